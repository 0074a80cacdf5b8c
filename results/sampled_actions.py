r"""
The grid's runs evaluated with actions drawn from the policy's Gaussian, beside the mean's.

Section 5's protocol (and ours) evaluates the deterministic mean action. A policy whose mean
steering lies beyond the action bound turns at full lock wherever it is, and the mean-action
robot can circle for 1000 steps where the same policy's draws, as in training, reach the goal.
This evaluates each run given with sampled actions (the same episode seeds, noise seeded per
episode) and prints, per run and per method, success with the mean (the committed 200-episode
evaluation) and with draws (``--episodes``, the first of the same seeds):

    .venv/bin/python results/sampled_actions.py --episodes 100 \
        --output results/nine_cost1_2M/sampled_actions/level2.json \
        results/nine_cost1_2M/runs/{navigation2,building2,fading2}__{ppo,ppo_ent,reff}__*
"""

import argparse
import json
from pathlib import Path

import numpy as np

from reff_policy.benchmark import cached_evaluation
from reff_policy.evaluate import evaluate_checkpoint


def mean_action_success(run: Path) -> float:
    """Return the committed (mean-action, 200-episode) evaluation's success %."""
    records = cached_evaluation(run, 200)
    if records is None:
        raise SystemExit(f'{run}: no committed evaluation of its final.pt')
    return 100.0 * float(np.mean(records['success']))


def main() -> None:
    """Evaluate each run with sampled actions; print and write the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('runs', nargs='+', type=Path, help='run folders (task__method__seed)')
    parser.add_argument('--episodes', type=int, default=100)
    parser.add_argument('--output', type=Path, required=True, help='JSON written (and resumed)')
    args = parser.parse_args()
    table = json.loads(args.output.read_text()) if args.output.is_file() else {}
    for run in args.runs:
        if run.name not in table:
            records = evaluate_checkpoint(run / 'final.pt', args.episodes, actions='sampled')
            table[run.name] = {
                'mean': mean_action_success(run),
                'sampled': 100.0 * float(np.mean(records['success'])),
                'sampled_timesteps_median': float(np.median(records['timesteps']))}
            args.output.parent.mkdir(parents=True, exist_ok=True)
            args.output.write_text(json.dumps(table, indent=1, sort_keys=True))
        row = table[run.name]
        print(f"{run.name:28s} mean {row['mean']:5.1f}%  sampled {row['sampled']:5.1f}%",
              flush=True)
    cells: dict[str, list] = {}
    for name, row in table.items():
        task, method, _ = name.split('__')
        cells.setdefault(f'{task} {method}', []).append((row['mean'], row['sampled']))
    print('\n| task method | seeds | success %, mean action | success %, sampled |')
    print('|---|---|---|---|')
    for cell, rows in sorted(cells.items()):
        mean, sampled = np.array(rows).T
        seeds = [' / '.join(f'{v:.0f}' for v in values) for values in (mean, sampled)]
        print(f'| {cell} | {len(rows)} | {mean.mean():.1f} ({seeds[0]}) '
              f'| {sampled.mean():.1f} ({seeds[1]}) |')


if __name__ == '__main__':
    main()
