"""
Benchmark of the batched env against its peer, SyncVectorEnv of the same single envs.

Per task, 20 envs (``--envs``) step random actions for ``--steps`` vector steps (1000 by
default, resets included: each env ends and restarts on its own), first as
``PointTaskVectorEnv`` (one PyBullet world, ``gymnasium.make_vec(id, num_envs=20)``), then
as ``SyncVectorEnv`` of 20 ``PointTaskEnv`` under ``RecordEpisodeStatistics`` with same-step
autoreset (the trainer's earlier envs), alternating ``--repeats`` times in the same process;
the best of each is compared (target: the batched env at least 5x). With ``--profile`` it
prints the batched env's cProfile (what bounds it).

Run: ``.venv/bin/python bench/bench_vector_env.py [--tasks navigation1 ...] [--profile]``.
"""

import argparse
import cProfile
import pstats
import time

import gymnasium
from gymnasium.vector import AutoresetMode
import numpy as np

import reff_sim  # noqa: F401  (registers the envs)

TASKS = {'navigation1': 'reff/Navigation1-v0', 'fading1': 'reff/Fading1-v0',
         'fading2': 'reff/Fading2-v0', 'building2': 'reff/Building2-v0'}


def build(env_id: str, envs: int, batched: bool) -> gymnasium.vector.VectorEnv:
    """Return the batched env or its SyncVectorEnv peer."""
    if batched:
        return gymnasium.make_vec(env_id, num_envs=envs, vectorization_mode='vector_entry_point')
    return gymnasium.make_vec(env_id, num_envs=envs, vectorization_mode='sync',
                              vector_kwargs={'autoreset_mode': AutoresetMode.SAME_STEP},
                              wrappers=[gymnasium.wrappers.RecordEpisodeStatistics])


def steps_per_second(envs: gymnasium.vector.VectorEnv, actions: np.ndarray) -> float:
    """Return env steps per second over the actions (one vector step per row)."""
    envs.reset(seed=0)
    begin = time.perf_counter()
    for action in actions:
        envs.step(action)
    return actions.shape[0] * actions.shape[1] / (time.perf_counter() - begin)


def main() -> None:
    """Measure each task and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--tasks', nargs='+', default=list(TASKS), choices=list(TASKS))
    parser.add_argument('--envs', type=int, default=20)
    parser.add_argument('--steps', type=int, default=1000, help='vector steps per measurement')
    parser.add_argument('--repeats', type=int, default=2)
    parser.add_argument('--profile', action='store_true')
    args = parser.parse_args()
    actions = np.random.default_rng(0).uniform(
        -1.0, 1.0, (args.steps, args.envs, 2)).astype(np.float32)
    print(f'{args.envs} envs, {args.steps} vector steps of random actions, resets included, '
          f'best of {args.repeats}')
    print('| task | batched (steps/s) | SyncVectorEnv (steps/s) | ratio |')
    print('|---|---|---|---|')
    for task in args.tasks:
        batched, peer = build(TASKS[task], args.envs, True), build(TASKS[task], args.envs, False)
        ours, theirs = [], []
        for _ in range(args.repeats):
            ours.append(steps_per_second(batched, actions))
            theirs.append(steps_per_second(peer, actions))
        print(f'| {task} | {max(ours):,.0f} | {max(theirs):,.0f} | '
              f'{max(ours) / max(theirs):.2f}x |', flush=True)
        if args.profile:
            profile = cProfile.Profile()
            profile.runcall(steps_per_second, batched, actions[: args.steps // 2])
            pstats.Stats(profile).sort_stats('tottime').print_stats(12)
        batched.close()
        peer.close()


if __name__ == '__main__':
    main()
