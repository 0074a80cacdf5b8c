"""Across processes over DDS: the stack command, and the reward node on a real recording."""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import PointStamped, Twist, Vector3Stamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan

from reff_reward import qos
from reff_reward.reward_node import RewardNode
from ros_helpers import fresh_domain, Probe, ros_context, spin_until

BIN = Path(sys.executable).parent


def test_stack_runs_three_processes_over_dds_and_stops_cleanly():
    # Its own domain: no process left over from another test can join this graph.
    domain = fresh_domain()
    stack = subprocess.Popen([str(BIN / 'reff_stack'), '--rate', '50'], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True,
                             env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
    # Read the stack's output as it comes, so that a full pipe never stalls the nodes.
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(stack.stdout.readline, '')),
                              daemon=True)
    reader.start()
    try:
        with ros_context(domain) as context:
            probe = Probe(context)
            rewards = probe.listen(Vector3Stamped, 'reff/reward', qos.RELIABLE)
            commands = probe.listen(Twist, 'cmd_vel', qos.RELIABLE)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(probe.node)
            # Generous: a fresh clone compiles the kernels in all three processes first.
            assert spin_until(executor, lambda: len(rewards) >= 25 and len(commands) >= 25,
                              240.0), (len(rewards), len(commands))
            assert all(not math.isnan(m.vector.y) for m in rewards)
            stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in rewards]
            assert stamps == sorted(stamps)
            probe.node.destroy_node()
    finally:
        stack.send_signal(signal.SIGINT)
        stack.wait(timeout=120)
        reader.join(timeout=10)
    output = ''.join(lines)
    assert stack.returncode == 0, output
    assert 'stopped sim_node (0), reward_node (0), policy_node (0)' in output, output


def read_real_scans(bag: Path) -> list[LaserScan]:
    scans = []
    path = next(bag.glob('*.mcap'))
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, _, _, decoded in reader.iter_decoded_messages(topics=['/scan']):
            scan = LaserScan()
            scan.header.stamp.sec = decoded.header.stamp.sec
            scan.header.stamp.nanosec = decoded.header.stamp.nanosec
            scan.header.frame_id = decoded.header.frame_id
            for name in ('angle_min', 'angle_max', 'angle_increment', 'time_increment',
                         'scan_time', 'range_min', 'range_max'):
                setattr(scan, name, getattr(decoded, name))
            scan.ranges = np.asarray(decoded.ranges, dtype=np.float32)
            scans.append(scan)
    return scans


def test_reward_node_on_the_real_recording(real_scans):
    scans = read_real_scans(real_scans / 'ccny_scan_tools_demo_ros2')
    with ros_context(fresh_domain()) as context:
        reward = RewardNode(context=context, parameter_overrides=[
            Parameter('categories', value=['obstacles']), Parameter('goal_category', value=''),
            Parameter('publish_graph', value=True)])
        probe = Probe(context)
        outputs = probe.listen(Vector3Stamped, 'reff/reward', qos.RELIABLE)
        player = Node('player', context=context)
        scan_topic = player.create_publisher(LaserScan, 'scan/obstacles', qos.SENSOR)
        goal_topic = player.create_publisher(PointStamped, 'goal_point', qos.RELIABLE)
        executor = SingleThreadedExecutor(context=context)
        for node in (reward, probe.node, player):
            executor.add_node(node)
        spin_until(executor, lambda: scan_topic.get_subscription_count() > 0, 5.0)
        goal = PointStamped()
        goal.header.frame_id = 'laser'
        goal.point.x, goal.point.y = 1.5, 0.0
        goal_topic.publish(goal)
        assert spin_until(executor, lambda: reward._goal is not None, 5.0)
        period = 0.1  # the recording's 10 Hz
        for k, scan in enumerate(scans):
            due = time.monotonic() + period
            scan_topic.publish(scan)
            # The first scans may compile kernels (a fresh clone): wait as long as needed.
            assert spin_until(executor, lambda: len(outputs) == k + 1, 60.0), f'scan {k}'
            while time.monotonic() < due:
                executor.spin_once(timeout_sec=0.005)
        assert len(outputs) == len(scans) == 360
        assert reward.counts['dropped'] == 0 and reward.counts['invalid'] == 0
        assert reward.counts['invalid_readings'] == 13342
        values = np.array([[m.vector.x, m.vector.y, m.vector.z] for m in outputs])
        assert np.all(np.isfinite(values))
        for node in (reward, probe.node, player):
            node.destroy_node()


def _alive(pid: int) -> bool:
    """Tell whether ``pid`` runs (a zombie waiting to be reaped does not)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as stat:
            return stat.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


@pytest.mark.parametrize('how', [signal.SIGKILL, signal.SIGTERM, signal.SIGHUP],
                         ids=['SIGKILL', 'SIGTERM', 'SIGHUP'])
def test_the_nodes_die_with_the_stack_however_it_ends(how):
    domain = fresh_domain()
    stack = subprocess.Popen([str(BIN / 'reff_stack'), '--lockstep'], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True,
                             env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(stack.stdout.readline, '')),
                              daemon=True)
    reader.start()
    children: list[int] = []
    try:
        deadline = time.monotonic() + 240.0
        while not any('[policy_node]' in line and 'bins' in line for line in lines):
            assert time.monotonic() < deadline and stack.poll() is None, ''.join(lines)
            time.sleep(0.1)
        children = [int(pid) for pid in subprocess.run(
            ['pgrep', '-P', str(stack.pid)], capture_output=True, text=True).stdout.split()]
        assert len(children) == 3, children
        stack.send_signal(how)
        deadline = time.monotonic() + 15.0
        while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [pid for pid in children if _alive(pid)], ''.join(lines)
        if how != signal.SIGKILL:
            stack.wait(timeout=30)
    finally:
        for pid in children:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if stack.poll() is None:
            stack.kill()
        stack.wait(timeout=30)
        reader.join(timeout=10)
    if how != signal.SIGKILL:
        # Asked to stop, the stack stops its nodes cleanly and says so.
        assert 'stopped sim_node (0), reward_node (0), policy_node (0)' in ''.join(lines)
