"""r_int of section 3.2 (all four cases), eq. 1, and the per-environment tracker."""

import math

import numpy as np
import pytest

from reff_reward.intrinsic_reward import (
    intrinsic_reward, IntrinsicRewardTracker, RewardWeights, total_reward)


def test_the_four_cases():
    before = np.array([2.0, 2.0, np.inf, np.inf])
    after = np.array([1.5, np.inf, 1.0, np.inf])
    seen_before = np.array([True, True, False, False])
    seen_after = np.array([True, False, True, False])
    reward = intrinsic_reward(before, after, seen_before, seen_after, beta=5.0)
    np.testing.assert_allclose(reward, [0.5, -5.0, 5.0, 0.0])


def test_resistance_rising_is_penalised():
    assert intrinsic_reward(np.array([1.0]), np.array([1.25]), [True], [True])[0] == -0.25


def test_non_finite_resistance_never_becomes_a_nan_reward():
    reward = intrinsic_reward(np.array([np.inf, np.nan]), np.array([np.inf, 1.0]),
                              [True, True], [True, True])
    assert np.all(np.isfinite(reward))


def test_alpha_scales_all_of_r_int():
    np.testing.assert_allclose(total_reward([0.1, 0.0], [-5.0, 0.5], alpha=10.0), [-49.9, 5.0])


def test_tracker_primes_on_reset_and_resets_per_environment():
    tracker = IntrinsicRewardTracker(2, beta=5.0)
    tracker.reset(np.array([2.0, np.inf]), np.array([True, False]))
    np.testing.assert_allclose(tracker.step(np.array([1.0, 3.0]), np.array([True, True])),
                               [1.0, 5.0])
    np.testing.assert_allclose(tracker.step(np.array([np.inf, 2.0]), np.array([False, True])),
                               [-5.0, 1.0])
    # Environment 0 starts a new episode; environment 1 carries on.
    tracker.reset(np.array([4.0, 0.0]), np.array([True, True]), mask=np.array([True, False]))
    np.testing.assert_allclose(tracker.step(np.array([3.0, 2.5]), np.array([True, True])),
                               [1.0, -0.5])


def test_tracker_without_reset_gives_zero_first():
    tracker = IntrinsicRewardTracker(1)
    assert tracker.step(np.array([1.0]), np.array([True]))[0] == 0.0
    assert tracker.step(np.array([0.5]), np.array([True]))[0] == 0.5


def test_defaults_are_the_papers():
    weights = RewardWeights()
    assert (weights.alpha, weights.beta) == (10.0, 5.0)


@pytest.mark.parametrize('kwargs', [{'alpha': -1.0}, {'beta': math.nan}, {'beta': math.inf}])
def test_bad_weights(kwargs):
    with pytest.raises(ValueError):
        RewardWeights(**kwargs)


def test_bad_tracker_use():
    with pytest.raises(ValueError, match='num_envs'):
        IntrinsicRewardTracker(0)
    tracker = IntrinsicRewardTracker(2)
    with pytest.raises(ValueError, match='shape'):
        tracker.step(np.zeros(3), np.zeros(3, bool))
    with pytest.raises(ValueError, match='mask'):
        tracker.reset(np.zeros(2), np.zeros(2, bool), mask=np.ones(3, bool))
