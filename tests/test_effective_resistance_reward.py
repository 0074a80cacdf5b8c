"""The whole per-step reward: vicinities to r_int, r_total and kappa."""

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig

CATEGORIES = ('buttons', 'goal', 'hazards', 'gremlins')


def lidar(envs=1, bins=32):
    return np.zeros((envs, len(CATEGORIES), bins))


def test_moving_toward_the_goal_earns_positive_r_int():
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES), num_envs=1)
    far, near = lidar(), lidar()
    far[0, 1, 4:6] = [0.40, 0.38]
    near[0, 1, 4:6] = [0.60, 0.58]
    start = reward.reset(far)
    step = reward.step(near, extrinsic=np.array([0.1]))
    # Only the goal is lit: its bins merge into one node of vicinity max(bins), joined to
    # the agent by one edge of that weight, so R_eff = 1 / vicinity (1 / conductance).
    assert start.resistance[0] == pytest.approx(1 / 0.40, rel=1e-12)
    assert step.metrics.resistance[0] == pytest.approx(1 / 0.60, rel=1e-12)
    expected = 1 / 0.40 - 1 / 0.60  # r_int = -(R(t+1) - R(t)) = 0.8333...
    assert step.intrinsic[0] == pytest.approx(expected, rel=1e-12)
    assert step.total[0] == pytest.approx(0.1 + 10.0 * expected, rel=1e-12)


def test_losing_and_recovering_the_goal():
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES), num_envs=2)
    seen, unseen = lidar(2), lidar(2)
    seen[:, 1, 0] = 0.5
    reward.reset(np.stack([seen[0], unseen[1]]))
    step = reward.step(np.stack([unseen[0], seen[1]]))
    np.testing.assert_allclose(step.intrinsic, [-5.0, 5.0])
    np.testing.assert_allclose(step.total, [-50.0, 50.0])


def test_kappa_can_be_switched_off():
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES, compute_kappa=False))
    observation = lidar()
    observation[0, 0, 3] = 0.5
    assert reward.reset(observation).kappa[0] == 0.0


def test_unknown_categories_name_the_valid_ones():
    with pytest.raises(ValueError, match='buttons, goal, hazards, gremlins'):
        RewardConfig(CATEGORIES, goal_category='target')
    with pytest.raises(ValueError, match='valid|categories are'):
        RewardConfig(CATEGORIES).category_index('walls')
    with pytest.raises(ValueError, match='distinct'):
        RewardConfig(('goal', 'goal'))
    with pytest.raises(ValueError, match='at least one'):
        RewardConfig(())


def test_wrong_shapes_and_bad_rewards_raise():
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES), num_envs=2)
    with pytest.raises(ValueError, match=r'shape \(2, 4, 32\)'):
        reward.reset(lidar(3))
    reward.reset(lidar(2))
    with pytest.raises(ValueError, match='finite rewards'):
        reward.step(lidar(2), extrinsic=np.array([0.0, np.nan]))


observations = st.lists(st.sampled_from([0.0, 0.0, 0.0, 0.05, 0.2, 0.5, 0.51, 0.9, 1.0]),
                        min_size=4 * 16, max_size=4 * 16)


@settings(max_examples=100, derandomize=True, deadline=None)
@given(st.lists(observations, min_size=2, max_size=6))
def test_no_nan_ever_leaves_as_a_reward(sequence):
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES), num_envs=1, num_bins=16)
    frames = [np.array(frame).reshape(1, 4, 16) for frame in sequence]
    reward.reset(frames[0])
    for frame in frames[1:]:
        step = reward.step(frame, extrinsic=np.array([0.0]))
        assert np.all(np.isfinite(step.intrinsic)) and np.all(np.isfinite(step.total))
        assert np.all(np.isfinite(step.metrics.kappa))


def test_fast_path_equals_the_graph_path():
    rng = np.random.default_rng(5)
    frame = np.where(rng.random((7, 4, 32)) < 0.75, 0.0, rng.random((7, 4, 32)))
    frame[3, 1] = 0.0
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES), num_envs=7)
    fast = reward.evaluate(frame)
    full = reward.evaluate(frame, keep_graphs=True)
    assert fast.graphs is None and full.graphs is not None
    np.testing.assert_array_equal(fast.resistance, full.resistance)
    np.testing.assert_array_equal(fast.goal_visible, full.goal_visible)
    np.testing.assert_array_equal(fast.kappa, full.kappa)
    assert not fast.goal_visible[3] and fast.resistance[3] == np.inf


def test_bad_vicinity_on_the_fast_path_names_the_problem():
    reward = EffectiveResistanceReward(RewardConfig(CATEGORIES))
    frame = lidar()
    frame[0, 2, 5] = np.nan
    with pytest.raises(ValueError, match='finite'):
        reward.evaluate(frame)
    frame[0, 2, 5] = 1.5
    with pytest.raises(ValueError, match=r'\[0, 1\]'):
        reward.evaluate(frame)


def test_step_one_equals_step():
    rng = np.random.default_rng(9)
    frames = np.where(rng.random((30, 1, 4, 32)) < 0.8, 0.0, rng.random((30, 1, 4, 32)))
    batch = EffectiveResistanceReward(RewardConfig(CATEGORIES))
    lean = EffectiveResistanceReward(RewardConfig(CATEGORIES))
    batch.reset(frames[0])
    lean.reset(frames[0])
    for frame in frames[1:]:
        step = batch.step(frame, extrinsic=np.array([0.25]))
        intrinsic, total, resistance, kappa, visible = lean.step_one(frame[0], 0.25)
        assert (intrinsic, total, resistance, kappa, visible) == (
            step.intrinsic[0], step.total[0], step.metrics.resistance[0], step.metrics.kappa[0],
            step.metrics.goal_visible[0])
    with pytest.raises(ValueError, match='finite'):
        lean.step_one(frames[1, 0], float('nan'))
    with pytest.raises(ValueError, match='one environment'):
        EffectiveResistanceReward(RewardConfig(CATEGORIES), num_envs=2).step_one(frames[1, 0])
