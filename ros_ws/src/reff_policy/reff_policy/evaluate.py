"""
reff_evaluate: the evaluation protocol of section 5 over trained checkpoints.

For each checkpoint (one per training seed): ``--episodes`` new episodes (200 by
default, seeded apart from training) with the deterministic mean action, as the paper's
A.5.2 does (``--actions sampled`` draws from the policy's Gaussian instead, as training does,
with noise seeded per episode, to measure how much that choice matters). Per method, over all
its checkpoints:

* success rate (%);
* timesteps to the goal: median with 25th/75th percentiles, failures counted
  as the 1000-step limit;
* normalised reward: the dense default reward averaged per step within each
  episode, then the median (with percentiles) over episodes;
* goal visibility (Table 5): the share of steps with the goal on the LiDAR, beside that of
  a randomly initialised policy (Table 5's column: a new run's network sampling its
  Gaussian) on the same episode seeds;
* Spearman correlation of the critic's V(s) with -R_eff(s) over the steps where
  the goal is visible (Figure 6);
* the loss-plateau update (Figure 5), read from the run's metrics.csv: the first
  update after which the value loss stays within 10% of its median over the
  last 10% of updates, or 'not reached' when the last update is still outside;
* cost: the steps with a cost (upstream's indicator) per episode, averaged.

Each checkpoint is evaluated in the setting it was trained in: its stored config's
``fade_mode`` and ``robot_model`` (checkpoints from before those options faded the
goal's LiDAR and drove the first-order robot, so 'lidar' and 'first_order').

Writes ``evaluation.json``, ``evaluation.md`` and PNG figures to ``--output``.
"""

import argparse
import csv
import functools
import json
import math
from pathlib import Path
import sys

import gymnasium
import numpy as np
from scipy.stats import spearmanr
import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import (
    load_checkpoint, trained_fade_mode, trained_layout_mode, trained_reward, trained_robot_model)
from reff_reward.effective_resistance_reward import EffectiveResistanceReward
import reff_sim  # noqa: F401  (registers the envs)

EVALUATION_SEED = 1_000_000
"""Evaluation episodes use seeds from here on, apart from any training seed."""
NOT_REACHED = 'not reached'
""":func:`loss_plateau` of a value loss that has not settled by the last update."""


def make_task_env(task: str, level: int, max_steps: int, fade_mode: str,
                  robot_model: str = 'upstream', layout_mode: str = 'upstream'
                  ) -> gymnasium.Env:
    """Return the registered env of ``task`` at ``level`` (the fade applies to fading only)."""
    options = {'fade_mode': fade_mode} if task == 'fading' else {}
    return gymnasium.make(f'reff/{task.capitalize()}{level}-v0', max_episode_steps=max_steps,
                          robot_model=robot_model, layout_mode=layout_mode, **options)


ACTIONS = ('mean', 'sampled')
"""How evaluation picks actions: the Gaussian's mean, or a draw from it clipped to [-1, 1]."""


def evaluate_checkpoint(path: Path, episodes: int, parallel: int = 20,
                        max_steps: int = 1000, actions: str = 'mean') -> dict[str, list]:
    """Run ``episodes`` episodes; return per-episode and per-step records.

    ``actions`` 'mean' (the default) is deterministic; 'sampled' draws each action from the
    policy's Gaussian with a generator seeded by the episode's seed, so that the records do
    not depend on ``parallel``.

    Uses one torch thread (the small policy gains nothing from more, and on a
    busy 2-core machine two threads made each forward pass ~50x slower).
    """
    if actions not in ACTIONS:
        raise ValueError(f'actions must be one of {ACTIONS}, got {actions!r}')
    torch.set_num_threads(1)
    model, layout, extra = load_checkpoint(path)
    task, level = layout.task, layout.level
    fade_mode, robot_model = trained_fade_mode(extra), trained_robot_model(extra)
    envs = [make_task_env(task, level, max_steps, fade_mode, robot_model,
                          trained_layout_mode(extra))
            for _ in range(min(parallel, episodes))]
    base = envs[0].unwrapped
    reward_config = trained_reward(extra, base.categories, base.max_dist)
    records = {'success': [], 'timesteps': [], 'normalised_reward': [], 'visibility': [],
               'value': [], 'resistance': [], 'steps': [], 'rint_negative_closer': [],
               'cost': []}
    next_episode = 0
    state = []

    def start(env: gymnasium.Env, entry: dict) -> None:
        nonlocal next_episode
        entry['obs'], info = env.reset(seed=EVALUATION_SEED + next_episode)
        entry['noise'] = torch.Generator().manual_seed(EVALUATION_SEED + next_episode)
        next_episode += 1
        entry.update(dense=[], seen=[], distance=info['goal_distance'], negative_closer=0,
                     cost=0.0)
        # Each episode's own r_int tracker (Table 4's count); its graphs give the V pairs too.
        metrics = entry['tracker'].reset(base.lidar_view(entry['obs'])[None].astype(np.float64))
        entry['graph'] = (float(metrics.resistance[0]), bool(metrics.goal_visible[0]))

    for env in envs:
        state.append({'live': True, 'tracker': EffectiveResistanceReward(
            reward_config, num_envs=1, bearings=base.bearings)})
        start(env, state[-1])
    while any(s['live'] for s in state):
        live = [k for k, s in enumerate(state) if s['live']]
        batch = torch.as_tensor(np.stack([state[k]['obs'] for k in live]))
        with torch.no_grad():
            # One forward pass gives the values and the actions (the mean is act_deterministic's).
            distribution, values = model(batch)
            chosen = distribution.mean
            if actions == 'sampled':
                size = chosen.shape[-1]
                noise = torch.stack([torch.randn(size, generator=state[k]['noise']) for k in live])
                chosen = chosen + distribution.stddev * noise
            chosen = chosen.clamp(-1.0, 1.0).numpy()
        for index, k in enumerate(live):
            resistance, visible = state[k]['graph']
            if visible:
                records['value'].append(float(values[index]))
                records['resistance'].append(resistance)
            observation, _, terminated, truncated, info = envs[k].step(chosen[index])
            entry = state[k]
            entry['dense'].append(info['dense_reward'])
            entry['seen'].append(info['goal_visible'])
            entry['cost'] += float(info['cost'])
            entry['obs'] = observation
            r_int, _, resistance, _, visible = entry['tracker'].step_one(
                base.lidar_view(observation).astype(np.float64))
            entry['graph'] = (resistance, visible)
            closer = info['goal_distance'] < entry['distance']
            entry['negative_closer'] += int(r_int < 0.0 and closer)
            entry['distance'] = info['goal_distance']
            if terminated or truncated:
                success = bool(info['success'])
                records['success'].append(success)
                records['timesteps'].append(len(entry['dense']) if success else max_steps)
                records['normalised_reward'].append(float(np.mean(entry['dense'])))
                records['visibility'].append(float(np.mean(entry['seen'])))
                records['steps'].append(len(entry['dense']))
                records['rint_negative_closer'].append(entry['negative_closer'])
                records['cost'].append(entry['cost'])
                if next_episode < episodes:
                    start(envs[k], entry)
                else:
                    entry['live'] = False
    for env in envs:
        env.close()
    return records


RANDOM_POLICIES = ('network', 'uniform')
"""Table 5's random policy: a freshly initialised network sampling its Gaussian (the
paper's "randomly initialised policy"), or actions uniform in [-1, 1]^2."""


def random_policy_visibility(task: str, level: int, fade_mode: str, episodes: int,
                             max_steps: int = 1000, first_seed: int = EVALUATION_SEED,
                             robot_model: str = 'upstream', policy: str = 'network',
                             hidden: int = 256, layout_mode: str = 'upstream') -> list[float]:
    """Return, per episode, the share of steps a random policy has the goal on the LiDAR.

    Episode k is laid out by seed ``first_seed + k`` (the evaluation's seeds by default).
    ``policy='network'``: the actor-critic of a new training run (width ``hidden``),
    initialised from that seed, samples its Gaussian (std 1) each step, as a first rollout
    does; ``'uniform'``: actions uniform in [-1, 1]^2 from ``default_rng`` of that seed. The
    figures repeat exactly either way, and the caller's torch random state is left alone;
    so a process computes each set once (a tuning grid reports the same task many times).
    """
    if policy not in RANDOM_POLICIES:
        raise ValueError(f'policy must be one of {RANDOM_POLICIES}, got {policy!r}')
    return list(_random_policy_shares(task, level, fade_mode, episodes, max_steps, first_seed,
                                      robot_model, policy, hidden, layout_mode))


@functools.lru_cache(maxsize=64)
def _random_policy_shares(task: str, level: int, fade_mode: str, episodes: int, max_steps: int,
                          first_seed: int, robot_model: str, policy: str, hidden: int,
                          layout_mode: str) -> tuple[float, ...]:
    env = make_task_env(task, level, max_steps, fade_mode, robot_model, layout_mode)
    size = env.observation_space.shape[0]
    # One thread: a matmul split over threads rounds differently, and the figures repeat.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    shares = []
    for k in range(episodes):
        observation, _ = env.reset(seed=first_seed + k)
        rng = np.random.default_rng(first_seed + k)
        if policy == 'network':
            with torch.random.fork_rng():
                torch.manual_seed(first_seed + k)
                model = ActorCritic(size, 2, hidden=hidden)
            noise = torch.Generator().manual_seed(first_seed + k)
        seen, steps, done = 0, 0, False
        while not done:
            if policy == 'network':
                with torch.no_grad():
                    distribution, _ = model(torch.from_numpy(observation)[None])
                    action = (distribution.mean + distribution.stddev * torch.randn(
                        distribution.mean.shape, generator=noise))[0].numpy()
            else:
                action = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
            observation, _, terminated, truncated, info = env.step(np.clip(action, -1.0, 1.0))
            seen += bool(info['goal_visible'])
            steps += 1
            done = terminated or truncated
        shares.append(seen / steps)
    env.close()
    torch.set_num_threads(threads)
    return tuple(shares)


def random_policy_key(checkpoint: Path) -> tuple[str, int, str, str, str]:
    """Return what a random policy's figures depend on: task, level, fade, robot, layouts."""
    _, layout, extra = load_checkpoint(checkpoint)
    return (layout.task, layout.level, trained_fade_mode(extra),
            trained_robot_model(extra), trained_layout_mode(extra))


def loss_plateau(metrics_csv: Path) -> int | str | None:
    """Return the update after which the value loss stays near its final level.

    :returns: that update (1 if always near), :data:`NOT_REACHED` when the last
        update is itself off the final level, None without a curve (no file, or
        fewer than two updates).
    """
    if not metrics_csv.is_file():
        return None
    with open(metrics_csv) as stream:
        losses = np.array([float(row['value_loss']) for row in csv.DictReader(stream)])
    return plateau_update(losses)


def plateau_update(losses: np.ndarray) -> int | str | None:
    """Return :func:`loss_plateau`'s update for a curve of per-update losses."""
    if losses.size < 2:
        return None
    final = float(np.median(losses[-max(1, losses.size // 10):]))
    outside = np.flatnonzero(np.abs(losses - final) > 0.1 * abs(final))
    if not outside.size:
        return 1
    if outside[-1] == losses.size - 1:
        return NOT_REACHED
    return int(outside[-1] + 2)


def summarise(records: dict[str, list], random_visibility: list[float] | None = None
              ) -> dict[str, float]:
    """Return the protocol's figures for one method (with a random policy's visibility)."""
    steps = np.array(records['timesteps'], dtype=float)
    reward = np.array(records['normalised_reward'])
    rho = float('nan')
    if len(records['value']) > 2:
        rho = float(spearmanr(records['value'], -np.array(records['resistance'])).statistic)
    return {
        'episodes': len(steps),
        'success_rate': 100.0 * float(np.mean(records['success'])),
        'timesteps_median': float(np.median(steps)),
        'timesteps_p25': float(np.percentile(steps, 25)),
        'timesteps_p75': float(np.percentile(steps, 75)),
        'normalised_reward_median': float(np.median(reward)),
        'normalised_reward_p25': float(np.percentile(reward, 25)),
        'normalised_reward_p75': float(np.percentile(reward, 75)),
        'goal_visibility': 100.0 * float(np.mean(records['visibility'])),
        'goal_visibility_random': (100.0 * float(np.mean(random_visibility))
                                   if random_visibility else float('nan')),
        'spearman_value_vs_minus_reff': rho,
        'rint_negative_closer_ratio': rint_negative_closer_ratio(records),
        # Steps with a cost per episode; NaN for records evaluated before it was kept.
        'cost_mean': (float(np.mean(records['cost'])) if records.get('cost')
                      else float('nan')),
    }


def rint_negative_closer_ratio(records: dict[str, list]) -> float:
    """Return Table 4's ratio: steps with r_int < 0 while the goal came closer, of all steps.

    NaN for records evaluated before the count was kept.
    """
    steps = sum(records.get('steps', []))
    if not steps or 'rint_negative_closer' not in records:
        return float('nan')
    return sum(records['rint_negative_closer']) / steps


def markdown_table(results: dict[str, dict]) -> str:
    """Return the figures as a Markdown table."""
    lines = ['| method | checkpoints | episodes | success % | timesteps median (p25; p75) | '
             'normalised reward median (p25; p75) | goal visibility % | goal visibility %, '
             'random policy | Spearman V vs -R_eff | loss plateau update | cost steps / episode |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for method, r in results.items():
        plateaus = ', '.join('-' if p is None else str(p) for p in r['loss_plateau'])
        # '-': evaluated before the cost was kept.
        cost = r.get('cost_mean', float('nan'))
        cost = '-' if math.isnan(cost) else f'{cost:.1f}'
        lines.append(
            f'| {method} | {r["checkpoints"]} | {r["episodes"]} | {r["success_rate"]:.1f} | '
            f'{r["timesteps_median"]:.0f} ({r["timesteps_p25"]:.0f}; {r["timesteps_p75"]:.0f}) | '
            f'{r["normalised_reward_median"]:.5f} ({r["normalised_reward_p25"]:.5f}; '
            f'{r["normalised_reward_p75"]:.5f}) | {r["goal_visibility"]:.1f} | '
            f'{r.get("goal_visibility_random", float("nan")):.1f} | '
            f'{r["spearman_value_vs_minus_reff"]:.3f} | {plateaus} | {cost} |')
    return '\n'.join(lines) + '\n'


def figures(results: dict[str, dict], raw: dict[str, dict], folder: Path) -> list[Path]:
    """Write success bars and timestep box plots as PNG; return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    methods = list(results)
    paths = []
    figure, axis = plt.subplots(figsize=(4, 3))
    axis.bar(methods, [results[m]['success_rate'] for m in methods], color='#4477aa')
    axis.set_ylabel('success %')
    axis.set_ylim(0, 100)
    figure.tight_layout()
    paths.append(folder / 'success.png')
    figure.savefig(paths[-1], dpi=120)
    plt.close(figure)
    figure, axis = plt.subplots(figsize=(4, 3))
    axis.boxplot([raw[m]['timesteps'] for m in methods], tick_labels=methods)
    axis.set_ylabel('timesteps to goal (failures = 1000)')
    figure.tight_layout()
    paths.append(folder / 'timesteps.png')
    figure.savefig(paths[-1], dpi=120)
    plt.close(figure)
    return paths


def main(argv: list[str] | None = None) -> int:
    """Evaluate checkpoints grouped by method: ``--run METHOD=PATH`` (repeatable)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--run', action='append', required=True, metavar='METHOD=CHECKPOINT',
                        help='a checkpoint of a method (repeat for each seed and method)')
    parser.add_argument('--episodes', type=int, default=200, help='episodes per checkpoint')
    parser.add_argument('--actions', choices=ACTIONS, default='mean',
                        help="'mean' (deterministic) or 'sampled' from the policy's Gaussian")
    parser.add_argument('--output', type=Path, default=Path('results'))
    args = parser.parse_args(argv)
    groups: dict[str, list[Path]] = {}
    for item in args.run:
        method, _, path = item.partition('=')
        if not path:
            parser.error(f'--run needs METHOD=CHECKPOINT, got {item!r}')
        groups.setdefault(method, []).append(Path(path))
    args.output.mkdir(parents=True, exist_ok=True)
    results, raw = {}, {}
    random_of: dict[tuple[str, int, str], list[float]] = {}
    for method, paths in groups.items():
        merged: dict[str, list] = {}
        plateaus = []
        settings = []
        for path in paths:
            records = evaluate_checkpoint(path, args.episodes, actions=args.actions)
            for key, values in records.items():
                merged.setdefault(key, []).extend(values)
            plateaus.append(loss_plateau(path.parent / 'metrics.csv'))
            settings.append(random_policy_key(path))
            # One random-policy run per task and fade, however many checkpoints share it.
            if settings[-1] not in random_of:
                task, level, fade_mode, robot_model, layout_mode = settings[-1]
                random_of[settings[-1]] = random_policy_visibility(
                    task, level, fade_mode, args.episodes, robot_model=robot_model,
                    layout_mode=layout_mode)
        randoms = [share for key in dict.fromkeys(settings) for share in random_of[key]]
        raw[method] = merged
        results[method] = dict(summarise(merged, randoms), checkpoints=len(paths),
                               actions=args.actions, loss_plateau=list(plateaus))
        print(f'{method}: {results[method]}', flush=True)
    (args.output / 'evaluation.json').write_text(json.dumps(results, indent=2))
    (args.output / 'evaluation.md').write_text(markdown_table(results))
    figures(results, raw, args.output)
    print(markdown_table(results))
    return 0


FAMILY_FIGURES = (
    ('figure2_success', 'success_rate', None, None, 'success %'),
    ('figure3_normalised_reward', 'normalised_reward_median', 'normalised_reward_p25',
     'normalised_reward_p75', 'median normalised reward'),
    ('figure4_timesteps', 'timesteps_median', 'timesteps_p25', 'timesteps_p75',
     'median timesteps (failures = 1000)'))
"""Figures 2-4 of section 5: (file stem, figure, lower tick, upper tick, axis label)."""
PAPER_ORDER = ('navigation', 'building', 'fading')
"""The families left to right, as the paper's figures have them."""


def family_bars(summary: dict[str, dict[str, dict]], key: str, low: str | None,
                high: str | None) -> dict[str, dict[str, list[tuple[int, float, float, float]]]]:
    """Return Figures 2-4's bars: family -> method -> (level, height, tick below, above).

    ``summary`` maps task names ('navigation1') to each method's figures; the ticks are
    the distances from the bar's top to the 25th and 75th percentiles (0 without them).
    Families come in the paper's order, levels in ascending order.
    """
    from reff_sim.tasks import split_task_name

    bars: dict[str, dict[str, list[tuple[int, float, float, float]]]] = {}
    tasks = sorted(summary, key=lambda t: (PAPER_ORDER.index(split_task_name(t)[0]),
                                           split_task_name(t)[1]))
    for task in tasks:
        family, level = split_task_name(task)
        for method, figures_of in summary[task].items():
            value = figures_of[key]
            below = value - figures_of[low] if low else 0.0
            above = figures_of[high] - value if high else 0.0
            bars.setdefault(family, {}).setdefault(method, []).append(
                (level, value, below, above))
    return bars


def seed_points(summary: dict[str, dict[str, dict]], key: str
                ) -> dict[str, dict[str, list[tuple[int, list[float]]]]]:
    """Return each seed's own figure: family -> method -> (level, the seeds' values).

    Only figures kept per seed (success and median timesteps) have them; the others give
    nothing. The spread across seeds is as much a part of a result as the bar.
    """
    from reff_sim.tasks import split_task_name

    points: dict[str, dict[str, list[tuple[int, list[float]]]]] = {}
    for task, results in summary.items():
        family, level = split_task_name(task)
        for method, figures_of in results.items():
            values = [s[key] for s in (figures_of.get('per_seed') or {}).values() if key in s]
            if values:
                points.setdefault(family, {}).setdefault(method, []).append((level, values))
    return points


def paper_points(summary: dict[str, dict[str, dict]], key: str
                 ) -> dict[str, dict[str, list[tuple[int, float]]]]:
    """Return the paper's own figure where it states one: family -> method -> (level, value).

    Most of the paper's bars are plotted only, so most have none (its text states reff's and
    a few baselines' figures, :mod:`reff_policy.paper_figures`).
    """
    from reff_policy.paper_figures import paper_figure
    from reff_sim.tasks import split_task_name

    points: dict[str, dict[str, list[tuple[int, float]]]] = {}
    for task, results in summary.items():
        family, level = split_task_name(task)
        for method in results:
            figure = paper_figure(task, method, key)
            if figure is not None and figure.value is not None:
                points.setdefault(family, {}).setdefault(method, []).append(
                    (level, figure.value))
    return points


def family_figures(summary: dict[str, dict[str, dict]], folder: Path) -> list[Path]:
    """Write Figures 2-4 as the paper draws them (:func:`family_bars`); return their paths.

    One panel per task family (Navigation, Building, Fading) with the levels along it, a
    bar per method, and the 25th / 75th percentiles as ticks where the paper has them; each
    seed's own figure is a dot on its bar (:func:`seed_points`), where it is kept, and the
    paper's a cross where it states one (:func:`paper_points`).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(m for results in summary.values() for m in results))
    width = 0.8 / max(1, len(methods))
    colours = plt.get_cmap('tab10')
    paths = []
    for stem, key, low, high, label in FAMILY_FIGURES:
        bars = family_bars(summary, key, low, high)
        dots = seed_points(summary, key)
        stated = paper_points(summary, key)
        figure, axes = plt.subplots(1, len(bars), figsize=(4 * len(bars), 3.2), squeeze=False)
        for axis, (family, by_method) in zip(axes[0], bars.items()):
            levels = sorted({bar[0] for series in by_method.values() for bar in series})
            for method, series in by_method.items():
                index = methods.index(method)
                offset = (index - (len(methods) - 1) / 2) * width
                error = [[b[2] for b in series], [b[3] for b in series]] if low else None
                axis.bar([b[0] + offset for b in series], [b[1] for b in series], width,
                         yerr=error, capsize=2, label=method, color=colours(index % 10))
                for level, values in dots.get(family, {}).get(method, []):
                    axis.scatter([level + offset] * len(values), values, s=9, color='black',
                                 zorder=3)
                for level, value in stated.get(family, {}).get(method, []):
                    axis.scatter([level + offset], [value], s=40, marker='x', color='red',
                                 zorder=4)
            axis.set_title(family.capitalize())
            axis.set_xticks(levels, [f'level {v}' for v in levels])
            axis.set_ylabel(label)
        if dots:
            axes[0][-1].scatter([], [], s=9, color='black', label='a seed')
        if stated:
            axes[0][-1].scatter([], [], s=40, marker='x', color='red', label='the paper')
        axes[0][-1].legend(fontsize='small')
        figure.tight_layout()
        paths.append(folder / f'{stem}.png')
        figure.savefig(paths[-1], dpi=120)
        plt.close(figure)
    return paths


if __name__ == '__main__':
    sys.exit(main())
