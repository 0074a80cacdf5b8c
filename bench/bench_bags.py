"""
Benchmark of the bag layer: recorder throughput over DDS, and BagWriter against rosbags' Writer.

1. recorder_node in its own process records one reliable LaserScan topic
   (32 beams, like the simulator's) that this process publishes at a fixed rate
   for a few seconds; it prints what was published, what the recorder received
   and wrote (none may be lost: target >= 10,000 messages/s), and the recorder's
   CPU use during the burst (from /proc); once per executor named with ``--executors``
   (its ``executor`` parameter; the default, the SingleThreadedExecutor, is the only one
   the recorder takes: rclpy's EventsExecutor gives it no message info).
2. In-process writing speed of the same serialized messages into an MCAP bag:
   reff_bags.BagWriter against rosbags' rosbag2 Writer (the peer), as a ratio.

    .venv/bin/python bench/bench_bags.py [--rates 2000 5000 10000] [--seconds 5]
"""

import argparse
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import LaserScan

from reff_bags.bag_writer import BagWriter
from reff_bags.qos_profiles import profile_to_dict
from reff_ros import qos

TICKS = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid: int) -> float:
    """Return user + system CPU seconds of a process (Linux /proc)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def sample_scan(k: int) -> LaserScan:
    scan = LaserScan()
    scan.header.stamp.sec, scan.header.stamp.nanosec = k // 1000, (k % 1000) * 1_000_000
    scan.header.frame_id = 'base_scan'
    scan.angle_increment = 0.19634954
    scan.range_max = 3.0
    scan.ranges = [1.0 + 0.01 * (i + k % 7) for i in range(32)]
    return scan


def recorder_burst(rate: float, seconds: float, folder: Path, executor: str) -> dict:
    """Publish at ``rate`` for ``seconds`` into a recorder process; return the counts."""
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'reff_bags.recorder_node', '--ros-args', '-p',
         f'output:={folder}', '-p', "topics:=['/bench/scan']", '-p', 'discovery_period:=0.1',
         '-p', f'executor:={executor}'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    while True:
        line = recorder.stdout.readline()
        if 'recording /bench/scan' in line or not line:
            break
    context = Context()
    rclpy.init(context=context)
    node = Node('bench_publisher', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    publisher = node.create_publisher(LaserScan, '/bench/scan', qos.RELIABLE)
    deadline = time.monotonic() + 20.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    time.sleep(1.0)  # the recorder's subscription is matched both ways
    payloads = [serialize_message(sample_scan(k)) for k in range(64)]
    count = int(rate * seconds)
    cpu_before = cpu_seconds(recorder.pid)
    begin = time.monotonic()
    for k in range(count):
        due = begin + k / rate
        while time.monotonic() < due:
            pass
        publisher.publish(payloads[k % 64])
    publish_seconds = time.monotonic() - begin
    time.sleep(1.5)  # let the recorder drain its queue
    cpu = cpu_seconds(recorder.pid) - cpu_before
    elapsed = time.monotonic() - begin
    node.destroy_node()
    rclpy.shutdown(context=context)
    recorder.send_signal(signal.SIGINT)
    output, _ = recorder.communicate(timeout=60)
    match = re.search(r'(\d+) messages on \d+ topics written, (\d+) received', output)
    written, received = (int(match.group(1)), int(match.group(2))) if match else (-1, -1)
    return {'rate': rate, 'published': count, 'achieved_rate': count / publish_seconds,
            'received': received, 'written': written, 'cpu_percent': 100.0 * cpu / elapsed}


def writer_speed(count: int, scratch: Path) -> tuple[float, float]:
    """Return messages per second written by BagWriter and by rosbags' Writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    payloads = [serialize_message(sample_scan(k)) for k in range(64)]
    begin = time.perf_counter()
    with BagWriter(scratch / 'ours') as writer:
        channel = writer.add_topic('/bench/scan', 'sensor_msgs/msg/LaserScan',
                                   [profile_to_dict(qos.SENSOR)])
        for k in range(count):
            writer.write(channel, payloads[k % 64], 1_000_000 * k)
    ours = count / (time.perf_counter() - begin)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    begin = time.perf_counter()
    with Writer(scratch / 'peer', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/bench/scan', 'sensor_msgs/msg/LaserScan',
                                           typestore=typestore)
        for k in range(count):
            writer.write(connection, 1_000_000 * k, payloads[k % 64])
    peer = count / (time.perf_counter() - begin)
    return ours, peer


def main() -> None:
    """Print the benchmark's figures."""
    parser = argparse.ArgumentParser(description='bag benchmark')
    parser.add_argument('--rates', type=float, nargs='+', default=[2000.0, 5000.0, 10000.0])
    parser.add_argument('--executors', nargs='+', default=['single_threaded'])
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--writes', type=int, default=100_000)
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    scratch = Path(tempfile.mkdtemp(prefix='bench_bags_'))
    try:
        print('recorder_node over DDS (one reliable LaserScan topic, 32 beams, own process):')
        print(f'{"executor":>15} {"target/s":>9} {"achieved/s":>10} {"published":>9} '
              f'{"received":>8} {"written":>8} {"lost":>5} {"recorder CPU":>12}')
        for index, (rate, executor) in enumerate(
                (r, e) for r in args.rates for e in args.executors):
            row = recorder_burst(rate, args.seconds, scratch / f'burst{index}', executor)
            print(f'{executor:>15} {rate:9.0f} {row["achieved_rate"]:10.0f} '
                  f'{row["published"]:9d} {row["received"]:8d} {row["written"]:8d} '
                  f'{row["published"] - row["written"]:5d} {row["cpu_percent"]:11.1f}%',
                  flush=True)
        ours, peer = writer_speed(args.writes, scratch)
        print(f'writing {args.writes} serialized LaserScans in-process: BagWriter '
              f'{ours:,.0f} msg/s, rosbags Writer {peer:,.0f} msg/s ({ours / peer:.2f}x)')
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == '__main__':
    main()
