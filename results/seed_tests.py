r"""
One-sided Mann-Whitney tests on per-seed success, a method against its rivals over the seeds.

Reads a ``reff_benchmark`` results.json (its ``per_seed`` figures) and, for each task, tests
``--method`` against each of ``--against``:

    .venv/bin/python results/seed_tests.py results/nine_cost1_2M/level2_5seeds/results.json \
        --method reff --against ppo ppo_ent gcpo aim srl_std
"""

import argparse
import json
from pathlib import Path

from scipy.stats import mannwhitneyu


def per_seed(cell: dict) -> dict[str, float]:
    """Return a method's success % by seed."""
    return {seed: row['success_rate'] for seed, row in cell['per_seed'].items()}


def per_seed_success(cell: dict) -> list[float]:
    """Return a method's success % per seed, in seed order."""
    by_seed = per_seed(cell)
    return [by_seed[seed] for seed in sorted(by_seed, key=int)]


def main() -> None:
    """Print, per task and rival, the method's mean success, the rival's and the p-value."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('results', type=Path, help="reff_benchmark's results.json")
    parser.add_argument('--method', default='reff')
    parser.add_argument('--against', nargs='+', default=['ppo', 'ppo_ent'])
    args = parser.parse_args()
    summary = json.loads(args.results.read_text())
    print('| task | method | rival | seeds | method % | rival % | p (method > rival) |')
    print('|---|---|---|---|---|---|---|')
    for task, cells in summary.items():
        ours = per_seed_success(cells[args.method])
        for rival in args.against:
            theirs = per_seed_success(cells[rival])
            p = mannwhitneyu(ours, theirs, alternative='greater').pvalue
            print(f'| {task} | {args.method} | {rival} | {len(ours)} / {len(theirs)} | '
                  f'{sum(ours) / len(ours):.1f} | {sum(theirs) / len(theirs):.1f} | {p:.3f} |')


if __name__ == '__main__':
    main()
