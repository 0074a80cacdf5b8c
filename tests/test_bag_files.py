"""The bag layer without a ROS graph: schemas, metadata, writer, reader, damage, recovery."""

import math
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import Imu, LaserScan
import yaml

from reff_bags import bag_info
from reff_bags.bag_reader import BagError, BagReader, MessageDecoder
from reff_bags.bag_recovery import recover_bag
from reff_bags.bag_writer import BagWriter
from reff_bags.message_definitions import message_definition, SEPARATOR, type_hash
from reff_bags.qos_profiles import (
    dict_to_profile, profile_to_dict, subscription_profile)
from reff_bags.rosbag2_metadata import parse_qos_yaml
from reff_ros import qos

RANGES = [1.0, math.inf, -math.inf, math.nan, 0.25]


def scan(index: int) -> LaserScan:
    message = LaserScan()
    message.header.stamp.sec = index
    message.header.frame_id = 'base_scan'
    message.angle_min, message.angle_increment = -1.0, 0.5
    message.range_min, message.range_max = 0.1, 3.0
    message.ranges = RANGES
    return message


def record(index: int) -> DiagnosticArray:
    status = DiagnosticStatus(name='reff/step', level=DiagnosticStatus.OK, message='')
    status.values = [KeyValue(key='step', value=str(index))]
    return DiagnosticArray(status=[status])


def write_bag(folder: Path, count: int = 50, chunk_size: int = 4096) -> Path:
    with BagWriter(folder, chunk_size=chunk_size) as writer:
        scans = writer.add_topic('/scan/goal', 'sensor_msgs/msg/LaserScan',
                                 [profile_to_dict(qos.SENSOR)])
        imu = writer.add_topic('/imu/data_raw', 'sensor_msgs/msg/Imu',
                               [profile_to_dict(qos.LOCKSTEP)])
        steps = writer.add_topic('/reff/step', 'diagnostic_msgs/msg/DiagnosticArray',
                                 [profile_to_dict(qos.RELIABLE)])
        for k in range(count):
            t = 1_000_000_000 + k * 20_000_000
            writer.write(scans, serialize_message(scan(k)), t)
            reading = Imu()
            reading.linear_acceleration.z = 9.81 + k
            writer.write(imu, serialize_message(reading), t)
            writer.write(steps, serialize_message(record(k)), t)
    return folder


def test_schema_text_holds_every_dependency_once():
    text = message_definition('sensor_msgs/msg/LaserScan')
    assert text.startswith('# Single scan from a planar laser')
    assert text.count('MSG: std_msgs/Header\n') == 1
    assert text.count('MSG: builtin_interfaces/Time\n') == 1
    assert text.count(SEPARATOR) == 2
    odometry = message_definition('nav_msgs/Odometry')
    for dependency in ('geometry_msgs/PoseWithCovariance', 'geometry_msgs/Quaternion',
                       'geometry_msgs/Vector3'):
        assert odometry.count(f'MSG: {dependency}\n') == 1
    assert type_hash('sensor_msgs/msg/LaserScan') == (
        'RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828')
    with pytest.raises(ValueError, match='not a ROS 2 message type name'):
        message_definition('LaserScan')
    with pytest.raises(ValueError, match='no nope_msgs/msg/Thing.msg'):
        message_definition('nope_msgs/msg/Thing')


def test_written_bag_is_rosbag2_layout(tmp_path):
    folder = write_bag(tmp_path / 'run')
    assert sorted(p.name for p in folder.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    info = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == 150 and info['relative_file_paths'] == ['run_0.mcap']
    assert info['duration']['nanoseconds'] == 49 * 20_000_000
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    scan_meta = topics['/scan/goal']['topic_metadata']
    assert scan_meta['type'] == 'sensor_msgs/msg/LaserScan'
    assert scan_meta['offered_qos_profiles'][0]['reliability'] == 'best_effort'
    assert scan_meta['offered_qos_profiles'][0]['deadline'] == {
        'sec': 9223372036, 'nsec': 854775807}
    assert scan_meta['type_description_hash'].startswith('RIHS01_')
    with open(folder / 'run_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            assert parse_qos_yaml(channel.metadata['offered_qos_profiles'])
        names = [m.name for m in reader.iter_metadata()]
        assert names == ['rosbag2']
        decoded = [(c.topic, m) for _, c, _, m in reader.iter_decoded_messages()]
    scans = [m for topic, m in decoded if topic == '/scan/goal']
    assert len(scans) == 50 and scans[7].header.stamp.sec == 7


def test_independent_readers_decode_the_same_fields(tmp_path):
    folder = write_bag(tmp_path / 'run', count=20)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([folder], default_typestore=typestore) as reader:
        by_topic: dict[str, list] = {}
        for connection, _, raw in reader.messages():
            by_topic.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
        qos_ext = {c.topic: c.ext.offered_qos_profiles[0].reliability.name
                   for c in reader.connections}
    assert qos_ext == {'/scan/goal': 'BEST_EFFORT', '/imu/data_raw': 'RELIABLE',
                       '/reff/step': 'RELIABLE'}
    ours = BagReader(folder)
    decoder = MessageDecoder(ours)
    mine: dict[str, list] = {}
    for message in ours.messages():
        mine.setdefault(message.topic, []).append(decoder.decode(message))
    assert ours.damage is None and ours.complete
    for theirs, own in zip(by_topic['/scan/goal'], mine['/scan/goal']):
        assert theirs.header.frame_id == own.header.frame_id == 'base_scan'
        for a, b, expected in zip(theirs.ranges, own.ranges, RANGES):
            assert (math.isnan(a) and math.isnan(b) and math.isnan(expected)) or (
                a == b == expected)
    assert [m.linear_acceleration.z for m in by_topic['/imu/data_raw']] == [
        m.linear_acceleration.z for m in mine['/imu/data_raw']]
    assert [m.status[0].values[0].value for m in mine['/reff/step']] == [
        str(k) for k in range(20)]


def test_destinations_that_cannot_be_written_fail_at_start(tmp_path):
    existing = tmp_path / 'taken'
    existing.mkdir()
    (existing / 'file').write_text('x')
    with pytest.raises(ValueError, match='already exists'):
        BagWriter(existing)
    blocker = tmp_path / 'a_file'
    blocker.write_text('x')
    with pytest.raises(ValueError, match='not writable|cannot create'):
        BagWriter(blocker / 'bag')
    with pytest.raises(ValueError, match='MiB free'):
        BagWriter(tmp_path / 'huge', min_free_bytes=2**62)
    with pytest.raises(ValueError, match='chunk_size'):
        BagWriter(tmp_path / 'tiny', chunk_size=10)


def test_truncated_bag_gives_its_readable_part_and_recovers(tmp_path, capsys):
    folder = write_bag(tmp_path / 'run', count=200, chunk_size=2048)
    data = (folder / 'run_0.mcap').read_bytes()
    damaged = tmp_path / 'cut'
    damaged.mkdir()
    (damaged / 'cut_0.mcap').write_bytes(data[:len(data) // 2])
    reader = BagReader(damaged)
    messages = list(reader.messages())
    assert 0 < len(messages) < 600 and not reader.complete
    assert 'truncated' in reader.damage
    assert bag_info.main([str(damaged)]) == 1
    assert 'truncated' in capsys.readouterr().err
    folder_out, count, damage = recover_bag(damaged)
    assert count == len(messages) and 'truncated' in damage
    assert (damaged / 'cut_0.mcap.damaged').is_file() and (damaged / 'metadata.yaml').is_file()
    with AnyReader([damaged], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as recovered:
        assert sum(1 for _ in recovered.messages()) == count
    again = BagReader(damaged)
    assert len(list(again.messages())) == count and again.damage is None


def test_corrupt_chunk_is_reported(tmp_path):
    folder = write_bag(tmp_path / 'run', count=100, chunk_size=2048)
    path = folder / 'run_0.mcap'
    data = bytearray(path.read_bytes())
    # Flip a byte of a message payload a third of the way in (inside a chunk).
    inside = data.index(b'base_scan', len(data) // 3)
    data[inside] ^= 0xFF
    path.write_bytes(bytes(data))
    reader = BagReader(folder)
    messages = list(reader.messages())
    # Only the damaged chunk is skipped: the chunks after it are read too.
    assert reader.chunks_lost == 1 and 0 < reader.messages_lost < 20
    assert len(messages) == 300 - reader.messages_lost
    assert 'CRC mismatch' in reader.damage and f'read {len(messages)} messages' in reader.damage


def test_paths_that_are_not_bags(tmp_path):
    with pytest.raises(BagError, match='no bag'):
        BagReader(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='neither metadata.yaml nor an .mcap'):
        BagReader(tmp_path / 'empty')
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / 'metadata.yaml').write_text('just: text')
    with pytest.raises(BagError, match='not rosbag2 metadata'):
        BagReader(tmp_path / 'bad')


def test_qos_round_trip_and_matching_rules():
    for profile in (qos.SENSOR, qos.RELIABLE, qos.LOCKSTEP):
        back = dict_to_profile(profile_to_dict(profile))
        assert (back.reliability, back.durability, back.history, back.depth) == (
            profile.reliability, profile.durability, profile.history, profile.depth)
    # rosbag2 v8 wrote integer enums in a YAML string.
    old = parse_qos_yaml('- history: 1\n  depth: 5\n  reliability: 2\n  durability: 2\n')
    assert old[0]['reliability'] == 'best_effort' and old[0]['history'] == 'keep_last'
    mixed = subscription_profile([qos.RELIABLE, qos.SENSOR], depth=50)
    assert mixed.reliability.name == 'BEST_EFFORT' and mixed.depth == 50
    latched = subscription_profile([qos.LOCKSTEP], depth=50)
    assert (latched.reliability.name, latched.durability.name) == (
        'RELIABLE', 'TRANSIENT_LOCAL')
    with pytest.raises(ValueError, match='not a list of profiles'):
        parse_qos_yaml('reliability: reliable')
