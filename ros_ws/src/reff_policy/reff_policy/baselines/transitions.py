"""
A rollout as the baselines see it, and the interface their rewards share.

The shape follows the intrinsic-reward libraries (RLeXplore / RLLTE): a module
``compute``s r_int for a whole rollout of shape (steps, envs) and then
``update``s its own networks on it. The trainer adds ``weight * r_int`` to the
rewards before GAE (CleanRL's place for it), so every method is scored by the
same PPO and the same evaluation. What a rollout carries beyond PPO's own arrays is
recorded step by step by a :class:`TransitionRecorder` into the trainer's rollout buffer.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import torch

from reff_policy.rollout_buffer import RolloutBuffer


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


class TransitionRecorder:
    """Records, step by step, what a baseline reads beyond PPO's own rollout.

    The true next observations (an ended episode's final one, not its reset's), r_ext
    and, for the methods over achieved goals, the robot's and goal's positions. Its
    arrays are the rollout buffer's :attr:`~reff_policy.rollout_buffer.RolloutBuffer.extras`,
    so the trainer keeps one buffer and :meth:`transitions` hands the baseline the rollout.
    """

    def __init__(self, buffer: RolloutBuffer, positions: bool) -> None:
        """Allocate the extra arrays in ``buffer``; ``positions`` as well for AIM / MEGA / GCPO."""
        self.buffer = buffer
        size = buffer.observations.shape[-1]
        self.next_observations = buffer.extra('next_observations', (size,))
        self.extrinsic = buffer.extra('extrinsic')
        self.positions = self.next_positions = self.goals = None
        if positions:
            self.positions = buffer.extra('positions', (2,), numpy=True)
            self.next_positions = buffer.extra('next_positions', (2,), numpy=True)
            self.goals = buffer.extra('goals', (2,), numpy=True)
        self._position: np.ndarray | None = None
        self._goal: np.ndarray | None = None

    def start(self, reset_info: dict) -> None:
        """Note where the robot and goal are after the envs' reset (the first step's 'before')."""
        if self.positions is not None:
            self._position = reset_info['position'].copy()
            self._goal = reset_info['goal_position'].copy()

    def record(self, t: int, extrinsic: torch.Tensor, next_observation: np.ndarray,
               ended: np.ndarray, info: dict) -> None:
        """Store step ``t`` of every env (``info`` as a same-step-autoreset vector env has it)."""
        self.extrinsic[t] = extrinsic
        self.next_observations[t] = torch.as_tensor(next_observation)
        for k in np.flatnonzero(ended):
            self.next_observations[t, k] = torch.as_tensor(info['final_obs'][k])
        if self.positions is not None:
            self.positions[t], self.goals[t] = self._position, self._goal
            self.next_positions[t] = info['position']
            if ended.any():
                final = info['final_info']
                self.next_positions[t, ended] = final['position'][ended]
            self._position = info['position'].copy()
            self._goal = info['goal_position'].copy()

    def transitions(self) -> Transitions:
        """Return the recorded rollout, over the buffer's own arrays (no copies)."""
        buffer = self.buffer
        return Transitions(buffer.observations, buffer.actions, self.next_observations,
                           buffer.ends, self.extrinsic, self.positions, self.next_positions,
                           self.goals)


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
