"""
reff_train: PPO on the Point tasks, with or without the effective-resistance reward.

:meth:`Trainer.run` reads top to bottom like CleanRL (collect a rollout -> a baseline's
bonus -> GAE -> epochs -> log and checkpoint), the rollout in a
:class:`~reff_policy.rollout_buffer.RolloutBuffer` (shared with online training) and the
maths in :mod:`reff_policy.ppo`. Environments run in one process
(``SyncVectorEnv``, same-step autoreset, so a time-limited episode's true final
observation is at hand to bootstrap its value). For ``--method reff`` the
rewards are r_ext + alpha * r_int from the batched wrapper; for a baseline
(:mod:`reff_policy.baselines`) its bonus is added to the rollout's rewards
before GAE (what it reads beyond PPO's rollout is recorded into the buffer's extras by
its :class:`~reff_policy.baselines.transitions.TransitionRecorder`), and MEGA / GCPO pick
behaviour goals at each reset. Metrics go to
``<output>/<run>/metrics.csv`` and to TensorBoard event files in
``<output>/<run>/tensorboard/`` every update (``tensorboard --logdir runs``);
checkpoints are written atomically and a killed run resumes from the last one
(``--resume``), dropping the metrics it logged after that checkpoint from both the CSV and
TensorBoard so that each update appears once.
"""

from collections.abc import Callable
import csv
from dataclasses import asdict, dataclass, field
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
from reff_policy.baselines.transitions import TransitionRecorder
from reff_policy.checkpoint import (
    load_checkpoint, ObservationLayout, save_checkpoint, this_machine, trained_machines)
from reff_policy.config import (
    BASELINES, config_from_arguments, parser_for, run_differences, TrainConfig)
from reff_policy.ppo import bootstrap_truncated, explained_variance
from reff_policy.ppo_update import ppo_update
from reff_policy.rollout_buffer import RolloutBuffer
from reff_policy.run_lock import BUSY_EXIT, RunFolderBusy, RunLock
import reff_policy.safety_gym  # noqa: F401  (registers reff/SafetyPointButton1-v0)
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
            # Our ids (the tasks, the Safety-Gymnasium proxies) follow our rules, the cost too.
            options = ({'cost_coefficient': config.cost_coefficient}
                       if config.gym_env.startswith('reff/') else {})
            env = gymnasium.wrappers.RescaleAction(
                gymnasium.make(config.gym_env, **options), -1.0, 1.0)
            return gymnasium.wrappers.RecordEpisodeStatistics(env)
        env = gymnasium.make(config.env_id, max_episode_steps=config.max_episode_steps,
                             robot_model=config.robot_model,
                             reward_mode=config.reward_mode, max_dist=config.reward.max_dist,
                             sparse_every=config.sparse_every, fade_mode=config.fade_mode,
                             sparse_bonus=config.sparse_bonus,
                             cost_coefficient=config.cost_coefficient,
                             graph_lidar=config.graph_lidar, layout_mode=config.layout_mode)
        if baseline is not None and baseline.goals is not None:
            env = BehaviourGoalWrapper(env, baseline.goals)
        if baseline is not None and baseline.needs_positions:
            env = PositionInfo(env)
        # Episode statistics of the env's own r_ext, whatever the training reward adds.
        return gymnasium.wrappers.RecordEpisodeStatistics(env)

    if config.vector_env == 'batched' and not config.gym_env:
        envs = gymnasium.make_vec(
            config.env_id, num_envs=config.num_envs, vectorization_mode='vector_entry_point',
            max_episode_steps=config.max_episode_steps, robot_model=config.robot_model,
            reward_mode=config.reward_mode, sparse_every=config.sparse_every,
            sparse_bonus=config.sparse_bonus, cost_coefficient=config.cost_coefficient,
            max_dist=config.reward.max_dist,
            fade_mode=config.fade_mode, graph_lidar=config.graph_lidar,
            layout_mode=config.layout_mode,
            positions=baseline is not None and baseline.needs_positions,
            goal_source=None if baseline is None else baseline.goals)
    else:
        envs = gymnasium.vector.SyncVectorEnv(
            [make] * config.num_envs, autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)
    if config.method == 'reff':
        envs = EffectiveResistanceRewardVectorWrapper(
            envs, config.reward.weights(), tau=config.reward.tau,
            join_representatives=config.join_representatives)
    return envs


@dataclass
class _Episodes:
    """What the episodes that ended during one rollout scored."""

    returns: list[float] = field(default_factory=list)
    lengths: list[float] = field(default_factory=list)
    successes: list[float] = field(default_factory=list)
    behaviour_reached: int = 0
    """Behaviour goals (MEGA / GCPO) reached."""


class MetricsLog:
    """``metrics.csv`` and the TensorBoard events of a run: one row per update."""

    def __init__(self, folder: Path, update: int, global_step: int, tensorboard: bool) -> None:
        """Open the run's log; a resumed run (``update`` > 0) drops what came after it."""
        csv_path = folder / 'metrics.csv'
        new_file = not csv_path.exists() or update == 0
        if not new_file:
            # Like TensorBoard's purge below: the rows a killed run logged after its last
            # checkpoint are dropped, since this run logs those updates again.
            keep_rows_up_to(csv_path, update)
        self.board = None
        if tensorboard:
            # A resumed run drops any events logged after its checkpoint.
            self.board = SummaryWriter(str(folder / 'tensorboard'),
                                       purge_step=global_step + 1 if global_step else None)
        self.stream = open(csv_path, 'w' if new_file else 'a', newline='')
        # A run resumed from before a column existed keeps its file's columns.
        columns = METRICS if new_file else _columns(csv_path)
        self.writer = csv.DictWriter(self.stream, fieldnames=columns, extrasaction='ignore')
        if new_file:
            self.writer.writeheader()

    def write(self, metrics: dict[str, float], global_step: int) -> None:
        """Append one update's metrics to the CSV and to TensorBoard, flushed."""
        self.writer.writerow(metrics)
        self.stream.flush()
        if self.board is not None:
            for key in METRICS[2:]:
                self.board.add_scalar(f'{TENSORBOARD_GROUPS[key]}/{key}', metrics[key],
                                      global_step)
            self.board.flush()

    def close(self) -> None:
        """Close the CSV, then the TensorBoard writer."""
        self.stream.close()
        if self.board is not None:
            self.board.close()

    def __enter__(self) -> 'MetricsLog':
        """Return the open log."""
        return self

    def __exit__(self, *exception: object) -> None:
        """Close the log."""
        self.close()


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
            self.layout = ObservationLayout(config.task, categories, num_bins,
                                            level=config.level)
        self.model = ActorCritic(self.layout.size, self.action_size, hidden=config.hidden)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.learning_rate,
                                          eps=1e-5)
        self.folder = Path(config.output) / config.run_name
        self.folder.mkdir(parents=True, exist_ok=True)
        self.update = 0
        self.global_step = 0
        self.episodes = 0
        self.pretraining: dict[str, float] = {}
        self.machines = [this_machine()]
        """The machines the run trained on: runtimes compare only within one."""

    # ------------------------------------------------------------ checkpoints
    def save(self, name: str = 'checkpoint.pt', optimizer: bool = True) -> Path:
        """Write the model, counters and (for resuming) the optimiser atomically."""
        path = self.folder / name
        extra = {'config': json.dumps(asdict(self.config)), 'update': self.update,
                 'global_step': self.global_step, 'episodes': self.episodes,
                 'machines': self.machines}
        if optimizer:
            extra['optimizer'] = self.optimizer.state_dict()
            if self.baseline is not None and self.baseline.anchor is not None \
                    and self.baseline.anchor.reference is not None:
                extra['anchor'] = self.baseline.anchor.state()
        save_checkpoint(path, self.model, self.layout, extra)
        return path

    def resume(self) -> bool:
        """Continue from the run folder's checkpoint if there is one.

        ValueError if the folder's checkpoint or final policy was trained with other
        settings: resuming would mix two settings in one run, or train over a finished one.
        """
        path = self.folder / 'checkpoint.pt'
        for kept in (path, self.folder / 'final.pt'):
            if not kept.is_file():
                continue
            stored = json.loads(load_checkpoint(kept)[2].get('config') or '{}')
            differences = run_differences(stored, self.config)
            if differences:
                raise ValueError(f'{kept} was trained with other settings ('
                                 f'{"; ".join(differences)}): resume it with its own, or '
                                 'train into another --output')
        if not path.is_file():
            return False
        model, _, extra = load_checkpoint(path)
        self.model.load_state_dict(model.state_dict())
        self.optimizer.load_state_dict(extra['optimizer'])
        self.update, self.global_step = int(extra['update']), int(extra['global_step'])
        self.episodes = int(extra['episodes'])
        # Unrecorded ones (a checkpoint from before machines were kept) count as another.
        self.machines = trained_machines(extra) or ['unrecorded']
        if self.machines[-1] != this_machine():
            self.machines.append(this_machine())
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
        Each update: collect a rollout -> a baseline's bonus -> GAE -> PPO epochs -> log and
        checkpoint.

        :raises RunFolderBusy: if another process is training into the same run folder.
        """
        with RunLock(self.folder):
            return self._train(on_update)

    def _train(self, on_update: Callable[[dict[str, float], Path | None], None] | None
               ) -> dict[str, float]:
        config = self.config
        buffer = RolloutBuffer(config.rollout_steps, config.num_envs, self.layout.size,
                               self.action_size)
        if self.baseline is not None and self.update == 0 and self.baseline.pretrain is not None:
            self._pretrain()
        # What only a baseline reads (true next observations, r_ext, positions) goes into
        # the buffer's extras through its recorder.
        recorder = self.baseline.recorder(buffer) if self.baseline is not None else None
        observation, reset_info = self.envs.reset(seed=config.seed + 1000 * self.update)
        observation = torch.as_tensor(observation)
        if recorder is not None:
            recorder.start(reset_info)
        metrics: dict[str, float] = {}
        with MetricsLog(self.folder, self.update, self.global_step, config.tensorboard) as log:
            while self.global_step < config.total_steps:
                begin = time.perf_counter()
                chosen_before = self._behaviour_goals_chosen()
                observation, episodes = self._collect(buffer, recorder, observation)
                self.global_step += buffer.steps * buffer.envs
                bonus_seconds = self._add_bonus(buffer, recorder)
                with torch.no_grad():
                    _, next_value = self.model(observation)
                buffer.compute_advantages(next_value, config.gamma, config.gae_lambda)
                rollout = buffer.flat()
                losses = self._update(rollout.observations, rollout.actions,
                                      rollout.log_probs, rollout.advantages, rollout.returns)
                self.update += 1
                elapsed = time.perf_counter() - begin
                metrics = self._metrics(buffer, episodes, losses, elapsed, bonus_seconds,
                                        self._behaviour_goals_chosen() - chosen_before)
                log.write(metrics, self.global_step)
                saved = self.save() if self.update % config.checkpoint_every == 0 else None
                if on_update is not None:
                    on_update(metrics, saved)
                if not self.quiet:
                    self._print_progress(metrics)
        self.save()
        # The final policy is for evaluating and running, kept with results: a third of the
        # size without Adam's moments (checkpoint.pt resumes).
        self.save('final.pt', optimizer=False)
        self.envs.close()
        return metrics

    def _pretrain(self) -> None:
        # GCPO: behavioural cloning on scripted demonstrations before any PPO.
        baseline = self.baseline
        started = time.perf_counter()
        self.pretraining = baseline.pretrain(self.model)
        self.pretraining['seconds'] = time.perf_counter() - started
        # The demonstrations are environment steps too: they count in the budget.
        self.global_step += int(self.pretraining.get('demonstration_steps', 0))
        if baseline.anchor is not None:
            baseline.anchor.capture(self.model, self.global_step)
        if not self.quiet:
            print(f'[{self.config.run_name}] pretraining: {self.pretraining}', flush=True)

    def _collect(self, buffer: RolloutBuffer, recorder: TransitionRecorder | None,
                 observation: torch.Tensor) -> tuple[torch.Tensor, _Episodes]:
        """Step the envs for one rollout into ``buffer``; return the next observation."""
        buffer.clear()
        episodes = _Episodes()
        for t in range(buffer.steps):
            with torch.no_grad():
                distribution, value = self.model(observation)
                action = distribution.sample()
            log_prob = distribution.log_prob(action).sum(-1)
            step = self.envs.step(action.clamp(-1.0, 1.0).numpy())
            next_observation, reward, terminated, truncated, info = step
            reward = torch.as_tensor(reward, dtype=torch.float32)
            ended = terminated | truncated
            if recorder is not None:
                recorder.record(t, reward, next_observation, ended, info)
            reward = self._bootstrap_truncations(reward, truncated, next_observation, info)
            buffer.add(observation, action, log_prob, value, reward, ended)
            if 'r_int' in info:
                buffer.intrinsic[t] = info['r_int']
            self._track(info, ended, episodes)
            observation = torch.as_tensor(next_observation)
        return observation, episodes

    def _bootstrap_truncations(self, reward: torch.Tensor, truncated: np.ndarray,
                               next_observation: np.ndarray, info: dict) -> torch.Tensor:
        """Return ``reward`` plus gamma * V(true final observation) where a time limit cut in."""
        if not truncated.any():
            return reward
        final = torch.as_tensor(np.stack([
            info['final_obs'][k] if truncated[k] else next_observation[k]
            for k in range(len(truncated))]))
        with torch.no_grad():
            _, final_value = self.model(final)
        return bootstrap_truncated(reward, torch.as_tensor(truncated), final_value,
                                   self.config.gamma)

    def _add_bonus(self, buffer: RolloutBuffer, recorder: TransitionRecorder | None) -> float:
        """Give a baseline the rollout (its r_int goes into the rewards); return its seconds."""
        if self.baseline is None:
            return 0.0
        started = time.perf_counter()
        bonus_losses = self.baseline.step(recorder.transitions())
        if self.baseline.bonus is not None:
            buffer.add_bonus(bonus_losses.pop('r_int'), self.baseline.bonus.weight)
        return time.perf_counter() - started

    def _behaviour_goals_chosen(self) -> int:
        baseline = self.baseline
        return baseline.goals.chosen if baseline and baseline.goals else 0

    def _metrics(self, buffer: RolloutBuffer, episodes: _Episodes, losses: dict[str, float],
                 elapsed: float, bonus_seconds: float, behaviour_goals: int
                 ) -> dict[str, float]:
        transitions = buffer.steps * buffer.envs
        return {
            'update': self.update, 'global_step': self.global_step,
            'episodes': self.episodes,
            'episode_return': _mean(episodes.returns),
            'episode_length': _mean(episodes.lengths),
            'success_rate': _mean(episodes.successes),
            'intrinsic_per_step': float(buffer.intrinsic.mean()),
            'penalty': 0.0,  # GCPO's KL toward its cloned policy; 0 for the others
            **losses,
            'explained_variance': explained_variance(buffer.values.reshape(-1),
                                                     buffer.returns.reshape(-1)),
            'steps_per_second': transitions / elapsed,
            'seconds_per_update': elapsed,
            'bonus_seconds': bonus_seconds,
            'behaviour_goals': behaviour_goals,
            'behaviour_goals_reached': episodes.behaviour_reached,
        }

    def _print_progress(self, metrics: dict[str, float]) -> None:
        print(f'[{self.config.run_name}] {self.global_step:>9d}/{self.config.total_steps} '
              f'steps  return {metrics["episode_return"]:8.3f}  success '
              f'{metrics["success_rate"]:5.2f}  std {metrics["action_std"]:.3f}  '
              f'{metrics["steps_per_second"]:6.0f} steps/s', flush=True)

    def _track(self, info: dict, ended: np.ndarray, episodes: _Episodes) -> None:
        # The env's own r_ext and episode statistics, whatever the training reward.
        final = info.get('final_info', {})
        for k in np.flatnonzero(ended):
            self.episodes += 1
            episodes.successes.append(float(bool(final.get('success',
                                                           np.zeros(len(ended)))[k])))
        if 'episode' in final:
            episodes.returns.extend(final['episode']['r'][ended].tolist())
            episodes.lengths.extend(final['episode']['l'][ended].tolist())
        # An ended env's info is its reset's; its last step is in final_info.
        if 'behaviour_goal_reached' in info:
            episodes.behaviour_reached += int(np.count_nonzero(
                info['behaviour_goal_reached'] & ~ended))
        if ended.any() and 'behaviour_goal_reached' in final:
            episodes.behaviour_reached += int(np.count_nonzero(
                final['behaviour_goal_reached'] & ended))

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
    try:
        if resume and trainer.resume():
            print(f'resumed {config.run_name} at update {trainer.update}')
    except ValueError as error:
        print(f'reff_train: {error}', file=sys.stderr)
        return 2
    print(json.dumps(asdict(config)))
    try:
        trainer.run()
    except RunFolderBusy as error:
        print(f'reff_train: {error}', file=sys.stderr)
        return BUSY_EXIT
    return 0


if __name__ == '__main__':
    sys.exit(main())
