"""recorder_node and player_node over DDS, in their own processes, with real bags."""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String

from conftest import REPO
from reff_bags.bag_reader import BagReader, MessageDecoder
from reff_bags.bag_recovery import recover_bag
from reff_reward_ros.reward_node import RewardNode
from reff_ros import qos
from ros_helpers import fresh_domain, Probe, ros_context, spin_until

SAMPLE_BAG = REPO / 'bags' / 'sample_navigation1'


def start(domain: int, module: str, *parameters: str) -> subprocess.Popen:
    """Start a bag node on ``domain`` (each test's own: nothing left over can join it)."""
    command = [sys.executable, '-m', module, '--ros-args']
    for parameter in parameters:
        command += ['-p', parameter]
    environment = dict(os.environ, PYTHONUNBUFFERED='1', ROS_DOMAIN_ID=str(domain))
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=environment)


def wait_for_line(process: subprocess.Popen, text: str, timeout: float = 60.0) -> list[str]:
    lines = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        line = process.stdout.readline()
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f'{text!r} never printed:\n' + ''.join(lines))


# Reliable with a deep history: a loaded machine must not make the publisher drop samples.
DEEP_RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def published_strings(node, executor, topic: str, values: range, period: float) -> None:
    publisher = node.create_publisher(String, topic, DEEP_RELIABLE)
    spin_until(executor, lambda: publisher.get_subscription_count() > 0, timeout=20.0)
    for value in values:
        publisher.publish(String(data=str(value)))
        executor.spin_once(timeout_sec=period)


def recorder_counts(diagnostics: list) -> dict[str, int]:
    """Return the newest counts the recorder reported on /diagnostics (received, written)."""
    for message in reversed(diagnostics):
        status = message.status[0]
        if status.name == 'recorder_node':
            return {v.key: int(v.value) for v in status.values if v.key != 'cpu_percent'}
    return {}


def read_strings(folder: Path, topic: str) -> list[int]:
    with AnyReader([folder], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return [int(reader.deserialize(raw, c.msgtype).data)
                for c, _, raw in reader.messages() if c.topic == topic]


def test_recorder_writes_a_complete_bag_on_ctrl_c(tmp_path):
    domain = fresh_domain()
    bag = tmp_path / 'run'
    recorder = start(domain, 'reff_bags.recorder_node', f'output:={bag}',
                     "topics:=['/test/reliable', '/test/scan']", 'discovery_period:=0.1')
    wait_for_line(recorder, 'recording /test/reliable, /test/scan')
    with ros_context(domain) as context:
        probe = Probe(context, 'publisher')
        diagnostics = probe.listen(DiagnosticArray, '/diagnostics', qos.RELIABLE)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe.node)
        scans = probe.node.create_publisher(LaserScan, '/test/scan', qos.SENSOR)
        spin_until(executor, lambda: scans.get_subscription_count() > 0, timeout=20.0)
        for k in range(20):
            scans.publish(LaserScan(ranges=[float(k), math.inf]))
            executor.spin_once(timeout_sec=0.01)
        # Best effort may lose a few: count what the recorder got (its 1 Hz /diagnostics).
        spin_until(executor, lambda: recorder_counts(diagnostics).get('received') == 20, 5.0)
        heard = recorder_counts(diagnostics).get('received', 0)
        assert heard >= 15
        published_strings(probe.node, executor, '/test/reliable', range(300), 0.002)
        # Stop only once every message is in: the 300 reliable ones after the scans.
        assert spin_until(executor, lambda: recorder_counts(diagnostics).get('written')
                          == heard + 300, 30.0), recorder_counts(diagnostics)
        # And each topic's share, by name.
        counts = recorder_counts(diagnostics)
        assert (counts['received /test/scan'], counts['received /test/reliable']) == (heard, 300)
    recorder.send_signal(signal.SIGINT)
    output, _ = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, output
    assert (f'{heard + 300} messages on 2 topics written, {heard + 300} received, 0 dropped'
            in output), output
    assert read_strings(bag, '/test/reliable') == list(range(300))
    reader = BagReader(bag)
    assert reader.topics['/test/reliable'].offered_qos_profiles[0]['reliability'] == 'reliable'
    assert reader.topics['/test/scan'].offered_qos_profiles[0]['reliability'] == 'best_effort'
    decoder = MessageDecoder(reader)
    ranges = [decoder.decode(m).ranges for m in reader.messages({'/test/scan'})]
    assert len(ranges) == heard and all(r[1] == math.inf for r in ranges)
    assert [r[0] for r in ranges] == sorted(r[0] for r in ranges)  # in the order sent


def test_killed_recorder_is_recovered_losing_at_most_the_last_chunk(tmp_path):
    domain = fresh_domain()
    bag = tmp_path / 'killed'
    recorder = start(domain, 'reff_bags.recorder_node', f'output:={bag}', "topics:=['/test/seq']",
                     'discovery_period:=0.1', 'flush_period:=0.2')
    wait_for_line(recorder, 'recording /test/seq')
    with ros_context(domain) as context:
        probe = Probe(context, 'publisher')
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe.node)
        published_strings(probe.node, executor, '/test/seq', range(200), 0.002)

        def on_disk() -> int:
            # What a reader finds in the file being written (flushed chunks only).
            return sum(1 for _ in BagReader(bag).messages())

        # Within flush_period (0.2 s) of arriving, all 200 are in chunks on disk.
        assert spin_until(executor, lambda: on_disk() == 200, 20.0), on_disk()
        publisher = probe.node.create_publisher(String, '/test/seq', DEEP_RELIABLE)
        for value in range(200, 260):
            publisher.publish(String(data=str(value)))
        recorder.send_signal(signal.SIGKILL)
        recorder.communicate(timeout=30)
    assert not (bag / 'metadata.yaml').exists()
    damaged = BagReader(bag)
    list(damaged.messages())
    assert not damaged.complete
    _, count, damage = recover_bag(bag)
    assert damage is not None
    values = read_strings(bag, '/test/seq')
    assert len(values) == count >= 200
    assert values == list(range(len(values)))  # a prefix: nothing lost but the open chunk


def test_recorder_refuses_an_existing_destination(tmp_path):
    domain = fresh_domain()
    (tmp_path / 'taken').mkdir()
    (tmp_path / 'taken' / 'x').write_text('x')
    recorder = start(domain, 'reff_bags.recorder_node', f'output:={tmp_path / "taken"}')
    output, _ = recorder.communicate(timeout=60)
    assert recorder.returncode == 2
    assert 'already exists' in output


def test_player_plays_a_real_recording_with_remap_offset_and_clock(real_scans):
    domain = fresh_domain()
    bag = real_scans / 'ccny_scan_tools_demo_ros2'
    reader = BagReader(bag)
    times = [m.log_time_ns for m in reader.messages()]
    expected = sum(1 for t in times if t - times[0] >= 32e9)
    with ros_context(domain) as context:
        probe = Probe(context, 'listener')
        scans = probe.listen(LaserScan, '/scan/obstacles', qos.SENSOR)
        clock = probe.listen(Clock, '/clock', qos.RELIABLE)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe.node)
        player = start(domain, 'reff_bags.player_node', f'bag:={bag}', 'start_offset:=32.0',
                       'rate:=2.0', "remap:=['/scan:=/scan/obstacles']",
                       'wait_for_subscribers:=true')
        spin_until(executor, lambda: player.poll() is not None, timeout=60.0)
        # The last scans may still be on their way (best effort: one may be lost).
        spin_until(executor, lambda: len(scans) == expected, timeout=5.0)
        output, _ = player.communicate(timeout=10)
    assert player.returncode == 0, output
    assert expected - 2 <= len(scans) <= expected, output
    assert len(scans[0].ranges) == 681
    stamps = [c.clock.sec * 10**9 + c.clock.nanosec for c in clock]
    assert stamps == sorted(stamps) and stamps[0] - times[0] >= 32e9


def test_replaying_a_recorded_run_into_a_fresh_reward_node_gives_back_its_r_int():
    domain = fresh_domain()
    reader = BagReader(SAMPLE_BAG)
    decoder = MessageDecoder(reader)
    recorded = {}
    for message in reader.messages({'/reff/reward'}):
        value = decoder.decode(message)
        stamp = value.header.stamp.sec * 10**9 + value.header.stamp.nanosec
        recorded[stamp] = (value.vector.x, value.vector.y, value.vector.z)
    categories = ['buttons', 'goal', 'hazards', 'gremlins']
    with ros_context(domain) as context:
        node = RewardNode(context=context, parameter_overrides=[
            Parameter('categories', value=categories), Parameter('use_step_records', value=True),
            Parameter('reliable', value=True), Parameter('max_dist', value=3.0)])
        probe = Probe(context)
        replayed = probe.listen(Vector3Stamped, 'reff/reward', qos.LOCKSTEP)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(probe.node)
        names = [f'/scan/{c}' for c in categories] + ['/reff/step']
        topics = "topics:=['" + "', '".join(names) + "']"
        player = start(domain, 'reff_bags.player_node', f'bag:={SAMPLE_BAG}', topics, 'rate:=2.0',
                       'wait_for_subscribers:=true')
        spin_until(executor, lambda: player.poll() is not None, timeout=90.0)
        spin_until(executor, lambda: len(replayed) >= len(recorded), timeout=10.0)
        output, _ = player.communicate(timeout=10)
        node.destroy_node()
    assert player.returncode == 0, output
    again = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec:
             (m.vector.x, m.vector.y, m.vector.z) for m in replayed}
    assert len(recorded) > 100 and set(recorded) <= set(again)
    for stamp, (resistance, intrinsic, kappa) in recorded.items():
        new = again[stamp]
        assert new[1] == intrinsic and new[2] == kappa
        assert new[0] == resistance or (math.isinf(new[0]) and math.isinf(resistance))


def test_player_loops_a_bag(tmp_path):
    domain = fresh_domain()
    from rclpy.serialization import serialize_message

    from reff_bags.bag_writer import BagWriter
    from reff_bags.qos_profiles import profile_to_dict

    with BagWriter(tmp_path / 'short') as writer:
        channel = writer.add_topic('/test/loop', 'std_msgs/msg/String',
                                   [profile_to_dict(qos.RELIABLE)])
        for k in range(10):
            writer.write(channel, serialize_message(String(data=str(k))), k * 10_000_000)
    with ros_context(domain) as context:
        probe = Probe(context, 'listener')
        heard = probe.listen(String, '/test/loop', qos.RELIABLE)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe.node)
        player = start(domain, 'reff_bags.player_node', f'bag:={tmp_path / "short"}', 'loop:=true',
                       'wait_for_subscribers:=true')
        assert spin_until(executor, lambda: len(heard) >= 35, timeout=60.0)
        player.send_signal(signal.SIGINT)
        output, _ = player.communicate(timeout=30)
    assert player.returncode == 0, output
    # More than three bags' worth of the bag's ten messages: it started over. (On a loaded
    # machine a keep-last-10 reliable stream may skip a few, so the order is not asserted.)
    values = [int(m.data) for m in heard]
    assert len(values) >= 35 and set(values) == set(range(10))
