"""The compiled reward step against the graph path: wrap, kappa and visibility flags, step_one."""

import numpy as np
import pytest

from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.graph import GraphConfig
from reff_reward.intrinsic_reward import RewardWeights

CATEGORIES = ('buttons', 'goal', 'hazards')


def frame(goal=True):
    """Return one (1, C, 16) frame: a button lit across bins 15 and 0 (a wrapping segment)."""
    vicinity = np.zeros((1, len(CATEGORIES), 16))
    vicinity[0, 0, [14, 15]] = [0.6, 0.62]
    vicinity[0, 0, [0, 1]] = [0.64, 0.3]
    vicinity[0, 2, 7] = 0.4
    if goal:
        vicinity[0, 1, 4] = 0.5
    return vicinity


@pytest.mark.parametrize('wrap', [True, False])
@pytest.mark.parametrize('kappa', [True, False])
def test_the_stepped_metrics_are_the_graph_paths(wrap, kappa):
    config = RewardConfig(CATEGORIES, graph=GraphConfig(wrap=wrap), compute_kappa=kappa)
    graph_path = EffectiveResistanceReward(config, num_bins=16)
    for goal in (True, False):
        reward = EffectiveResistanceReward(config, num_bins=16)
        reward.reset(frame(not goal))
        step = reward.step(frame(goal))
        expected = graph_path.evaluate(frame(goal), keep_graphs=True)
        fast = graph_path.evaluate(frame(goal))
        for metrics in (step.metrics, fast):
            np.testing.assert_array_equal(metrics.resistance, expected.resistance)
            np.testing.assert_array_equal(metrics.kappa, expected.kappa)
        assert step.metrics.goal_visible.tolist() == [goal]
        assert expected.goal_visible.tolist() == [goal]
        assert (step.metrics.kappa[0] > 0.0) == kappa
        lean = EffectiveResistanceReward(config, num_bins=16)
        lean.reset(frame(not goal))
        intrinsic, total, resistance, kappa_one, visible = lean.step_one(frame(goal)[0])
        assert (intrinsic, resistance, kappa_one, visible) == (
            step.intrinsic[0], step.metrics.resistance[0], step.metrics.kappa[0], goal)
        # No r_ext given: r_total is alpha * r_int.
        assert total == 10.0 * intrinsic


def test_the_wrap_flag_changes_the_graph():
    wrapped, cut = (EffectiveResistanceReward(
        RewardConfig(CATEGORIES, graph=GraphConfig(wrap=wrap)), num_bins=16)
        for wrap in (True, False))
    assert wrapped.evaluate(frame()).resistance[0] != cut.evaluate(frame()).resistance[0]


def test_step_one_converts_other_layouts_and_checks_the_shape():
    config = RewardConfig(CATEGORIES)
    for vicinity in (frame()[0].astype(np.float32), np.asfortranarray(frame()[0])):
        expected = EffectiveResistanceReward(config, num_bins=16)
        expected.reset(frame(False))
        want = expected.step_one(np.ascontiguousarray(vicinity, dtype=np.float64), 0.5)
        reward = EffectiveResistanceReward(config, num_bins=16)
        reward.reset(frame(False))
        assert reward.step_one(vicinity, 0.5) == want
    reward = EffectiveResistanceReward(config, num_bins=16)
    for shape in ((len(CATEGORIES), 8), (16,), (1, len(CATEGORIES), 16)):
        with pytest.raises(ValueError, match='vicinity must have shape'):
            reward.step_one(np.zeros(shape))


def test_step_one_names_a_bad_vicinity():
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES), num_bins=16)
    bad = frame()[0]
    bad[2, 3] = 1.5
    with pytest.raises(ValueError, match=r'vicinity values must lie in \[0, 1\]'):
        reward.step_one(bad)
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match='vicinity must be finite'):
        reward.step_one(bad)


def test_the_config_keeps_categories_as_a_tuple_and_finds_them():
    config = RewardConfig(['buttons', 'goal'])
    assert config.categories == ('buttons', 'goal') and config.goal_index == 1
    assert config.category_index('goal') == 1 and config.category_index('buttons') == 0
    with pytest.raises(ValueError, match="^unknown category 'walls'; the categories are "
                                         'buttons, goal$'):
        config.category_index('walls')


def test_step_keeping_the_graphs_gives_the_fast_steps_numbers():
    config = RewardConfig(CATEGORIES)
    fast, kept = (EffectiveResistanceReward(config, num_bins=16) for _ in range(2))
    for reward in (fast, kept):
        reward.reset(frame(False))
    quick = fast.step(frame(), extrinsic=np.array([0.5]))
    full = kept.step(frame(), extrinsic=np.array([0.5]), keep_graphs=True)
    assert quick.metrics.graphs is None and full.metrics.graphs is not None
    assert full.metrics.graphs.weights.shape[0] == 1
    for a, b in ((quick.intrinsic, full.intrinsic), (quick.total, full.total),
                 (quick.metrics.resistance, full.metrics.resistance),
                 (quick.metrics.kappa, full.metrics.kappa),
                 (quick.metrics.goal_visible, full.metrics.goal_visible)):
        np.testing.assert_array_equal(a, b)
    assert full.intrinsic[0] == 5.0 and full.total[0] == 50.5  # the goal came into view
    with pytest.raises(ValueError, match=r'extrinsic must be 1 finite rewards'):
        kept.step(frame(), extrinsic=np.array([np.inf]), keep_graphs=True)


def test_step_with_a_goal_override_tracks_the_given_goal():
    reward = EffectiveResistanceReward(RewardConfig(('buttons', 'hazards'), goal_category=None),
                                       num_bins=16)
    empty = np.zeros((1, 2, 16))
    start = reward.reset(empty, goal_override=np.array([[0.4, 0.3]]))
    assert start.resistance[0] == pytest.approx(1 / 0.4, rel=1e-12)
    step = reward.step(empty, extrinsic=np.array([0.1]), goal_override=np.array([[0.6, 0.3]]))
    assert step.metrics.graphs is None and step.metrics.goal_visible.tolist() == [True]
    assert step.metrics.resistance[0] == pytest.approx(1 / 0.6, rel=1e-12)
    assert step.intrinsic[0] == pytest.approx(1 / 0.4 - 1 / 0.6, rel=1e-12)
    assert step.total[0] == pytest.approx(0.1 + 10.0 * (1 / 0.4 - 1 / 0.6), rel=1e-12)
    lost = reward.step(empty, goal_override=np.array([[0.0, 0.3]]))
    assert lost.metrics.goal_visible.tolist() == [False]
    assert (lost.intrinsic[0], lost.total[0]) == (-5.0, -50.0)


def test_step_names_a_bad_vicinity():
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES), num_bins=16)
    reward.reset(frame())
    bad = frame()
    bad[0, 2, 3] = 1.5
    with pytest.raises(ValueError, match=r'vicinity values must lie in \[0, 1\]'):
        reward.step(bad)


def test_given_bearings_are_used_and_checked():
    config = RewardConfig(CATEGORIES)
    bearings = np.linspace(0.0, 3.0, 16)
    reward = EffectiveResistanceReward(config, bearings=bearings)
    np.testing.assert_array_equal(reward.bearings, np.broadcast_to(bearings, (3, 16)))
    for shape in ((2, 16), (3, 2, 16)):
        with pytest.raises(ValueError, match=r'bearings must have shape \(bins,\) or \(3, bins\)'):
            EffectiveResistanceReward(config, bearings=np.zeros(shape))


def test_without_a_goal_category_no_category_is_the_goal():
    reward = EffectiveResistanceReward(RewardConfig(('buttons', 'hazards'), goal_category=None),
                                       num_bins=16)
    lit = np.zeros((1, 2, 16))
    lit[0, 1, 3] = 0.5
    for metrics in (reward.evaluate(lit), reward.evaluate(lit, keep_graphs=True),
                    reward.reset(lit), reward.step(lit).metrics):
        assert metrics.goal_visible.tolist() == [False] and metrics.resistance[0] == np.inf


def test_reset_masks_and_keeps_graphs_only_when_asked():
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES), num_envs=2, num_bins=16)
    both = np.concatenate([frame(), frame()])
    assert reward.reset(np.concatenate([frame(), frame(False)])).graphs is None
    assert reward.reset(both, mask=np.array([True, False]), keep_graphs=True).graphs is not None
    # Environment 0 restarted with the goal in view; environment 1 still had it hidden.
    np.testing.assert_array_equal(reward.step(both).intrinsic, [0.0, 5.0])


def test_the_graph_path_loses_the_goal_at_the_configured_beta():
    config = RewardConfig(CATEGORIES, weights=RewardWeights(alpha=1.0, beta=2.0))
    reward = EffectiveResistanceReward(config, num_bins=16)
    reward.reset(frame())
    step = reward.step(frame(False), extrinsic=np.array([0.5]), keep_graphs=True)
    assert (step.intrinsic[0], step.total[0]) == (-2.0, -1.5)


def test_an_empty_category_list_is_named():
    with pytest.raises(ValueError, match='^categories must name at least one LiDAR category$'):
        RewardConfig(())
