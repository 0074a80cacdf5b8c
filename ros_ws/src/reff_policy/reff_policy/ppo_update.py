"""
One PPO update: epochs of shuffled minibatches over a collected rollout.

Shared by the in-process trainer (:mod:`reff_policy.train`) and online training
over topics (:mod:`reff_policy.online_ppo`), so both optimise the same losses
(:mod:`reff_policy.ppo`) with the same clipping, normalisation and gradient-norm
limit.
"""

from collections.abc import Callable

import torch
from torch.distributions import Normal

from reff_policy.actor_critic import ActorCritic
from reff_policy.config import TrainConfig
from reff_policy.ppo import bound_penalty, clipped_policy_loss, normalize, value_loss


def ppo_update(model: ActorCritic, optimizer: torch.optim.Optimizer, config: TrainConfig,
               seed: int, observations: torch.Tensor, actions: torch.Tensor,
               old_log_probs: torch.Tensor, advantages: torch.Tensor,
               returns: torch.Tensor,
               penalty: Callable[[Normal, torch.Tensor], torch.Tensor] | None = None
               ) -> dict[str, float]:
    """Run ``config.epochs`` epochs over the flat rollout; return the mean losses.

    ``seed`` fixes the minibatch order, so a seeded run repeats exactly. ``penalty(
    distribution, observations)``, when given, is added to each minibatch's loss (GCPO's
    KL toward its cloned policy) and its mean reported as ``penalty``.
    """
    count = observations.shape[0]
    generator = torch.Generator().manual_seed(seed)
    totals = {'policy_loss': 0.0, 'value_loss': 0.0, 'entropy': 0.0}
    if penalty is not None:
        totals['penalty'] = 0.0
    batches = 0
    for _ in range(config.epochs):
        order = torch.randperm(count, generator=generator)
        for start in range(0, count, config.minibatch_size):
            index = order[start:start + config.minibatch_size]
            distribution, value = model(observations[index])
            new_log_prob = distribution.log_prob(actions[index]).sum(-1)
            entropy = distribution.entropy().sum(-1).mean()
            policy = clipped_policy_loss(new_log_prob, old_log_probs[index],
                                         normalize(advantages[index]), config.clip)
            critic = value_loss(value, returns[index])
            loss = policy + config.value_coefficient * critic - config.entropy * entropy
            if config.bound_coefficient:
                loss = loss + config.bound_coefficient * bound_penalty(distribution.mean)
            if penalty is not None:
                extra = penalty(distribution, observations[index])
                loss = loss + extra
                totals['penalty'] += extra.item()
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.max_grad_norm)
            optimizer.step()
            totals['policy_loss'] += policy.item()
            totals['value_loss'] += critic.item()
            totals['entropy'] += entropy.item()
            batches += 1
    result = {key: value / batches for key, value in totals.items()}
    result['action_std'] = model.log_std.detach().exp().mean().item()
    return result
