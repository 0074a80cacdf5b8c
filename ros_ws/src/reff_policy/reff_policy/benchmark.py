"""
reff_benchmark: train a grid of tasks x methods x seeds, evaluate it, write one report.

Each run is ``reff_train`` with the given budget (a run whose ``final.pt`` already
exists in ``--runs`` with the same budget is reused, so an interrupted grid
continues); up to ``--jobs`` runs train at once, each in its own process with one
torch thread, or with ``--backend ray`` as Ray Tune trials (:mod:`reff_policy.ray_grid`).
Each task is then evaluated by ``reff_evaluate``'s protocol and the report
``<output>/report.md`` gathers the tables and figures: learning curves (training success
rate and return against steps, mean and min-max over seeds), success bars and timestep
box plots.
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

from reff_policy.evaluate import (
    evaluate_checkpoint, figures, loss_plateau, markdown_table, random_policy_key,
    random_policy_visibility, summarise)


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
    return ['--task', task[:-1], '--level', task[-1], '--method', method, '--seed', str(seed),
            '--total-steps', str(args.total_steps), '--output', str(args.runs.resolve())
            ] + args.train_args.split()


def train_grid(grid: list[tuple[str, str, int]], args: argparse.Namespace) -> None:
    """Train every run of the grid that has not finished, ``--jobs`` at a time."""
    pending = [item for item in grid
               if not finished(run_folder(args.runs, *item), args.total_steps)]
    if args.backend == 'ray':
        from reff_policy.ray_grid import train_on_ray
        if pending:
            train_on_ray([train_arguments(*item, args) for item in pending], args)
        return
    running: list[subprocess.Popen] = []
    while pending or running:
        while pending and len(running) < args.jobs:
            task, method, seed = pending.pop(0)
            command = [sys.executable, '-m', 'reff_policy.train', '--resume'] + train_arguments(
                task, method, seed, args)
            log = open(args.runs / f'log_{task}_{method}_{seed}.txt', 'a')
            print(f'training {task} {method} seed {seed}', flush=True)
            running.append(subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT))
        time.sleep(1.0)
        for process in list(running):
            if process.poll() is not None:
                running.remove(process)
                if process.returncode != 0:
                    raise RuntimeError(f'a training run failed: {process.args}')


def evaluation_of(folder: Path, episodes: int) -> dict[str, list]:
    """Return ``reff_evaluate``'s records of the run's final.pt, cached beside it.

    The cache (``evaluation_<episodes>.json.gz``, gzip: the per-step values make it large)
    names the SHA-256 of the checkpoint it evaluated, so it holds across clones (where file
    times are checkout times) and a retrained run is evaluated afresh. A plain
    ``evaluation_<episodes>.json`` is read too: with the digest, or from before it (the bare
    records) while it is newer than the checkpoint.
    """
    checkpoint = folder / 'final.pt'
    cache = folder / f'evaluation_{episodes}.json.gz'
    plain = folder / f'evaluation_{episodes}.json'
    digest = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    for path in (cache, plain):
        if not path.is_file():
            continue
        opener = gzip.open if path.suffix == '.gz' else open
        with opener(path, 'rt') as stream:
            stored = json.load(stream)
        if stored.get('checkpoint_sha256') == digest:
            return stored['records']
        if ('records' not in stored and path == plain
                and path.stat().st_mtime >= checkpoint.stat().st_mtime):
            return stored
    records = evaluate_checkpoint(checkpoint, episodes)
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


def runtime_table(task: str, methods: list[str], seeds: dict[str, list[int]],
                  runs: Path) -> str:
    """Return each method's wall seconds per training iteration, from its runs' metrics.

    The median over iterations (the first left out) and seeds; the module column
    is the part spent in the method's own reward and networks (``bonus_seconds``).
    Runs trained at different times on a shared machine compare only roughly;
    ``bench/bench_baselines.py`` measures them side by side.
    """
    lines = ['| method | s per iteration | in its module | / ppo |', '|---|---|---|---|']
    medians = {}
    for method in methods:
        seconds, module = [], []
        for seed in seeds[method]:
            with open(run_folder(runs, task, method, seed) / 'metrics.csv') as stream:
                rows = list(csv.DictReader(stream))[1:]
            seconds.append(np.median([float(r['seconds_per_update']) for r in rows]))
            module.append(np.median([float(r.get('bonus_seconds') or 0.0) for r in rows]))
        medians[method] = (float(np.median(seconds)), float(np.median(module)))
    for method, (seconds, module) in medians.items():
        ratio = f'{seconds / medians["ppo"][0]:.2f}x' if 'ppo' in medians else '-'
        lines.append(f'| {method} | {seconds:.1f} | {module:.2f} | {ratio} |')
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
    args.runs.mkdir(parents=True, exist_ok=True)
    args.output.mkdir(parents=True, exist_ok=True)
    grid = [(t, m, s) for t in args.tasks for m in args.methods for s in args.seeds]
    if not args.no_train:
        train_grid(grid, args)
    missing = [item for item in grid
               if not finished(run_folder(args.runs, *item), args.total_steps)]
    report = [f'# Benchmark: {", ".join(args.tasks)}; methods {", ".join(args.methods)}; '
              f'seeds {", ".join(map(str, args.seeds))}; {args.total_steps:,} steps per run\n',
              f'Evaluation: {args.episodes} new episodes per run, deterministic mean actions '
              f'(section 5).\n']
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
        folder = args.output / task
        folder.mkdir(exist_ok=True)
        curves = learning_curves(task, methods, seeds_of, args.runs, args.output)
        report += [f'## {task}\n', markdown_table(results), '', per_seed_table(results),
                   '', 'Runtime per training iteration (from the runs):', '',
                   runtime_table(task, methods, seeds_of, args.runs),
                   f'![curves]({curves.name})\n']
        for path in figures(results, raw, folder):
            report.append(f'![{path.stem}]({task}/{path.name})\n')
        summary[task] = results
    (args.output / 'results.json').write_text(json.dumps(summary, indent=2))
    (args.output / 'report.md').write_text('\n'.join(report))
    print((args.output / 'report.md').read_text())
    return 0


if __name__ == '__main__':
    sys.exit(main())
