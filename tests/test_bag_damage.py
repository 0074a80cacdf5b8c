"""Damaged bags: every reader skips a damaged chunk, keeps every intact one, says what it lost."""

import json
import os
from pathlib import Path
import random
import re
import shutil
import signal
import struct
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk, StreamReader
from mcap.writer import CompressionType, Writer
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import Imu, LaserScan
from std_msgs.msg import String
import yaml

from conftest import REPO
from reff_bags import bag_evaluation, bag_info, bag_metrics
from reff_bags import scan_trace
from reff_bags.bag_reader import BagReader
from reff_bags.bag_recovery import main as recover_main
from reff_bags.bag_writer import BagWriter
from reff_bags.message_definitions import message_definition
from reff_bags.qos_profiles import profile_to_dict
from reff_ros import qos

STEPS = 830
"""Each step writes a scan, an IMU reading and a step record: 2490 messages in 30 chunks."""
CHUNK_SIZE = 16 * 1024
TOPICS = ['/scan/goal', '/imu/data_raw', '/reff/step', '/goal_point']
EMPTY_TOPIC = '/goal_point'
MIDDLE = 15
SAMPLE_BAG = REPO / 'bags' / 'sample_navigation1'


def write_stack_like_bag(folder: Path) -> Path:
    """Write a bag of small chunks with three busy topics and one that never gets a message."""
    with BagWriter(folder, chunk_size=CHUNK_SIZE) as writer:
        scans = writer.add_topic('/scan/goal', 'sensor_msgs/msg/LaserScan',
                                 [profile_to_dict(qos.SENSOR)])
        imu = writer.add_topic('/imu/data_raw', 'sensor_msgs/msg/Imu',
                               [profile_to_dict(qos.LOCKSTEP)])
        steps = writer.add_topic('/reff/step', 'diagnostic_msgs/msg/DiagnosticArray',
                                 [profile_to_dict(qos.RELIABLE)])
        writer.add_topic(EMPTY_TOPIC, 'geometry_msgs/msg/PointStamped',
                         [profile_to_dict(qos.RELIABLE)])
        for k in range(STEPS):
            t = 1_000_000_000 + k * 20_000_000
            scan = LaserScan(angle_min=-1.0, angle_increment=0.5, range_min=0.1,
                             range_max=3.0, ranges=[1.0, 2.0, 0.5 + (k % 7) * 0.1, 3.0, 0.25])
            scan.header.stamp.sec, scan.header.frame_id = k, 'base_scan'
            writer.write(scans, serialize_message(scan), t)
            reading = Imu()
            reading.linear_acceleration.z = 9.81 + k
            writer.write(imu, serialize_message(reading), t)
            status = DiagnosticStatus(name='reff/step',
                                      values=[KeyValue(key='step', value=str(k))])
            writer.write(steps, serialize_message(DiagnosticArray(status=[status])), t)
    return folder


def chunk_layout(path: Path) -> list[tuple[int, int, list[tuple[str, int, bytes]]]]:
    """Return (offset, length, messages) of each chunk, read by the mcap library itself."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
        stream.seek(0)
        chunks = [r for r in StreamReader(stream, emit_chunks=True).records
                  if isinstance(r, Chunk)]
    topics = {c.id: c.topic for c in summary.channels.values()}
    layout = []
    for index, chunk in zip(sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset),
                            chunks):
        messages = [(topics[r.channel_id], r.log_time, r.data)
                    for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
        layout.append((index.chunk_start_offset, index.chunk_length, messages))
    return layout


@pytest.fixture(scope='module')
def intact(tmp_path_factory) -> tuple[Path, list]:
    """Return the intact bag and its chunks (offset, length, messages)."""
    folder = write_stack_like_bag(tmp_path_factory.mktemp('intact') / 'run')
    layout = chunk_layout(folder / 'run_0.mcap')
    assert len(layout) == 30 and sum(len(c[2]) for c in layout) == 3 * STEPS
    return folder, layout


def damaged_copy(intact: tuple[Path, list], destination: Path, how: str,
                 cut_last: bool = False) -> tuple[Path, list]:
    """Copy the bag, damage chunk MIDDLE and return the copy and its intact chunks' messages.

    ``how``: 'flip' (one byte), 'random_4k' (4 KiB of random bytes) or 'none'; with
    ``cut_last`` the file also ends halfway through its last chunk, as a killed recorder's.
    """
    folder, layout = intact
    shutil.copytree(folder, destination)
    path = destination / 'run_0.mcap'
    data = bytearray(path.read_bytes())
    offset, length, _ = layout[MIDDLE]
    # Inside the chunk's records, well past its header (the header is 45 bytes).
    if how == 'flip':
        data[offset + length // 2] ^= 0x01
    elif how == 'random_4k':
        start = offset + 200
        assert start + 4096 < offset + length
        data[start:start + 4096] = random.Random(4).randbytes(4096)
    if cut_last:
        last_offset, last_length, _ = layout[-1]
        data = data[:last_offset + last_length // 2]
        (destination / 'metadata.yaml').unlink()  # a killed recorder writes none
    path.write_bytes(bytes(data))
    lost = {MIDDLE} if how != 'none' else set()
    if cut_last:
        lost.add(len(layout) - 1)
    keep = [m for i, (_, _, messages) in enumerate(layout) if i not in lost for m in messages]
    return destination, keep


@pytest.mark.parametrize('how', ['flip', 'random_4k'])
@pytest.mark.parametrize('cut_last', [False, True], ids=['finished', 'unfinished'])
def test_a_damaged_middle_chunk_loses_only_its_own_messages(
        intact, tmp_path, capsys, how, cut_last):
    folder, layout = intact
    bag, keep = damaged_copy(intact, tmp_path / 'run', how, cut_last)
    lost = len(layout[MIDDLE][2])
    reader = BagReader(bag)
    read = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
    assert read == keep
    assert len(read) == 3 * STEPS - lost - (len(layout[-1][2]) if cut_last else 0)
    middle = reader.losses[0]
    assert (middle.offset, middle.chunks, middle.messages) == (layout[MIDDLE][0], 1, lost)
    assert f'lost 1 chunk ({lost} messages) at offset {layout[MIDDLE][0]}: CRC mismatch' in (
        reader.damage)
    if cut_last:
        assert len(reader.losses) == 2 and reader.losses[1].cut_off
        assert reader.losses[1].offset == layout[-1][0]
    else:
        assert len(reader.losses) == 1 and reader.messages_lost == lost
        assert f'read {len(keep)} messages, lost 1 chunk ({lost} messages)' in reader.damage
    assert bag_info.main([str(bag)]) == 1
    captured = capsys.readouterr()
    assert f'messages:  {len(keep)}' in captured.out
    assert f'lost 1 chunk ({lost} messages) at offset {layout[MIDDLE][0]}' in captured.err


def test_recover_keeps_every_intact_chunk_and_every_topic_and_exits_1(
        intact, tmp_path, capsys):
    folder, layout = intact
    bag, keep = damaged_copy(intact, tmp_path / 'run', 'random_4k')
    lost = len(layout[MIDDLE][2])
    assert recover_main([str(bag)]) == 1
    captured = capsys.readouterr()
    assert (f'lost 1 chunk ({lost} messages) at offset {layout[MIDDLE][0]}: CRC mismatch'
            in captured.out)
    assert f'wrote {3 * STEPS - lost} messages on 4 topics (1 without messages)' in captured.out
    assert f'lost 1 chunk ({lost} messages) in all' in captured.err
    assert (bag / 'run_0.mcap.damaged').is_file()
    # The mcap library's own reader, with CRCs checked, and rosbags: independent readers.
    with open(bag / 'run_0.mcap', 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        topics = {c.id: c.topic for c in reader.get_summary().channels.values()}
        assert sorted(topics.values()) == sorted(TOPICS)
        assert [(topics[m.channel_id], m.log_time, m.data)
                for _, _, m in reader.iter_messages(log_time_order=False)] == keep
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as theirs:
        assert sorted(c.topic for c in theirs.connections) == sorted(TOPICS)
        assert sum(1 for _ in theirs.messages()) == len(keep)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts == {'/scan/goal': sum(1 for m in keep if m[0] == '/scan/goal'),
                      '/imu/data_raw': sum(1 for m in keep if m[0] == '/imu/data_raw'),
                      '/reff/step': sum(1 for m in keep if m[0] == '/reff/step'),
                      EMPTY_TOPIC: 0}
    assert info['message_count'] == sum(counts.values()) == len(keep)
    assert info['files'][0]['message_count'] == len(keep)
    again = BagReader(bag)
    assert sum(1 for _ in again.messages()) == len(keep) and again.damage is None


def test_an_unfinished_last_chunk_recovers_with_exit_0_naming_the_cut_off(
        intact, tmp_path, capsys):
    folder, layout = intact
    bag, keep = damaged_copy(intact, tmp_path / 'run', 'none', cut_last=True)
    assert recover_main([str(bag), '-o', str(tmp_path / 'out')]) == 0
    out = capsys.readouterr().out
    assert (f'lost 1 chunk (messages unknown) at offset {layout[-1][0]}: the file is truncated '
            'inside it' in out and 'unfinished last chunk' in out)
    assert f'wrote {len(keep)} messages on 4 topics (1 without messages)' in out
    with AnyReader([tmp_path / 'out'],
                   default_typestore=get_typestore(Stores.ROS2_JAZZY)) as theirs:
        assert sorted(c.topic for c in theirs.connections) == sorted(TOPICS)
        assert sum(1 for _ in theirs.messages()) == len(keep) == 3 * STEPS - len(layout[-1][2])


def test_a_damaged_and_unfinished_recording_exits_1(intact, tmp_path, capsys):
    folder, layout = intact
    bag, keep = damaged_copy(intact, tmp_path / 'run', 'flip', cut_last=True)
    assert recover_main([str(bag)]) == 1
    captured = capsys.readouterr()
    lost = len(layout[MIDDLE][2])
    assert f'lost 1 chunk ({lost} messages) at offset {layout[MIDDLE][0]}' in captured.out
    assert 'unfinished last chunk' in captured.out
    assert f'wrote {len(keep)} messages' in captured.out


@pytest.mark.parametrize('cut_last', [False, True], ids=['finished', 'unfinished'])
def test_scan_trace_skips_the_damaged_chunk(intact, tmp_path, capsys, cut_last):
    folder, layout = intact
    bag, keep = damaged_copy(intact, tmp_path / 'run', 'flip', cut_last)
    lost = len(layout[MIDDLE][2])
    # The folder, with its metadata.yaml or (a killed recording) without it, and its file.
    for path in (bag, bag / 'run_0.mcap'):
        assert scan_trace.main([str(path), '--every', '1000']) == 1
        captured = capsys.readouterr()
        scans = sum(1 for m in keep if m[0] == '/scan/goal')
        assert f'{scans} scans, 0 dropped' in captured.out
        assert (f'lost 1 chunk ({lost} messages) at offset {layout[MIDDLE][0]}: CRC mismatch'
                in captured.err)
        if cut_last:
            assert (f'lost 1 chunk (messages unknown) at offset {layout[-1][0]}: the file is '
                    'truncated inside it' in captured.err)
            assert (f'read {len(keep)} messages, lost 2 chunks ({lost} messages, and an '
                    'unknown number more); run reff_bag_recover on it' in captured.err)
        else:
            assert f'read {len(keep)} messages, lost 1 chunk ({lost} messages)' in captured.err
        assert 'the trace covers every intact chunk' in captured.err


def test_evaluation_uses_every_intact_chunk_and_reports_the_loss(tmp_path, capsys):
    bag = tmp_path / 'sample'
    shutil.copytree(SAMPLE_BAG, bag)
    path = bag / 'sample_navigation1_0.mcap'
    layout = chunk_layout(path)
    offset, length, messages = layout[len(layout) // 2]
    data = bytearray(path.read_bytes())
    data[offset + length // 2] ^= 0x01
    path.write_bytes(bytes(data))
    code = bag_evaluation.main([str(bag), '-o', str(tmp_path / 'report'), '--no-figures'])
    assert code == 1
    assert f'lost 1 chunk ({len(messages)} messages) at offset {offset}' in (
        capsys.readouterr().err)
    document = json.loads((tmp_path / 'report' / 'report.json').read_text())
    assert document['lost_chunks'] == 1 and document['lost_messages'] == len(messages)
    # Steps after the damaged chunk are still evaluated: more than up to the damage.
    intact_steps = bag_metrics.evaluate_bag(SAMPLE_BAG)[0].overall['steps']
    lost_steps = sum(1 for topic, _, _ in messages if topic.endswith('reff/step'))
    assert document['overall']['steps'] == intact_steps - lost_steps


def test_player_plays_past_the_damaged_chunk_and_logs_the_loss(intact, tmp_path):
    folder, layout = intact
    bag, keep = damaged_copy(intact, tmp_path / 'run', 'flip')
    lost = len(layout[MIDDLE][2])
    result = subprocess.run(
        [sys.executable, '-m', 'reff_bags.player_node', '--ros-args', '-p', f'bag:={bag}',
         '-p', 'rate:=1000.0', '-p', 'clock:=false'],
        capture_output=True, text=True, timeout=120, env=dict(os.environ))
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    assert f'lost 1 chunk ({lost} messages) at offset {layout[MIDDLE][0]}' in output
    assert 'playing on' in output
    assert f'played {len(keep)} messages' in output


# --- a damaged length field: the chunk's header, its index and its CRC decide ----------

SMALL_STEPS = 200
"""Two topics, a message on each per step: 400 messages in 6 chunks of 4 KiB."""
DAMAGED = 2
"""The chunk whose length field is damaged: two intact chunks before it, three after."""
COMPRESSIONS = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
                'lz4': CompressionType.LZ4}


def write_small_mcap(path: Path, compression: CompressionType) -> Path:
    """Write a rosbag2-profile .mcap of 400 std_msgs/String messages in 6 chunks."""
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=4096, compression=compression)
        writer.start(profile='ros2', library='reff_bags')
        schema = writer.register_schema(
            name='std_msgs/msg/String', encoding='ros2msg',
            data=message_definition('std_msgs/msg/String').encode('utf-8'))
        channels = [writer.register_channel(topic=topic, message_encoding='cdr',
                                            schema_id=schema, metadata={})
                    for topic in ('/small/a', '/small/b')]
        for k in range(SMALL_STEPS):
            for channel in channels:
                text = String(data=f'message {k} on {channel}')
                writer.add_message(channel_id=channel, log_time=k * 10_000_000,
                                   publish_time=k * 10_000_000, sequence=k,
                                   data=serialize_message(text))
        writer.finish()
    return path


@pytest.fixture(scope='module')
def small(tmp_path_factory) -> dict[str, tuple[bytes, list]]:
    """Return each compression's intact .mcap bytes and its chunks (offset, length, messages)."""
    folder = tmp_path_factory.mktemp('small')
    bags = {}
    for name, compression in COMPRESSIONS.items():
        path = write_small_mcap(folder / f'{name}.mcap', compression)
        layout = chunk_layout(path)
        assert len(layout) == 6 and sum(len(c[2]) for c in layout) == 2 * SMALL_STEPS
        bags[name] = path.read_bytes(), layout
    return bags


def data_end(data: bytes) -> int:
    """Return where the DataEnd record starts: a killed recording's file ends there."""
    summary_start = struct.unpack_from('<Q', data, len(data) - 8 - 20)[0]
    assert data[summary_start - 13] == Opcode.DATA_END
    return summary_start - 13


def records_length_at(data: bytes, offset: int) -> int:
    """Return where the chunk header at ``offset`` holds its records length."""
    (name_length,) = struct.unpack_from('<I', data, offset + 9 + 28)
    return offset + 9 + 32 + name_length


def flip_bit(data: bytearray, at: int, bit: int) -> int:
    """Flip one bit of the uint64 at ``at``; return its new value."""
    value = struct.unpack_from('<Q', data, at)[0] ^ (1 << bit)
    struct.pack_into('<Q', data, at, value)
    return value


def end_as(data: bytearray, layout: list, ending: str) -> bytearray:
    """End the file as a recording would have: finished, killed, or killed mid-chunk.

    'finished': as written; 'killed': no DataEnd, summary or footer; 'cut': killed
    halfway through its last chunk.
    """
    if ending != 'finished':
        data = data[:data_end(data)]
    if ending == 'cut':
        data = data[:layout[-1][0] + layout[-1][1] // 2]
    return data


def read_small(path: Path) -> tuple[BagReader, list]:
    reader = BagReader(path)
    return reader, [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]


@pytest.mark.parametrize('field, bit', [('record', bit) for bit in (0, 3, 13, 14, 22, 40, 63)]
                         + [('header', bit) for bit in (0, 13, 63)])
@pytest.mark.parametrize('ending', ['finished', 'killed', 'cut'])
@pytest.mark.parametrize('compression', list(COMPRESSIONS))
def test_a_flipped_chunk_length_bit_loses_no_intact_chunk(
        small, tmp_path, compression, ending, field, bit):
    intact, layout = small[compression]
    data = bytearray(intact)
    offset, length, _ = layout[DAMAGED]
    value = flip_bit(data, offset + 1 if field == 'record' else records_length_at(data, offset),
                     bit)
    path = tmp_path / 'run_0.mcap'
    path.write_bytes(bytes(end_as(data, layout, ending)))
    reader, read = read_small(path)
    # Every message of every chunk, the damaged length's one too (its CRC vouches for it).
    kept = layout if ending != 'cut' else layout[:-1]
    assert read == [m for _, _, messages in kept for m in messages]
    assert len(read) == (2 * SMALL_STEPS if ending != 'cut' else 2 * SMALL_STEPS - len(
        layout[-1][2]))
    damaged = reader.losses[0]
    assert (damaged.offset, damaged.chunks, damaged.messages, damaged.lost_data) == (
        offset, 0, 0, False)
    if field == 'record':
        why = (f'a chunk record length is damaged ({value} bytes; read by its header, the '
               f'chunk is {length - 9} bytes and intact)')
    else:
        why = (f'a chunk header records length is damaged (read by its record length of '
               f'{length - 9} bytes, the chunk is intact)')
    assert damaged.reason == why
    assert f'damaged records at offset {offset} (no messages lost): {why}' in reader.damage
    if ending == 'cut':
        assert len(reader.losses) == 2 and reader.losses[1].cut_off
        assert reader.losses[1].offset == layout[-1][0]
        assert f'read {len(read)} messages, lost 1 chunk (messages unknown)' in reader.damage
    else:
        assert len(reader.losses) == 1 and reader.messages_lost == reader.chunks_lost == 0
        assert f'read {2 * SMALL_STEPS} messages, lost nothing' in reader.damage


@pytest.mark.parametrize('ending', ['finished', 'killed'])
@pytest.mark.parametrize('compression', list(COMPRESSIONS))
def test_a_flipped_length_bit_in_a_damaged_chunk_loses_that_chunk_only(
        small, tmp_path, compression, ending):
    intact, layout = small[compression]
    data = bytearray(intact)
    offset, length, lost = layout[DAMAGED]
    value = flip_bit(data, offset + 1, 13)
    data[offset + length - 20] ^= 0x10  # and its records (compressed or not) too
    path = tmp_path / 'run_0.mcap'
    path.write_bytes(bytes(end_as(data, layout, ending)))
    reader, read = read_small(path)
    assert read == [m for i, (_, _, messages) in enumerate(layout) if i != DAMAGED
                    for m in messages]
    assert len(read) == 2 * SMALL_STEPS - len(lost)
    assert len(reader.losses) == 1
    loss = reader.losses[0]
    # The chunk index, or the message index records after the chunk, count its messages.
    assert (loss.offset, loss.chunks, loss.messages) == (offset, 1, len(lost))
    why = ('the chunk header is damaged' if ending == 'finished' else
           f'the chunk record length ({value} bytes) and its header disagree, and it decodes '
           'to neither end')
    assert loss.reason == why
    assert f'lost 1 chunk ({len(lost)} messages) at offset {offset}: {why}' in reader.damage


@pytest.mark.parametrize('bit', [0, 1, 2, 3])
@pytest.mark.parametrize('ending', ['finished', 'killed'])
@pytest.mark.parametrize('compression', list(COMPRESSIONS))
def test_a_flipped_chunk_opcode_bit_loses_nothing(small, tmp_path, compression, ending, bit):
    # 0x06 becomes a message index, a channel, a footer or a summary offset record.
    intact, layout = small[compression]
    data = bytearray(intact)
    offset = layout[DAMAGED][0]
    data[offset] ^= 1 << bit
    path = tmp_path / 'run_0.mcap'
    path.write_bytes(bytes(end_as(data, layout, ending)))
    reader, read = read_small(path)
    assert read == [m for _, _, messages in layout for m in messages]
    assert len(reader.losses) == 1
    loss = reader.losses[0]
    assert (loss.offset, loss.chunks, loss.messages) == (offset, 0, 0)
    assert loss.reason == (f'a chunk opcode is damaged (0x{Opcode.CHUNK ^ (1 << bit):02x}; '
                           'read as a chunk, it is intact)')


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_a_killed_recording_with_a_damaged_chunk_length_recovers_every_message(
        small, tmp_path, capsys, compression):
    intact, layout = small[compression]
    data = bytearray(intact)
    offset = layout[DAMAGED][0]
    flip_bit(data, offset + 1, 13)
    path = tmp_path / 'run_0.mcap'
    path.write_bytes(bytes(end_as(data, layout, 'killed')))
    assert recover_main([str(path)]) == 0
    out = capsys.readouterr().out
    assert f'damaged records at offset {offset} (no messages lost): a chunk record length' in out
    assert 'wrote 400 messages on 2 topics (0 without messages)' in out
    with open(tmp_path / 'run_0_recovered' / 'run_0_recovered_0.mcap', 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        topics = {c.id: c.topic for c in reader.get_summary().channels.values()}
        assert [(topics[m.channel_id], m.log_time, m.data)
                for _, _, m in reader.iter_messages(log_time_order=False)] == [
            m for _, _, messages in layout for m in messages]


def test_player_loops_a_damaged_bag_skipping_the_damaged_chunk_each_pass(intact, tmp_path):
    folder, layout = intact
    bag, keep = damaged_copy(intact, tmp_path / 'run', 'flip')
    lost = len(layout[MIDDLE][2])
    player = subprocess.Popen(
        [sys.executable, '-m', 'reff_bags.player_node', '--ros-args', '-p', f'bag:={bag}',
         '-p', 'rate:=1000.0', '-p', 'clock:=false', '-p', 'loop:=true'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED='1'))
    lines = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and player.poll() is None:
            lines.append(player.stdout.readline())
            if 'pass 3: ' in lines[-1]:
                break
        player.send_signal(signal.SIGINT)
        rest, _ = player.communicate(timeout=30)
    finally:
        if player.poll() is None:
            player.kill()
            player.communicate()
    output = ''.join(lines) + rest
    assert player.returncode == 1, output
    # Each pass plays every intact message and skips the damaged chunk again ...
    for k in (1, 2, 3):
        assert (f'pass {k}: played {len(keep)} messages, skipped what is damaged (lost 1 chunk '
                f'({lost} messages)); starting over') in output, output
    # ... and the loss is warned about once in all, on the first pass.
    where = f'lost 1 chunk ({lost} messages) at offset {layout[MIDDLE][0]}: CRC mismatch'
    assert sum(1 for line in output.splitlines() if where in line and 'playing on' in line) == 1
    final = [line for line in output.splitlines() if ' passes; ' in line]
    assert len(final) == 1 and where in final[0], output
    played, passes = map(int, re.search(r'played (\d+) messages in (\d+) passes',
                                        final[0]).groups())
    assert passes >= 3 and passes * len(keep) <= played < (passes + 1) * len(keep)
