"""
Benchmark of online training over topics: ``reff_stack --lockstep --train`` steps/s.

Runs the stack's online PPO (sim_node, reward_node and policy_node, three processes over
DDS on loopback) once per executor, and beside it the same learner
(:class:`reff_policy.online_ppo.OnlinePPO`) driving the in-process env with the reward
core, which is what the topics cost is measured against. The rate is taken between
policy_node's first and last update lines, so process start-up and kernel compilation
are left out; each update includes its PPO step in both.

Run: ``.venv/bin/python bench/bench_online.py [--updates 3] [--rollout-steps 1024]``.
"""

import argparse
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import torch

from reff_bringup.stack import write_random_policy
from reff_policy.checkpoint import load_checkpoint
from reff_policy.config import TrainConfig
from reff_policy.online_ppo import OnlinePPO
from reff_sim.intrinsic_reward_wrapper import EffectiveResistanceRewardWrapper
from reff_sim.point_env import PointTaskEnv

UPDATE_LINE = re.compile(r'\[(\d+\.\d+)\] \[policy_node\]: update (\d+): (\d+) steps')


NODES = {'reff_sim.sim_node': 'sim_node', 'reff_reward_ros.reward_node': 'reward_node',
         'reff_policy.policy_node': 'policy_node'}


def node_cpu_seconds(stack_pid: int) -> dict[str, float]:
    """Return the CPU time (user + system) each of the stack's node processes has used."""
    tick = os.sysconf('SC_CLK_TCK')
    used = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
            command = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if int(stat[1]) != stack_pid:
            continue
        name = next((NODES[c.decode()] for c in command if c.decode() in NODES), None)
        if name:
            used[name] = (int(stat[11]) + int(stat[12])) / tick
    return used


def over_topics(executor: str, updates: int, rollout: int, domain: int
                ) -> tuple[float, dict[str, float]]:
    """Return the stack's online-training env steps/s and each node's CPU ms per step.

    Both are taken between policy_node's first and last update lines.
    """
    lines: list[str] = []
    marks: list[tuple[float, int, dict[str, float]]] = []
    with tempfile.TemporaryDirectory() as scratch:
        stack = subprocess.Popen(
            [str(Path(sys.executable).parent / 'reff_stack'), '--lockstep', '--train',
             '--total-steps', str(updates * rollout), '--rollout-steps', str(rollout),
             '--executor', executor, '--output', str(Path(scratch) / 'policy.pt')],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=dict(os.environ, ROS_DOMAIN_ID=str(domain), OMP_NUM_THREADS='1'))
        reader = threading.Thread(target=lambda: lines.extend(iter(stack.stdout.readline, '')),
                                  daemon=True)
        reader.start()
        # Sample the nodes' CPU time as each update line appears (the last one before the
        # node exits: the final update's line comes just before training ends).
        seen = 0
        while stack.poll() is None:
            found = UPDATE_LINE.findall(''.join(lines))
            if len(found) > seen:
                seen = len(found)
                marks.append((time.monotonic(), int(found[-1][2]), node_cpu_seconds(stack.pid)))
            time.sleep(0.05)
        reader.join(timeout=10)
    if stack.returncode != 0:
        raise RuntimeError(''.join(lines))
    output = ''.join(lines)
    stamps = [(float(t), int(s)) for t, _, s in UPDATE_LINE.findall(output)]
    (t0, s0), (t1, s1) = stamps[0], stamps[-1]
    usable = [m for m in marks if set(m[2]) == set(NODES.values())]
    first, last = usable[0], usable[-1]
    cpu = {name: 1000.0 * (last[2][name] - first[2][name]) / (last[1] - first[1])
           for name in NODES.values()} if last[1] > first[1] else {}
    return (s1 - s0) / (t1 - t0), cpu


def in_process(updates: int, rollout: int) -> float:
    """Return env steps/s of the same learner and reward on the in-process env."""
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as scratch:
        model, layout, _ = load_checkpoint(write_random_policy(
            Path(scratch) / 'policy.pt', 'navigation', 1, 0))
    config = TrainConfig(task='navigation', level=1, num_envs=1, seed=1,
                         total_steps=updates * rollout, rollout_steps=rollout,
                         minibatch_size=min(TrainConfig().minibatch_size, rollout))
    learner = OnlinePPO(model, layout, config)
    env = EffectiveResistanceRewardWrapper(PointTaskEnv('navigation', 1))
    observation, _ = env.reset(seed=0)
    start = None
    while not learner.finished:
        if learner.update == 1 and start is None:
            start = time.perf_counter()
        action = learner.act(observation)
        observation, reward, terminated, truncated, _ = env.step(action)
        learner.feedback(reward, terminated, truncated, observation)
        if terminated or truncated:
            observation, _ = env.reset()
    learner.flush(observation)
    return (updates - 1) * rollout / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    """Measure the in-process peer, then the stack on each executor; print the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--updates', type=int, default=3,
                        help='PPO updates per run; the rate is taken after the first (>= 2)')
    parser.add_argument('--rollout-steps', type=int, default=1024)
    parser.add_argument('--executors', nargs='+', default=['single_threaded', 'events'],
                        choices=['single_threaded', 'events'])
    args = parser.parse_args(argv)
    if args.updates < 2:
        parser.error('--updates must be at least 2: the rate is measured between updates')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    peer = in_process(args.updates, args.rollout_steps)
    print(f'in-process OnlinePPO + reward core: {peer:8.1f} env steps/s (the peer)')
    rates = {}
    for k, executor in enumerate(args.executors):
        rate, cpu = over_topics(executor, args.updates, args.rollout_steps,
                                domain=int(np.random.default_rng().integers(100, 200)) + k)
        rates[executor] = rate
        print(f'reff_stack --lockstep --train, {executor:>15}: {rate:8.1f} env steps/s '
              f'({1000.0 / rate:.2f} ms a step) = {rate / peer:.2f}x the in-process peer')
        print('    CPU ms per step: ' + ', '.join(f'{n} {v:.2f}' for n, v in cpu.items())
              + f' (sum {sum(cpu.values()):.2f})')
    if {'single_threaded', 'events'} <= rates.keys():
        print(f"events / single_threaded: {rates['events'] / rates['single_threaded']:.2f}x")
    return 0


if __name__ == '__main__':
    sys.exit(main())
