"""
The Safety-Gymnasium cross-check: training on upstream's Button1 beside ours on navigation1.

Reads the committed training logs (``metrics.csv``) of runs on
``reff/SafetyPointButton1-v0`` and of our navigation1 pilots, and prints, at a few points of
the budget, the training success rate and episode length (each the mean over the updates
within 50k steps before that point, episodes that ended in them), then each run's final
evaluation (200 episodes of the mean action, ``evaluation_200.json.gz``). Our pilots train
for 2M steps, upstream's runs for 1M, so the table compares them over the first 1M.

Run: ``.venv/bin/python results/safety_gym_check.py``.
"""

import argparse
import csv
import gzip
import json
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
RUNS = {
    'Safety-Gymnasium Button1': (HERE / 'safety_gym_1M' / 'runs',
                                 'reff_SafetyPointButton1-v0__{method}__{seed}'),
    'ours, navigation1': (HERE / 'pilot_2M' / 'runs', 'navigation1__{method}__{seed}'),
}
POINTS = (250_000, 500_000, 750_000, 1_000_000)
WINDOW = 50_000


def curve_at(rows: list[dict], step: int) -> tuple[float, float]:
    """Return the mean training success and episode length of the updates just before ``step``."""
    near = [r for r in rows if step - WINDOW < int(r['global_step']) <= step]
    success = [float(r['success_rate']) for r in near if not math.isnan(float(r['success_rate']))]
    length = [float(r['episode_length']) for r in near
              if not math.isnan(float(r['episode_length']))]
    return (float(np.mean(success)) if success else math.nan,
            float(np.mean(length)) if length else math.nan)


def evaluation(folder: Path) -> str:
    """Return the run's evaluation as 'success % / median steps', or '-' if there is none."""
    path = folder / 'evaluation_200.json.gz'
    if not path.is_file():
        return '-'
    with gzip.open(path, 'rt') as stream:
        records = json.load(stream)['records']
    return (f'{100.0 * float(np.mean(records["success"])):.1f} / '
            f'{float(np.median(records["timesteps"])):g}')


def main(argv: list[str] | None = None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--methods', nargs='+', default=['ppo', 'reff'])
    parser.add_argument('--seeds', nargs='+', type=int, default=[1])
    args = parser.parse_args(argv)
    header = ' | '.join(f'{p // 1000}k' for p in POINTS)
    print(f'| simulator | method | seed | training success / episode length at {header} | '
          'evaluation (success % / median steps) |')
    print('|---|---|---|' + '---|' * len(POINTS) + '---|')
    for simulator, (runs, pattern) in RUNS.items():
        for method in args.methods:
            for seed in args.seeds:
                folder = runs / pattern.format(method=method, seed=seed)
                if not (folder / 'metrics.csv').is_file():
                    continue
                with open(folder / 'metrics.csv') as stream:
                    rows = list(csv.DictReader(stream))
                cells = []
                for point in POINTS:
                    success, length = curve_at(rows, point)
                    cells.append(f'{success:.2f} / {length:.0f}')
                print(f'| {simulator} | {method} | {seed} | ' + ' | '.join(cells)
                      + f' | {evaluation(folder)} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
