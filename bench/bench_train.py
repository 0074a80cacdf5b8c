"""
Benchmark of training cost: wall-clock per PPO update of reff against ppo, in one run.

Each method trains navigation1 for ``--updates`` updates with the paper's 20
environments and networks (rollout ``--rollout-steps`` per env, minibatch 2048,
4 epochs, one torch thread); the first update is left out of the figures (it
loads the compiled kernels). Prints seconds per update, environment steps per
second of training, and the ratio reff / ppo (target: at most 1.10; the paper
reports 1.1-1.25).

Run: ``.venv/bin/python bench/bench_train.py [--updates 4] [--rollout-steps 200]``.
"""

import argparse
import csv
import sys
import tempfile

import numpy as np

from reff_policy.config import TrainConfig
from reff_policy.train import Trainer


def seconds_per_update(method: str, updates: int, rollout: int,
                       folder: str) -> tuple[float, float]:
    """Train ``updates`` updates; return (median seconds per update, steps per second)."""
    config = TrainConfig(task='navigation', level=1, method=method, seed=0,
                         total_steps=updates * rollout * 20, rollout_steps=rollout,
                         output=folder, checkpoint_every=10**6)
    trainer = Trainer(config, quiet=True)
    trainer.run()
    with open(trainer.folder / 'metrics.csv') as stream:
        rows = list(csv.DictReader(stream))[1:]
    seconds = np.median([float(r['seconds_per_update']) for r in rows])
    return float(seconds), float(np.median([float(r['steps_per_second']) for r in rows]))


def main(argv: list[str] | None = None) -> int:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--updates', type=int, default=4)
    parser.add_argument('--rollout-steps', type=int, default=200)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        results = {method: seconds_per_update(method, args.updates, args.rollout_steps, folder)
                   for method in ('ppo', 'reff')}
    print(f'navigation1, 20 envs x {args.rollout_steps} steps per update, minibatch 2048, '
          f'4 epochs, {args.updates - 1} timed updates each')
    for method, (seconds, rate) in results.items():
        print(f'  {method:<5} {seconds:7.2f} s per update, {rate:6.0f} env steps/s of training')
    ratio = results['reff'][0] / results['ppo'][0]
    print(f'  reff / ppo: {ratio:.3f}x per update  [{"met" if ratio <= 1.10 else "MISSED"}] '
          f'target <= 1.10x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
