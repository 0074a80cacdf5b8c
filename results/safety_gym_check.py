"""
The Safety-Gymnasium cross-check: training on upstream's Button1 beside ours on navigation1.

Reads the committed training logs (``metrics.csv``) of runs on
``reff/SafetyPointButton1-v0`` and of our navigation1 pilots, and prints, at a few points of
the budget, the training success rate and episode length (each the mean over the updates
within 50k steps before that point, episodes that ended in them), then each run's final
evaluation (episodes of the mean action). Upstream's runs train for 1M steps; ours are set
beside them at 1M (the tuning grid's ppo and reff at alpha 10, 100 evaluation episodes) and
at 2M (the pilots).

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
    'Safety-Gymnasium Button1, 1M': (
        {m: HERE / 'safety_gym_1M' / 'runs' for m in ('ppo', 'reff')},
        'reff_SafetyPointButton1-v0__{method}__{seed}', 200),
    "ours, navigation1, 1M (tuning_1M; reff at the paper's alpha 10)": (
        {'ppo': HERE / 'tuning_1M' / 'ppo' / 'runs',
         'reff': HERE / 'tuning_1M' / 'reff__alpha_10' / 'runs'},
        'navigation1__{method}__{seed}', 100),
    'ours, navigation1, 2M (pilot_2M)': (
        {m: HERE / 'pilot_2M' / 'runs' for m in ('ppo', 'reff')},
        'navigation1__{method}__{seed}', 200),
}
"""Per simulator: (runs folder per method, run name, evaluation episodes)."""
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


def evaluation(folder: Path, episodes: int) -> str:
    """Return the run's evaluation as 'success % / median steps (episodes)', or '-'."""
    path = folder / f'evaluation_{episodes}.json.gz'
    if not path.is_file():
        return '-'
    with gzip.open(path, 'rt') as stream:
        records = json.load(stream)['records']
    cost = f', cost {np.mean(records["cost"]):.1f}' if 'cost' in records else ''
    return (f'{100.0 * float(np.mean(records["success"])):.1f} / '
            f'{float(np.median(records["timesteps"])):g} ({episodes}{cost})')


def main(argv: list[str] | None = None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--methods', nargs='+', default=['ppo', 'reff'])
    parser.add_argument('--seeds', nargs='+', type=int, default=[1])
    args = parser.parse_args(argv)
    header = ' | '.join(f'{p // 1000}k' for p in POINTS)
    print(f'| simulator | method | seed | training success / episode length at {header} | '
          'evaluation: success % / median steps (episodes, mean cost) |')
    print('|---|---|---|' + '---|' * len(POINTS) + '---|')
    for simulator, (runs, pattern, episodes) in RUNS.items():
        for method in args.methods:
            for seed in args.seeds:
                folder = runs[method] / pattern.format(method=method, seed=seed)
                if not (folder / 'metrics.csv').is_file():
                    continue
                with open(folder / 'metrics.csv') as stream:
                    rows = list(csv.DictReader(stream))
                cells = []
                for point in POINTS:
                    success, length = curve_at(rows, point)
                    cells.append(f'{success:.2f} / {length:.0f}')
                print(f'| {simulator} | {method} | {seed} | ' + ' | '.join(cells)
                      + f' | {evaluation(folder, episodes)} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
