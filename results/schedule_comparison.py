r"""
Update schedules side by side: update count, action-std decline, value-loss plateau, evaluation.

Issue 18 part 3 compares readings of Table 2's "2 episodes between policy updates, batch
2048" on the same task, methods and seeds. Each reading is a ``reff_benchmark`` output
(its ``results.json``) with the runs it trained (``metrics.csv`` per run). For every run
this prints the number of updates and of gradient steps, the policy's action std at 0, 25,
50, 75 and 100% of training, the value-loss plateau (raw: the benchmark's rule on the
per-update loss; smoothed: the same rule on a running median over 2% of the updates, since
a ~1000-update curve is too noisy for the raw rule), and the run's evaluation:

    .venv/bin/python results/schedule_comparison.py \
        2000x20=results/schedule_2M/2000x20=results/schedule_2M/2000x20/runs \
        103x20=results/schedule_2M/103x20=results/pilot_2M/runs
"""

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np

from reff_policy.evaluate import loss_plateau, plateau_update


def running_median(values: np.ndarray, window: int) -> np.ndarray:
    """Return the median of each update's trailing ``window`` values."""
    return np.array([np.median(values[max(0, k - window + 1):k + 1])
                     for k in range(values.size)])


def run_figures(metrics: Path) -> dict:
    """Return one run's schedule figures from its metrics.csv."""
    with open(metrics) as stream:
        rows = list(csv.DictReader(stream))
    updates = len(rows)
    steps = int(rows[-1]['global_step'])
    losses = np.array([float(r['value_loss']) for r in rows])
    std = np.array([float(r['action_std']) for r in rows])
    marks = [std[min(updates - 1, round(f * (updates - 1)))] for f in (0, 0.25, 0.5, 0.75, 1)]
    window = max(1, updates // 50)
    return {'updates': updates, 'steps': steps, 'transitions_per_update': steps / updates,
            'action_std': marks, 'plateau_raw': loss_plateau(metrics),
            'plateau_smoothed': plateau_update(running_median(losses, window)),
            'smoothing_window': window}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('readings', nargs='+',
                        help='NAME=RESULTS_FOLDER or NAME=RESULTS_FOLDER=RUNS_FOLDER')
    parser.add_argument('--json', type=Path, default=None, help='also write the figures here')
    args = parser.parse_args()
    table, document = [], {}
    for reading in args.readings:
        name, folder, *runs = reading.split('=')
        folder = Path(folder)
        runs = Path(runs[0]) if runs else folder / 'runs'
        results = json.loads((folder / 'results.json').read_text())
        for task, methods in results.items():
            for method, summary in methods.items():
                for seed, evaluation in sorted(summary['per_seed'].items()):
                    metrics = runs / f'{task}__{method}__{seed}' / 'metrics.csv'
                    figures = run_figures(metrics)
                    figures.update(success=evaluation['success_rate'],
                                   median_steps=evaluation['timesteps_median'])
                    document.setdefault(name, {}).setdefault(task, {}).setdefault(
                        method, {})[seed] = figures
                    table.append((name, task, method, seed, figures))
    print('| reading | task | method | seed | updates | transitions / update | action std at '
          '0 / 25 / 50 / 75 / 100% | value-loss plateau (raw; smoothed) | success % '
          '| median timesteps |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for name, task, method, seed, f in table:
        stds = ' / '.join(f'{s:.2f}' for s in f['action_std'])
        steps = f['median_steps']
        print(f'| {name} | {task} | {method} | {seed} | {f["updates"]} '
              f'| {f["transitions_per_update"]:.0f} | {stds} '
              f'| {f["plateau_raw"]}; {f["plateau_smoothed"]} | {f["success"]:.1f} '
              f'| {"-" if steps is None or math.isnan(steps) else f"{steps:.0f}"} |')
    if args.json:
        args.json.write_text(json.dumps(document, indent=1) + '\n')


if __name__ == '__main__':
    main()
