"""
The paper's agent (A.5.2, Table 2): a shared two-layer MLP with actor and critic heads.

Input: the 12 agent sensors followed by the LiDAR vicinities. Shared trunk
``[obs, 256] -> [256, 256]`` (tanh); actor head ``256 -> 2``, the mean of a
Gaussian over (throttle, steering) whose standard deviation is a learnable,
state-independent parameter of size 2; critic head ``256 -> 1``. (A shared trunk
goes against the PPO literature's preference for separate networks; we keep it
as the paper states it.) Evaluation acts with the mean.
"""

import math

import torch
from torch import nn
from torch.distributions import Normal


def orthogonal(layer: nn.Linear, gain: float) -> nn.Linear:
    """Initialise a layer orthogonally with zero bias (the PPO convention)."""
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


class ActorCritic(nn.Module):
    """Shared-trunk Gaussian actor and value critic."""

    def __init__(self, observation_size: int, action_size: int = 2, hidden: int = 256,
                 log_std: float = 0.0) -> None:
        """Build the network for ``observation_size`` inputs."""
        super().__init__()
        if observation_size < 1 or action_size < 1 or hidden < 1:
            raise ValueError('observation_size, action_size and hidden must be positive')
        self.trunk = nn.Sequential(
            orthogonal(nn.Linear(observation_size, hidden), math.sqrt(2)), nn.Tanh(),
            orthogonal(nn.Linear(hidden, hidden), math.sqrt(2)), nn.Tanh())
        self.actor = orthogonal(nn.Linear(hidden, action_size), 0.01)
        self.critic = orthogonal(nn.Linear(hidden, 1), 1.0)
        self.log_std = nn.Parameter(torch.full((action_size,), float(log_std)))

    def forward(self, observation: torch.Tensor) -> tuple[Normal, torch.Tensor]:
        """Return the action distribution and the value for a batch of observations."""
        features = self.trunk(observation)
        mean = self.actor(features)
        return Normal(mean, self.log_std.exp().expand_as(mean)), self.critic(features).squeeze(-1)

    @torch.no_grad()
    def act_deterministic(self, observation: torch.Tensor) -> torch.Tensor:
        """Return the mean action (evaluation), clipped to [-1, 1]."""
        return self.actor(self.trunk(observation)).clamp(-1.0, 1.0)
