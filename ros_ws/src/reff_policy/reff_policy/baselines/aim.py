"""
AIM: adversarial intrinsic motivation (Durugkar et al. 2021).

A critic f(s, g) over achieved goals (the robot's (x, y)) and the desired goal
estimates the Wasserstein-1 distance between the policy's state visitation and
the goal distribution: it is trained to make f high at the goal and low where
the policy goes,

    loss = E_visited[f(s, g)] - E_goal[f(g, g)] + lambda * E[max(|f(s', g) - f(s, g)| - 1, 0)^2],

the last term being AIM's penalty form of the constraint that f is 1-Lipschitz
with respect to the environment's transitions (one step apart = distance 1).
The reward is r_int = f(s', g) - f(s, g): a step toward the goal under the learnt
metric earns up to 1. On-policy, the critic takes ``updates`` Adam steps on each
rollout. It reads the simulator's positions, which the policy never sees.
"""

import numpy as np
import torch
from torch import nn

from reff_policy.baselines.baseline_config import AIMConfig
from reff_policy.baselines.transitions import ExplorationBonus, Transitions

POSITION_SCALE = 2.0
"""Metres per critic input unit (the arenas span about +-2 m)."""


def lipschitz_penalty(f_now: torch.Tensor, f_next: torch.Tensor) -> torch.Tensor:
    """Return mean(max(|f(s') - f(s)| - 1, 0)^2), AIM's transition-Lipschitz penalty."""
    return ((f_next - f_now).abs() - 1.0).clamp(min=0.0).pow(2).mean()


def aim_critic_loss(f_visited: torch.Tensor, f_goal: torch.Tensor, f_now: torch.Tensor,
                    f_next: torch.Tensor, penalty: float) -> torch.Tensor:
    """Return the critic's loss: E[f(visited)] - E[f(goal)] + penalty * Lipschitz term."""
    return f_visited.mean() - f_goal.mean() + penalty * lipschitz_penalty(f_now, f_next)


class PotentialCritic(nn.Module):
    """f(s, g): a small MLP over (position, goal) in metres / POSITION_SCALE."""

    def __init__(self, hidden: int = 64) -> None:
        """Build the critic."""
        super().__init__()
        self.network = nn.Sequential(nn.Linear(4, hidden), nn.Tanh(), nn.Linear(hidden, hidden),
                                     nn.Tanh(), nn.Linear(hidden, 1))

    def forward(self, position: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Return f for batches of (x, y) positions and goals."""
        return self.network(torch.cat([position, goal], -1) / POSITION_SCALE).squeeze(-1)


class AIMBonus(ExplorationBonus):
    """r_int = f(s', g) - f(s, g) with a transition-Lipschitz Wasserstein critic f."""

    needs_positions = True

    def __init__(self, config: AIMConfig, seed: int = 0) -> None:
        """Create the critic and its optimiser."""
        torch.manual_seed(seed)
        self.config = config
        self.weight = config.weight
        self.critic = PotentialCritic(config.hidden)
        self.optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.learning_rate)
        self.generator = torch.Generator().manual_seed(seed)

    def compute(self, batch: Transitions) -> np.ndarray:
        """Return f(s', g) - f(s, g) per transition."""
        with torch.no_grad():
            goal = batch.flat('goals')
            reward = (self.critic(batch.flat('next_positions'), goal)
                      - self.critic(batch.flat('positions'), goal))
        return reward.reshape(batch.ends.shape).numpy().astype(np.float64)

    def update(self, batch: Transitions) -> dict[str, float]:
        """Take ``updates`` critic steps on random minibatches of the rollout."""
        now, following = batch.flat('positions'), batch.flat('next_positions')
        goal = batch.flat('goals')
        count = now.shape[0]
        total = 0.0
        for _ in range(self.config.updates):
            index = torch.randint(count, (self.config.minibatch_size,), generator=self.generator)
            f_now = self.critic(now[index], goal[index])
            f_next = self.critic(following[index], goal[index])
            f_goal = self.critic(goal[index], goal[index])
            loss = aim_critic_loss(f_next, f_goal, f_now, f_next, self.config.penalty)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            total += loss.item()
        return {'aim_critic_loss': total / self.config.updates}
