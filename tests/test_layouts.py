"""Upstream's layouts: each object within the extent shrunk by its keepout, the goal drawn last."""

import math

import numpy as np
import pytest

from reff_sim.point_env import PointTaskEnv
from reff_sim.tasks import (
    _upstream_centres, AGENT_KEEPOUT, LAYOUT_MODES, LayoutError, sample_layout, task_spec, TASKS)


def objects_of(spec, agent, layout, goal):
    """Return (x, y, keepout) of everything placed, the zone goal included."""
    placed = [(agent[0], agent[1], AGENT_KEEPOUT)]
    for index, (objects, rows) in enumerate(zip(spec.objects, layout)):
        for k, (x, y, _) in enumerate(rows):
            keepout = objects.keepout
            if spec.goal_kind == 'button' and index == 0 and k == 0:
                keepout = max(keepout, spec.goal_keepout)
            placed.append((x, y, keepout))
    if spec.goal_kind == 'zone':
        placed.append((goal[0], goal[1], spec.goal_keepout))
    return placed


@pytest.mark.parametrize('task', TASKS)
@pytest.mark.parametrize('level', [0, 1, 2])
def test_every_object_lies_within_the_extent_shrunk_by_its_keepout(task, level):
    spec = task_spec(task, level)
    rng = np.random.default_rng(level)
    for _ in range(60):
        placed = objects_of(spec, *sample_layout(spec, rng))
        for x, y, keepout in placed:
            assert max(abs(x), abs(y)) <= spec.extent - keepout
        for i, (x, y, k) in enumerate(placed):
            for px, py, pk in placed[i + 1:]:
                assert math.hypot(x - px, y - py) >= k + pk


def test_the_earlier_sampling_uses_the_whole_extent_and_stays_an_option():
    spec = task_spec('fading', 2)
    rng = np.random.default_rng(4)
    beyond = 0
    for _ in range(60):
        placed = objects_of(spec, *sample_layout(spec, rng, mode='unshrunk'))
        assert all(max(abs(x), abs(y)) <= spec.extent for x, y, _ in placed)
        beyond += sum(max(abs(x), abs(y)) > spec.extent - k for x, y, k in placed)
    assert beyond > 0
    assert LAYOUT_MODES == ('upstream', 'unshrunk')
    with pytest.raises(ValueError, match='unknown layout mode'):
        sample_layout(spec, rng, mode='wide')
    with pytest.raises(ValueError, match='unknown layout_mode'):
        PointTaskEnv('fading', 2, layout_mode='wide')


def test_the_goal_zone_is_drawn_last_against_everything_else():
    # Upstream builds the layout with a goal, then draws the goal again: the final goal need
    # not keep away from where the first one was, only from the robot and the objects. The
    # same seed without the redraw gives the same layout but for the goal's first spot.
    spec = task_spec('fading', 1)
    keepouts = np.array([AGENT_KEEPOUT, spec.goal_keepout]
                        + [o.keepout for o in spec.objects for _ in range(o.count)])
    near_first = 0
    for seed in range(200):
        once, twice = np.empty((keepouts.size, 2)), np.empty((keepouts.size, 2))
        assert _upstream_centres(seed, spec.extent, keepouts, -1, 100, 10_000, once)
        assert _upstream_centres(seed, spec.extent, keepouts, 1, 100, 10_000, twice)
        np.testing.assert_array_equal(np.delete(once, 1, 0), np.delete(twice, 1, 0))
        assert not np.array_equal(once[1], twice[1])
        others = np.delete(twice, 1, 0)
        gaps = np.hypot(*(others - twice[1]).T)
        assert (gaps >= spec.goal_keepout + np.delete(keepouts, 1)).all()
        near_first += np.hypot(*(twice[1] - once[1])) < 2 * spec.goal_keepout
    assert near_first > 0


def test_a_layout_that_cannot_be_placed_says_so():
    spec = task_spec('navigation', 2)
    with pytest.raises(LayoutError, match='attempts'):
        sample_layout(spec, np.random.default_rng(0), tries=1, layouts=2)
