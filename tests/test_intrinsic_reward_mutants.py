"""r_int and its tracker in the cases that surviving mutants of intrinsic_reward went through."""

import numpy as np
import pytest

from reff_reward.intrinsic_reward import (
    intrinsic_reward, IntrinsicRewardTracker, RewardWeights, total_reward)


def test_a_non_finite_difference_is_exactly_zero():
    reward = intrinsic_reward(np.array([np.inf, np.nan, 2.0]), np.array([np.inf, 1.0, np.inf]),
                              [True, True, True], [True, True, True])
    np.testing.assert_array_equal(reward, [0.0, 0.0, 0.0])


def test_any_shape_is_flattened_to_one_reward_per_environment():
    reward = intrinsic_reward(np.array([[2.0, 3.0]]), np.array([[1.0, 3.5]]),
                              np.array([[True, True]]), np.array([[True, False]]), beta=4.0)
    np.testing.assert_array_equal(reward, [1.0, -4.0])


def test_total_reward_is_float_for_integer_inputs():
    total = total_reward([1, 2], [0, 1], alpha=10)
    assert total.dtype == np.float64
    np.testing.assert_array_equal(total, [1.0, 12.0])


def test_zero_and_fractional_weights_are_valid():
    weights = RewardWeights(alpha=0.0, beta=0.5)
    assert (weights.alpha, weights.beta) == (0.0, 0.5)
    with pytest.raises(ValueError, match=r'alpha must be a finite number >= 0, got -1\.0'):
        RewardWeights(alpha=-1.0)


def test_tracker_state_is_three_rows_per_environment():
    assert IntrinsicRewardTracker(4).state.shape == (3, 4)


def test_tracker_loss_then_recovery_across_steps():
    tracker = IntrinsicRewardTracker(1, beta=5.0)
    tracker.reset(np.array([2.0]), np.array([True]))
    assert tracker.step(np.array([np.inf]), np.array([False]))[0] == -5.0
    assert tracker.step(np.array([np.inf]), np.array([False]))[0] == 0.0
    assert tracker.step(np.array([1.5]), np.array([True]))[0] == 5.0
    assert tracker.step(np.array([1.0]), np.array([True]))[0] == 0.5


def test_tracker_integer_mask_is_a_boolean_mask():
    tracker = IntrinsicRewardTracker(2, beta=5.0)
    tracker.reset(np.array([2.0, 3.0]), np.array([True, True]), mask=[1, 0])
    # Only environment 0 started: environment 1 is not primed and gives 0.
    np.testing.assert_array_equal(tracker.step(np.array([1.0, 1.0]), np.array([True, True])),
                                  [1.0, 0.0])


def test_tracker_rejects_a_resistance_of_the_wrong_shape_alone():
    tracker = IntrinsicRewardTracker(2)
    with pytest.raises(ValueError, match='expected arrays of shape'):
        tracker.step(np.zeros(3), np.zeros(2, bool))
    with pytest.raises(ValueError, match='expected arrays of shape'):
        tracker.step(np.zeros(2), np.zeros(3, bool))


def test_tracker_state_rows_are_resistance_and_0_1_flags():
    tracker = IntrinsicRewardTracker(2)
    np.testing.assert_array_equal(tracker.state, [[np.inf, np.inf], [0.0, 0.0], [0.0, 0.0]])
    tracker.reset(np.array([2.0, 3.0]), np.array([2, 0]))
    np.testing.assert_array_equal(tracker.state, [[2.0, 3.0], [1.0, 0.0], [1.0, 1.0]])
    tracker.step(np.array([1.5, np.inf]), np.array([True, False]))
    np.testing.assert_array_equal(tracker.state, [[1.5, np.inf], [1.0, 0.0], [1.0, 1.0]])
