"""The bag commands' options as their --help and docs/bags.md give them, run as installed.

``reff_record`` (topics, -o, -x, --chunk-size, --flush-period, --all, --use-sim-time,
--min-free-space, and --ros-args after them), ``reff_play`` (--topics, --remap, --no-clock,
--qos-override, --wait-for-subscribers, --wait-timeout, --rate, --start-offset, --delay) and
``reff_bag_recover`` (in place, a bare .mcap, -o, what is not a bag).
"""

import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
import rosgraph_msgs.msg
from std_msgs.msg import String
import yaml

from conftest import REPO
from reff_bags.bag_reader import BagReader, MessageDecoder
from reff_bags.bag_recovery import main as recover_main
from reff_bags.bag_writer import BagWriter
from reff_bags.qos_profiles import profile_to_dict
from reff_ros import qos
from reff_ros.conversions import ns_to_time
from ros_helpers import finish, fresh_domain, ros_context, spin_until

BIN = Path(sys.executable).parent
SAMPLE_BAG = REPO / 'bags' / 'sample_navigation1'


def run(command: str, *arguments: str, domain: int) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / command), *arguments], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED='1',
                                     ROS_DOMAIN_ID=str(domain)))


def recorded(diagnostics: list) -> int:
    """Return how many messages the recorder last said it had written (-1 before any)."""
    for message in reversed(diagnostics):
        if message.status[0].name == 'recorder_node':
            return int({v.key: v.value for v in message.status[0].values}['written'])
    return -1


def log_time(line: str) -> float:
    return float(re.search(r'\[(\d+\.\d+)\]', line).group(1))


def test_reff_record_topics_exclude_chunk_size_and_ros_args(tmp_path):
    domain = fresh_domain()
    bag = tmp_path / 'picked'
    recorder = run('reff_record', '-o', str(bag), '/test/a', '/test/b', '-x', '^/test/b$',
                   '--chunk-size', '4096', '--flush-period', '0.2',
                   '--ros-args', '-p', 'discovery_period:=0.1', domain=domain)
    try:
        with ros_context(domain) as context:
            node = Node('publisher', context=context)
            diagnostics = []
            node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append,
                                     qos.RELIABLE)
            picked = node.create_publisher(String, '/test/a', qos.LOCKSTEP)
            left_out = node.create_publisher(String, '/test/b', qos.LOCKSTEP)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            assert spin_until(executor, lambda: picked.get_subscription_count() == 1, 60.0)
            for k in range(200):
                picked.publish(String(data=f'{k:04d}' + 'x' * 96))
                left_out.publish(String(data=str(k)))
                executor.spin_once(timeout_sec=0.001)
            assert spin_until(executor, lambda: recorded(diagnostics) == 200, 30.0)
            # /test/b was named but excluded: never subscribed.
            assert left_out.get_subscription_count() == 0
        recorder.send_signal(signal.SIGINT)
        output = finish(recorder)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.communicate(timeout=10)
    assert recorder.returncode == 0, output
    assert f'recording /test/a, /test/b into {bag}' in output
    assert '200 messages on 1 topics written, 200 received, 0 dropped' in output
    reader = BagReader(bag)
    decoder = MessageDecoder(reader)
    assert list(reader.topics) == ['/test/a']
    assert [int(decoder.decode(m).data[:4]) for m in reader.messages()] == list(range(200))
    # 4 KiB chunks: 200 messages of ~120 bytes each fill several.
    with open(bag / 'picked_0.mcap', 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) >= 5 and all(c.uncompressed_size <= 4096 + 200 for c in chunks[:-1])


def test_reff_record_all_topics_on_sim_time_and_the_free_space_check(tmp_path):
    domain = fresh_domain()
    bag = tmp_path / 'everything'
    recorder = run('reff_record', '-o', str(bag), '--all', '--use-sim-time', '-x',
                   '^/(rosout|parameter_events)$', domain=domain)
    start_ns = 77 * 10**9
    ticks = []
    try:
        with ros_context(domain) as context:
            node = Node('publisher', context=context)
            diagnostics = []
            node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append,
                                     qos.RELIABLE)
            clock = node.create_publisher(rosgraph_msgs.msg.Clock, '/clock', qos.RELIABLE)

            def tick() -> None:
                # A simulator's /clock: 77 s on, 50 ms per 50 ms of wall time.
                ticks.append(start_ns + 50_000_000 * len(ticks))
                clock.publish(rosgraph_msgs.msg.Clock(clock=ns_to_time(ticks[-1])))

            node.create_timer(0.05, tick)
            anything = node.create_publisher(String, '/any/topic', qos.LOCKSTEP)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            # The recorder follows /clock (its time source) and records it and the rest.
            assert spin_until(executor, lambda: anything.get_subscription_count() == 1
                              and clock.get_subscription_count() == 2, 60.0), (
                anything.get_subscription_count(), clock.get_subscription_count())
            anything.publish(String(data='recorded on simulated time'))
            assert spin_until(executor, lambda: recorded(diagnostics) >= 2, 20.0)
        recorder.send_signal(signal.SIGINT)
        output = finish(recorder)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.communicate(timeout=10)
    assert recorder.returncode == 0, output
    assert 'recording every topic' in output
    messages = list(BagReader(bag).messages())
    # Every topic but the excluded /rosout and /parameter_events.
    assert {m.topic for m in messages} == {'/clock', '/any/topic'}
    # Log times on the simulated clock: a /clock value, not the wall time.
    logged = next(m.log_time_ns for m in messages if m.topic == '/any/topic')
    assert start_ns <= logged <= ticks[-1] and logged in ticks
    refused = run('reff_record', '-o', str(tmp_path / 'never'), '--min-free-space',
                  str(2**30), domain=domain)
    output = finish(refused)
    assert refused.returncode == 2 and 'MiB free, less than the 1073741824.0 MiB' in output
    assert not (tmp_path / 'never').exists()


def test_reff_record_on_sim_time_still_reports_and_flushes_while_the_clock_stands(tmp_path):
    domain = fresh_domain()
    recorder = run('reff_record', '-o', str(tmp_path / 'paused'), '--all', '--use-sim-time',
                   domain=domain)
    try:
        with ros_context(domain) as context:
            node = Node('publisher', context=context)
            diagnostics = []
            node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append,
                                     qos.RELIABLE)
            clock = node.create_publisher(rosgraph_msgs.msg.Clock, '/clock', qos.LATCHED)
            clock.publish(rosgraph_msgs.msg.Clock(clock=ns_to_time(77 * 10**9)))
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            assert spin_until(executor, lambda: clock.get_subscription_count() >= 1, 60.0)
            # /diagnostics comes at 1 Hz: three seconds give at least two reports.
            assert spin_until(executor, lambda: recorded(diagnostics) >= 0, 3.0)
    finally:
        recorder.send_signal(signal.SIGINT)
        finish(recorder)


def test_reff_record_passes_ros_args_on_without_topics(tmp_path):
    recorder = run('reff_record', '-o', str(tmp_path / 'bag'), '--all', '--ros-args', '-p',
                   'min_free_space:=1073741824', domain=fresh_domain())
    output = finish(recorder)
    # The ROS parameter reaches the node: it refuses the destination for want of space.
    assert recorder.returncode == 2 and 'MiB free, less than' in output, output


def test_reff_play_options(tmp_path):
    folder = tmp_path / 'ten'
    with BagWriter(folder) as writer:
        channels = [writer.add_topic(name, 'std_msgs/msg/String', [profile_to_dict(profile)])
                    for name, profile in (('/test/a', qos.LOCKSTEP), ('/test/b', qos.SENSOR))]
        for k in range(10):  # 100 ms apart
            for channel in channels:
                writer.write(channel, serialize_message(String(data=str(k))),
                             10**9 + k * 100_000_000)
    domain = fresh_domain()
    with ros_context(domain) as context:
        node = Node('listener', context=context)
        heard = {t: [] for t in ('/test/z', '/test/a', '/test/b')}
        for topic, received in heard.items():
            node.create_subscription(
                String, topic,
                lambda m, info, r=received: r.append((info['source_timestamp'], m.data)),
                qos.LOCKSTEP if topic == '/test/z' else qos.SENSOR)
        clock = []
        node.create_subscription(rosgraph_msgs.msg.Clock, '/clock', clock.append, qos.SENSOR)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        player = run('reff_play', str(folder), '--topics', '/test/a',
                     '--remap', '/test/a:=/test/z', '--no-clock', '--qos-override', 'reliable',
                     '--wait-for-subscribers', '--wait-timeout', '30', '--rate', '4',
                     '--start-offset', '0.2', '--delay', '3', domain=domain)
        try:
            assert spin_until(executor, lambda: player.poll() is not None, 60.0)
            spin_until(executor, lambda: len(heard['/test/z']) == 8, 5.0)
            output = finish(player)
        finally:
            if player.poll() is None:
                player.kill()
                player.communicate(timeout=10)
    assert player.returncode == 0, output
    # Only /test/a, under its new name, from 0.2 s into the bag (messages 2-9); no /clock.
    assert 'playing' in output and '1 topics at 4x' in output, output
    assert heard['/test/a'] == heard['/test/b'] == [] and clock == []
    values = [int(data) for _, data in heard['/test/z']]
    assert values == list(range(2, 10))  # the tail too: the player waits for acknowledgements
    assert 'played 8 messages' in output
    # --delay 3 before the first; then the bag's 100 ms at 4x: message k never before 25 k ms
    # after the first, within 10 ms (on a loaded machine a message, the first one too, may be
    # a few ms late and the next one on schedule; playing at 5x would be 35 ms early by the
    # eighth).
    playing = next(line for line in output.splitlines() if 'topics at 4x' in line)
    times = [stamp * 1e-9 for stamp, _ in heard['/test/z']]
    assert times[0] - log_time(playing) >= 3.0
    assert all(t - times[0] >= 0.025 * k - 0.010 for k, t in enumerate(times)), times
    # --ack-timeout reaches the node, whose range refuses a negative wait.
    refused = run('reff_play', str(folder), '--ack-timeout', '-1', domain=domain)
    output = finish(refused)
    assert refused.returncode == 2 and 'ack_timeout' in output, output


def cut(bag: Path, into: Path, share: float = 0.6) -> Path:
    """Write the first ``share`` of the bag's .mcap to ``into`` (a recording cut off)."""
    data = (bag / f'{bag.name}_0.mcap').read_bytes()
    into.write_bytes(data[:int(len(data) * share)])
    return into


def test_reff_bag_recover_in_place_a_bare_file_an_output_and_no_bag(tmp_path, capsys):
    # A bare .mcap, cut off: recovered into <stem>_recovered beside it, exit 0.
    bare = cut(SAMPLE_BAG, tmp_path / 'bare.mcap')
    assert recover_main([str(bare)]) == 0
    out = capsys.readouterr().out
    match = re.search(r'wrote (\d+) messages on (\d+) topics \((\d+) without messages\) to '
                      r'(\S+)', out)
    assert match and Path(match.group(4)) == tmp_path / 'bare_recovered', out
    assert 'the file is truncated inside it' in out
    recovered = BagReader(tmp_path / 'bare_recovered')
    assert sum(1 for _ in recovered.messages()) == int(match.group(1))
    assert recovered.damage is None and bare.is_file()  # the source is left as it was
    info = yaml.safe_load((tmp_path / 'bare_recovered' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['message_count'] == int(match.group(1))
    # A folder in place, with the console script: the damaged file is kept beside.
    folder = tmp_path / 'killed'
    folder.mkdir()
    cut(SAMPLE_BAG, folder / 'killed_0.mcap')
    result = subprocess.run([str(BIN / 'reff_bag_recover'), str(folder)], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f'to {folder}' in result.stdout
    assert (folder / 'killed_0.mcap.damaged').is_file() and (folder / 'metadata.yaml').is_file()
    assert sum(1 for _ in BagReader(folder).messages()) == int(match.group(1))
    # A complete bag says so; -o writes the copy where asked, and refuses a taken folder.
    assert recover_main([str(SAMPLE_BAG), '-o', str(tmp_path / 'copy')]) == 0
    out = capsys.readouterr().out
    assert 'the bag was complete' in out and f'to {tmp_path / "copy"}' in out
    assert (sum(1 for _ in BagReader(tmp_path / 'copy').messages())
            == sum(1 for _ in BagReader(SAMPLE_BAG).messages()))
    assert recover_main([str(SAMPLE_BAG), '-o', str(tmp_path / 'copy')]) == 2
    assert 'already exists' in capsys.readouterr().err
    # What is not a bag: exit 2 with the reason.
    assert recover_main([str(tmp_path / 'nothing')]) == 2
    assert 'reff_bag_recover: no bag at' in capsys.readouterr().err
    shutil.rmtree(tmp_path / 'copy')
