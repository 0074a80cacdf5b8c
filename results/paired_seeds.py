r"""
One method's per-seed success in two runs of the grid (a reference and a variation), seed by seed.

Each seed of a cell starts from the same initial weights and episodes in both, so the pairs are
matched: per task, the success of each seed in the reference and in the variation, the means,
how many seeds rose or fell, and a one-sided Wilcoxon signed-rank p (variation > reference):

    .venv/bin/python results/paired_seeds.py results/nine_cost1_2M/level2_5seeds/results.json \
        results/bound_penalty_cost1_2M/b2/results.json --method reff

With several methods (``--method gcpo aim``) each row names its method too.
"""

import argparse
import json
from pathlib import Path

from scipy.stats import wilcoxon
from seed_tests import per_seed  # a script beside this one: results/ is on sys.path


def main() -> None:
    """Print a row per task with a seed of both: the pairs, the means, rises, falls and p."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('reference', type=Path, help="the reference's results.json")
    parser.add_argument('variation', type=Path, help="the variation's results.json")
    parser.add_argument('--method', nargs='+', default=['reff'],
                        help='one method, or several (a row per task and method)')
    args = parser.parse_args()
    reference = json.loads(args.reference.read_text())
    variation = json.loads(args.variation.read_text())
    several = len(args.method) > 1
    print('| task |' + (' method |' if several else '') + ' seeds | per seed: reference -> '
          'variation | reference % | variation % | rose / fell | p (variation > reference) |')
    print('|---|' + ('---|' if several else '') + '---|---|---|---|---|---|')
    for task, cells in variation.items():
        for method in args.method:
            if method not in cells or method not in reference.get(task, {}):
                continue
            before, after = per_seed(reference[task][method]), per_seed(cells[method])
            seeds = sorted(set(before) & set(after), key=int)
            if not seeds:
                continue
            old, new = [before[s] for s in seeds], [after[s] for s in seeds]
            pairs = ', '.join(f'{s}: {a:.1f} -> {b:.1f}' for s, a, b in zip(seeds, old, new))
            differences = [b - a for a, b in zip(old, new)]
            rose, fell = sum(d > 0 for d in differences), sum(d < 0 for d in differences)
            p = (wilcoxon(new, old, alternative='greater').pvalue
                 if any(differences) else float('nan'))
            print(f'| {task} |' + (f' {method} |' if several else '')
                  + f' {len(seeds)} | {pairs} | {sum(old) / len(old):.1f} | '
                  f'{sum(new) / len(new):.1f} | {rose} / {fell} | {p:.3f} |')


if __name__ == '__main__':
    main()
