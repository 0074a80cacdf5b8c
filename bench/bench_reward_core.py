"""
Benchmark of the reward core: R_eff per graph against its peers, and the whole per-step reward.

Prints microseconds per graph at n = 5, 10, 20, 40 for

* ``core single``: :func:`reff_reward.effective_resistance.effective_resistance` on one
  weight matrix (validation, Laplacian, Cholesky, connectivity check included);
* ``core batch20``: :func:`effective_resistance_batch` over 20 graphs, per graph;
* ``networkx``: ``nx.from_numpy_array`` + ``nx.resistance_distance(invert_weight=False)``;
* ``numpy pinv``: Laplacian + ``np.linalg.pinv(hermitian=True)`` + the quadratic form of eq. 2;

then the whole per-step reward (vicinities -> nodes -> graph -> R_eff -> r_int) for
Level-2-like input, 4 categories x 32 bins (Safety-Gymnasium pseudo-LiDAR of 4 buttons,
the goal, 8 hazards and 6 gremlins around a moving agent), batched over 20 environments,
with and without kappa. Each figure is the median of several repetitions; the targets are
ratios or per-step budgets checked in the same run.

Run: ``make bench`` (or ``.venv/bin/python bench/bench_reward_core.py [--quick]``).
"""

import argparse
import statistics
import sys
import time
import warnings

import networkx as nx
import numpy as np

from reff_reward.effective_resistance import (
    effective_resistance, effective_resistance_batch, laplacian)
from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.scan_model import pseudo_lidar_bearings

SIZES = (5, 10, 20, 40)
ENVS = 20
BINS = 32
CATEGORIES = ('buttons', 'goal', 'hazards', 'gremlins')
LEVEL2_COUNTS = (4, 1, 8, 6)


def random_graphs(count: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Return ``count`` complete graphs on ``n`` nodes with weights in [0.01, 1]."""
    upper = np.triu(rng.uniform(0.01, 1.0, (count, n, n)), 1)
    return upper + np.swapaxes(upper, 1, 2)


def per_call_us(function, repeats: int) -> float:
    """Return the median over ``repeats`` runs of ``function()``'s time per item, in us."""
    samples = []
    for _ in range(repeats):
        begin = time.perf_counter()
        items = function()
        samples.append((time.perf_counter() - begin) / items)
    return 1e6 * statistics.median(samples)


def resistance_table(repeats: int, graphs_per_run: int) -> dict[tuple[str, int], float]:
    """Time each R_eff method at each size; return us per graph."""
    rng = np.random.default_rng(0)
    table = {}
    for n in SIZES:
        graphs = random_graphs(graphs_per_run, n, rng)
        stacks = graphs[: (graphs_per_run // ENVS) * ENVS].reshape(-1, ENVS, n, n)
        nx_graphs = graphs[: max(graphs_per_run // 10, 10)]

        def core_single(graphs=graphs, n=n):
            for w in graphs:
                effective_resistance(w, 0, n - 1)
            return len(graphs)

        def core_batch(stacks=stacks, n=n):
            for stack in stacks:
                effective_resistance_batch(stack, 0, n - 1)
            return stacks.shape[0] * ENVS

        def with_networkx(nx_graphs=nx_graphs, n=n):
            for w in nx_graphs:
                nx.resistance_distance(nx.from_numpy_array(w), 0, n - 1, weight='weight',
                                       invert_weight=False)
            return len(nx_graphs)

        def with_pinv(graphs=graphs, n=n):
            x = np.zeros(n)
            x[0], x[n - 1] = 1.0, -1.0
            for w in graphs:
                float(x @ np.linalg.pinv(laplacian(w), hermitian=True) @ x)
            return len(graphs)

        for name, function in (('core single', core_single), ('core batch20', core_batch),
                               ('networkx', with_networkx), ('numpy pinv', with_pinv)):
            table[name, n] = per_call_us(function, repeats)
    return table


def level2_frames(steps: int, rng: np.random.Generator) -> np.ndarray:
    """Return (steps, ENVS, 4, 32) pseudo-LiDAR vicinities of Level-2-like layouts."""
    bin_size = 2 * np.pi / BINS
    layouts = [rng.uniform(-1.8, 1.8, (ENVS, count, 2)) for count in LEVEL2_COUNTS]
    agent = rng.uniform(-1.8, 1.8, (ENVS, 2))
    heading = rng.uniform(0, 2 * np.pi, ENVS)
    frames = np.zeros((steps, ENVS, len(CATEGORIES), BINS))
    for t in range(steps):
        agent += 0.02 * np.stack([np.cos(heading), np.sin(heading)], -1)
        heading += rng.normal(0.0, 0.05, ENVS)
        # Turn back toward the centre on leaving the arena, so every frame is Level-2-like.
        outside = np.abs(agent).max(axis=1) > 1.8
        heading[outside] = np.arctan2(-agent[outside, 1], -agent[outside, 0])
        for c, objects in enumerate(layouts):
            offset = objects - agent[:, None, :]
            cos, sin = np.cos(-heading)[:, None], np.sin(-heading)[:, None]
            ego_x = cos * offset[..., 0] - sin * offset[..., 1]
            ego_y = sin * offset[..., 0] + cos * offset[..., 1]
            dist = np.hypot(ego_x, ego_y)
            angle = np.mod(np.arctan2(ego_y, ego_x), 2 * np.pi)
            sensed = np.maximum(0.0, 3.0 - dist) / 3.0
            b = np.minimum((angle // bin_size).astype(int), BINS - 1)
            alias = (angle - b * bin_size) / bin_size
            for e in range(ENVS):
                ring = frames[t, e, c]
                for k in range(objects.shape[1]):
                    s = sensed[e, k]
                    ring[b[e, k]] = max(ring[b[e, k]], s)
                    ring[(b[e, k] + 1) % BINS] = max(ring[(b[e, k] + 1) % BINS], alias[e, k] * s)
                    ring[(b[e, k] - 1) % BINS] = max(ring[(b[e, k] - 1) % BINS],
                                                     (1 - alias[e, k]) * s)
    return frames


def per_step_us(frames: np.ndarray, compute_kappa: bool, repeats: int) -> tuple[float, float]:
    """Return (us per env-step, mean nodes per graph) of the whole reward over ``frames``."""
    config = RewardConfig(CATEGORIES, compute_kappa=compute_kappa)
    nodes = []

    def run():
        reward = EffectiveResistanceReward(config, num_envs=ENVS,
                                           bearings=pseudo_lidar_bearings(BINS))
        reward.reset(frames[0])
        for frame in frames[1:]:
            reward.step(frame)
        return (len(frames) - 1) * ENVS

    reward = EffectiveResistanceReward(config, num_envs=ENVS,
                                       bearings=pseudo_lidar_bearings(BINS))
    for frame in frames[1:]:
        graphs = reward.evaluate(frame, keep_graphs=True).graphs
        nodes.append(graphs.valid.sum(axis=1).mean())
    return per_call_us(run, repeats), float(np.mean(nodes))


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the figures and whether each target is met."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='fewer repetitions (a smoke run)')
    args = parser.parse_args(argv)
    repeats, graphs_per_run, steps = (3, 100, 21) if args.quick else (7, 400, 201)
    warnings.simplefilter('ignore')

    print(f'R_eff(u, v) per graph, us (median of {repeats} runs, complete random graphs, '
          f'weights U[0.01, 1]; numpy {np.__version__}, networkx {nx.__version__})')
    table = resistance_table(repeats, graphs_per_run)
    methods = ('core single', 'core batch20', 'networkx', 'numpy pinv')
    print(f'{"n":>4} ' + ' '.join(f'{m:>13}' for m in methods)
          + f' {"nx/core":>9} {"pinv/core":>9}')
    for n in SIZES:
        core = table['core single', n]
        print(f'{n:4d} ' + ' '.join(f'{table[m, n]:13.1f}' for m in methods)
              + f' {table["networkx", n] / core:8.1f}x {table["numpy pinv", n] / core:8.1f}x')

    frames = level2_frames(steps, np.random.default_rng(1))
    with_kappa, nodes = per_step_us(frames, True, repeats)
    without_kappa, _ = per_step_us(frames, False, repeats)
    print(f'\nwhole per-step reward, Level-2-like input ({len(CATEGORIES)} categories x {BINS} '
          f'bins, {nodes:.1f} nodes per graph on average), batched over {ENVS} envs:')
    print(f'  without kappa: {without_kappa:6.1f} us per env-step')
    print(f'  with kappa:    {with_kappa:6.1f} us per env-step '
          f'(kappa adds {with_kappa - without_kappa:.1f} us)')

    checks = [
        ('n=20 core single >= 50x faster than networkx',
         table['networkx', 20] / table['core single', 20] >= 50.0),
        ('n=20 core single >= 5x faster than numpy pinv',
         table['numpy pinv', 20] / table['core single', 20] >= 5.0),
        ('whole per-step reward <= 20 us per env-step (batched, without kappa)',
         without_kappa <= 20.0),
        ('kappa adds <= 30 us per env-step', with_kappa - without_kappa <= 30.0),
    ]
    print()
    for label, passed in checks:
        print(f'  [{"met" if passed else "MISSED"}] {label}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
