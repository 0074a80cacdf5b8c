"""
Benchmark of the simulator: steps per second of one process with random actions.

For navigation1, navigation2 and fading1 (32 bins, pseudo LiDAR), over ``--steps``
steps (20k by default), resets included, then step-only (resets excluded from the
clock), with and without the effective-resistance reward wrapper. Beside them, the
upstream peers Safety-Gymnasium ``SafetyPointButton1-v0`` and ``SafetyPointGoal1-v0``
in the same run, when a Python 3.10 venv with ``safety-gymnasium`` exists at
``$SAFETY_GYM_PYTHON`` (default ``/tmp/sg310/bin/python``; make it with
``$(pyenv root)/versions/3.10.13/bin/python3 -m venv /tmp/sg310 &&
/tmp/sg310/bin/pip install safety-gymnasium``); otherwise the peers are skipped and
the ratios are not printed.

Run: ``.venv/bin/python bench/bench_sim.py [--steps N]``.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time

import gymnasium
import numpy as np

import reff_sim  # noqa: F401  (registers the envs)
from reff_sim.intrinsic_reward_wrapper import (
    EffectiveResistanceRewardVectorWrapper, EffectiveResistanceRewardWrapper)

OURS = {'navigation1': 'reff/Navigation1-v0', 'navigation2': 'reff/Navigation2-v0',
        'fading1': 'reff/Fading1-v0'}
PEERS = {'navigation1': 'SafetyPointButton1-v0', 'fading1': 'SafetyPointGoal1-v0'}

PEER_SCRIPT = """
import json, sys, time
import numpy as np
import safety_gymnasium
env = safety_gymnasium.make(sys.argv[1])
env.unwrapped.task.lidar_conf.num_bins = 32
env.unwrapped.task.build_observation_space()
steps = int(sys.argv[2])
rng = np.random.default_rng(0)
env.reset(seed=0)
step_time = 0.0
begin = time.perf_counter()
for _ in range(steps):
    action = rng.uniform(-1, 1, 2)
    t = time.perf_counter()
    _, _, _, terminated, truncated, _ = env.step(action)
    step_time += time.perf_counter() - t
    if terminated or truncated:
        env.reset()
total = time.perf_counter() - begin
print(json.dumps({'total': steps / total, 'step_only': steps / step_time}))
"""


def measure(env_id: str, steps: int, wrapped: bool) -> dict[str, float]:
    """Return steps/s with resets and step-only for ``env_id`` under random actions."""
    env = gymnasium.make(env_id)
    if wrapped:
        env = EffectiveResistanceRewardWrapper(env)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, 2)).astype(np.float32)
    env.reset(seed=0)
    step_time = 0.0
    begin = time.perf_counter()
    for action in actions:
        t = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        step_time += time.perf_counter() - t
        if terminated or truncated:
            env.reset()
    total = time.perf_counter() - begin
    env.close()
    return {'total': steps / total, 'step_only': steps / step_time}


def measure_vector(env_id: str, steps: int, envs: int, wrapped: bool) -> float:
    """Return env-steps/s of a SyncVectorEnv of ``envs`` copies, with autoresets."""
    vector = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(env_id)] * envs)
    if wrapped:
        vector = EffectiveResistanceRewardVectorWrapper(vector)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, envs, 2)).astype(np.float32)
    vector.reset(seed=0)
    begin = time.perf_counter()
    for action in actions:
        vector.step(action)
    elapsed = time.perf_counter() - begin
    vector.close()
    return steps * envs / elapsed


def measure_peer(env_id: str, steps: int, python: Path) -> dict[str, float] | None:
    """Run the upstream env in its own interpreter; None when it is not installed."""
    if not python.is_file():
        return None
    result = subprocess.run([str(python), '-c', PEER_SCRIPT, env_id, str(steps)],
                            capture_output=True, text=True, timeout=3600)
    if result.returncode != 0:
        print(f'  peer {env_id} failed: {result.stderr.strip().splitlines()[-1:]}')
        return None
    return json.loads(result.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Print steps/s of ours (with and without the reward wrapper) beside upstream's."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--steps', type=int, default=20000)
    args = parser.parse_args(argv)
    python = Path(os.environ.get('SAFETY_GYM_PYTHON', '/tmp/sg310/bin/python'))
    # Warm up the compiled kernels so that compiling is not timed.
    measure(OURS['fading1'], 50, True)
    print(f'steps/s, random actions, {args.steps} steps, one process')
    print(f'{"task":<12} {"env":<24} {"with resets":>12} {"step only":>10}')
    rows = {}
    for name, env_id in OURS.items():
        plain = measure(env_id, args.steps, False)
        wrapped = measure(env_id, args.steps, True)
        rows[name] = (plain, wrapped)
        print(f'{name:<12} {env_id:<24} {plain["total"]:12.0f} {plain["step_only"]:10.0f}')
        print(f'{"":<12} {"+ R_eff reward wrapper":<24} {wrapped["total"]:12.0f} '
              f'{wrapped["step_only"]:10.0f}   (wrapper costs '
              f'{100 * (plain["total"] / wrapped["total"] - 1):.1f}%)')
    vector_steps = max(args.steps // 20, 50)
    plain = measure_vector(OURS['navigation1'], vector_steps, 20, False)
    wrapped = measure_vector(OURS['navigation1'], vector_steps, 20, True)
    print(f'{"navigation1":<12} {"20 envs, SyncVectorEnv":<24} {plain:12.0f}')
    print(f'{"":<12} {"+ vector R_eff wrapper":<24} {wrapped:12.0f} {"":>10}   (wrapper costs '
          f'{100 * (plain / wrapped - 1):.1f}%, one batched reward call per step)')
    for name, peer_id in PEERS.items():
        peer = measure_peer(peer_id, args.steps, python)
        if peer is None:
            print(f'{name:<12} {peer_id:<24} skipped (no safety-gymnasium at {python})')
            continue
        plain = rows[name][0]
        print(f'{name:<12} {peer_id:<24} {peer["total"]:12.0f} {peer["step_only"]:10.0f}   '
              f'ours/upstream: {plain["total"] / peer["total"]:.1f}x with resets, '
              f'{plain["step_only"] / peer["step_only"]:.1f}x step only')
    return 0


if __name__ == '__main__':
    sys.exit(main())
