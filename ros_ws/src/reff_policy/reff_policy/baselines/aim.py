"""
AIM: adversarial intrinsic motivation (Durugkar et al. 2021), as its authors' code runs it.

A critic f(s, g) over achieved goals (the robot's (x, y)) and the desired goal
estimates the Wasserstein-1 distance between the policy's state visitation and
the goal distribution: it is trained to make f high at the goal and low where
the policy goes,

    loss = E_visited[f(s', g)] - E_goal[f(g, g)]
           + lambda * E[max(|f(s', g) - f(s, g)| - bound, 0)^2],

the last term being the authors' penalty form of the constraint that f changes by at
most ``bound`` (0.1) over one transition. The reward is the authors' normalised potential

    r_int = (f(s', g) - (max f + 0.1)) / (2 (std f + 0.1)),

max and std taken over the critic's values at the goal and visited states of its last
training batches, so r_int <= 0 and rises toward the goal. The critic is the authors' (one
hidden layer of 64 ReLU units, Adam 1e-3, batches of 256) and takes their 10 steps per
1000 environment steps. It reads the simulator's positions, which the policy never sees.
"""

import numpy as np
import torch
from torch import nn

from reff_policy.baselines.baseline_config import AIMConfig
from reff_policy.baselines.transitions import ExplorationBonus, Transitions

POSITION_SCALE = 2.0
"""Metres per critic input unit (the arenas span about +-2 m)."""


def lipschitz_penalty(f_now: torch.Tensor, f_next: torch.Tensor,
                      bound: float = 0.1) -> torch.Tensor:
    """Return mean(max(|f(s') - f(s)| - bound, 0)^2), AIM's transition penalty."""
    return ((f_next - f_now).abs() - bound).clamp(min=0.0).pow(2).mean()


def aim_critic_loss(f_visited: torch.Tensor, f_goal: torch.Tensor, f_now: torch.Tensor,
                    f_next: torch.Tensor, penalty: float, bound: float = 0.1) -> torch.Tensor:
    """Return the critic's loss: E[f(visited)] - E[f(goal)] + penalty * transition term."""
    return (f_visited.mean() - f_goal.mean()
            + penalty * lipschitz_penalty(f_now, f_next, bound))


def normalised_potential(f_next: torch.Tensor, top: float, spread: float) -> torch.Tensor:
    """Return the authors' reward (f(s') - top) / (2 spread), top = max f + 0.1."""
    return (f_next - top) / (2.0 * spread)


class PotentialCritic(nn.Module):
    """f(s, g): a small MLP over (position, goal) in metres / POSITION_SCALE."""

    def __init__(self, hidden: int = 64) -> None:
        """Build the critic."""
        super().__init__()
        self.network = nn.Sequential(nn.Linear(4, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, position: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Return f for batches of (x, y) positions and goals."""
        return self.network(torch.cat([position, goal], -1) / POSITION_SCALE).squeeze(-1)


class AIMBonus(ExplorationBonus):
    """r_int = the normalised potential of f(s', g), a transition-bounded Wasserstein critic."""

    needs_positions = True

    def __init__(self, config: AIMConfig, seed: int = 0) -> None:
        """Create the critic and its optimiser."""
        torch.manual_seed(seed)
        self.config = config
        self.weight = config.weight
        self.critic = PotentialCritic(config.hidden)
        self.optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.learning_rate)
        self.generator = torch.Generator().manual_seed(seed)
        self.top: float | None = None
        """max f + 0.1 over the last training batches (None before the first)."""
        self.spread = 1.0
        """std f + 0.1 over the same values."""

    def compute(self, batch: Transitions) -> np.ndarray:
        """Return the normalised potential of f(s', g) per transition."""
        with torch.no_grad():
            goal = batch.flat('goals')
            f_next = self.critic(batch.flat('next_positions'), goal)
            if self.top is None:
                # Before the first update: the statistics of this batch, as the authors
                # take them from their first critic steps.
                values = torch.cat([self.critic(goal, goal), f_next])
                self.top = float(values.max()) + 0.1
                self.spread = float(values.std()) + 0.1
            reward = normalised_potential(f_next, self.top, self.spread)
        return reward.reshape(batch.ends.shape).numpy().astype(np.float64)

    def update(self, batch: Transitions) -> dict[str, float]:
        """Take the authors' 10 critic steps per 1000 transitions on random batches."""
        now, following = batch.flat('positions'), batch.flat('next_positions')
        goal = batch.flat('goals')
        count = now.shape[0]
        steps = max(1, round(self.config.steps_per_1000 * count / 1000))
        total, seen = 0.0, []
        for _ in range(steps):
            index = torch.randint(count, (self.config.minibatch_size,), generator=self.generator)
            f_now = self.critic(now[index], goal[index])
            f_next = self.critic(following[index], goal[index])
            f_goal = self.critic(goal[index], goal[index])
            loss = aim_critic_loss(f_next, f_goal, f_now, f_next, self.config.penalty,
                                   self.config.bound)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            total += loss.item()
            seen.append(torch.cat([f_goal, f_now]).detach())
        values = torch.cat(seen)
        self.top = float(values.max()) + 0.1
        self.spread = float(values.std()) + 0.1
        return {'aim_critic_loss': total / steps}
