"""PPO's maths on inputs that tell each operand apart (reff_policy.ppo's surviving mutants)."""

import math

import pytest
import torch

from reff_policy.ppo import clipped_policy_loss, explained_variance, normalize, value_loss


def loss_of(ratio: float, advantage: float, clip: float = 0.2) -> float:
    """Return the clipped loss of one sample with this probability ratio and advantage."""
    old = torch.log(torch.tensor([0.5]))
    new = torch.log(torch.tensor([0.5 * ratio]))
    return clipped_policy_loss(new, old, torch.tensor([advantage]), clip).item()


def test_clipped_loss_clips_a_small_ratio_at_one_minus_clip():
    # A = -1, ratio 0.5: min(-0.5, 0.8 * -1) = -0.8, the lower bound of the clip binds.
    assert loss_of(0.5, -1.0) == pytest.approx(0.8)
    # A = -2: min(-1.0, -1.6).
    assert loss_of(0.5, -2.0) == pytest.approx(1.6)


def test_clipped_loss_multiplies_the_ratio_by_the_advantage():
    # A = 2, ratio 1.5: min(3.0, 1.2 * 2) = 2.4; A = 2, ratio 0.5: min(1.0, 0.8 * 2) = 1.0.
    assert loss_of(1.5, 2.0) == pytest.approx(-2.4)
    assert loss_of(0.5, 2.0) == pytest.approx(-1.0)
    # Inside the clip range the loss is -ratio * A.
    assert loss_of(1.1, 4.0) == pytest.approx(-4.4)


def test_clipped_loss_is_the_mean_over_samples():
    old = torch.log(torch.tensor([0.5, 0.5, 0.5]))
    new = torch.log(torch.tensor([0.75, 0.25, 0.5]))
    advantages = torch.tensor([2.0, -2.0, 0.5])
    # min(3, 2.4) = 2.4; min(-1, -1.6) = -1.6; min(0.5, 0.5) = 0.5.
    assert clipped_policy_loss(new, old, advantages, 0.2).item() == pytest.approx(
        -(2.4 - 1.6 + 0.5) / 3)


def test_value_loss_is_half_the_mean_squared_difference():
    assert value_loss(torch.tensor([1.0, 3.0]), torch.tensor([2.0, 1.0])).item() == 1.25


def test_normalize_adds_eps_to_the_standard_deviation():
    # std (biased) of [1, 2, 3] is sqrt(2/3); with eps = 1 the scale is sqrt(2/3) + 1.
    out = normalize(torch.tensor([1.0, 2.0, 3.0]), eps=1.0)
    scale = math.sqrt(2.0 / 3.0) + 1.0
    torch.testing.assert_close(out, torch.tensor([-1.0 / scale, 0.0, 1.0 / scale]))


def test_explained_variance_uses_biased_variances_of_residual_and_target():
    # Var(target) = 1.25, Var(residual [0, 0, 0, -1]) = 0.1875 (both with 1/n).
    value = explained_variance(torch.tensor([1.0, 2.0, 3.0, 5.0]),
                               torch.tensor([1.0, 2.0, 3.0, 4.0]))
    assert value == pytest.approx(1.0 - 0.1875 / 1.25)


def test_explained_variance_is_nan_only_for_a_constant_target():
    # Var([0, 2]) = 1 exactly: a finite answer, not the constant target's nan.
    assert explained_variance(torch.tensor([0.0, 2.0]), torch.tensor([0.0, 2.0])) == 1.0
    assert explained_variance(torch.tensor([1.0, 1.0]), torch.tensor([0.0, 2.0])) == 0.0
