"""
reff_appendix: the paper's appendix experiments on reff, each beside the paper's figure.

Three variations of reff, each trained through ``reff_benchmark`` in a runs folder of its
own under ``--output`` (resumable: finished runs are skipped), and set beside the nine-task
grid's own reff runs (tau 0.10, the sparse reward, Algorithm 1 whole) on the same seeds:

* A.9 / Figure 19: the clustering threshold tau in {0.08, 0.09, 0.11, 0.12} on one task of
  each family at level 1, 2 seeds;
* A.12 / Figure 23: Algorithm 1 without the edges among the degree-central representatives
  (``--no-join-representatives``; the agent's edges and those within a category stay), the
  same tasks and seeds;
* A.14 / Tables 6-7: the dense reward (the environment's reward every step, K = 1) on the
  level-0 and level-2 tasks, 3 seeds.

``<output>/report.md`` tabulates each against the reference and the paper.
"""

import argparse
from dataclasses import dataclass
import json
from pathlib import Path
import sys

from reff_policy import benchmark
from reff_policy.paper_figures import ENVIRONMENTS, notes_of, paper_figure

LEVEL1 = ('navigation1', 'building1', 'fading1')
LEVELS_0_2 = ('navigation0', 'building0', 'fading0', 'navigation2', 'building2', 'fading2')


@dataclass(frozen=True)
class Arm:
    """One variation of reff: its folder, reff_train options, tasks and seeds."""

    name: str
    options: str
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    label: str


TAUS = (0.08, 0.09, 0.11, 0.12)
ARMS = (*(Arm(f'tau_{tau:g}', f'--tau {tau:g}', LEVEL1, (1, 2), f'tau {tau:g}') for tau in TAUS),
        Arm('no_joins', '--no-join-representatives', LEVEL1, (1, 2),
            'no representatives joined'),
        Arm('dense', '--sparse-every 1', LEVELS_0_2, (1, 2, 3), 'dense reward (K = 1)'))
"""The appendix's arms, in the order they train."""


def reference_arms() -> tuple[Arm, ...]:
    """Return the references: the grid's reff runs on each seed set of the arms, its tasks.

    Reported in folders of their own, so that each arm is set beside the same seeds pooled.
    """
    seed_sets = sorted({a.seeds for a in ARMS})
    return tuple(Arm('reference_seeds_' + '_'.join(map(str, seeds)), '', tuple(sorted(
        {t for a in ARMS if a.seeds == seeds for t in a.tasks}, key=_task_order)), seeds,
        'tau 0.1, sparse, Algorithm 1 (the grid)') for seeds in seed_sets)


def arm_result(arm: Arm, args: argparse.Namespace, reference: bool = False
               ) -> tuple[dict, int]:
    """Train (unless ``--no-train``) and report one arm, or a reference (never trained here).

    Return its results.json ({task: {'reff': summary}}, only tasks with a finished run) and
    reff_benchmark's exit status. A reference's runs are the nine-task grid's (``make
    nine-tasks``), checked to have been trained with the same settings.
    """
    folder = args.output / arm.name
    if reference:
        runs, options, no_train = args.grid, [], True
    else:
        runs, options = folder / 'runs', ['--method-args', f'reff={arm.options}']
        no_train = args.no_train
    command = ['--tasks', *arm.tasks, '--methods', 'reff', '--seeds', *map(str, arm.seeds),
               '--total-steps', str(args.total_steps), '--episodes', str(args.episodes),
               '--jobs', str(args.jobs), '--tuned', str(args.tuned),
               f'--train-args={args.train_args}', *options,
               '--runs', str(runs), '--output', str(folder)]
    code = benchmark.main(command + (['--no-train'] if no_train else []))
    path = folder / 'results.json'
    return (json.loads(path.read_text()) if code == 0 and path.is_file() else {}), code


def _task_order(task: str) -> tuple[int, int]:
    """Level first, then the paper's order of the families."""
    return int(task[-1]), ENVIRONMENTS.index(task[:-1])


def seed_result(result: dict, seeds: tuple[int, ...]) -> dict | None:
    """Return the per-seed part of a summary restricted to ``seeds``, or None if any misses."""
    per_seed = result.get('per_seed', {})
    chosen = [per_seed.get(str(s), per_seed.get(s)) for s in seeds]
    return None if any(c is None for c in chosen) else dict(zip(seeds, chosen))


def cells(summary: dict) -> list[str]:
    """Success, median steps (p25; p75), median normalised reward (p25; p75), per-seed success."""
    per_seed = summary.get('per_seed', {})
    seeds = ' / '.join(f'{per_seed[k]["success_rate"]:.1f}' for k in sorted(per_seed, key=int))
    return [f'{summary["success_rate"]:.1f}',
            f'{summary["timesteps_median"]:.0f} ({summary["timesteps_p25"]:.0f}; '
            f'{summary["timesteps_p75"]:.0f})',
            f'{summary["normalised_reward_median"]:.5f} ({summary["normalised_reward_p25"]:.5f}; '
            f'{summary["normalised_reward_p75"]:.5f})', seeds]


def relative_change(mine: float, reference: float) -> str:
    """Return ``mine`` against ``reference`` in percent of the reference's size, signed."""
    return f'{100.0 * (mine - reference) / abs(reference):+.1f}%' if reference else '-'


HEADER = ('| arm | seeds | success % | median steps (p25; p75) | median normalised reward '
          '(p25; p75) | success per seed |\n|---|---|---|---|---|---|')


def arm_row(arm: Arm, results: dict, task: str, missing: str = 'not trained yet'
            ) -> tuple[str, dict | None]:
    """Return an arm's row on ``task`` and its summary (None until all its seeds finished).

    ``results`` is the arm's results.json.
    """
    summary = results.get(task, {}).get('reff')
    if summary is None or seed_result(summary, arm.seeds) is None:
        done = '' if summary is None else f' ({summary["checkpoints"]} of {len(arm.seeds)})'
        return f'| {arm.label} | {missing}{done} | | | | |', None
    return (f'| {arm.label} | {", ".join(map(str, arm.seeds))} | ' + ' | '.join(cells(summary))
            + ' |'), summary


def _reference(references: dict[tuple[int, ...], tuple[Arm, dict]], arm: Arm, task: str
               ) -> tuple[str, dict | None]:
    """Return the reference's row for ``arm`` on ``task`` (the same seeds pooled)."""
    reference, results = references[arm.seeds]
    return arm_row(reference, results, task, "the grid's runs not all finished")


def tau_section(results: dict[str, dict], references: dict) -> list[str]:
    """A.9: each level-1 task's rows over tau."""
    lines = ['## A.9 / Figure 19: the clustering threshold tau\n',
             'The paper shows Figure 19 as a plot only and states no number; its text reads '
             '"minor fluctuations ... no unified value of tau that works the best", tau 0.10 '
             'chosen for all tasks.\n']
    for task in LEVEL1:
        lines += [f'### {task}\n', HEADER]
        rows = {}
        for arm in ARMS:
            if arm.name.startswith('tau_'):
                rows[float(arm.name[4:])] = arm_row(arm, results[arm.name], task)[0]
                rows[0.10] = _reference(references, arm, task)[0]
        lines += [rows[tau] for tau in sorted(rows)] + ['']
    return lines


def joins_section(results: dict, references: dict) -> list[str]:
    """A.12: Algorithm 1 with and without the representatives' edges."""
    arm = next(a for a in ARMS if a.name == 'no_joins')
    lines = ['## A.12 / Figure 23: without the edges among the representatives\n',
             "The ablation removes Algorithm 1's edges among the representatives (A.5.1 "
             "(c)): the degree-central node of each category, the goal's included, joined to "
             "those of the others; the agent's edges to every node and the edges within a "
             'category stay. Figure 23 is '
             "a plot only; A.12's text states relative changes, set beside ours.\n"]
    for task in arm.tasks:
        row, summary = arm_row(arm, results, task)
        base_row, base = _reference(references, arm, task)
        lines += [f'### {task}\n', HEADER, base_row, row, '']
        if summary is not None and base is not None:
            steps = relative_change(summary['timesteps_median'], base['timesteps_median'])
            reward = relative_change(summary['normalised_reward_median'],
                                     base['normalised_reward_median'])
            lines.append(f'Without the joins: median steps {steps}, median normalised reward '
                         f'{reward}, success {summary["success_rate"] - base["success_rate"]:+.1f}'
                         ' points.')
        notes = [n for n in notes_of(task) if n.metric == 'central_node_ablation']
        lines.append('The paper: ' + ('; '.join(
            f'{n.values[0]:+g}% steps, {n.values[1]:+g}% reward ({n.source}; the levels not '
            'named)' for n in notes)
            if notes else '"the fading environment is relatively less sensitive" (A.12 text; '
            'no number)') + '.\n')
    return lines


def _paper(task: str, metric: str) -> str:
    """Return reff's figure in the paper as the paper prints it, with where it says so."""
    figure = paper_figure(task, 'reff', metric)
    cell = benchmark.paper_cell(figure)
    return cell if figure is None or not figure.given else f'{cell} [{figure.source}]'


def dense_section(results: dict, references: dict) -> list[str]:
    """A.14: the dense reward against the sparse one, beside Tables 6 and 7."""
    arm = next(a for a in ARMS if a.name == 'dense')
    lines = ['## A.14 / Tables 6-7: the dense reward (K = 1) against the sparse one (K = 25)\n']
    for task in arm.tasks:
        row, _ = arm_row(arm, results, task)
        base_row, _ = _reference(references, arm, task)
        sparse = base_row.replace('sparse, Algorithm 1 (the grid)', "the grid's sparse reward")
        lines += [f'### {task}\n', HEADER, sparse,
                  row, '', '| the paper | success % | median steps (p25; p75) | median '
                  'normalised reward (p25; p75) |', '|---|---|---|---|',
                  f'| sparse (K = 25) | {_paper(task, "success_rate")} | '
                  f'{_paper(task, "timesteps_median")} | '
                  f'{_paper(task, "normalised_reward_median")} |',
                  f'| dense (K = 1) | {_paper(task, "dense_success_rate")} | '
                  f'{_paper(task, "dense_timesteps_median")} | '
                  f'{_paper(task, "dense_normalised_reward_median")} |', '']
    return lines


def report(args: argparse.Namespace, results: dict[str, dict], references: dict) -> str:
    """Return the appendix report as markdown."""
    lines = ['# The appendix experiments on reff\n',
             f'Each arm: reff at the tuned values of `{args.tuned}` with one option changed, '
             f'{args.total_steps:,} steps a run, {args.episodes} evaluation episodes a seed '
             "(section 5's protocol, the figures pooled over the seeds: "
             f'{2 * args.episodes} or {3 * args.episodes} episodes, where the paper pools 5 '
             'seeds, 1000); the reference is the '
             f"nine-task grid's reff runs ({args.grid}). Made by `reff_appendix` (`make "
             'appendix`).\n']
    lines += tau_section(results, references)
    lines += joins_section(results['no_joins'], references)
    lines += dense_section(results['dense'], references)
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Train the appendix arms (resumably) and write the report."""
    parser = argparse.ArgumentParser(prog='reff_appendix',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--tuned', type=Path, required=True, metavar='BEST_JSON',
                        help="reff_tune's best.json: reff's alpha (the grid's)")
    parser.add_argument('--grid', type=Path, default=Path('results/nine_cost1_2M/runs'),
                        help="the nine-task grid's runs folder: the reference")
    parser.add_argument('--output', type=Path, default=Path('results/appendix_cost1_2M'))
    parser.add_argument('--arms', nargs='+', choices=[a.name for a in ARMS],
                        default=[a.name for a in ARMS], help='the arms to train (all reported)')
    parser.add_argument('--total-steps', type=int, default=2_000_000)
    parser.add_argument('--episodes', type=int, default=200, help='evaluation episodes per run')
    parser.add_argument('--jobs', type=int, default=2, help='runs trained at once')
    parser.add_argument('--train-args', default='',
                        help="more reff_train options for every run, the grid's own "
                             '(checked against its runs); one option alone needs the = form')
    parser.add_argument('--no-train', action='store_true',
                        help='train nothing: report the runs that have finished (a finished '
                             'run not yet evaluated is evaluated, its cache written beside it)')
    args = parser.parse_args(argv)
    if not args.grid.is_dir():
        parser.error(f"--grid {args.grid}: no such runs folder (the nine-task grid's, "
                     'make nine-tasks)')
    args.output.mkdir(parents=True, exist_ok=True)
    # The references first: they train nothing, and a grid trained with other settings
    # stops the appendix before any arm has trained.
    references = {}
    for arm in reference_arms():
        result, code = arm_result(arm, args, reference=True)
        if code != 0:
            print(f'reff_appendix: the reference {arm.name} stopped (exit {code})',
                  file=sys.stderr)
            return code
        references[arm.seeds] = arm, result
    results = {}
    trained = False
    for arm in ARMS:
        train = arm.name in args.arms and not args.no_train
        trained = trained or train
        results[arm.name], code = arm_result(arm, argparse.Namespace(
            **{**vars(args), 'no_train': not train}))
        if code != 0:
            print(f'reff_appendix: arm {arm.name} stopped (exit {code})', file=sys.stderr)
            return code
    if trained:
        # Reported again after the (long) training: a grid run finished meanwhile counts.
        for arm in reference_arms():
            references[arm.seeds] = arm, arm_result(arm, args, reference=True)[0]
    text = report(args, results, references)
    (args.output / 'report.md').write_text(text)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
