"""recorder_node and player_node options from docs/bags.md's tables, in their own processes.

Recorder: ``min_free_space`` refused at start, a write error later (the file system full)
stops the recording, keeps what was written and exits 1; ``exclude``, ``all_topics`` and
``use_sim_time``. Player: ``qos_override``, ``delay``, ``wait_timeout`` and ``ack_timeout``.
"""

from contextlib import contextmanager
import os
from pathlib import Path
import re
import resource
import signal
import subprocess
import sys
import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from reff_bags.bag_reader import BagReader, MessageDecoder
from reff_bags.bag_recovery import recover
from reff_bags.bag_writer import BagWriter
from reff_bags.qos_profiles import profile_to_dict
from reff_bags.recorder_node import RecorderNode
from reff_ros import qos
from reff_ros.conversions import ns_to_time
from ros_helpers import finish, fresh_domain, Probe, ros_context, spin_until

STRINGS = ['/test/keep', '/test/skip/one', '/other', '/scan/front', '/reff/graph']


def start(domain: int, module: str, *parameters: str, **popen: object) -> subprocess.Popen:
    command = [sys.executable, '-m', module, '--ros-args']
    for parameter in parameters:
        command += ['-p', parameter]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=dict(os.environ, PYTHONUNBUFFERED='1',
                                                ROS_DOMAIN_ID=str(domain)), **popen)


def test_min_free_space_is_refused_at_start_with_the_reason(tmp_path):
    recorder = start(fresh_domain(), 'reff_bags.recorder_node', f'output:={tmp_path / "bag"}',
                     'min_free_space:=1073741824')  # 1 PiB
    output = finish(recorder, 60.0)
    assert recorder.returncode == 2, output
    assert re.search(r'bag destination \S+ has [\d.]+ MiB free, less than the 1073741824\.0 '
                     'MiB required', output), output
    assert not (tmp_path / 'bag').exists()


def full_disk(limit: int):
    """Return a preexec_fn: files the child writes stop at ``limit`` bytes (EFBIG)."""
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails instead of killing
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


def test_a_write_error_stops_the_recording_keeps_what_was_written_and_exits_1(tmp_path):
    domain = fresh_domain()
    bag = tmp_path / 'full'
    recorder = start(domain, 'reff_bags.recorder_node', f'output:={bag}',
                     "topics:=['/test/seq']", 'discovery_period:=0.1', 'flush_period:=0.1',
                     'chunk_size:=1024', preexec_fn=full_disk(16384))
    try:
        with ros_context(domain) as context:
            probe = Probe(context, 'publisher')
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(probe.node)
            publisher = probe.node.create_publisher(String, '/test/seq', qos.LOCKSTEP)
            assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, 60.0)
            sent = 0
            # 100-byte messages until the file reaches the limit and the recorder gives up.
            while recorder.poll() is None and sent < 2000:
                publisher.publish(String(data=f'{sent:08d}' + 'x' * 92))
                sent += 1
                executor.spin_once(timeout_sec=0.005)
            assert spin_until(executor, lambda: recorder.poll() is not None, 30.0)
            assert sent < 2000  # it stopped well before all were sent
        output = finish(recorder)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.communicate(timeout=10)
    assert recorder.returncode == 1, output
    assert re.search(r'writing \S+full_0\.mcap failed: File too large; recording stopped, '
                     r'\d+ messages kept \(run reff_bag_recover on the bag\)', output), output
    # What was written is kept: the file up to the limit, a prefix of what was sent.
    assert (bag / 'full_0.mcap').stat().st_size == 16384
    result = recover(bag, tmp_path / 'recovered')
    reader = BagReader(tmp_path / 'recovered')
    decoder = MessageDecoder(reader)
    values = [int(decoder.decode(m).data[:8]) for m in reader.messages()]
    assert result.messages == len(values) > 50
    assert values == list(range(len(values)))


def test_exclude_all_topics_and_use_sim_time(tmp_path):
    with ros_context(fresh_domain()) as context:
        source = Node('source', context=context)
        publishers = {n: source.create_publisher(String, n, qos.RELIABLE) for n in STRINGS}
        clock = source.create_publisher(Clock, '/clock', qos.RELIABLE)
        recorders = {
            'stack': RecorderNode(context=context, parameter_overrides=[
                Parameter('output', value=str(tmp_path / 'stack')),
                Parameter('discovery_period', value=0.1)]),
            'all': RecorderNode(context=context, parameter_overrides=[
                Parameter('output', value=str(tmp_path / 'all')),
                Parameter('all_topics', value=True), Parameter('exclude', value='^/test/skip'),
                Parameter('discovery_period', value=0.1),
                Parameter('use_sim_time', value=True)])}
        executor = SingleThreadedExecutor(context=context)
        for node in (source, *recorders.values()):
            executor.add_node(node)
        expected = {'stack': {'/scan/front', '/clock'},
                    'all': {'/test/keep', '/other', '/scan/front', '/reff/graph', '/clock'}}
        assert spin_until(executor, lambda: all(
            expected[k] <= set(r._channels) for k, r in recorders.items()))
        listeners = {'/test/keep': 1, '/test/skip/one': 0, '/other': 1, '/scan/front': 2,
                     '/reff/graph': 1}
        assert spin_until(executor, lambda: all(
            publishers[n].get_subscription_count() == c for n, c in listeners.items()))
        # use_sim_time: the recorder's clock is /clock, so the bag's times are simulated.
        sim_ns = 1234 * 10**9 + 5678
        clock.publish(Clock(clock=ns_to_time(sim_ns)))
        assert spin_until(executor, lambda: recorders['all'].get_clock().now().nanoseconds
                          == sim_ns)
        for name, publisher in publishers.items():
            publisher.publish(String(data=name))

        def written(recorder: RecorderNode, topic: str) -> int:
            return recorder.writer.topics[recorder._channels[topic]].message_count

        assert spin_until(executor, lambda: all(
            written(recorders['all'], t) == 1 for t in listeners if listeners[t])
            and written(recorders['stack'], '/scan/front') == 1)
        topics = {k: set(r._channels) for k, r in recorders.items()}
        for recorder in recorders.values():
            recorder.destroy_node()
    # Default: the stack's topics only, never reff/graph. all_topics: every topic (the
    # nodes' /rosout and /parameter_events too) but what exclude matches.
    assert topics['stack'] == {'/scan/front', '/clock'}
    assert expected['all'] <= topics['all'] and not any('/test/skip' in t for t in topics['all'])
    assert topics['all'] - expected['all'] <= {'/rosout', '/parameter_events'}
    times = {m.topic: m.log_time_ns for m in BagReader(tmp_path / 'all').messages()
             if m.topic != '/clock' and m.topic in expected['all']}
    assert set(times) == {'/test/keep', '/other', '/scan/front', '/reff/graph'}
    assert set(times.values()) == {sim_ns}
    stack_times = [m.log_time_ns for m in BagReader(tmp_path / 'stack').messages()
                   if m.topic == '/scan/front']
    assert len(stack_times) == 1 and abs(stack_times[0] - time.time_ns()) < 600 * 10**9


# ---------------------------------------------------------------- player_node


def two_topic_bag(folder: Path) -> Path:
    """/test/reliable (recorded reliable, kept for late joiners) and /test/best (best effort).

    Five messages each, 50 ms apart.
    """
    with BagWriter(folder) as writer:
        channels = {'/test/reliable': writer.add_topic('/test/reliable', 'std_msgs/msg/String',
                                                       [profile_to_dict(qos.LOCKSTEP)]),
                    '/test/best': writer.add_topic('/test/best', 'std_msgs/msg/String',
                                                   [profile_to_dict(qos.SENSOR)])}
        for k in range(5):
            for topic, channel in channels.items():
                writer.write(channel, serialize_message(String(data=f'{topic} {k}')),
                             10**9 + k * 50_000_000)
    return folder


def log_time(line: str) -> float:
    """Return the wall time (s) of a ROS log line."""
    return float(re.search(r'\[(\d+\.\d+)\]', line).group(1))


def test_player_offers_the_recorded_qos_or_the_override(tmp_path):
    bag = two_topic_bag(tmp_path / 'two')
    reliable, best = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
    topics = ('/test/reliable', '/test/best')
    domain = fresh_domain()
    for override, expected in (('', (reliable, best)), ('reliable', (reliable, reliable)),
                               ('best_effort', (best, best))):
        with ros_context(domain) as context:
            probe = Node('probe', context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(probe)
            # The player waits for a subscriber on each topic: the probe reads the QoS the
            # publishers offer first, then subscribes, and the player plays.
            player = start(domain, 'reff_bags.player_node', f'bag:={bag}',
                           f"qos_override:='{override}'", 'wait_for_subscribers:=true',
                           'wait_timeout:=60.0')
            try:
                def offered() -> list:
                    found = [probe.get_publishers_info_by_topic(t) for t in topics]
                    return [i[0].qos_profile.reliability for i in found if i]

                spin_until(executor, lambda: len(offered()) == 2 or player.poll() is not None,
                           60.0)
                assert tuple(offered()) == expected, (override, offered())
                heard = []
                for topic in topics:
                    probe.create_subscription(String, topic, heard.append, qos.SENSOR)
                assert spin_until(executor, lambda: player.poll() is not None, 60.0)
                output = finish(player)
            finally:
                if player.poll() is None:
                    player.kill()
                    player.communicate(timeout=10)
        assert player.returncode == 0 and 'played 10 messages' in output, output
        assert 'without subscribers' not in output
    refused = start(domain, 'reff_bags.player_node', f'bag:={bag}', 'qos_override:=fast')
    output = finish(refused, 60.0)
    assert refused.returncode == 2
    assert "qos_override must be '', 'reliable' or 'best_effort', got 'fast'" in output


def play_listening(bag: Path, *parameters: str, expect: int = 5
                   ) -> tuple[str, list[tuple[int, str]]]:
    """Play ``bag`` to a probe on /test/reliable; return the output and (publish ns, data)."""
    domain = fresh_domain()
    with ros_context(domain) as context:
        probe = Node('probe', context=context)
        heard = []
        probe.create_subscription(
            String, '/test/reliable',
            lambda m, info: heard.append((info['source_timestamp'], m.data)), qos.LOCKSTEP)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        player = start(domain, 'reff_bags.player_node', f'bag:={bag}', *parameters)
        try:
            assert spin_until(executor, lambda: player.poll() is not None, 60.0)
            if expect:
                spin_until(executor, lambda: len(heard) == expect, 5.0)
            output = finish(player)
        finally:
            if player.poll() is None:
                player.kill()
                player.communicate(timeout=10)
    assert player.returncode == 0, output
    return output, heard


def test_player_delay_holds_the_first_message_back(tmp_path):
    bag = two_topic_bag(tmp_path / 'two')
    output, heard = play_listening(bag, 'delay:=3.0', "topics:=['/test/reliable']",
                                   'wait_for_subscribers:=true')
    # The player waits for the probe to acknowledge every message before it exits.
    assert [d for _, d in heard] == [f'/test/reliable {k}' for k in range(5)]
    # The player says 'playing' once its publishers exist; it publishes the first message
    # (the sample's own source time) no sooner than the 3 s delay after that.
    playing = next(line for line in output.splitlines() if 'topics at 1x' in line)
    assert heard[0][0] * 1e-9 - log_time(playing) >= 3.0, output
    # Then the bag's own spacing, 50 ms apart.
    gaps = [(b - a) * 1e-9 for (a, _), (b, _) in zip(heard, heard[1:])]
    assert all(gap >= 0.045 for gap in gaps), gaps
    assert 'played 5 messages' in output


def test_wait_timeout_bounds_the_wait_for_subscribers(tmp_path):
    bag = two_topic_bag(tmp_path / 'two')
    # Nobody subscribes to /test/best: after wait_timeout the player warns and plays.
    output, _ = play_listening(bag, 'wait_for_subscribers:=true', 'wait_timeout:=0.5',
                               expect=0)
    lines = output.splitlines()
    playing = next(line for line in lines if 'topics at 1x' in line)
    warned = next(line for line in lines
                  if 'playing without subscribers on /test/best' in line)
    waited = log_time(warned) - log_time(playing)
    assert 0.5 <= waited < 3.0, output  # the 0.5 s asked for, not the default 10 s
    # (/test/reliable is named too when the probe was not matched yet.) Then all 10 play.
    assert 'played 10 messages' in output


STALLING_SUBSCRIBER = """
import os, signal
import rclpy
from std_msgs.msg import String
from reff_ros import qos
rclpy.init()
node = rclpy.create_node('stalling')
def stall(message):
    print('heard', message.data, flush=True)
    os.kill(os.getpid(), signal.SIGSTOP)  # the whole process, DDS threads too: no more acks
node.create_subscription(String, '/test/reliable', stall, qos.LOCKSTEP)
rclpy.spin(node)
"""


def slow_bag(folder: Path) -> Path:
    """Ten /test/reliable messages 500 ms apart: a subscriber stalls long before the last."""
    with BagWriter(folder) as writer:
        channel = writer.add_topic('/test/reliable', 'std_msgs/msg/String',
                                   [profile_to_dict(qos.LOCKSTEP)])
        for k in range(10):
            writer.write(channel, serialize_message(String(data=f'/test/reliable {k}')),
                         10**9 + k * 500_000_000)
    return folder


@contextmanager
def playing_to_a_stalling_subscriber(tmp_path: Path, ack_timeout: float):
    """Yield (player, heard): the slow bag played to a subscriber that stalls on its first message.

    ``heard`` gets the subscriber's output once both processes are gone.
    """
    domain = fresh_domain()
    subscriber = subprocess.Popen([sys.executable, '-c', STALLING_SUBSCRIBER],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
    heard = []
    player = None
    try:
        player = start(domain, 'reff_bags.player_node', f'bag:={slow_bag(tmp_path / "slow")}',
                       'wait_for_subscribers:=true', 'wait_timeout:=60.0',
                       f'ack_timeout:={ack_timeout}')
        yield player, heard
    finally:
        if player is not None and player.poll() is None:
            player.kill()
            player.communicate(timeout=10)
        subscriber.kill()
        heard.append(subscriber.communicate(timeout=10)[0])


def test_ack_timeout_bounds_the_wait_for_a_subscriber_that_stopped_acknowledging(tmp_path):
    with playing_to_a_stalling_subscriber(tmp_path, 1.5) as (player, heard):
        output = finish(player, 90.0)
    assert 'heard /test/reliable' in heard[0], heard
    assert player.returncode == 0, output
    lines = output.splitlines()
    played = next(line for line in lines if 'played 10 messages' in line)
    warned = next(line for line in lines if 'not acknowledged by every subscriber within '
                  '1.5 s: /test/reliable' in line)
    # The last message was published at least 4.5 s after the first reached the subscriber;
    # the player gave up 1.5 s after it, then said what it played.
    first = next(line for line in lines if 'topics at 1x' in line)
    assert log_time(warned) - log_time(first) >= 1.5 + 4.5, output
    assert log_time(played) >= log_time(warned)


def test_ctrl_c_ends_the_wait_for_acknowledgements_and_the_player_still_reports(tmp_path):
    with playing_to_a_stalling_subscriber(tmp_path, 120.0) as (player, _):
        lines = []
        for line in player.stdout:  # until the player says it is waiting
            lines.append(line)
            if 'for every subscriber to acknowledge /test/reliable' in line:
                break
        asked = time.monotonic()
        player.send_signal(signal.SIGINT)
        output = ''.join(lines) + finish(player, 60.0)
        ended = time.monotonic() - asked
    assert 'waiting up to 1' in output, output  # 120 s less what the loop took
    assert player.returncode == 0 and 'played 10 messages' in output, output
    assert 'not acknowledged' not in output
    assert ended < 30.0, output  # the stop ends the wait, not the 120 s ack_timeout
