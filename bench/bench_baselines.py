"""
Benchmark of each method's extra compute: runtime per training iteration relative to PPO.

The paper's A.11 compares the process time of the methods against PPO; this
trains navigation1 with each method in turn, in one process, with the paper's
20 environments, rollout and networks (one torch thread), and prints per
iteration (rollout + bonus + PPO update; the first iteration is left out) the
median wall and process (CPU) seconds, the share spent in the method's own
module (``bonus_seconds``: its reward and its networks' training), and the
ratio to ppo's. GCPO's one-off behavioural cloning is printed apart.

Run: ``.venv/bin/python bench/bench_baselines.py [--updates 3] [--rollout-steps 2000]
[--methods ppo ngu ...]``.
"""

import argparse
import csv
import sys
import tempfile
import time

import numpy as np

from reff_policy.config import METHODS, TrainConfig
from reff_policy.train import Trainer


def measure(method: str, updates: int, rollout: int, folder: str) -> dict[str, float]:
    """Train ``updates`` iterations of ``method``; return its median figures per iteration."""
    config = TrainConfig(task='navigation', level=1, method=method, seed=0,
                         total_steps=updates * rollout * 20, rollout_steps=rollout,
                         output=folder, checkpoint_every=10**6, tensorboard=False)
    trainer = Trainer(config, quiet=True)
    process_times = []
    original = trainer._update

    def timed_update(*args, **kwargs):
        result = original(*args, **kwargs)
        process_times.append(time.process_time())
        return result

    trainer._update = timed_update
    started = time.process_time()
    trainer.run()
    with open(trainer.folder / 'metrics.csv') as stream:
        rows = list(csv.DictReader(stream))
    cpu = np.diff([started] + process_times)[1:]
    wall = [float(r['seconds_per_update']) for r in rows][1:]
    bonus = [float(r['bonus_seconds']) for r in rows][1:]
    return {'wall': float(np.median(wall)), 'cpu': float(np.median(cpu)),
            'bonus': float(np.median(bonus)),
            'pretraining': float(trainer.pretraining.get('seconds', 0.0))}


def main(argv: list[str] | None = None) -> int:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--updates', type=int, default=3)
    parser.add_argument('--rollout-steps', type=int, default=2000)
    parser.add_argument('--methods', nargs='+', default=list(METHODS), choices=METHODS)
    parser.add_argument('--repeats', type=int, default=1,
                        help='runs of every method, taken in turn; the median run is printed')
    args = parser.parse_args(argv)
    methods = ['ppo'] + [m for m in args.methods if m != 'ppo']
    with tempfile.TemporaryDirectory() as folder:
        # The first trainer of a process pays one-off costs (kernels loaded, the allocator
        # and caches warmed): a discarded ppo run takes them, so ppo is not measured cold.
        measure('ppo', 2, args.rollout_steps, folder + '/warm-up')
        # Runs of one method differ by up to a third from run to run at short rollouts:
        # methods taken in turn, repeated, and each one's median run kept.
        runs: dict[str, list[dict[str, float]]] = {m: [] for m in methods}
        for repeat in range(args.repeats):
            for m in methods:
                runs[m].append(measure(m, args.updates, args.rollout_steps,
                                       f'{folder}/{repeat}'))
        results = {m: {key: float(np.median([r[key] for r in found])) for key in found[0]}
                   for m, found in runs.items()}
    print(f'navigation1, 20 envs x {args.rollout_steps} steps per iteration, '
          f'{args.updates - 1} timed iterations a run (medians), {args.repeats} run(s) a method '
          '(medians)')
    print(f'  {"method":<9} {"wall s":>7} {"CPU s":>7} {"module s":>8} {"CPU / ppo":>9} '
          f'{"wall / ppo":>10}')
    base = results['ppo']
    for method, figures in results.items():
        print(f'  {method:<9} {figures["wall"]:7.2f} {figures["cpu"]:7.2f} '
              f'{figures["bonus"]:8.2f} {figures["cpu"] / base["cpu"]:8.2f}x '
              f'{figures["wall"] / base["wall"]:9.2f}x')
    if 'gcpo' in results:
        print(f'  gcpo behavioural cloning before training (once): '
              f'{results["gcpo"]["pretraining"]:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
