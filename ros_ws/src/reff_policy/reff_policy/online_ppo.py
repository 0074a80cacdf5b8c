"""
OnlinePPO: PPO fed one transition at a time, for training over topics (policy_node train mode).

The caller alternates :meth:`OnlinePPO.act` (an observation in, a sampled action
out) and :meth:`OnlinePPO.feedback` (the reward and end flags of the step that
action led to). Every ``rollout_steps`` transitions it runs the same update as
the in-process trainer (:func:`reff_policy.ppo_update.ppo_update`): GAE over
the rollout, a time-limit truncation bootstrapped with the value of the true
final observation, a termination not. The rollout is a one-environment
:class:`~reff_policy.rollout_buffer.RolloutBuffer`, the trainer's. ROS-free, so it is
tested without topics.
"""

from dataclasses import asdict
import json
from pathlib import Path

import numpy as np
import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import ObservationLayout, save_checkpoint
from reff_policy.config import TrainConfig
from reff_policy.ppo import bootstrap_truncated
from reff_policy.ppo_update import ppo_update
from reff_policy.rollout_buffer import RolloutBuffer


class OnlinePPO:
    """One environment's PPO learner, driven step by step."""

    def __init__(self, model: ActorCritic, layout: ObservationLayout,
                 config: TrainConfig) -> None:
        """Train ``model`` (updated in place) with ``config``'s PPO settings."""
        self.model = model
        self.layout = layout
        self.config = config
        self.optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate, eps=1e-5)
        torch.manual_seed(config.seed)
        self.buffer = RolloutBuffer(config.rollout_steps, 1, layout.size,
                                    int(model.log_std.shape[0]))
        self._pending: tuple[torch.Tensor, ...] | None = None
        """The last action's observation, action, log-probability and value."""
        self.update = 0
        self.global_step = 0
        self.episode_returns: list[float] = []
        self._episode_return = 0.0
        self.last_losses: dict[str, float] = {}

    @property
    def waiting(self) -> bool:
        """Return whether the last action still waits for its feedback."""
        return self._pending is not None

    @property
    def finished(self) -> bool:
        """Return whether ``total_steps`` transitions have been learnt from."""
        return self.global_step >= self.config.total_steps

    def act(self, observation: np.ndarray) -> np.ndarray:
        """Return a sampled action in [-1, 1] for ``observation`` (and update when due)."""
        if self.waiting:
            raise ValueError('act() called twice without feedback() for the first action')
        current = torch.as_tensor(observation, dtype=torch.float32)
        if current.shape != (self.layout.size,):
            raise ValueError(f'observation has shape {tuple(current.shape)}, expected '
                             f'({self.layout.size},)')
        if self.buffer.full:
            self._learn(current)
        with torch.no_grad():
            distribution, value = self.model(current[None])
            action = distribution.sample()[0]
        log_prob = distribution.log_prob(action[None]).sum(-1)
        self._pending = current.clone(), action, log_prob, value
        return action.clamp(-1.0, 1.0).numpy()

    def feedback(self, reward: float, terminated: bool, truncated: bool,
                 final_observation: np.ndarray | None = None) -> None:
        """Complete the last action's transition; a truncation needs its final observation."""
        if not self.waiting:
            raise ValueError('feedback() without an action to complete')
        if not np.isfinite(reward):
            raise ValueError(f'reward must be finite, got {reward}')
        value = torch.tensor(float(reward))
        if truncated and not terminated:
            if final_observation is None:
                raise ValueError('a truncated step needs its final observation to bootstrap')
            with torch.no_grad():
                _, final_value = self.model(torch.as_tensor(
                    final_observation, dtype=torch.float32)[None])
            value = bootstrap_truncated(value, torch.tensor(True), final_value[0],
                                        self.config.gamma)
        self.buffer.add(*self._pending, value, bool(terminated or truncated))
        self._pending = None
        self._episode_return += float(reward)
        if terminated or truncated:
            self.episode_returns.append(self._episode_return)
            self._episode_return = 0.0

    def _learn(self, next_observation: torch.Tensor) -> None:
        with torch.no_grad():
            _, next_value = self.model(next_observation[None])
        self.buffer.compute_advantages(next_value, self.config.gamma, self.config.gae_lambda)
        rollout = self.buffer.flat()
        self.last_losses = ppo_update(
            self.model, self.optimizer, self.config, self.config.seed * 100003 + self.update,
            rollout.observations, rollout.actions, rollout.log_probs, rollout.advantages,
            rollout.returns)
        self.update += 1
        self.global_step += self.buffer.filled
        self.buffer.clear()

    def flush(self, next_observation: np.ndarray) -> bool:
        """Learn from a full rollout now (before saving at the end); return whether it did."""
        if not self.buffer.full or self.waiting:
            return False
        self._learn(torch.as_tensor(next_observation, dtype=torch.float32))
        return True

    def save(self, path: Path) -> Path:
        """Write the model and counters; ``policy_node`` in run mode loads the file."""
        save_checkpoint(Path(path), self.model, self.layout, {
            'config': json.dumps(asdict(self.config)), 'update': self.update,
            'global_step': self.global_step, 'episodes': len(self.episode_returns),
            'trained_online': True})
        return Path(path)
