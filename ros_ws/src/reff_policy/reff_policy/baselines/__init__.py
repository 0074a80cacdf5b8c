"""
The paper's other baselines (section 5), as ``--method`` choices of one PPO trainer.

They share the trainer and the evaluation of ppo, ppo_ent and reff.

=========  ==========================================================  =================
method     what it adds to PPO                                          module
=========  ==========================================================  =================
srl_std    surprisal of a learned Gaussian dynamics model              :mod:`.surprise`
srl_diff   k-step learning progress of that model                      :mod:`.surprise`
ngu        episodic k-NN novelty x life-long RND novelty               :mod:`.ngu`
aim        Wasserstein-1 potential toward the goal, f(s') - f(s)       :mod:`.aim`
mega       behaviour goals where achieved goals are least dense        :mod:`.mega`
gcpo       behavioural cloning, then a self-curriculum of goals        :mod:`.gcpo`
=========  ==========================================================  =================

A baseline is up to three parts: an :class:`ExplorationBonus` (r_int over a
rollout, then its own update), a goal source (called at each episode's reset to
set a behaviour goal) and a pretraining step (GCPO's cloning). AIM, MEGA and
GCPO work in the space of achieved goals, the robot's (x, y), which they read
from the simulator; the R_eff reward and the other three need only observations.
"""

from dataclasses import dataclass
from typing import Callable

from reff_policy.baselines.transitions import ExplorationBonus, TransitionRecorder, Transitions
from reff_policy.rollout_buffer import RolloutBuffer


@dataclass
class Baseline:
    """The parts of one baseline method."""

    bonus: ExplorationBonus | None = None
    goals: object | None = None
    """A goal source with ``choose()`` and ``observe(batch)`` (MEGA, GCPO)."""
    pretrain: Callable | None = None
    """Called once with the policy before training (GCPO)."""
    anchor: object | None = None
    """Fine-tuning terms toward the pretrained policy (GCPO's ClonedPolicyAnchor)."""

    @property
    def needs_positions(self) -> bool:
        """Tell whether the rollout must carry the robot's and goal's positions."""
        return self.goals is not None or (self.bonus is not None and self.bonus.needs_positions)

    def recorder(self, buffer: RolloutBuffer) -> TransitionRecorder:
        """Return what records this method's extra per-step data into ``buffer``'s extras."""
        return TransitionRecorder(buffer, positions=self.needs_positions)

    def step(self, batch: Transitions) -> dict:
        """After a rollout: r_int for it (key ``r_int``), then update every part on it."""
        result: dict = {}
        if self.bonus is not None:
            result['r_int'] = self.bonus.compute(batch)
            result.update(self.bonus.update(batch))
        if self.goals is not None:
            self.goals.observe(batch)
        return result


def make_baseline(config, observation_size: int, action_size: int) -> Baseline | None:
    """Return the parts of ``config.method``, or None for ppo / ppo_ent / reff."""
    seed = config.seed
    if config.method == 'srl_std':
        from reff_policy.baselines.surprise import SurprisalBonus
        return Baseline(SurprisalBonus(observation_size, action_size, config.srl, seed))
    if config.method == 'srl_diff':
        from reff_policy.baselines.surprise import LearningProgressBonus
        return Baseline(LearningProgressBonus(observation_size, action_size, config.srl, seed))
    if config.method == 'ngu':
        from reff_policy.baselines.ngu import NGUBonus
        return Baseline(NGUBonus(observation_size, action_size, config.ngu, seed))
    if config.method == 'aim':
        from reff_policy.baselines.aim import AIMBonus
        return Baseline(AIMBonus(config.aim, seed))
    if config.method == 'mega':
        from reff_policy.baselines.mega import DensityGoalSource
        return Baseline(goals=DensityGoalSource(
            config.mega, seed, max_steps=config.mega.behaviour_steps, terminate=False,
            probability=config.mega.probability))
    if config.method == 'gcpo':
        from reff_policy.baselines.gcpo import make_gcpo
        return make_gcpo(config)
    return None


__all__ = ['Baseline', 'ExplorationBonus', 'make_baseline', 'TransitionRecorder', 'Transitions']
