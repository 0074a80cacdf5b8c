"""
reff_train: PPO on the Point tasks, with or without the effective-resistance reward.

Reads top to bottom like CleanRL (rollout -> GAE -> epochs -> log), with the maths
in :mod:`reff_policy.ppo`. Environments run in one process
(``SyncVectorEnv``, same-step autoreset, so a time-limited episode's true final
observation is at hand to bootstrap its value). For ``--method reff`` the
rewards are r_ext + alpha * r_int from the batched wrapper; for a baseline
(:mod:`reff_policy.baselines`) its bonus is added to the rollout's rewards
before GAE, and MEGA / GCPO pick behaviour goals at each reset. Metrics go to
``<output>/<run>/metrics.csv`` and to TensorBoard event files in
``<output>/<run>/tensorboard/`` every update (``tensorboard --logdir runs``);
checkpoints are written atomically and a killed run resumes from the last one
(``--resume``), dropping the metrics it logged after that checkpoint from both the CSV and
TensorBoard so that each update appears once.
"""

from collections.abc import Callable
import csv
from dataclasses import asdict
import json
from pathlib import Path
import random
import sys
import time

import gymnasium
import numpy as np
import torch
from torch.utils.tensorboard import SummaryWriter

from reff_policy.actor_critic import ActorCritic
from reff_policy.baselines import Baseline, make_baseline
from reff_policy.baselines.goal_wrappers import BehaviourGoalWrapper, PositionInfo
from reff_policy.baselines.transitions import Transitions
from reff_policy.checkpoint import load_checkpoint, ObservationLayout, save_checkpoint
from reff_policy.config import BASELINES, config_from_arguments, parser_for, TrainConfig
from reff_policy.ppo import bootstrap_truncated, explained_variance, generalized_advantages
from reff_policy.ppo_update import ppo_update
from reff_reward.intrinsic_reward import RewardWeights
import reff_sim  # noqa: F401  (registers the envs)
from reff_sim.intrinsic_reward_wrapper import EffectiveResistanceRewardVectorWrapper

METRICS = ('update', 'global_step', 'episodes', 'episode_return', 'episode_length',
           'success_rate', 'intrinsic_per_step', 'policy_loss', 'value_loss', 'entropy',
           'action_std', 'explained_variance', 'steps_per_second', 'seconds_per_update',
           'bonus_seconds', 'behaviour_goals', 'behaviour_goals_reached', 'penalty')
TENSORBOARD_GROUPS = dict.fromkeys(METRICS, 'charts') | dict.fromkeys(
    ('policy_loss', 'value_loss', 'entropy', 'action_std', 'explained_variance', 'penalty'),
    'losses') | (
    dict.fromkeys(('steps_per_second', 'seconds_per_update', 'bonus_seconds'), 'speed'))
"""TensorBoard sections, as CleanRL groups them."""


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and torch (the environments are seeded on reset)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def make_envs(config: TrainConfig, baseline: Baseline | None = None
              ) -> gymnasium.vector.VectorEnv:
    """Return the training vector env (with the R_eff reward for method 'reff').

    A baseline that reads positions gets them in ``info``; one with a goal source
    (MEGA, GCPO) sets each episode's behaviour goal at reset.
    """
    def make() -> gymnasium.Env:
        if config.gym_env:
            env = gymnasium.wrappers.RescaleAction(gymnasium.make(config.gym_env), -1.0, 1.0)
            return gymnasium.wrappers.RecordEpisodeStatistics(env)
        env = gymnasium.make(config.env_id, max_episode_steps=config.max_episode_steps,
                             robot_model=config.robot_model,
                             reward_mode=config.reward_mode, fade_mode=config.fade_mode,
                             graph_lidar=config.graph_lidar, layout_mode=config.layout_mode)
        if baseline is not None and baseline.goals is not None:
            env = BehaviourGoalWrapper(env, baseline.goals)
        if baseline is not None and baseline.needs_positions:
            env = PositionInfo(env)
        # Episode statistics of the env's own r_ext, whatever the training reward adds.
        return gymnasium.wrappers.RecordEpisodeStatistics(env)

    goals = baseline is not None and baseline.goals is not None
    if config.vector_env == 'batched' and not config.gym_env and not goals:
        envs = gymnasium.make_vec(
            config.env_id, num_envs=config.num_envs, vectorization_mode='vector_entry_point',
            max_episode_steps=config.max_episode_steps, robot_model=config.robot_model,
            reward_mode=config.reward_mode, fade_mode=config.fade_mode,
            graph_lidar=config.graph_lidar, layout_mode=config.layout_mode,
            positions=baseline is not None and baseline.needs_positions)
    else:
        envs = gymnasium.vector.SyncVectorEnv(
            [make] * config.num_envs, autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)
    if config.method == 'reff':
        envs = EffectiveResistanceRewardVectorWrapper(
            envs, RewardWeights(alpha=config.alpha, beta=config.beta), tau=config.tau)
    return envs


class Trainer:
    """One training run."""

    def __init__(self, config: TrainConfig, quiet: bool = False) -> None:
        """Set up envs, network, optimiser and the run folder."""
        self.config = config
        self.quiet = quiet
        torch.set_num_threads(config.threads)
        seed_everything(config.seed)
        self.baseline = None
        if config.method in BASELINES:
            # Its parts exist before the envs (MEGA's goal source goes into their wrappers).
            probe = gymnasium.make(config.env_id)
            self.baseline = make_baseline(config, int(np.prod(probe.observation_space.shape)),
                                          int(probe.action_space.shape[0]))
            probe.close()
        self.envs = make_envs(config, self.baseline)
        base = self.envs.unwrapped
        self.action_size = int(self.envs.single_action_space.shape[0])
        if config.gym_env:
            size = int(np.prod(self.envs.single_observation_space.shape))
            self.layout = ObservationLayout(config.gym_env, (), 0, sensor_size=size)
        else:
            categories = base.get_attr('categories')[0]
            num_bins = base.get_attr('num_bins')[0]
            self.layout = ObservationLayout(f'{config.task}{config.level}', categories,
                                            num_bins)
        self.model = ActorCritic(self.layout.size, self.action_size, hidden=config.hidden)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.learning_rate,
                                          eps=1e-5)
        self.folder = Path(config.output) / config.run_name
        self.folder.mkdir(parents=True, exist_ok=True)
        self.update = 0
        self.global_step = 0
        self.episodes = 0
        self.pretraining: dict[str, float] = {}

    # ------------------------------------------------------------ checkpoints
    def save(self, name: str = 'checkpoint.pt', optimizer: bool = True) -> Path:
        """Write the model, counters and (for resuming) the optimiser atomically."""
        path = self.folder / name
        extra = {'config': json.dumps(asdict(self.config)), 'update': self.update,
                 'global_step': self.global_step, 'episodes': self.episodes}
        if optimizer:
            extra['optimizer'] = self.optimizer.state_dict()
            if self.baseline is not None and self.baseline.anchor is not None \
                    and self.baseline.anchor.reference is not None:
                extra['anchor'] = self.baseline.anchor.state()
        save_checkpoint(path, self.model, self.layout, extra)
        return path

    def resume(self) -> bool:
        """Continue from the run folder's checkpoint if there is one."""
        path = self.folder / 'checkpoint.pt'
        if not path.is_file():
            return False
        model, _, extra = load_checkpoint(path)
        self.model.load_state_dict(model.state_dict())
        self.optimizer.load_state_dict(extra['optimizer'])
        self.update, self.global_step = int(extra['update']), int(extra['global_step'])
        self.episodes = int(extra['episodes'])
        if 'anchor' in extra and self.baseline is not None and self.baseline.anchor is not None:
            self.baseline.anchor.restore(extra['anchor'], self.model)
        seed_everything(self.config.seed + self.update)
        return True

    # ---------------------------------------------------------------- training
    def run(self, on_update: Callable[[dict[str, float], Path | None], None] | None = None
            ) -> dict[str, float]:
        """Train until ``total_steps``; return the last update's metrics.

        ``on_update(metrics, checkpoint)`` is called after every update, with the path of
        the checkpoint written at that update or None (the Ray grid reports through it).
        """
        config = self.config
        envs_count, horizon = config.num_envs, config.rollout_steps
        size = self.layout.size
        observations = torch.zeros((horizon, envs_count, size))
        actions = torch.zeros((horizon, envs_count, self.action_size))
        log_probs = torch.zeros((horizon, envs_count))
        rewards = torch.zeros((horizon, envs_count))
        values = torch.zeros((horizon, envs_count))
        ends = torch.zeros((horizon, envs_count), dtype=torch.bool)
        intrinsic = np.zeros((horizon, envs_count))
        baseline = self.baseline
        if baseline is not None and self.update == 0 and baseline.pretrain is not None:
            # GCPO: behavioural cloning on scripted demonstrations before any PPO.
            started = time.perf_counter()
            self.pretraining = baseline.pretrain(self.model)
            self.pretraining['seconds'] = time.perf_counter() - started
            # The demonstrations are environment steps too: they count in the budget.
            self.global_step += int(self.pretraining.get('demonstration_steps', 0))
            if baseline.anchor is not None:
                baseline.anchor.capture(self.model, self.global_step)
            if not self.quiet:
                print(f'[{config.run_name}] pretraining: {self.pretraining}', flush=True)
        # What only a baseline reads: the true next observations and r_ext of the rollout.
        kept = (horizon, envs_count) if baseline is not None else (0, 0)
        next_observations = torch.zeros(kept + (size,))
        extrinsic = torch.zeros(kept)
        tracked = baseline is not None and baseline.needs_positions
        positions = np.zeros((horizon, envs_count, 2))
        next_positions = np.zeros((horizon, envs_count, 2))
        goals = np.zeros((horizon, envs_count, 2))
        observation, reset_info = self.envs.reset(seed=config.seed + 1000 * self.update)
        observation = torch.as_tensor(observation)
        if tracked:
            position, goal = reset_info['position'].copy(), reset_info['goal_position'].copy()
        metrics: dict[str, float] = {}
        csv_path = self.folder / 'metrics.csv'
        new_file = not csv_path.exists() or self.update == 0
        if not new_file:
            # Like TensorBoard's purge below: the rows a killed run logged after its last
            # checkpoint are dropped, since this run logs those updates again.
            keep_rows_up_to(csv_path, self.update)
        board = None
        if config.tensorboard:
            # A resumed run drops any events logged after its checkpoint.
            board = SummaryWriter(str(self.folder / 'tensorboard'),
                                  purge_step=self.global_step + 1 if self.global_step else None)
        with open(csv_path, 'w' if new_file else 'a', newline='') as stream:
            # A run resumed from before a column existed keeps its file's columns.
            columns = METRICS if new_file else _columns(csv_path)
            writer = csv.DictWriter(stream, fieldnames=columns, extrasaction='ignore')
            if new_file:
                writer.writeheader()
            while self.global_step < config.total_steps:
                begin = time.perf_counter()
                finished_returns, finished_lengths, finished_success = [], [], []
                chosen_before = baseline.goals.chosen if baseline and baseline.goals else 0
                behaviour_reached = 0
                for t in range(horizon):
                    with torch.no_grad():
                        distribution, value = self.model(observation)
                        action = distribution.sample()
                    observations[t], actions[t], values[t] = observation, action, value
                    log_probs[t] = distribution.log_prob(action).sum(-1)
                    step = self.envs.step(action.clamp(-1.0, 1.0).numpy())
                    next_observation, reward, terminated, truncated, info = step
                    reward = torch.as_tensor(reward, dtype=torch.float32)
                    ended = terminated | truncated
                    if baseline is not None:
                        extrinsic[t] = reward
                        next_observations[t] = torch.as_tensor(next_observation)
                        for k in np.flatnonzero(ended):
                            next_observations[t, k] = torch.as_tensor(info['final_obs'][k])
                    if tracked:
                        positions[t], goals[t] = position, goal
                        next_positions[t] = info['position']
                        if ended.any():
                            final = info['final_info']
                            next_positions[t, ended] = final['position'][ended]
                        position = info['position'].copy()
                        goal = info['goal_position'].copy()
                    if truncated.any():
                        final = torch.as_tensor(np.stack([
                            info['final_obs'][k] if truncated[k] else next_observation[k]
                            for k in range(envs_count)]))
                        with torch.no_grad():
                            _, final_value = self.model(final)
                        reward = bootstrap_truncated(reward, torch.as_tensor(truncated),
                                                     final_value, config.gamma)
                    rewards[t] = reward
                    ends[t] = torch.as_tensor(terminated | truncated)
                    if 'r_int' in info:
                        intrinsic[t] = info['r_int']
                    # An ended env's info is its reset's; its last step is in final_info.
                    if 'behaviour_goal_reached' in info:
                        behaviour_reached += int(np.count_nonzero(
                            info['behaviour_goal_reached'] & ~ended))
                    if ended.any() and 'behaviour_goal_reached' in info.get('final_info', {}):
                        behaviour_reached += int(np.count_nonzero(
                            info['final_info']['behaviour_goal_reached'] & ended))
                    self._track(info, terminated | truncated, finished_returns,
                                finished_lengths, finished_success)
                    observation = torch.as_tensor(next_observation)
                self.global_step += horizon * envs_count
                bonus_seconds = 0.0
                if baseline is not None:
                    started = time.perf_counter()
                    batch = Transitions(observations, actions, next_observations, ends,
                                        extrinsic, positions if tracked else None,
                                        next_positions if tracked else None,
                                        goals if tracked else None)
                    bonus_losses = baseline.step(batch)
                    if baseline.bonus is not None:
                        intrinsic[:] = bonus_losses.pop('r_int')
                        rewards += baseline.bonus.weight * torch.as_tensor(
                            intrinsic, dtype=torch.float32)
                    bonus_seconds = time.perf_counter() - started
                with torch.no_grad():
                    _, next_value = self.model(observation)
                advantages, returns = generalized_advantages(
                    rewards, values, next_value, ends, config.gamma, config.gae_lambda)
                losses = self._update(observations.reshape(-1, size),
                                      actions.reshape(-1, self.action_size),
                                      log_probs.reshape(-1), advantages.reshape(-1),
                                      returns.reshape(-1))
                self.update += 1
                elapsed = time.perf_counter() - begin
                metrics = {
                    'update': self.update, 'global_step': self.global_step,
                    'episodes': self.episodes,
                    'episode_return': _mean(finished_returns),
                    'episode_length': _mean(finished_lengths),
                    'success_rate': _mean(finished_success),
                    'intrinsic_per_step': float(intrinsic.mean()),
                    'penalty': 0.0,  # GCPO's KL toward its cloned policy; 0 for the others
                    **losses,
                    'explained_variance': explained_variance(values.reshape(-1),
                                                             returns.reshape(-1)),
                    'steps_per_second': horizon * envs_count / elapsed,
                    'seconds_per_update': elapsed,
                    'bonus_seconds': bonus_seconds,
                    'behaviour_goals': (baseline.goals.chosen - chosen_before
                                        if baseline and baseline.goals else 0),
                    'behaviour_goals_reached': behaviour_reached,
                }
                writer.writerow(metrics)
                stream.flush()
                if board is not None:
                    for key in METRICS[2:]:
                        board.add_scalar(f'{TENSORBOARD_GROUPS[key]}/{key}', metrics[key],
                                         self.global_step)
                    board.flush()
                saved = self.save() if self.update % config.checkpoint_every == 0 else None
                if on_update is not None:
                    on_update(metrics, saved)
                if not self.quiet:
                    print(f'[{config.run_name}] {self.global_step:>9d}/{config.total_steps} '
                          f'steps  return {metrics["episode_return"]:8.3f}  success '
                          f'{metrics["success_rate"]:5.2f}  std {metrics["action_std"]:.3f}  '
                          f'{metrics["steps_per_second"]:6.0f} steps/s', flush=True)
        if board is not None:
            board.close()
        self.save()
        # The final policy is for evaluating and running, kept with results: a third of the
        # size without Adam's moments (checkpoint.pt resumes).
        self.save('final.pt', optimizer=False)
        self.envs.close()
        return metrics

    def _track(self, info: dict, ended: np.ndarray, returns: list, lengths: list,
               successes: list) -> None:
        # The env's own r_ext and episode statistics, whatever the training reward.
        final = info.get('final_info', {})
        for k in np.flatnonzero(ended):
            self.episodes += 1
            successes.append(float(bool(final.get('success', np.zeros(len(ended)))[k])))
        if 'episode' in final:
            returns.extend(final['episode']['r'][ended].tolist())
            lengths.extend(final['episode']['l'][ended].tolist())

    def _update(self, observations: torch.Tensor, actions: torch.Tensor,
                old_log_probs: torch.Tensor, advantages: torch.Tensor,
                returns: torch.Tensor) -> dict[str, float]:
        anchor = self.baseline.anchor if self.baseline is not None else None
        penalty = anchor.penalty if anchor is not None and anchor.coefficient > 0 else None
        # GCPO's value warm-up: the cloned trunk and actor take no step (Adam skips them).
        frozen = (anchor.frozen_in_warmup(self.model)
                  if anchor is not None and anchor.warming_up(self.global_step) else [])
        for parameter in frozen:
            parameter.requires_grad_(False)
        try:
            return ppo_update(self.model, self.optimizer, self.config,
                              self.config.seed * 100003 + self.update, observations, actions,
                              old_log_probs, advantages, returns, penalty)
        finally:
            for parameter in frozen:
                parameter.requires_grad_(True)


def keep_rows_up_to(metrics_csv: Path, update: int) -> int:
    """Drop the rows after ``update`` from ``metrics_csv`` (atomically); return how many."""
    with open(metrics_csv, newline='') as stream:
        reader = csv.DictReader(stream)
        fieldnames = reader.fieldnames or list(METRICS)
        rows = list(reader)
    kept = [row for row in rows if int(row['update']) <= update]
    if len(kept) == len(rows):
        return 0
    temporary = metrics_csv.with_name(metrics_csv.name + '.tmp')
    with open(temporary, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=fieldnames)
        writer.writeheader()
        writer.writerows(kept)
    temporary.replace(metrics_csv)
    return len(rows) - len(kept)


def _columns(metrics_csv: Path) -> list[str]:
    with open(metrics_csv, newline='') as stream:
        return next(csv.reader(stream), None) or list(METRICS)


def _mean(values: list) -> float:
    return float(np.mean(values)) if values else float('nan')


def main(argv: list[str] | None = None) -> int:
    """Train from the command line."""
    parser = parser_for(TrainConfig, __doc__.strip().splitlines()[0])
    parser.add_argument('--resume', action='store_true', help='continue a killed run')
    arguments = vars(parser.parse_args(argv))
    resume = arguments.pop('resume')
    try:
        config = config_from_arguments(TrainConfig, arguments)
    except ValueError as error:
        print(f'reff_train: {error}', file=sys.stderr)
        return 2
    trainer = Trainer(config)
    if resume and trainer.resume():
        print(f'resumed {config.run_name} at update {trainer.update}')
    print(json.dumps(asdict(config)))
    trainer.run()
    return 0


if __name__ == '__main__':
    sys.exit(main())
