"""
reff_benchmark: train a grid of tasks x methods x seeds, evaluate it, write one report.

Each run is ``reff_train`` with the given budget (a run whose ``final.pt`` already
exists in ``--runs`` with the same budget is reused, so an interrupted grid continues;
one trained with other settings stops the grid before anything trains); up to
``--jobs`` runs train at once, each in its own process with one torch thread, or with
``--backend ray`` as Ray Tune trials (:mod:`reff_policy.ray_grid`).
Each task is then evaluated by ``reff_evaluate``'s protocol and the report
``<output>/report.md`` gathers the tables and figures: learning curves (training success
rate and return against steps, mean and min-max over seeds), success bars and timestep
box plots, and a section per task that sets our figures beside the paper's own
(:mod:`reff_policy.paper_figures`).
"""

import argparse
import csv
import gzip
import hashlib
import json
from pathlib import Path
import subprocess
import sys
import time
import warnings

import numpy as np

from reff_policy.checkpoint import load_checkpoint, trained_machines
from reff_policy.config import (
    config_from_arguments, METHODS, parser_for, run_differences, TrainConfig)
from reff_policy.evaluate import (
    evaluate_checkpoint, family_figures, figures, loss_plateau, markdown_table, random_policy_key,
    random_policy_visibility, summarise)
from reff_policy.paper_figures import notes_of, paper_figure, PaperFigure, PLOT_ONLY
from reff_policy.run_lock import BUSY_EXIT
from reff_sim.tasks import split_task_name


def run_folder(runs: Path, task: str, method: str, seed: int) -> Path:
    """Return the folder reff_train writes a run to."""
    return runs / f'{task}__{method}__{seed}'


def finished(folder: Path, total_steps: int) -> bool:
    """Tell whether a run with this budget already ended there."""
    metrics = folder / 'metrics.csv'
    if not (folder / 'final.pt').is_file() or not metrics.is_file():
        return False
    with open(metrics) as stream:
        rows = list(csv.DictReader(stream))
    return bool(rows) and int(rows[-1]['global_step']) >= total_steps


def train_arguments(task: str, method: str, seed: int, args: argparse.Namespace) -> list[str]:
    """Return the reff_train arguments of one run of the grid (either backend's)."""
    family, level = split_task_name(task)
    return ['--task', family, '--level', str(level), '--method', method, '--seed', str(seed),
            '--total-steps', str(args.total_steps), '--output', str(args.runs.resolve())
            ] + args.train_args.split() + method_options(args).get(method, [])


def requested_config(task: str, method: str, seed: int, args: argparse.Namespace
                     ) -> TrainConfig:
    """Return the config reff_train would train one run of the grid with.

    Options reff_train does not take exit as reff_train would (SystemExit, after argparse's
    message); bad values raise ValueError.
    """
    parser = parser_for(TrainConfig, '')
    parser.prog = 'reff_train'
    options = parser.parse_args(train_arguments(task, method, seed, args))
    return config_from_arguments(TrainConfig, vars(options))


def settings_differences(requested: dict[tuple[str, str, int], TrainConfig], runs: Path
                         ) -> list[str]:
    """Return a line per run in ``runs`` (finished or resumable) trained otherwise than asked.

    A grid that reused such a run would report it under settings it did not train with,
    and one that resumed it would mix two settings in one run. Both the final policy and
    the checkpoint are read; one that cannot be read is named too.
    """
    lines = []
    for item, config in requested.items():
        folder = run_folder(runs, *item)
        for name in ('final.pt', 'checkpoint.pt'):
            if not (folder / name).is_file():
                continue
            try:
                stored = json.loads(load_checkpoint(folder / name)[2].get('config') or '{}')
            except Exception as error:  # whatever torch.load raises is reported
                lines.append(f'{folder} ({name}): cannot be read: {error}')
                continue
            differences = run_differences(stored, config)
            if differences:
                lines.append(f'{folder} ({name}): {"; ".join(differences)}')
    return lines


def tuned_method_args(best: Path, methods: list[str]) -> list[str]:
    """Return the ``METHOD='OPTIONS'`` items of a reff_tune ``best.json`` for ``methods``.

    :raises ValueError: if the file is not a tuning outcome, or one of ``methods`` but plain
        ppo has grid points not trained yet or no tuning in it (its best is not known).
    """
    try:
        outcome = json.loads(best.read_text())
        items, incomplete = list(outcome['method_args']), list(outcome['incomplete'])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f'--tuned {best}: not a reff_tune best.json ({error})') from error
    # A point is METHOD__KNOB_VALUE; plain ppo's one point has no value to choose.
    unfinished = sorted({point.split('__')[0] for point in incomplete if '__' in point}
                        & set(methods))
    if unfinished:
        raise ValueError(f'--tuned {best}: the tuning of {", ".join(unfinished)} has points '
                         'not trained yet (reff_tune lists them in "incomplete")')
    # Plain ppo has no knob; any other method absent from the outcome was never tuned there
    # (a reff_tune of other methods wrote it), and its default would pass for a tuned value.
    chosen = [item for item in items if item.partition('=')[0] in methods]
    untuned = sorted(set(methods) - {'ppo'} - {item.partition('=')[0] for item in chosen})
    if untuned:
        raise ValueError(f'--tuned {best}: no value for {", ".join(untuned)} (reff_tune '
                         '--no-train over every method gathers the finished tunings)')
    return chosen


def method_options(args: argparse.Namespace) -> dict[str, list[str]]:
    """Return ``--method-args``' options by method (``METHOD='OPTIONS'`` items)."""
    options = {}
    for item in getattr(args, 'method_args', None) or []:
        method, separator, text = item.partition('=')
        if not separator or not method:
            raise ValueError(f"--method-args takes METHOD='OPTIONS' items, got {item!r}")
        options.setdefault(method, []).extend(text.split())
    return options


def options_line(args: argparse.Namespace) -> str:
    """Return the report's sentence on the options given to every run and to some methods."""
    parts = [f'every run {args.train_args.strip()}'] if args.train_args.strip() else []
    parts += [f'{method} {" ".join(options)}'
              for method, options in method_options(args).items() if method in args.methods]
    source = f' (values from {args.tuned})' if args.tuned is not None else ''
    return f' Options: {"; ".join(parts)}{source}.' if parts else ''


EVALUATE_RUN = ('import sys; from pathlib import Path; from reff_policy.benchmark import '
                'evaluation_of; evaluation_of(Path(sys.argv[1]), int(sys.argv[2]))')
"""What a job slot runs after a run's training: its evaluation, cached beside it."""


def train_grid(grid: list[tuple[str, str, int]], args: argparse.Namespace) -> None:
    """Train every run of the grid that has not finished, ``--jobs`` at a time.

    On the local backend each run is evaluated in its slot as soon as it is trained, so
    a finished run is whole (weights, metrics, evaluation) and can be kept long before
    the grid ends; the report then reads the cached evaluations.
    """
    pending = [item for item in grid
               if not finished(run_folder(args.runs, *item), args.total_steps)]
    if args.backend == 'ray':
        from reff_policy.ray_grid import train_on_ray
        if pending:
            train_on_ray([train_arguments(*item, args) for item in pending], args)
        return
    running: dict[subprocess.Popen, tuple[tuple[str, str, int], bool]] = {}
    while pending or running:
        while pending and len(running) < args.jobs:
            item = pending.pop(0)
            task, method, seed = item
            command = [sys.executable, '-m', 'reff_policy.train', '--resume'] + train_arguments(
                task, method, seed, args)
            print(f'training {task} {method} seed {seed}', flush=True)
            # The child keeps its own copy of the log's descriptor; ours closes here.
            with open(args.runs / f'log_{task}_{method}_{seed}.txt', 'a') as log:
                running[subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)] = (
                    item, False)
        time.sleep(1.0)
        for process, (item, evaluating) in list(running.items()):
            if process.poll() is None:
                continue
            del running[process]
            if process.returncode == BUSY_EXIT:
                raise RuntimeError(f'{" ".join(map(str, item))}: another process is training '
                                   f'into {run_folder(args.runs, *item)} (two grids over one '
                                   'runs folder?); its files are left as they were')
            if process.returncode != 0:
                raise RuntimeError(f'a training run failed: {process.args}')
            if not evaluating and getattr(args, 'episodes', 0):
                task, method, seed = item
                print(f'evaluating {task} {method} seed {seed}', flush=True)
                with open(args.runs / f'log_{task}_{method}_{seed}.txt', 'a') as log:
                    running[subprocess.Popen(
                        [sys.executable, '-c', EVALUATE_RUN, str(run_folder(args.runs, *item)),
                         str(args.episodes)], stdout=log, stderr=subprocess.STDOUT)] = (
                        item, True)


PER_STEP_DIGITS = 6
"""Significant digits the cache keeps of the per-step records (the value V and R_eff pairs of
the Spearman correlation): 6 cut a 2M-step run's cache from ~2.4 to ~0.95 MB and move the
correlation by under 1e-7 (navigation2 runs of results/nine_2M/cost_1)."""


def kept_records(records: dict[str, list]) -> dict[str, list]:
    """Return the records as the cache keeps them: per-step values to PER_STEP_DIGITS."""
    rounded = {key: [float(f'{x:.{PER_STEP_DIGITS}g}') for x in records[key]]
               for key in ('value', 'resistance') if key in records}
    return {**records, **rounded}


def cached_evaluation(folder: Path, episodes: int) -> dict[str, list] | None:
    """Return the cached records of the run's final.pt, or None if no cache holds them.

    The cache (``evaluation_<episodes>.json.gz``, gzip: the per-step values make it large;
    :func:`kept_records`) names the SHA-256 of the checkpoint it evaluated, so it holds
    across clones (where file times are checkout times) and a retrained run's is stale. A
    plain ``evaluation_<episodes>.json`` is read too: with the digest, or from before it (the
    bare records) while it is newer than the checkpoint.
    """
    checkpoint = folder / 'final.pt'
    if not checkpoint.is_file():
        return None
    digest = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    stem = folder / f'evaluation_{episodes}'
    for path in (stem.with_suffix('.json.gz'), stem.with_suffix('.json')):
        if not path.is_file():
            continue
        opener = gzip.open if path.suffix == '.gz' else open
        with opener(path, 'rt') as stream:
            stored = json.load(stream)
        if stored.get('checkpoint_sha256') == digest:
            return stored['records']
        if ('records' not in stored and path.suffix == '.json'
                and path.stat().st_mtime >= checkpoint.stat().st_mtime):
            return stored
    return None


def evaluation_of(folder: Path, episodes: int) -> dict[str, list]:
    """Return ``reff_evaluate``'s records of the run's final.pt, cached beside it.

    Read from the cache (:func:`cached_evaluation`) where it holds them, else evaluated and
    cached.
    """
    cached = cached_evaluation(folder, episodes)
    if cached is not None:
        return cached
    checkpoint = folder / 'final.pt'
    cache = folder / f'evaluation_{episodes}.json.gz'
    digest = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    # Returned as kept, so that a report made now and one made from the cache agree.
    records = kept_records(evaluate_checkpoint(checkpoint, episodes))
    # mtime=0: the same records give the same bytes.
    with gzip.GzipFile(cache, 'wb', mtime=0) as stream:
        stream.write(json.dumps({'checkpoint_sha256': digest, 'episodes': episodes,
                                 'records': records}).encode())
    return records


def learning_curves(task: str, methods: list[str], seeds: dict[str, list[int]], runs: Path,
                    output: Path) -> Path:
    """Plot training success and return against steps (mean, min-max band over seeds)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(8, 3))
    for method in methods:
        curves = []
        for seed in seeds[method]:
            with open(run_folder(runs, task, method, seed) / 'metrics.csv') as stream:
                rows = list(csv.DictReader(stream))
            curves.append([(int(r['global_step']), float(r['success_rate']),
                            float(r['episode_return'])) for r in rows])
        length = min(len(c) for c in curves)
        data = np.array([c[:length] for c in curves])
        steps = data[0, :, 0]
        for axis, column, label in ((axes[0], 1, 'training success rate'),
                                    (axes[1], 2, 'training return (r_ext)')):
            values = data[:, :, column]
            with warnings.catch_warnings():
                # Updates in which no episode ended have no figures (NaN) in any seed.
                warnings.simplefilter('ignore', RuntimeWarning)
                low, mean, high = (np.nanmin(values, axis=0), np.nanmean(values, axis=0),
                                   np.nanmax(values, axis=0))
            axis.plot(steps, mean, label=method)
            axis.fill_between(steps, low, high, alpha=0.2)
            axis.set_xlabel('environment steps')
            axis.set_ylabel(label)
    axes[0].legend()
    figure.tight_layout()
    path = output / f'{task}_learning_curves.png'
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def per_seed_table(results: dict[str, dict]) -> str:
    """Return success and median timesteps of each seed, for the spread."""
    lines = ['| method | seed | success % | timesteps median |', '|---|---|---|---|']
    for method, figures_of in results.items():
        for seed, values in figures_of['per_seed'].items():
            lines.append(f'| {method} | {seed} | {values["success_rate"]:.1f} | '
                         f'{values["timesteps_median"]:.0f} |')
    return '\n'.join(lines) + '\n'


def runtime_medians(task: str, methods: list[str], seeds: dict[str, list[int]],
                    runs: Path) -> dict[str, tuple[float, float]]:
    """Return each method's median wall seconds per training iteration and in its module.

    The median over iterations (the first left out) and seeds, from the runs' metrics.
    """
    medians = {}
    for method in methods:
        seconds, module = [], []
        for seed in seeds[method]:
            with open(run_folder(runs, task, method, seed) / 'metrics.csv') as stream:
                rows = list(csv.DictReader(stream))[1:]
            seconds.append(np.median([float(r['seconds_per_update']) for r in rows]))
            module.append(np.median([float(r.get('bonus_seconds') or 0.0) for r in rows]))
        medians[method] = (float(np.median(seconds)), float(np.median(module)))
    return medians


UNRECORDED, SEVERAL = 'unrecorded', 'several'
"""How :func:`same_machine_seeds` marks a run without a machine, and one trained on more."""


def same_machine_seeds(task: str, methods: list[str], seeds: dict[str, list[int]],
                       runs: Path) -> tuple[dict[str, list[int]], str]:
    """Return each method's seeds trained on one machine, the one that best covers the task.

    Seconds per iteration on two machines do not compare (a grid resumed in another
    session may run several times faster or slower), so the runtime table keeps to one
    machine, whole runs only: the one with a ppo run to divide by, then the most methods,
    then the most runs. Runs without a recorded machine (from before machines were kept)
    are left out, since a grid's runs come from several sessions. Also return a sentence
    naming what was left out ('' where nothing was).
    """
    trained: dict[tuple[str, int], str] = {}
    for method in methods:
        for seed in seeds[method]:
            final = run_folder(runs, task, method, seed) / 'final.pt'
            machines = trained_machines(load_checkpoint(final)[2]) if final.is_file() else []
            trained[method, seed] = (machines[0] if len(set(machines)) == 1 else
                                     UNRECORDED if not machines else SEVERAL)
    recorded = {m for m in trained.values() if m not in (UNRECORDED, SEVERAL)}
    if not recorded:
        why = ('no run with its machine recorded (runs from before they were kept)'
               if UNRECORDED in trained.values() else 'every run trained on several machines')
        return dict.fromkeys(methods, []), why + ', so none is compared'

    def coverage(machine: str) -> tuple:
        on = {m for (m, _), where in trained.items() if where == machine}
        return ('ppo' in on, len(on), sum(w == machine for w in trained.values()), machine)

    chosen = max(recorded, key=coverage)
    kept = {method: [s for s in seeds[method] if trained[method, s] == chosen]
            for method in methods}
    why = {UNRECORDED: 'machine not recorded', SEVERAL: 'trained on several machines'}
    left = [f'{m} seed {s} ({why.get(machine, "another machine")})'
            for (m, s), machine in trained.items() if machine != chosen]
    if not left:
        return kept, ''
    return kept, (f'{len(trained) - len(left)} of {len(trained)} runs, those trained on one '
                  f'machine (boot {chosen[:8]}); left out: {", ".join(left)}')


def runtime_ratios(medians: dict[str, tuple[float, float]]) -> dict[str, float | None]:
    """Return each method's seconds per iteration over ppo's (None without a ppo run)."""
    if 'ppo' not in medians:
        return dict.fromkeys(medians)
    return {method: seconds / medians['ppo'][0] for method, (seconds, _) in medians.items()}


def runtime_table(task: str, methods: list[str], seeds: dict[str, list[int]],
                  runs: Path, medians: dict[str, tuple[float, float]] | None = None) -> str:
    """Return each method's wall seconds per training iteration, from its runs' metrics.

    The median over iterations (the first left out) and seeds; the module column
    is the part spent in the method's own reward and networks (``bonus_seconds``).
    Runs trained at different times on a shared machine compare only roughly, and runs on
    different machines not at all (the report passes those of one, :func:`same_machine_seeds`);
    ``bench/bench_baselines.py`` measures them side by side. ``medians``: those of
    :func:`runtime_medians`, when the caller has them.
    """
    if medians is None:
        medians = runtime_medians(task, methods, seeds, runs)
    lines = ['| method | s per iteration | in its module | / ppo |', '|---|---|---|---|']
    ratios = runtime_ratios(medians)
    for method, (seconds, module) in medians.items():
        ratio = '-' if ratios[method] is None else f'{ratios[method]:.2f}x'
        lines.append(f'| {method} | {seconds:.2f} | {module:.2f} | {ratio} |')
    return '\n'.join(lines) + '\n'


PAPER_COLUMNS = (('success %', 'success_rate'), ('median steps', 'timesteps_median'),
                 ('median normalised reward', 'normalised_reward_median'),
                 ('goal visibility %', 'goal_visibility'), ('plateau update', 'loss_plateau'),
                 ('runtime / ppo', 'runtime_ratio'))
"""The metrics set beside the paper's: (label, :mod:`reff_policy.paper_figures` metric)."""


def _plain(value: float) -> str:
    """Return a paper's number as it prints it: no exponent, no trailing zeros."""
    return np.format_float_positional(float(value), trim='-')


def paper_cell(figure: PaperFigure | None, unit: str = '') -> str:
    """Return a paper figure as a table cell, or why the paper has none."""
    if figure is None:
        return 'not given'
    if not figure.given:
        return f'not given ({PLOT_ONLY})' if figure.source.endswith(f'{PLOT_ONLY})') \
            else 'not given'
    if figure.low is not None:
        return f'{_plain(figure.low)}-{_plain(figure.high)}{unit}'
    quartiles = [f'{name} {_plain(x)}' for name, x in (('p25', figure.p25), ('p75', figure.p75))
                 if x is not None]
    if figure.value is None:
        return f'not given ({"; ".join(quartiles)})'
    text = _plain(figure.value) + unit
    if figure.p25 is not None and figure.p75 is not None:
        return f'{text} ({_plain(figure.p25)}; {_plain(figure.p75)})'
    return f'{text} ({quartiles[0]})' if quartiles else text


OTHER_FIGURES = {
    'plateau_ratio_to_ppo': "plateau update over ppo's", 'two_minus_two_rho': '2 - 2 rho',
    'dense_success_rate': 'success % with the dense reward',
    'dense_timesteps_median': 'median steps with the dense reward',
    'dense_normalised_reward_median': 'median normalised reward with the dense reward'}
"""reff's figures the paper states beside the table's, listed after it."""


def _ours_beside(metric: str, results: dict[str, dict]) -> float | None:
    """Return our counterpart of an :data:`OTHER_FIGURES` metric, where this grid has one."""
    reff, ppo = results.get('reff'), results.get('ppo')
    if metric == 'two_minus_two_rho' and reff is not None:
        rho = reff.get('spearman_value_vs_minus_reff', float('nan'))
        return 2.0 - 2.0 * rho if np.isfinite(rho) else None
    if metric == 'plateau_ratio_to_ppo' and reff is not None and ppo is not None:
        mine, theirs = (_plateau_median(r.get('loss_plateau', [])) for r in (reff, ppo))
        return None if mine is None or not theirs else mine / theirs
    return None


def _plateau_median(plateaus: list) -> float | None:
    """Return the median plateau over seeds, or None unless every seed's loss settled."""
    if not plateaus or not all(isinstance(p, int) for p in plateaus):
        return None
    return float(np.median(plateaus))


def paper_row(task: str, method: str, summary: dict, ratio: float | None) -> list[str]:
    """Return one method's cells beside the paper's: ours, paper, difference per metric.

    ``summary`` is the method's entry of the task's results (``evaluate.summarise``'s keys
    and ``loss_plateau``), ``ratio`` its seconds per iteration over ppo's (or None).
    The plateau difference is the median over our seeds less the paper's, where every seed
    settled; a runtime range gives 'within' or the distance to its nearer end.
    """
    cells = []
    for _, metric in PAPER_COLUMNS:
        figure = paper_figure(task, method, metric)
        value = None if figure is None else figure.value
        if metric == 'success_rate':
            ours, mine = f'{summary["success_rate"]:.1f}', summary['success_rate']
            difference = None if value is None else f'{mine - value:+.1f}'
        elif metric == 'timesteps_median':
            mine = summary['timesteps_median']
            ours = (f'{mine:.0f} ({summary["timesteps_p25"]:.0f}; '
                    f'{summary["timesteps_p75"]:.0f})')
            difference = None if value is None else f'{mine - value:+g}'
        elif metric == 'normalised_reward_median':
            mine = summary['normalised_reward_median']
            ours = (f'{mine:.5f} ({summary["normalised_reward_p25"]:.5f}; '
                    f'{summary["normalised_reward_p75"]:.5f})')
            difference = None if value is None else f'{mine - value:+.5f}'
        elif metric == 'goal_visibility':
            ours, mine = f'{summary["goal_visibility"]:.1f}', summary['goal_visibility']
            difference = None if value is None else f'{mine - value:+.1f}'
        elif metric == 'loss_plateau':
            plateaus = summary.get('loss_plateau', [])
            ours = ', '.join('-' if p is None else str(p) for p in plateaus) or '-'
            mine = _plateau_median(plateaus)
            difference = (None if value is None or mine is None
                          else f'{mine - value:+g}')
        else:
            ours = '-' if ratio is None else f'{ratio:.2f}x'
            difference = None
            if ratio is not None and figure is not None and figure.low is not None:
                if ratio < figure.low:
                    difference = f'{figure.low - ratio:.2f}x below'
                elif ratio > figure.high:
                    difference = f'{ratio - figure.high:.2f}x above'
                else:
                    difference = 'within'
            elif ratio is not None and value is not None:
                difference = f'{ratio - value:+.2f}x'
        unit = 'x' if metric == 'runtime_ratio' else ''
        cells += [ours, paper_cell(figure, unit), '-' if difference is None else difference]
    return cells


def beside_the_paper(task: str, results: dict[str, dict],
                     ratios: dict[str, float | None]) -> str:
    """Return the task's section that sets our figures beside the paper's own.

    One row per method of ``results``; then the paper's sources, the random policy's goal
    visibility (Table 5), Table 4's ratio and the task's other stated figures.
    """
    header = ['method'] + [f'{label}: {part}' for label, _ in PAPER_COLUMNS
                           for part in ('ours', 'paper', 'difference')]
    lines = ['### Beside the paper\n',
             '| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    sources: dict[str, list[str]] = {}
    plots: list[str] = []
    for method, summary in results.items():
        lines.append('| ' + ' | '.join([method] + paper_row(
            task, method, summary, ratios.get(method))) + ' |')
        for label, metric in PAPER_COLUMNS:
            figure = paper_figure(task, method, metric)
            if figure is None:
                continue
            if figure.given:
                sources.setdefault(figure.source, []).append(f'{method} {label}')
            elif figure.source.split(' (')[0] not in plots:
                plots.append(figure.source.split(' (')[0])
    lines.append('')
    if sources:
        lines.append("The paper's figures: " + '; '.join(
            f'{", ".join(cells)} from {source}' for source, cells in sources.items()) + '.')
    if plots:
        lines.append(f'Shown only as plots, with no number stated: {", ".join(plots)}.')
    lines.append('The paper evaluates 5 training seeds x 200 episodes per method; its runtime '
                 'is process time per training episode (ours: wall time per training '
                 'iteration) and its plateau a training iteration (ours: a PPO update).')
    random_figure = paper_figure(task, 'reff', 'goal_visibility_random')
    randoms = [r['goal_visibility_random'] for r in results.values()
               if np.isfinite(r.get('goal_visibility_random', float('nan')))]
    if random_figure is not None:
        ours = f'ours {randoms[0]:.1f}%' if randoms else 'ours not measured'
        difference = f' (difference {randoms[0] - random_figure.value:+.1f})' if randoms else ''
        lines.append(f"A randomly initialised policy's goal visibility: {ours}, the paper "
                     f'{_plain(random_figure.value)}% [{random_figure.source}]{difference}.')
    table4 = paper_figure(task, 'reff', 'rint_negative_closer_ratio')
    if table4 is not None:
        ours = results.get('reff', {}).get('rint_negative_closer_ratio', float('nan'))
        measured = (f'ours {ours:.4f} (difference {ours - table4.value:+.4f}, over every '
                    "evaluation step of reff's checkpoints; the paper counts 100 rollouts)"
                    if np.isfinite(ours) else
                    "ours not measured (the evaluations predate the count: delete reff's "
                    'evaluation files to measure it)')
        lines.append(f'Steps with r_int < 0 while reff closes on the goal: the paper '
                     f'{_plain(table4.value)} [{table4.source}]; {measured}.')
    others = []
    for metric, label in OTHER_FIGURES.items():
        figure = paper_figure(task, 'reff', metric)
        if figure is not None and figure.given:
            mine = _ours_beside(metric, results)
            ours = '' if mine is None else f', ours {mine:.2f}'
            others.append(f'reff {label} {paper_cell(figure)}{ours} [{figure.source}]')
    others += [f'{note.text} [{note.source}]' for note in notes_of(task)]
    if others:
        lines.append('Also stated for this task: ' + '; '.join(others) + '.')
    return '\n'.join(lines) + '\n'


def overview_table(summary: dict[str, dict[str, dict]]) -> str:
    """Return one row per task and method: success, median steps and reward, each paper's."""
    lines = ['| task | method | success % | paper | median timesteps (p25; p75) | paper | '
             'median normalised reward (p25; p75) | paper |', '|' + '---|' * 8]
    for task, results in summary.items():
        for method, r in results.items():
            paper = [paper_figure(task, method, metric) for metric in (
                'success_rate', 'timesteps_median', 'normalised_reward_median')]
            given = [_plain(f.value) if f is not None and f.value is not None else '-'
                     for f in paper]
            lines.append(
                f'| {task} | {method} | {r["success_rate"]:.1f} | {given[0]} | '
                f'{r["timesteps_median"]:.0f} ({r["timesteps_p25"]:.0f}; '
                f'{r["timesteps_p75"]:.0f}) | {given[1]} | {r["normalised_reward_median"]:.5f} '
                f'({r["normalised_reward_p25"]:.5f}; {r["normalised_reward_p75"]:.5f}) | '
                f'{given[2]} |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Train, evaluate and report the grid."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--tasks', nargs='+', default=['navigation1', 'fading1'])
    parser.add_argument('--methods', nargs='+', default=['ppo', 'ppo_ent', 'reff'])
    parser.add_argument('--seeds', nargs='+', type=int, default=[1, 2, 3])
    parser.add_argument('--total-steps', type=int, default=2_000_000)
    parser.add_argument('--episodes', type=int, default=200, help='evaluation episodes per run')
    parser.add_argument('--jobs', type=int, default=2, help='runs trained at once')
    parser.add_argument('--train-args', default='',
                        help="more reff_train options, e.g. '--num-envs 4 --rollout-steps 200'")
    parser.add_argument('--method-args', nargs='+', default=[], metavar="METHOD='OPTIONS'",
                        help='reff_train options for one method only, after --train-args, e.g. '
                             "reff='--alpha 2.5' (reff_tune's best.json prints them)")
    parser.add_argument('--tuned', type=Path, default=None, metavar='BEST_JSON',
                        help="a reff_tune best.json: each grid method's chosen value, before "
                             '--method-args (a method whose tuning is unfinished is refused)')
    parser.add_argument('--runs', type=Path, default=Path('runs'))
    parser.add_argument('--output', type=Path, default=Path('results'))
    parser.add_argument('--backend', choices=('local', 'ray'), default='local',
                        help="where the runs train: 'local' (processes of this machine) or "
                             "'ray' (Ray Tune trials; needs ray[tune], see docs/training.md)")
    parser.add_argument('--address', default='',
                        help="ray: the cluster to join (e.g. 'auto' or HOST:6379); none starts "
                             'a local Ray with --jobs x --cpus-per-trial CPUs')
    parser.add_argument('--storage', type=Path, default=None,
                        help='ray: where Tune keeps its experiments and checkpoints (default '
                             '<runs>/ray; on a cluster, storage every node sees)')
    parser.add_argument('--cpus-per-trial', type=int, default=1, help='ray: CPUs per run')
    parser.add_argument('--max-failures', type=int, default=2,
                        help='ray: retries of a failed run, from its last checkpoint')
    parser.add_argument('--no-train', action='store_true',
                        help='train nothing: report the runs that have finished, say which '
                             'are missing')
    args = parser.parse_args(argv)
    try:
        if args.tuned is not None:
            args.method_args = tuned_method_args(args.tuned, args.methods) + args.method_args
        unknown = set(method_options(args)) - set(METHODS)
    except ValueError as error:
        parser.error(str(error))
    if unknown:
        parser.error(f'--method-args names unknown methods: {", ".join(sorted(unknown))}')
    args.runs.mkdir(parents=True, exist_ok=True)
    args.output.mkdir(parents=True, exist_ok=True)
    grid = [(t, m, s) for t in args.tasks for m in args.methods for s in args.seeds]
    try:
        requested = {item: requested_config(*item, args) for item in grid}
    except SystemExit:
        print('reff_benchmark: --train-args or --method-args hold an option reff_train does '
              'not take (above)', file=sys.stderr)
        return 2
    except ValueError as error:
        parser.error(f'--train-args or --method-args: {error}')
    differing = settings_differences(requested, args.runs)
    if differing:
        print('reff_benchmark: runs in ' + str(args.runs) + ' were trained with other settings '
              '(stored -> asked); give this grid another --runs, or ask for theirs:\n  '
              + '\n  '.join(differing), file=sys.stderr)
        return 2
    if not args.no_train:
        train_grid(grid, args)
    missing = [item for item in grid
               if not finished(run_folder(args.runs, *item), args.total_steps)]
    report = [f'# Benchmark: {", ".join(args.tasks)}; methods {", ".join(args.methods)}; '
              f'seeds {", ".join(map(str, args.seeds))}; {args.total_steps:,} steps per run\n',
              f'Evaluation: {args.episodes} new episodes per run, deterministic mean actions '
              f'(section 5).' + options_line(args) + '\n']
    if missing:
        report.append('Not trained yet, so left out: ' + ', '.join(
            f'{t} {m} seed {s}' for t, m, s in missing) + '.\n')
    summary = {}
    random_of: dict[tuple[str, int, str], list[float]] = {}
    for task in args.tasks:
        results, raw = {}, {}
        seeds_of = {m: [s for s in args.seeds if (task, m, s) not in missing]
                    for m in args.methods}
        methods = [m for m in args.methods if seeds_of[m]]
        for method in methods:
            merged: dict[str, list] = {}
            per_seed = {}
            for seed in seeds_of[method]:
                folder = run_folder(args.runs, task, method, seed)
                records = evaluation_of(folder, args.episodes)
                per_seed[seed] = {'success_rate': 100.0 * float(np.mean(records['success'])),
                                  'timesteps_median': float(np.median(records['timesteps']))}
                for key, values in records.items():
                    merged.setdefault(key, []).extend(values)
            raw[method] = merged
            plateaus = [loss_plateau(run_folder(args.runs, task, method, s) / 'metrics.csv')
                        for s in seeds_of[method]]
            # Table 5's random-policy column: once per task and fade, on the same seeds.
            first = run_folder(args.runs, task, method, seeds_of[method][0]) / 'final.pt'
            key = random_policy_key(first)
            if key not in random_of:
                task_name, level, fade_mode, robot_model, layout_mode = key
                random_of[key] = random_policy_visibility(
                    task_name, level, fade_mode, args.episodes, robot_model=robot_model,
                    layout_mode=layout_mode)
            results[method] = dict(summarise(merged, random_of[key]),
                                   checkpoints=len(seeds_of[method]), loss_plateau=plateaus,
                                   per_seed=per_seed)
            print(f'{task} {method}: {results[method]}', flush=True)
        if not results:
            report.append(f'## {task}\n\nNo run of this task has finished.\n')
            continue
        folder = args.output / task
        folder.mkdir(exist_ok=True)
        curves = learning_curves(task, methods, seeds_of, args.runs, args.output)
        timed, left_out = same_machine_seeds(task, methods, seeds_of, args.runs)
        timed_methods = [m for m in methods if timed[m]]
        medians = runtime_medians(task, timed_methods, timed, args.runs)
        where = f' ({left_out})' if left_out else ''
        report += [f'## {task}\n', markdown_table(results), '', per_seed_table(results),
                   '', f'Runtime per training iteration (from the runs{where}):', '',
                   runtime_table(task, timed_methods, timed, args.runs, medians)
                   if timed_methods else '',
                   f'![curves]({curves.name})\n']
        for path in figures(results, raw, folder):
            report.append(f'![{path.stem}]({task}/{path.name})\n')
        report.append(beside_the_paper(task, results, runtime_ratios(medians)))
        summary[task] = results
    if len(summary) > 1:
        report[2:2] = ['## Overview\n', overview_table(summary), '']
        report += ['## Figures 2-4 (all tasks)\n'] + [
            f'![{path.stem}]({path.name})\n' for path in family_figures(summary, args.output)]
    (args.output / 'results.json').write_text(json.dumps(summary, indent=2))
    (args.output / 'report.md').write_text('\n'.join(report))
    print((args.output / 'report.md').read_text())
    return 0


if __name__ == '__main__':
    sys.exit(main())
