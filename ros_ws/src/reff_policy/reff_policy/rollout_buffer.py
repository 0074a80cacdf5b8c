"""
RolloutBuffer: one PPO rollout's per-step tensors, preallocated as (steps, envs, ...).

Shared by the in-process trainer (:mod:`reff_policy.train`, ``envs`` environments
stepped together) and online training over topics (:mod:`reff_policy.online_ppo`,
one environment). A step is :meth:`RolloutBuffer.add`-ed with its reward already
bootstrapped where a time limit cut in (:func:`reff_policy.ppo.bootstrap_truncated`);
when the buffer is full, :meth:`RolloutBuffer.compute_advantages` runs GAE over it
(:func:`reff_policy.ppo.generalized_advantages`) and :meth:`RolloutBuffer.flat` gives
the (steps * envs, ...) arrays PPO's update takes. Per-step data that only some methods
read (a baseline's true next observations, positions, goals) lives in
:attr:`RolloutBuffer.extras`, allocated by whoever reads it (:meth:`RolloutBuffer.extra`).
"""

from typing import NamedTuple

import numpy as np
import torch

from reff_policy.ppo import generalized_advantages


class FlatRollout(NamedTuple):
    """A rollout flattened to (steps * envs, ...), as :func:`ppo_update` takes it."""

    observations: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor


class RolloutBuffer:
    """The observations, actions, log-probabilities, values, rewards and ends of a rollout."""

    def __init__(self, steps: int, envs: int, observation_size: int, action_size: int) -> None:
        """Allocate zeroed (steps, envs, ...) arrays; nothing is filled yet."""
        if steps < 1 or envs < 1:
            raise ValueError(f'a rollout needs steps >= 1 and envs >= 1, got {steps}, {envs}')
        self.steps, self.envs = steps, envs
        self.observations = torch.zeros((steps, envs, observation_size))
        self.actions = torch.zeros((steps, envs, action_size))
        self.log_probs = torch.zeros((steps, envs))
        self.values = torch.zeros((steps, envs))
        self.rewards = torch.zeros((steps, envs))
        """The training reward, a time-limit truncation's already bootstrapped."""
        self.ends = torch.zeros((steps, envs), dtype=torch.bool)
        """True where the step ended its episode (terminated or truncated)."""
        self.intrinsic = np.zeros((steps, envs))
        """r_int per step where a method has one (R_eff's, or a baseline's bonus), for the log."""
        self.advantages: torch.Tensor | None = None
        self.returns: torch.Tensor | None = None
        self.extras: dict[str, torch.Tensor | np.ndarray] = {}
        """A method's own per-step arrays, each (steps, envs, ...), by name."""
        self.filled = 0

    @property
    def full(self) -> bool:
        """Return whether every step of the rollout has been added."""
        return self.filled == self.steps

    def extra(self, name: str, shape: tuple[int, ...] = (), numpy: bool = False
              ) -> torch.Tensor | np.ndarray:
        """Allocate (once) and return a zeroed (steps, envs, *shape) array in :attr:`extras`.

        A float32 tensor, or with ``numpy`` a float64 NumPy array.
        """
        if name not in self.extras:
            size = (self.steps, self.envs) + tuple(shape)
            self.extras[name] = np.zeros(size) if numpy else torch.zeros(size)
        return self.extras[name]

    def add(self, observation: torch.Tensor, action: torch.Tensor, log_prob: torch.Tensor,
            value: torch.Tensor, reward: torch.Tensor, ended: np.ndarray | bool) -> int:
        """Store one step of every env at the next free index and return that index."""
        if self.full:
            raise ValueError(f'the rollout is full ({self.steps} steps); clear() it first')
        t = self.filled
        self.observations[t], self.actions[t], self.values[t] = observation, action, value
        self.log_probs[t] = log_prob
        self.rewards[t] = reward
        self.ends[t] = torch.as_tensor(ended)
        self.filled += 1
        return t

    def add_bonus(self, intrinsic: np.ndarray, weight: float) -> None:
        """Store a whole rollout's r_int and add ``weight * r_int`` to its rewards."""
        self.intrinsic[:] = intrinsic
        self.rewards += weight * torch.as_tensor(self.intrinsic, dtype=torch.float32)

    def compute_advantages(self, next_value: torch.Tensor, gamma: float, lam: float
                           ) -> tuple[torch.Tensor, torch.Tensor]:
        """Run GAE(gamma, lambda) over the full rollout; keep and return (advantages, returns).

        ``next_value`` is (envs,): V of the observation after the last step.
        """
        if not self.full:
            raise ValueError(f'GAE needs the full rollout: {self.filled} of {self.steps} steps')
        self.advantages, self.returns = generalized_advantages(
            self.rewards, self.values, next_value, self.ends, gamma, lam)
        return self.advantages, self.returns

    def flat(self) -> FlatRollout:
        """Return the rollout as (steps * envs, ...) arrays (after :meth:`compute_advantages`)."""
        if self.advantages is None or self.returns is None:
            raise ValueError('compute_advantages() before flat()')
        return FlatRollout(self.observations.reshape(-1, self.observations.shape[-1]),
                           self.actions.reshape(-1, self.actions.shape[-1]),
                           self.log_probs.reshape(-1), self.advantages.reshape(-1),
                           self.returns.reshape(-1))

    def clear(self) -> None:
        """Start the next rollout: the arrays are kept and overwritten step by step."""
        self.filled = 0
        self.advantages = self.returns = None
