"""
SRL-Std and SRL-Diff: surprise-based intrinsic rewards (Achiam & Sastry 2017).

A Gaussian MLP dynamics model P_phi(s' | s, a) (diagonal covariance, both mean
and log-std predicted) is fitted online to every rollout by maximum likelihood.

* SRL-Std, *surprisal*: r_int = -log P_phi(s_{t+1} | s_t, a_t).
* SRL-Diff, *k-step learning progress*: r_int = log P_phi_t(s' | s, a) -
  log P_phi_{t-z}(s' | s, a), phi_{t-z} being the model of z iterations before,
  kept in a stream of saved models.

Both are weighted as the authors' code does (:func:`weighted_bonus`): the raw bonus b of
the rollout is scaled by eta_0 / max(1, |mean b|), and where mean b is negative, shifted
up by eta_0 * |mean b| / max(1, |mean b|) so that its mean is not negative (their
``normalize_bonus`` and ``nonnegative_bonus_mean``). It is then clipped to
+-``bonus_clip`` (ours: a dimension that first moves after the model learnt it still makes
a surprisal of 1e4 and more, which would swamp the value targets).

The model is fitted as theirs is, on a replay pool of the last ``pool_size`` transitions
(100k), a random ``fit_batch`` (10k) of them after each PPO iteration; where they take a
KL-constrained step, ours takes ``epochs`` Adam passes over that batch. SRL-Diff compares
with the model of z iterations before only once one exists: until z fitted models have
been saved its bonus is 0 (theirs compares with the untrained model until its queue
fills, which pays a large positive bonus while the model learns). Observations are
standardised by running statistics that live inside each saved model, so an old model
scores with the statistics it was fitted under.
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


def weighted_bonus(raw: torch.Tensor, eta0: float) -> torch.Tensor:
    """Return the rollout's bonus as the authors weight it.

    ``eta0 * raw / max(1, |mean raw|)``, minus ``eta0 * min(0, mean raw / max(1, |mean
    raw|))``: the weight falls as the bonus grows (Achiam & Sastry, section 4, eta =
    eta_0 / max(1, |mean r_int|)), and a negative mean is shifted to 0.
    """
    if not eta0 >= 0:
        raise ValueError(f'eta0 must be >= 0, got {eta0}')
    mean = float(raw.double().mean())
    scale = max(1.0, abs(mean))
    return eta0 * raw / scale - eta0 * min(0.0, mean / scale)


class ReplayPool:
    """The last ``size`` transitions (s, a, s'), oldest overwritten first."""

    def __init__(self, size: int, observation_size: int, action_size: int) -> None:
        """Allocate the pool."""
        self.observations = torch.zeros(size, observation_size)
        self.actions = torch.zeros(size, action_size)
        self.next_observations = torch.zeros(size, observation_size)
        self.size, self.count, self.top = size, 0, 0

    def add(self, observations: torch.Tensor, actions: torch.Tensor,
            next_observations: torch.Tensor) -> None:
        """Append transitions (the true next observation at an episode's end)."""
        for start in range(0, observations.shape[0], self.size):
            part = slice(start, start + self.size)
            count = observations[part].shape[0]
            index = (self.top + torch.arange(count)) % self.size
            self.observations[index] = observations[part]
            self.actions[index] = actions[part]
            self.next_observations[index] = next_observations[part]
            self.top = (self.top + count) % self.size
            self.count = min(self.size, self.count + count)

    def sample(self, count: int, generator: torch.Generator
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Return ``count`` transitions drawn uniformly (all of them if fewer are held)."""
        if self.count <= count:
            index = torch.arange(self.count)
        else:
            index = torch.randint(self.count, (count,), generator=generator)
        return self.observations[index], self.actions[index], self.next_observations[index]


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
            nn.Linear(observation_size + action_size, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 2 * observation_size))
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
        self.pool = ReplayPool(config.pool_size, observation_size, action_size)
        self.generator = torch.Generator().manual_seed(seed)
        self.weight = 1.0

    def _log_likelihood(self, model: GaussianDynamicsModel, batch: Transitions) -> torch.Tensor:
        with torch.no_grad():
            return model.log_likelihood(batch.flat('observations'), batch.flat('actions'),
                                        batch.flat('next_observations'))

    def _weighted(self, raw: torch.Tensor, batch: Transitions) -> np.ndarray:
        bonus = weighted_bonus(raw, self.config.eta0).clamp(
            -self.config.bonus_clip, self.config.bonus_clip)
        return bonus.reshape(batch.ends.shape).numpy().astype(np.float64)

    def compute(self, batch: Transitions) -> np.ndarray:
        """Return the weighted surprisal of each transition."""
        return self._weighted(-self._log_likelihood(self.model, batch), batch)

    def update(self, batch: Transitions) -> dict[str, float]:
        """Pool the rollout, refresh the statistics, fit the model on a batch of the pool."""
        self.pool.add(batch.flat('observations'), batch.flat('actions'),
                      batch.flat('next_observations'))
        self.statistics.update(batch.flat('observations'))
        observations, actions, next_observations = self.pool.sample(self.config.fit_batch,
                                                                    self.generator)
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
    """SRL-Diff: r_int = log P_phi_t(s' | s, a) - log P_phi_{t-z}(s' | s, a), weighted."""

    def __init__(self, observation_size: int, action_size: int, config: SurpriseConfig,
                 seed: int = 0) -> None:
        """Create the model and the stream of its fitted copies (up to z + 1)."""
        super().__init__(observation_size, action_size, config, seed)
        self.stream: deque[GaussianDynamicsModel] = deque(maxlen=config.z + 1)

    def compute(self, batch: Transitions) -> np.ndarray:
        """Return the weighted (log-likelihood now - log-likelihood z fitted models ago).

        0 until the stream holds a fitted model z iterations older than the current one.
        """
        if len(self.stream) <= self.config.z:
            return np.zeros(tuple(batch.ends.shape))
        progress = (self._log_likelihood(self.model, batch)
                    - self._log_likelihood(self.stream[0], batch))
        return self._weighted(progress, batch)

    def update(self, batch: Transitions) -> dict[str, float]:
        """Fit the model, then save a copy of it into the stream."""
        losses = super().update(batch)
        self.stream.append(copy.deepcopy(self.model))
        return losses
