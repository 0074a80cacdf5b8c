"""
PPO's maths as small pure functions, each with analytic tests.

Time limits: an episode cut by the time limit did not end in the MDP, so its last
reward is bootstrapped with the value of the true final observation
(``r_T + gamma * V(s_T)``, as Stable-Baselines3 does); an episode
that terminated (the goal reached) is not. Either way the advantage recursion
stops at the episode boundary.
"""

import torch


def bootstrap_truncated(rewards: torch.Tensor, truncated: torch.Tensor,
                        final_values: torch.Tensor, gamma: float) -> torch.Tensor:
    """Return rewards with ``gamma * V(final observation)`` added where a time limit cut in."""
    return rewards + gamma * truncated.float() * final_values


def generalized_advantages(rewards: torch.Tensor, values: torch.Tensor,
                           next_value: torch.Tensor, episode_ends: torch.Tensor,
                           gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Return (advantages, returns) by GAE(gamma, lambda) over a (T, E) rollout.

    :param rewards: (T, E) rewards, truncation already bootstrapped.
    :param values: (T, E) V(s_t).
    :param next_value: (E,) V of the observation after the last step.
    :param episode_ends: (T, E) True where step t ended its episode (terminated or
        truncated): nothing flows back across it.
    """
    steps = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(next_value)
    for t in reversed(range(steps)):
        following = next_value if t == steps - 1 else values[t + 1]
        alive = 1.0 - episode_ends[t].float()
        delta = rewards[t] + gamma * following * alive - values[t]
        running = delta + gamma * lam * alive * running
        advantages[t] = running
    return advantages, advantages + values


def normalize(advantages: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Return advantages shifted to mean 0 and scaled to standard deviation 1."""
    return (advantages - advantages.mean()) / (advantages.std(unbiased=False) + eps)


def clipped_policy_loss(new_log_prob: torch.Tensor, old_log_prob: torch.Tensor,
                        advantages: torch.Tensor, clip: float) -> torch.Tensor:
    """Return PPO's clipped surrogate loss (to minimise)."""
    ratio = (new_log_prob - old_log_prob).exp()
    unclipped = ratio * advantages
    clipped = ratio.clamp(1.0 - clip, 1.0 + clip) * advantages
    return -torch.min(unclipped, clipped).mean()


def value_loss(values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """Return half the mean squared error of the value estimates."""
    return 0.5 * (values - returns).pow(2).mean()


def bound_penalty(mean: torch.Tensor, bound: float = 1.0) -> torch.Tensor:
    """Return the batch mean of each action's squared excess of ``|mean|`` over ``bound``.

    The env clips actions to the bound, so a Gaussian mean beyond it changes nothing the
    agent does and its policy gradient there is flat; this pulls it back. 0 inside.
    """
    excess = (mean.abs() - bound).clamp_min(0.0)
    return excess.pow(2).sum(-1).mean()


def explained_variance(predicted: torch.Tensor, target: torch.Tensor) -> float:
    """Return 1 - Var(target - predicted) / Var(target) (nan when the target is constant)."""
    variance = target.var(unbiased=False)
    if variance == 0:
        return float('nan')
    return float(1.0 - (target - predicted).var(unbiased=False) / variance)
