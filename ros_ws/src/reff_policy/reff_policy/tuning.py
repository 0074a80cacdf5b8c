"""
reff_tune: one tuning budget for every method, the same small grid around each one's weight.

Each method's exploration weight (its bonus weight where it has one, otherwise the knob
that sets how much it departs from PPO) is tried at the same factors of its default,
on one task and the same seeds and budget for all, through ``reff_benchmark``'s runs
(an interrupted grid continues; finished runs are reused). The best value of each
method, by mean success over the seeds and then the median episode length, is written
to ``<output>/best.json`` with the ``reff_benchmark --method-args`` that carries it
forward, and ``<output>/report.md`` tabulates the whole grid. A best at the grid's edge
says only that the optimum may lie beyond it, so the grid then goes one factor further on
that side, up to ``--edge-steps`` times; the rule is the same for every method, and no
method gets a value outside its grid so extended.
"""

import argparse
from dataclasses import dataclass
import json
import math
from pathlib import Path
import shlex
import sys

from reff_policy import benchmark
from reff_policy.config import TrainConfig


@dataclass(frozen=True)
class Knob:
    """The option a method is tuned on."""

    option: str
    """reff_train's option."""
    default: float
    """reff_train's default for the method: the grid's factors multiply it."""
    what: str
    """What it weighs, and where the default comes from."""
    ceiling: float | None = None
    """The largest meaningful value (a probability's 1), where there is one."""


_TRAIN = TrainConfig()
KNOBS = {
    'reff': Knob('--alpha', _TRAIN.reward.alpha, 'weight of r_int (the paper, Table 2)'),
    'ppo_ent': Knob('--entropy-coefficient', TrainConfig(method='ppo_ent').entropy,
                    'entropy bonus (ours: a common PPO value)'),
    'srl_std': Knob('--srl-eta0', _TRAIN.srl.eta0, "surprisal bonus eta_0 (the authors' code)"),
    'srl_diff': Knob('--srl-eta0', _TRAIN.srl.eta0, "surprisal bonus eta_0 (the authors' code)"),
    'ngu': Knob('--ngu-weight', _TRAIN.ngu.weight, 'intrinsic weight beta (the NGU paper)'),
    'aim': Knob('--aim-weight', _TRAIN.aim.weight,
                "weight of AIM's reward (the authors' code pays it alone)"),
    'mega': Knob('--mega-probability', _TRAIN.mega.probability,
                 "share of episodes driven to a behaviour goal (mrl's, every episode)",
                 ceiling=1.0),
    'gcpo': Knob('--gcpo-kl-coefficient', _TRAIN.gcpo.kl_coefficient,
                 "KL pull toward the cloned policy (the authors')"),
}
"""Every method's knob; plain PPO has none and runs once per seed as the reference."""

FACTORS = (0.25, 1.0, 4.0)
"""The grid, as factors of each default (a probability's ceiling caps it: 1/16, 1/4, 1)."""


def grid_values(knob: Knob, factors: tuple[float, ...] = FACTORS) -> list[float]:
    """Return the values a knob is tried at: the factors of its default, capped below a ceiling.

    A capped knob (a probability at its ceiling of 1) shifts the grid down so that it keeps
    as many distinct points as the others: 1/16, 1/4 and 1 of the ceiling for the factors
    1/4, 1 and 4.
    """
    values = [knob.default * f for f in factors]
    if knob.ceiling is not None and max(values) > knob.ceiling:
        shift = knob.ceiling / max(values)
        values = [v * shift for v in values]
    return [float(f'{v:.6g}') for v in values]


EDGE_STEPS = 2
"""How many times a best at the grid's edge extends the grid one factor further."""


def past_edge(knob: Knob, values: list[float], best: float,
              factors: tuple[float, ...] = FACTORS) -> float | None:
    """Return the next value beyond the grid's edge where ``best`` lies on it, else None.

    The step is the grid's own spacing at that edge (x4 for the factors 1/4, 1, 4); upward
    it stops at a ceiling, so a probability already at 1 goes no further.
    """
    ordered, steps = sorted(set(values)), sorted(set(factors))
    if len(ordered) < 2 or len(steps) < 2:
        return None
    if best == ordered[-1]:
        if knob.ceiling is not None and best >= knob.ceiling:
            return None
        value = best * steps[-1] / steps[-2]
        if knob.ceiling is not None:
            value = min(value, knob.ceiling)
    elif best == ordered[0]:
        value = best * steps[0] / steps[1]
    else:
        return None
    return float(f'{value:.6g}')


def point_name(method: str, value: float) -> str:
    """Return the runs folder name of one grid point, e.g. 'reff__alpha_2.5'."""
    return f'{method}__{KNOBS[method].option.lstrip("-").replace("-", "_")}_{value:g}'


def best_point(points: dict[float, dict], default: float) -> float:
    """Return the value with the highest mean success, then the shortest median episode.

    A tie left after both (every point failing every episode, say) goes to the value nearest
    the default, so that the grid moves a method only on evidence.
    """
    return min(points, key=lambda v: (-points[v]['success_rate'], points[v]['timesteps_median'],
                                      abs(math.log(v / default))))


def method_args(best: dict[str, float]) -> list[str]:
    """Return ``reff_benchmark --method-args`` items that carry the chosen values forward."""
    return [f'{m}={KNOBS[m].option} {v:g}' for m, v in sorted(best.items())]


def main(argv: list[str] | None = None) -> int:
    """Train the tuning grid, pick each method's value, write the report."""
    parser = argparse.ArgumentParser(prog='reff_tune', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--task', default='navigation1')
    parser.add_argument('--methods', nargs='+', default=['ppo', *KNOBS],
                        choices=['ppo', *KNOBS])
    parser.add_argument('--factors', nargs='+', type=float, default=list(FACTORS),
                        help="the grid, as factors of each knob's default")
    parser.add_argument('--seeds', nargs='+', type=int, default=[1, 2])
    parser.add_argument('--total-steps', type=int, default=1_000_000)
    parser.add_argument('--episodes', type=int, default=100, help='evaluation episodes per run')
    parser.add_argument('--jobs', type=int, default=2, help='runs trained at once')
    parser.add_argument('--train-args', default='',
                        help='more reff_train options for every run (before the knob); one '
                             'option alone needs the = form, --train-args=--no-tensorboard')
    parser.add_argument('--output', type=Path, default=Path('results/tuning'))
    parser.add_argument('--edge-steps', type=int, default=EDGE_STEPS,
                        help="times a best at the grid's edge extends it one factor further")
    parser.add_argument('--no-train', action='store_true',
                        help='train nothing: report the grid points that have finished')
    args = parser.parse_args(argv)
    if min(args.factors) <= 0 or len(set(args.factors)) != len(args.factors):
        parser.error('--factors takes distinct positive factors')
    args.output.mkdir(parents=True, exist_ok=True)
    common = ['--tasks', args.task, '--seeds', *map(str, args.seeds), '--total-steps',
              str(args.total_steps), '--episodes', str(args.episodes), '--jobs', str(args.jobs)]
    if args.no_train:
        common.append('--no-train')
    rows: list[tuple[str, str, float | None, dict]] = []
    best: dict[str, float] = {}
    at_edge: list[str] = []
    incomplete: list[str] = []
    for method in args.methods:
        knob = KNOBS.get(method)
        values = (sorted(set(grid_values(knob, tuple(args.factors)))) if knob else [None])
        points: dict[float | None, dict] = {}
        pending = list(values)
        extensions = 0
        while pending:
            value = pending.pop(0)
            name = point_name(method, value) if knob else method
            result = grid_point(args, common, method, knob, value)
            if isinstance(result, int):
                # A point refused (its runs trained with other settings): nothing is chosen.
                print(f'reff_tune: grid point {name} stopped (exit {result}); best.json and '
                      'the report are left as they were', file=sys.stderr)
                return result
            if result is None or result['checkpoints'] != len(args.seeds):
                incomplete.append(name)
            if result is not None:
                rows.append((method, knob.option if knob else '', value, result))
                if result['checkpoints'] == len(args.seeds):
                    points[value] = result
            # Chosen only from a whole grid: every value with every seed.
            if knob and not pending and len(points) == len(values):
                chosen = best_point(points, knob.default)
                further = past_edge(knob, values, chosen, tuple(args.factors))
                if further is not None and extensions < args.edge_steps:
                    extensions += 1
                    values.append(further)
                    pending.append(further)
                else:
                    best[method] = chosen
                    if further is not None:
                        # The extensions spent, the optimum may still lie further out.
                        at_edge.append(method)
    (args.output / 'best.json').write_text(json.dumps(
        {'task': args.task, 'seeds': args.seeds, 'total_steps': args.total_steps,
         'factors': args.factors, 'edge_steps': args.edge_steps, 'best': best,
         'method_args': method_args(best), 'at_edge': at_edge, 'incomplete': incomplete},
        indent=2))
    (args.output / 'report.md').write_text(report(args, rows, best, incomplete, at_edge))
    print((args.output / 'report.md').read_text())
    return 0


def grid_point(args: argparse.Namespace, common: list[str], method: str, knob: Knob | None,
               value: float | None) -> dict | int | None:
    """Train (or with ``--no-train`` only report) one grid point through reff_benchmark.

    Return its result over the seeds, None where nothing of it has finished and nothing is
    to be trained, or reff_benchmark's exit status where it refused.
    """
    folder = args.output / (point_name(method, value) if knob else method)
    runs = folder / 'runs'
    done = [s for s in args.seeds if benchmark.finished(
        benchmark.run_folder(runs, args.task, method, s), args.total_steps)]
    if args.no_train and not done:
        return None
    # The = form: a one-word value ('--no-tensorboard') would read as an option.
    options = f'{args.train_args} {knob.option} {value:g}' if knob else args.train_args
    code = benchmark.main(['--methods', method, *common, f'--train-args={options.strip()}',
                           '--runs', str(runs), '--output', str(folder)])
    if code != 0:
        return code
    return json.loads((folder / 'results.json').read_text())[args.task][method]


def report(args: argparse.Namespace, rows: list[tuple[str, str, float | None, dict]],
           best: dict[str, float], incomplete: list[str], at_edge: list[str]) -> str:
    """Return the grid's table and the values taken forward, as markdown."""
    lines = [f'# Tuning grid: {args.task}, seeds {", ".join(map(str, args.seeds))}, '
             f'{args.total_steps:,} steps a run, {args.episodes} evaluation episodes a run\n',
             f'Each knob at {", ".join(f"{f:g}" for f in args.factors)} x its default, and one '
             f'factor further past an edge where the best lies on it (up to {args.edge_steps} '
             'times); the best by mean success, then median timesteps (`reff_tune`).\n',
             '| method | option | value | chosen | success % | median timesteps (p25; p75) | '
             'per seed (success / median) |', '|---|---|---|---|---|---|---|']
    for method, option, value, result in rows:
        per_seed = ', '.join(f'{seed}: {s["success_rate"]:.1f} / {s["timesteps_median"]:g}'
                             for seed, s in sorted(result['per_seed'].items(),
                                                   key=lambda item: int(item[0])))
        chosen = 'yes' if method in best and best[method] == value else ''
        shown = '' if value is None else f'{value:g}'
        lines.append(f'| {method} | {option} | {shown} | {chosen} | '
                     f'{result["success_rate"]:.1f} | {result["timesteps_median"]:g} '
                     f'({result["timesteps_p25"]:g}; {result["timesteps_p75"]:g}) | {per_seed} |')
    if incomplete:
        lines += ['', 'Not finished, so no value chosen for their method: ' + ', '.join(incomplete)
                  + '.']
    if at_edge:
        lines += ['', 'Chosen at the edge of the grid once its extensions were spent (a better '
                  'value may lie further out): ' + ', '.join(
                      f'{m} {best[m]:g}' for m in at_edge) + '.']
    if best:
        items = ' '.join(shlex.quote(a) for a in method_args(best))
        lines += ['', 'Taken forward: `reff_benchmark --method-args ' + items + ' ...`', '',
                  'Knobs: ' + '; '.join(f'{m} `{k.option}` ({k.what}, default {k.default:g})'
                                        for m, k in KNOBS.items() if m in args.methods) + '.']
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    sys.exit(main())
