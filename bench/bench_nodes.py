"""
Benchmark of the reward node across processes: scan set published -> r_int received.

Starts ``reward_node`` (default parameters for navigation1's categories: graph
markers on, kappa on) in its own process, then publishes navigation1 scan sets
recorded from the simulator at 50 Hz for ``--seconds`` (60 by default), each
stamped with the wall time of its publication, and measures when the matching
``reff/reward`` arrives. Prints p50/p99 end-to-end latency beside the node's own
computation per observation (from its /diagnostics).

Run: ``.venv/bin/python bench/bench_nodes.py [--seconds 60]``.
"""

import argparse
import os
import random
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import LaserScan

from reff_ros import qos
from reff_ros.conversions import ns_to_time, time_to_ns, vicinity_to_scan
from reff_sim.point_env import PointTaskEnv


def recorded_frames(count: int) -> tuple[list[np.ndarray], tuple[str, ...], float]:
    """Return ``count`` LiDAR frames of navigation1 under random actions."""
    env = PointTaskEnv('navigation', 1)
    observation, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(count):
        observation, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        frames.append(env.lidar_view(observation).astype(np.float64))
        if terminated or truncated:
            observation, _ = env.reset()
    categories, angle_min = env.categories, float(env.bearings[0])
    env.close()
    return frames, categories, angle_min


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--rate', type=float, default=50.0)
    parser.add_argument('--executor', default='single_threaded',
                        help="reward_node's executor parameter: single_threaded or events")
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(102, 200)))
    frames, categories, angle_min = recorded_frames(500)
    listed = '[' + ','.join(f"'{c}'" for c in categories) + ']'
    node_process = subprocess.Popen(
        [sys.executable, '-m', 'reff_reward_ros.reward_node', '--ros-args', '-p',
         f'categories:={listed}', '-p', 'max_dist:=3.0', '-p', f'executor:={args.executor}'],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    rclpy.init()
    node = Node('bench_nodes')
    publishers = [node.create_publisher(LaserScan, f'scan/{c}', qos.SENSOR) for c in categories]
    latencies: list[float] = []
    diagnostics: dict[str, str] = {}

    def on_reward(message: Vector3Stamped) -> None:
        latencies.append((time.time_ns() - time_to_ns(message.header.stamp)) * 1e-6)

    def on_diagnostics(message: DiagnosticArray) -> None:
        for status in message.status:
            if status.name.startswith('reward_node'):
                diagnostics.update({pair.key: pair.value for pair in status.values})

    node.create_subscription(Vector3Stamped, 'reff/reward', on_reward, qos.RELIABLE)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, qos.RELIABLE)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in
                                                  publishers):
        executor.spin_once(timeout_sec=0.05)
    # Let discovery settle before timing.
    for _ in range(40):
        executor.spin_once(timeout_sec=0.05)
    sent = 0

    def publish() -> None:
        nonlocal sent
        frame = frames[sent % len(frames)]
        stamp = ns_to_time(time.time_ns())
        for publisher, vicinity in zip(publishers, frame):
            publisher.publish(vicinity_to_scan(vicinity, angle_min, 3.0, stamp, 'base_scan',
                                               1.0 / args.rate))
        sent += 1

    node.create_timer(1.0 / args.rate, publish)
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    for _ in range(60):  # the last replies, and a diagnostics message
        executor.spin_once(timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()
    node_process.send_signal(2)
    _, errors = node_process.communicate(timeout=30)
    if node_process.returncode not in (0, -2):
        print(f'reward_node exited {node_process.returncode}: {errors.strip()[-500:]}')
    values = np.array(latencies)
    print(f'reward_node across processes, {args.rate:g} Hz for {args.seconds:g} s: '
          f'{sent} scan sets of {len(categories)} scans sent, {len(values)} results received')
    if values.size:
        print(f'  end to end (publish -> reff/reward arrives): p50 {np.percentile(values, 50):.2f}'
              f' ms, p99 {np.percentile(values, 99):.2f} ms, max {values.max():.2f} ms')
    print(f'  computation in the node: {diagnostics.get("compute_us_mean", "?")} us per '
          'observation (scans -> vicinities -> graph -> R_eff, r_int, kappa; no marker listener)')
    print(f'  node counters: { {k: v for k, v in diagnostics.items() if "reason" not in k} }')
    p99 = np.percentile(values, 99) if values.size else float('inf')
    compute = float(diagnostics.get('compute_us_mean', 'inf'))
    print(f'  [{"met" if p99 <= 5.0 else "MISSED"}] p99 <= 5 ms end to end')
    print(f'  [{"met" if compute <= 200.0 else "MISSED"}] computation <= 0.2 ms per observation')
    return 0


if __name__ == '__main__':
    sys.exit(main())
