"""Algorithm 1's inputs, checks and output types, where mutants of reff_reward.graph survived."""

import math

import numpy as np
import pytest

from reff_reward.graph import build_graph, build_graph_batch, GraphConfig
from reff_reward.scan_model import pseudo_lidar_bearings

BEARINGS = pseudo_lidar_bearings(8)


def rings(categories=2, envs=1):
    return np.zeros((envs, categories, 8))


@pytest.mark.parametrize('shape', [(1, 0, 8), (1, 2, 0), (2, 8)])
def test_vicinity_needs_a_category_and_a_bin(shape):
    with pytest.raises(ValueError, match=r'^vicinity must have shape \(envs, categories, bins\) '
                                         'with at least one category and bin'):
        build_graph_batch(np.zeros(shape), BEARINGS[:max(shape[-1], 1)], None)


def test_one_bin_is_enough():
    batch = build_graph_batch(np.full((1, 1, 1), 0.5), np.zeros(1), 0)
    assert batch.goal_visible.tolist() == [True]
    assert batch.effective_resistance()[0] == pytest.approx(2.0)


def test_the_messages_name_the_problem():
    with pytest.raises(ValueError, match='^bearings must be finite$'):
        build_graph_batch(rings(), np.full(8, np.nan), None)
    with pytest.raises(ValueError, match='^give the goal either as a category or as '
                                         'goal_override, not both$'):
        build_graph_batch(rings(), BEARINGS, 1, goal_override=np.array([[0.5, 0.0]]))
    with pytest.raises(ValueError, match=r'^vicinity must be finite \(found NaN or inf\)$'):
        build_graph_batch(np.full((1, 2, 8), np.nan), BEARINGS, None)
    with pytest.raises(ValueError, match=r'^vicinity values must lie in \[0, 1\], got range '
                                         r'\[0\.0, 1\.5\]$'):
        bad = rings()
        bad[0, 1, 2] = 1.5
        build_graph_batch(bad, BEARINGS, None)
    with pytest.raises(ValueError, match=r'^vicinity must have shape \(categories, bins\), '
                                         r'got \(1, 2, 8\)$'):
        build_graph(rings(), BEARINGS, None)


@pytest.mark.parametrize('override', [np.zeros((2, 2)), np.zeros((1, 3)),
                                      np.array([[0.5, np.nan]])])
def test_goal_override_is_one_finite_pair_per_environment(override):
    with pytest.raises(ValueError, match=r'^goal_override must be finite \(vicinity, bearing\) '
                                         r'pairs of shape \(1, 2\), got'):
        build_graph_batch(rings(3), BEARINGS, None, goal_override=override)


@pytest.mark.parametrize('vicinity', [-0.1, 1.5])
def test_goal_override_vicinity_lies_in_0_1(vicinity):
    with pytest.raises(ValueError, match=r'^goal_override vicinities must lie in \[0, 1\]$'):
        build_graph_batch(rings(), BEARINGS, None, goal_override=np.array([[vicinity, 0.0]]))


@pytest.mark.parametrize('vicinity, bearing', [(1.0, 0.0), (0.5, -3.0), (0.5, 4.0)])
def test_goal_override_bearings_are_any_angle(vicinity, bearing):
    batch = build_graph_batch(rings(), BEARINGS, None,
                              goal_override=np.array([[vicinity, bearing]]))
    assert batch.effective_resistance()[0] == pytest.approx(1.0 / vicinity)
    assert batch.bearing[0, -1] == pytest.approx(math.atan2(math.sin(bearing),
                                                            math.cos(bearing)))


def test_without_a_goal_category_no_category_is_the_goal():
    lit = rings(3)
    lit[0, 1, 2] = 0.5
    batch = build_graph_batch(lit, BEARINGS, None)
    assert batch.goal_visible.tolist() == [False]
    assert batch.category[0].tolist() == [-1, 1, -2]


def test_the_wrap_setting_reaches_the_segmentation():
    lit = rings(1)
    lit[0, 0, [0, 7]] = [0.5, 0.55]
    lit[0, 0, 3] = 0.4
    wrapped = build_graph_batch(lit, BEARINGS, None)
    cut = build_graph_batch(lit, BEARINGS, None, GraphConfig(wrap=False))
    assert wrapped.valid[0].sum() == 3 and cut.valid[0].sum() == 4


def test_output_arrays_have_their_documented_types():
    lit = rings(2, envs=2)
    lit[0, 0, 1] = 0.5
    lit[1, 1, 4] = 0.7
    batch = build_graph_batch(lit, BEARINGS, 1)
    assert batch.category.dtype == np.int64 and batch.node_of_bin.dtype == np.int64
    assert batch.representative.dtype == np.bool_ and batch.valid.dtype == np.bool_
    graph = batch.graph(1)
    assert graph.categories.dtype == np.int64 and graph.representative.dtype == np.bool_


def test_config_limits():
    assert GraphConfig(weight_floor=1.0).weight_floor == 1.0
    assert GraphConfig(max_dist=0.5).max_dist == 0.5
    with pytest.raises(ValueError, match=r'^weight_floor must lie in \(0, 1\], got 1\.5$'):
        GraphConfig(weight_floor=1.5)
    with pytest.raises(ValueError, match='^max_dist must be a positive finite number, got 0.0$'):
        GraphConfig(max_dist=0.0)
