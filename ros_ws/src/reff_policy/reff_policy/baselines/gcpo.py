"""
GCPO (Xudong et al. 2024, "Goal-Conditioned On-Policy RL"), on our PPO.

Their Algorithm 1 in two stages:

1. Pre-training: behavioural cloning of a goal-conditioned policy on
   demonstrations. Ours come from a scripted planner that reads the simulator's
   true positions (:mod:`reff_sim.scripted_planner`); only its successful
   episodes are kept. The actor's mean is regressed on the demonstrated actions
   (the log-std is left at its initial value so PPO can still explore).
2. On-policy fine-tuning with a self-curriculum: a share of the training
   episodes pursue a goal drawn from the achieved-goal distribution where it is
   least dense (MEGA's criterion, :mod:`.mega`), ending when it is reached; the
   rest pursue the task goal. Our policy is goal-conditioned through its goal
   LiDAR, which shows whichever goal is being pursued.

As the authors' code fine-tunes (:class:`ClonedPolicyAnchor`): first only the value head
learns, the cloned policy frozen, for ``value_warmup_fraction`` of the budget; throughout,
PPO's loss carries ``kl_coefficient`` x KL(cloned policy || policy), which keeps the
policy near what it cloned.
"""

import copy


import numpy as np
import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.baselines import Baseline
from reff_policy.baselines.baseline_config import GCPOConfig
from reff_policy.baselines.mega import DensityGoalSource


def behaviour_cloning(model: ActorCritic, observations: np.ndarray, actions: np.ndarray,
                      config: GCPOConfig, seed: int) -> dict[str, float]:
    """Fit the actor's mean to demonstrated actions (MSE); return the first and last loss."""
    observations = torch.as_tensor(observations, dtype=torch.float32)
    actions = torch.as_tensor(actions, dtype=torch.float32)
    width = model.actor.out_features
    if observations.ndim != 2 or actions.shape != (observations.shape[0], width):
        raise ValueError(f'observations (n, obs) and actions (n, {width}) do not match: '
                         f'{tuple(observations.shape)} and {tuple(actions.shape)}')
    if observations.shape[0] == 0:
        raise ValueError('no demonstrations to clone')
    parameters = [*model.trunk.parameters(), *model.actor.parameters()]
    optimizer = torch.optim.Adam(parameters, lr=config.bc_learning_rate)
    generator = torch.Generator().manual_seed(seed)
    count = observations.shape[0]
    losses = []
    for _ in range(config.bc_epochs):
        order = torch.randperm(count, generator=generator)
        total, batches = 0.0, 0
        for start in range(0, count, config.bc_minibatch_size):
            index = order[start:start + config.bc_minibatch_size]
            mean = model.actor(model.trunk(observations[index]))
            loss = (mean - actions[index]).pow(2).sum(-1).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += loss.item()
            batches += 1
        losses.append(total / batches)
    return {'bc_first_loss': losses[0], 'bc_last_loss': losses[-1],
            'demonstration_steps': float(count)}


class ClonedPolicyAnchor:
    """GCPO's fine-tuning terms: a KL penalty toward the cloned policy, a value warm-up."""

    def __init__(self, config: GCPOConfig, total_steps: int) -> None:
        """Anchor to the policy :meth:`capture` is given, for a run of ``total_steps``."""
        self.coefficient = config.kl_coefficient
        self.warmup_steps = int(config.value_warmup_fraction * total_steps)
        self.reference: ActorCritic | None = None
        self.warmup_end = 0
        """The global step at which the warm-up ends (set by :meth:`capture`)."""

    def capture(self, model: ActorCritic, global_step: int) -> None:
        """Keep a frozen copy of the cloned policy; the warm-up starts at ``global_step``."""
        self.reference = copy.deepcopy(model).eval()
        self.reference.requires_grad_(False)
        self.warmup_end = global_step + self.warmup_steps

    def penalty(self, distribution: torch.distributions.Normal,
                observations: torch.Tensor) -> torch.Tensor:
        """Return coefficient x the batch's mean KL(cloned || current), summed over actions."""
        with torch.no_grad():
            cloned, _ = self.reference(observations)
        divergence = torch.distributions.kl_divergence(cloned, distribution).sum(-1).mean()
        return self.coefficient * divergence

    def warming_up(self, global_step: int) -> bool:
        """Tell whether only the critic head (and log-std) may learn at ``global_step``."""
        return global_step < self.warmup_end

    @staticmethod
    def frozen_in_warmup(model: ActorCritic) -> list[torch.nn.Parameter]:
        """Return what the warm-up freezes: the shared trunk and the actor's mean head."""
        return [*model.trunk.parameters(), *model.actor.parameters()]

    def state(self) -> dict:
        """Return what a checkpoint keeps to resume the anchor."""
        return {'reference': self.reference.state_dict(), 'warmup_end': self.warmup_end}

    def restore(self, state: dict, model: ActorCritic) -> None:
        """Resume from :meth:`state` (``model`` gives the network's shape)."""
        self.reference = copy.deepcopy(model).eval()
        self.reference.load_state_dict(state['reference'])
        self.reference.requires_grad_(False)
        self.warmup_end = int(state['warmup_end'])


def make_gcpo(config) -> Baseline:
    """Return GCPO's parts for a TrainConfig: the cloning step and the curriculum."""
    gcpo = config.gcpo

    def pretrain(model: ActorCritic) -> dict[str, float]:
        from reff_sim.point_env import MAX_EPISODE_STEPS, PointTaskEnv
        from reff_sim.scripted_planner import collect_demonstrations

        env = PointTaskEnv(config.task, config.level, robot_model=config.robot_model,
                           reward_mode=config.reward_mode,
                           fade_mode=config.fade_mode, layout_mode=config.layout_mode)
        try:
            # Layout seeds far from the training and evaluation ones.
            demos = collect_demonstrations(env, gcpo.demo_episodes, 10_000_000 + config.seed,
                                           MAX_EPISODE_STEPS)
        finally:
            env.close()
        result = behaviour_cloning(model, demos['observations'], demos['actions'], gcpo,
                                   config.seed)
        result['demonstrations_succeeded'] = float(demos['succeeded'])
        return result

    source = DensityGoalSource(config.mega, config.seed, max_steps=config.max_episode_steps,
                               terminate=True, probability=gcpo.curriculum_probability)
    return Baseline(goals=source, pretrain=pretrain,
                    anchor=ClonedPolicyAnchor(gcpo, config.total_steps))
