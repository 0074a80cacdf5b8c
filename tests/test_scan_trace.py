"""scan_trace: the reward core over recorded LaserScans (a bag we write, and the real one)."""

import math
from pathlib import Path

from mcap_ros2.writer import Writer
import numpy as np
import pytest

from reff_reward.scan_trace import main, mcap_files, read_scans

LASER_SCAN_MSG = """std_msgs/Header header
float32 angle_min
float32 angle_max
float32 angle_increment
float32 time_increment
float32 scan_time
float32 range_min
float32 range_max
float32[] ranges
float32[] intensities
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def write_scans(path: Path, scans: list[list[float]], increment: float = 0.1) -> None:
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        schema = writer.register_msgdef('sensor_msgs/msg/LaserScan', LASER_SCAN_MSG)
        for index, ranges in enumerate(scans):
            message = {
                'header': {'stamp': {'sec': index, 'nanosec': 0}, 'frame_id': 'laser'},
                'angle_min': -1.0, 'angle_max': -1.0 + increment * (len(ranges) - 1),
                'angle_increment': increment, 'time_increment': 0.0, 'scan_time': 0.1,
                'range_min': 0.05, 'range_max': 4.0, 'ranges': ranges, 'intensities': []}
            writer.write_message('/scan', schema, message, log_time=index, publish_time=index)
        writer.finish()


def test_trace_of_a_written_bag(tmp_path, capsys):
    bag = tmp_path / 'scans.mcap'
    wall = [2.0] * 10 + [math.inf] * 5 + [0.0] * 2 + [math.nan] + [3.0] * 3
    write_scans(bag, [wall, [1.5] * 10 + wall[10:]])
    scans = [scan for _, scan in read_scans(bag)]
    assert len(scans) == 2 and scans[0].ranges.size == 21
    assert main([str(bag), '--every', '1', '--goal', '1.0', '0.5']) == 0
    out = capsys.readouterr().out
    assert '2 scans, 0 dropped, 6 invalid readings' in out
    rows = [line.split() for line in out.splitlines() if line.strip().startswith(('0.000',
                                                                                  '1.000'))]
    assert len(rows) == 2
    assert all(math.isfinite(float(row[3])) for row in rows)


def test_a_scan_of_other_geometry_is_dropped_with_a_diagnostic(tmp_path, capsys):
    bag = tmp_path / 'scans.mcap'
    write_scans(bag, [[1.0] * 8, [1.0] * 9, [1.2] * 8])
    assert main([str(bag), '--every', '1']) == 0
    captured = capsys.readouterr()
    assert 'dropped scan 1: scan geometry changed' in captured.err
    assert '2 scans, 1 dropped' in captured.out


def test_bad_paths_give_clear_errors(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    assert 'neither an .mcap file nor a bag folder' in capsys.readouterr().err
    with pytest.raises(ValueError, match='relative_file_paths'):
        (tmp_path / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
        mcap_files(tmp_path)


def test_real_hokuyo_recording(real_scans, capsys):
    bag = real_scans / 'ccny_scan_tools_demo_ros2'
    assert main([str(bag), '--every', '50']) == 0
    out = capsys.readouterr().out
    assert '681 beams over 239.4 deg' in out
    assert '360 scans, 0 dropped, 13342 invalid readings' in out
    rows = [line.split() for line in out.splitlines()]
    values = [float(row[3]) for row in rows if len(row) == 6 and row[0][0].isdigit()]
    assert len(values) == 8 and np.all(np.isfinite(values))
