"""
A rollout as the baselines see it, and the interface their rewards share.

The shape follows the intrinsic-reward libraries (RLeXplore / RLLTE): a module
``compute``s r_int for a whole rollout of shape (steps, envs) and then
``update``s its own networks on it. The trainer adds ``weight * r_int`` to the
rewards before GAE (CleanRL's place for it), so every method is scored by the
same PPO and the same evaluation.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Transitions:
    """One rollout; every array is (steps, envs, ...)."""

    observations: torch.Tensor
    actions: torch.Tensor
    next_observations: torch.Tensor
    """The true next observation: the final one where an episode ended (not the reset's)."""
    ends: torch.Tensor
    """Bool: the episode ended at this step (terminated or truncated)."""
    extrinsic: torch.Tensor
    """The env's reward r_ext."""
    positions: np.ndarray | None = None
    """(steps, envs, 2) robot (x, y) before the step (methods over achieved goals only)."""
    next_positions: np.ndarray | None = None
    """(steps, envs, 2) robot (x, y) after the step."""
    goals: np.ndarray | None = None
    """(steps, envs, 2) the goal (x, y) the robot is pursuing at the step."""

    def __post_init__(self) -> None:
        steps, envs = self.ends.shape
        for name in ('observations', 'actions', 'next_observations', 'extrinsic',
                     'positions', 'next_positions', 'goals'):
            value = getattr(self, name)
            if value is not None and tuple(value.shape[:2]) != (steps, envs):
                raise ValueError(f'{name} must start with (steps, envs) = {(steps, envs)}, '
                                 f'got {tuple(value.shape)}')

    def flat(self, name: str) -> torch.Tensor:
        """Return one field as a float tensor of (steps * envs, ...)."""
        value = getattr(self, name)
        tensor = torch.as_tensor(value, dtype=torch.float32)
        return tensor.reshape((-1,) + tuple(tensor.shape[2:]))


class RunningMeanStd:
    """Running mean and variance over batches (Chan et al.'s parallel update)."""

    def __init__(self, shape: tuple[int, ...] = ()) -> None:
        """Start at mean 0, variance 1, with a tiny count so the first batch dominates."""
        self.mean = torch.zeros(shape)
        self.var = torch.ones(shape)
        self.count = 1e-4

    def update(self, batch: torch.Tensor) -> None:
        """Fold a (n, *shape) batch in."""
        batch = batch.detach().double()
        count = batch.shape[0]
        if count == 0:
            return
        mean, var = batch.mean(0), batch.var(0, unbiased=False)
        delta = mean - self.mean.double()
        total = self.count + count
        new_mean = self.mean.double() + delta * count / total
        m2 = self.var.double() * self.count + var * count + delta ** 2 * self.count * count / total
        self.mean, self.var, self.count = new_mean.float(), (m2 / total).float(), total

    def normalize(self, batch: torch.Tensor) -> torch.Tensor:
        """Return (batch - mean) / std."""
        return (batch - self.mean) / torch.sqrt(self.var + 1e-8)


class ExplorationBonus(ABC):
    """An intrinsic reward: ``compute`` it for a rollout, then ``update`` on that rollout."""

    weight: float = 1.0
    """r_total = r_ext + weight * r_int."""
    needs_positions: bool = False
    """True if it reads ``positions`` / ``goals`` (the simulator's, not the observation)."""

    @abstractmethod
    def compute(self, batch: Transitions) -> np.ndarray:
        """Return r_int of shape (steps, envs), finite."""

    @abstractmethod
    def update(self, batch: Transitions) -> dict[str, float]:
        """Train the module's own networks on the rollout; return its losses."""
