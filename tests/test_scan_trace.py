"""scan_trace: the reward core over recorded LaserScans (a bag we write, and the real one)."""

import math
from pathlib import Path

from mcap_ros2.writer import Writer

from reff_bags.bag_reader import BagReader
from reff_bags.scan_trace import main, read_scans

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


def write_scans(path: Path, scans: list[list[float]], increment: float = 0.1,
                topic: str = '/scan', others: dict[str, list[list[float]]] | None = None
                ) -> None:
    """Write ``scans`` on ``topic`` (and ``others``' on theirs after it), one per second."""
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        schema = writer.register_msgdef('sensor_msgs/msg/LaserScan', LASER_SCAN_MSG)
        for name, listed in [(topic, scans), *(others or {}).items()]:
            for index, ranges in enumerate(listed):
                message = {
                    'header': {'stamp': {'sec': index, 'nanosec': 0}, 'frame_id': 'laser'},
                    'angle_min': -1.0, 'angle_max': -1.0 + increment * (len(ranges) - 1),
                    'angle_increment': increment, 'time_increment': 0.0, 'scan_time': 0.1,
                    'range_min': 0.05, 'range_max': 4.0, 'ranges': ranges,
                    'intensities': []}
                writer.write_message(name, schema, message, log_time=index,
                                     publish_time=index)
        writer.finish()


def trace_rows(out: str) -> list[list[str]]:
    """Return the per-scan rows of scan_trace output: t, nodes, goal, R_eff, r_int, kappa."""
    return [row for row in (line.split() for line in out.splitlines())
            if len(row) == 6 and row[0][0].isdigit()]


def test_trace_of_a_written_bag(tmp_path, capsys):
    bag = tmp_path / 'scans.mcap'
    wall = [2.0] * 10 + [math.inf] * 5 + [0.0] * 2 + [math.nan] + [3.0] * 3
    write_scans(bag, [wall, [1.5] * 10 + wall[10:]])
    scans = [scan for _, scan in read_scans(BagReader(bag))]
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
    assert main([str(tmp_path / 'nothing')]) == 2
    assert 'no bag at' in capsys.readouterr().err
    assert main([str(tmp_path)]) == 2
    assert 'holds neither metadata.yaml nor an .mcap file' in capsys.readouterr().err
    (tmp_path / 'scans.bag').write_bytes(b'#ROSBAG V2.0\n')
    assert main([str(tmp_path / 'scans.bag')]) == 2
    assert 'is not an .mcap file' in capsys.readouterr().err
    (tmp_path / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    assert main([str(tmp_path)]) == 2
    assert 'is not rosbag2 metadata' in capsys.readouterr().err


def test_real_hokuyo_recording(real_scans, capsys):
    bag = real_scans / 'ccny_scan_tools_demo_ros2'
    assert main([str(bag), '--every', '50']) == 0
    out = capsys.readouterr().out
    assert '681 beams over 239.4 deg' in out
    assert '360 scans, 0 dropped, 13342 invalid readings' in out
    # The values docs/demo.md prints for this recording: the first row and the summary.
    rows = trace_rows(out)
    assert rows[0] == ['0.000', '7', 'yes', '0.8618', '+0.0000', '1.1579']
    assert ('R_eff median 0.8475 (min 0.7068, max 1.0881); cumulative r_int +0.0064; '
            'kappa median 1.2943') in out
    # Every 50th of 360 scans: 0, 50, ..., 350; the goal point 1.5 m ahead always seen.
    assert len(rows) == 8 and all(row[2] == 'yes' for row in rows)
    assert all(0.7068 <= float(row[3]) <= 1.0881 for row in rows)


FREE = [math.inf] * 20
"""20 beams from -1 rad by 0.1 rad (a partial scan), nothing in range."""


def test_goal_and_max_dist_set_r_eff_exactly(tmp_path, capsys):
    # With nothing in range the graph is the agent and the goal, one edge of the goal's
    # vicinity 1 - d / max_dist: R_eff = 1 / that.
    bag = tmp_path / 'free.mcap'
    write_scans(bag, [FREE, FREE])
    cases = [([], 1 / (1 - 1.5 / 4.0)),  # defaults: goal (1.5, 0), max_dist = range_max 4 m
             (['--goal', '0.0', '1.0'], 1 / (1 - 1.0 / 4.0)),
             (['--goal', '0.6', '0.8', '--max-dist', '2.0'], 1 / (1 - 1.0 / 2.0))]
    for options, expected in cases:
        assert main([str(bag), '--every', '1', *options]) == 0
        out = capsys.readouterr().out
        rows = trace_rows(out)
        assert [row[1:5] for row in rows] == [['2', 'yes', f'{expected:.4f}', '+0.0000']] * 2
    assert 'goal point (0.60, 0.80) m' in out and 'max_dist 2.00 m' in out
    # A goal beyond max_dist is not seen: R_eff +inf.
    assert main([str(bag), '--goal', '3.0', '0.0', '--max-dist', '2.0']) == 0
    assert trace_rows(capsys.readouterr().out)[0][1:4] == ['1', 'no', 'inf']


def test_tau_bins_alpha_and_beta_options(tmp_path, capsys):
    bag = tmp_path / 'objects.mcap'
    # Vicinities 0.5 and 0.45 side by side (max_dist 4): one segment for tau 0.1, two for
    # tau 0.01. Beams 10-19 alternate a return and none: five segments, one per return.
    step = [2.0] * 5 + [2.2] * 5 + [1.0, math.inf] * 5
    write_scans(bag, [step])
    assert main([str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'tau 0.1, alpha 10.0, beta 5.0' in out
    assert trace_rows(out)[0][1] == str(2 + 1 + 5)  # agent, goal, 1 + 5 obstacle nodes
    assert main([str(bag), '--tau', '0.01', '--alpha', '2', '--beta', '1']) == 0
    out = capsys.readouterr().out
    assert 'tau 0.01, alpha 2.0, beta 1.0' in out
    assert trace_rows(out)[0][1] == str(2 + 2 + 5)
    # --bins 10 max-pools beam pairs: 2.0 | 2.0 | 2.2 ... and (1.0, inf) -> 1.0, so beams
    # 10-19 become one unbroken segment of five bins.
    assert main([str(bag), '--bins', '10']) == 0
    assert trace_rows(capsys.readouterr().out)[0][1] == str(2 + 1 + 1)


def test_topic_every_and_limit_options(tmp_path, capsys):
    bag = tmp_path / 'two.mcap'
    near = [1.0] * 20
    write_scans(bag, [FREE] * 5, others={'/scan2': [near] * 3})
    assert main([str(bag), '--topic', '/scan', '--every', '2']) == 0
    out = capsys.readouterr().out
    assert 'topic /scan:' in out and '5 scans, 0 dropped, 0 invalid readings' in out
    assert [row[0] for row in trace_rows(out)] == ['0.000', '2.000', '4.000']
    assert main([str(bag), '--topic', '/scan2', '--every', '1']) == 0
    out = capsys.readouterr().out
    assert 'topic /scan2:' in out and '3 scans, 0 dropped' in out
    assert [row[1] for row in trace_rows(out)] == ['3', '3', '3']  # one wall, agent, goal
    assert main([str(bag), '--topic', '/scan', '--limit', '2', '--every', '1']) == 0
    out = capsys.readouterr().out
    assert '2 scans, 0 dropped' in out and len(trace_rows(out)) == 2
    assert main([str(bag), '--every', '0']) == 2
    assert '--every must be at least 1' in capsys.readouterr().err
    assert main([str(bag), '--topic', '/nothing']) == 1
    assert 'no LaserScan messages found' in capsys.readouterr().err


def test_without_topic_the_first_laser_scan_topic_is_traced(tmp_path, capsys):
    bag = tmp_path / 'two.mcap'
    write_scans(bag, [FREE] * 5, others={'/scan2': [[1.0] * 20] * 3})
    assert main([str(bag), '--every', '1']) == 0
    out = capsys.readouterr().out
    assert 'topic /scan:' in out and '5 scans, 0 dropped' in out
    assert [row[1] for row in trace_rows(out)] == ['2'] * 5
