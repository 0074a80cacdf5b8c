"""
SRL-Std and SRL-Diff: surprise-based intrinsic rewards (Achiam & Sastry 2017).

A Gaussian MLP dynamics model P_phi(s' | s, a) (diagonal covariance, both mean
and log-std predicted) is fitted online to every rollout by maximum likelihood.

* SRL-Std, *surprisal*: r_int = -log P_phi(s_{t+1} | s_t, a_t).
* SRL-Diff, *k-step learning progress*: r_int = log P_phi_t(s' | s, a) -
  log P_phi_{t-z}(s' | s, a), phi_{t-z} being the model of z iterations before,
  kept in a stream of saved models.

Both are weighted as that paper does, eta = eta_0 / max(1, |mean r_ext|) over the
rollout, then clipped to +-``bonus_clip`` (ours: a dimension that first moves after
the model learnt it still makes a surprisal of 1e4 and more, which would swamp the
value targets). Adapted on-policy: the model is refitted after each PPO iteration by a
few Adam epochs (the paper takes a KL-constrained step on it instead).
Observations are standardised by running statistics that live inside each
saved model, so an old model scores with the statistics it was fitted under.
"""

from collections import deque
import copy
import math

import numpy as np
import torch
from torch import nn

from reff_policy.baselines.baseline_config import SurpriseConfig
from reff_policy.baselines.transitions import ExplorationBonus, RunningMeanStd, Transitions

LOG_STD_RANGE = (-3.0, 2.0)
"""The model's log-std is squashed into this range, so a likelihood stays finite."""
CLIP = 10.0
"""Standardised observations are clipped to +-CLIP (rare LiDAR blips otherwise explode)."""
STD_FLOOR = 0.01
"""A dimension's scale is at least this, so one that has not varied yet cannot make the
likelihood explode when it first does."""


def eta(eta0: float, extrinsic: torch.Tensor) -> float:
    """Return the bonus weight eta_0 / max(1, |mean r_ext|) (Achiam & Sastry, section 4)."""
    if not eta0 >= 0:
        raise ValueError(f'eta0 must be >= 0, got {eta0}')
    return float(eta0 / max(1.0, abs(float(extrinsic.float().mean()))))


def gaussian_log_likelihood(target: torch.Tensor, mean: torch.Tensor,
                            log_std: torch.Tensor) -> torch.Tensor:
    """Return log N(target; mean, diag(exp(log_std))^2), summed over the last axis."""
    z = (target - mean) * torch.exp(-log_std)
    return -(0.5 * z ** 2 + log_std + 0.5 * math.log(2 * math.pi)).sum(-1)


class GaussianDynamicsModel(nn.Module):
    """P_phi(s' | s, a): an MLP giving the mean and log-std of the standardised s'."""

    def __init__(self, observation_size: int, action_size: int, hidden: int = 64) -> None:
        """Build the model with its own observation statistics."""
        super().__init__()
        self.network = nn.Sequential(
            nn.Linear(observation_size + action_size, hidden), nn.Tanh(),
            nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, 2 * observation_size))
        self.register_buffer('observation_mean', torch.zeros(observation_size))
        self.register_buffer('observation_std', torch.ones(observation_size))

    def standardise(self, observation: torch.Tensor) -> torch.Tensor:
        """Return the observation in the model's units."""
        return (observation - self.observation_mean) / self.observation_std

    def log_likelihood(self, observation: torch.Tensor, action: torch.Tensor,
                       next_observation: torch.Tensor) -> torch.Tensor:
        """Return log P_phi(s' | s, a) per transition, a density over the raw s'.

        The model works in standardised units; the change of variables
        (minus the sum of log scales) makes models with different statistics
        comparable, as SRL-Diff's difference needs.
        """
        inputs = self.standardise(observation).clamp(-CLIP, CLIP)
        mean, raw = self.network(torch.cat([inputs, action], -1)).chunk(2, -1)
        low, high = LOG_STD_RANGE
        log_std = low + 0.5 * (high - low) * (torch.tanh(raw) + 1.0)
        target = self.standardise(next_observation).clamp(-CLIP, CLIP)
        return (gaussian_log_likelihood(target, mean, log_std)
                - torch.log(self.observation_std).sum())


class SurprisalBonus(ExplorationBonus):
    """SRL-Std: r_int = -log P_phi(s' | s, a), weighted by eta."""

    def __init__(self, observation_size: int, action_size: int, config: SurpriseConfig,
                 seed: int = 0) -> None:
        """Create the dynamics model and its optimiser."""
        torch.manual_seed(seed)
        self.config = config
        self.model = GaussianDynamicsModel(observation_size, action_size, config.hidden)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.learning_rate)
        self.statistics = RunningMeanStd((observation_size,))
        self.generator = torch.Generator().manual_seed(seed)
        self.weight = 1.0

    def _log_likelihood(self, model: GaussianDynamicsModel, batch: Transitions) -> torch.Tensor:
        with torch.no_grad():
            return model.log_likelihood(batch.flat('observations'), batch.flat('actions'),
                                        batch.flat('next_observations'))

    def compute(self, batch: Transitions) -> np.ndarray:
        """Return eta * surprisal for each transition."""
        surprisal = -self._log_likelihood(self.model, batch)
        bonus = (eta(self.config.eta0, batch.extrinsic) * surprisal).clamp(
            -self.config.bonus_clip, self.config.bonus_clip)
        return bonus.reshape(batch.ends.shape).numpy().astype(np.float64)

    def update(self, batch: Transitions) -> dict[str, float]:
        """Refresh the statistics and fit the model to the rollout by maximum likelihood."""
        observations, actions = batch.flat('observations'), batch.flat('actions')
        next_observations = batch.flat('next_observations')
        self.statistics.update(observations)
        self.model.observation_mean.copy_(self.statistics.mean)
        self.model.observation_std.copy_(torch.sqrt(self.statistics.var).clamp(min=STD_FLOOR))
        count, size = observations.shape[0], self.config.minibatch_size
        total, steps = 0.0, 0
        for _ in range(self.config.epochs):
            order = torch.randperm(count, generator=self.generator)
            for start in range(0, count, size):
                index = order[start:start + size]
                loss = -self.model.log_likelihood(observations[index], actions[index],
                                                  next_observations[index]).mean()
                self.optimizer.zero_grad()
                loss.backward()
                self.optimizer.step()
                total += loss.item()
                steps += 1
        return {'dynamics_nll': total / max(steps, 1)}


class LearningProgressBonus(SurprisalBonus):
    """SRL-Diff: r_int = log P_phi_t(s' | s, a) - log P_phi_{t-z}(s' | s, a), weighted by eta."""

    def __init__(self, observation_size: int, action_size: int, config: SurpriseConfig,
                 seed: int = 0) -> None:
        """Create the model and the stream of its saved copies (up to z + 1)."""
        super().__init__(observation_size, action_size, config, seed)
        self.stream: deque[GaussianDynamicsModel] = deque([copy.deepcopy(self.model)],
                                                          maxlen=config.z + 1)

    def compute(self, batch: Transitions) -> np.ndarray:
        """Return eta * (log-likelihood now - log-likelihood z models ago)."""
        progress = (self._log_likelihood(self.model, batch)
                    - self._log_likelihood(self.stream[0], batch))
        bonus = (eta(self.config.eta0, batch.extrinsic) * progress).clamp(
            -self.config.bonus_clip, self.config.bonus_clip)
        return bonus.reshape(batch.ends.shape).numpy().astype(np.float64)

    def update(self, batch: Transitions) -> dict[str, float]:
        """Fit the model, then save a copy of it into the stream."""
        losses = super().update(batch)
        self.stream.append(copy.deepcopy(self.model))
        return losses
