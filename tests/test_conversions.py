"""msg <-> numpy conversions: values, special values, dtypes."""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
import numpy as np
import pytest
from sensor_msgs.msg import LaserScan

from reff_reward.scan_model import scan_to_vicinity
from reff_ros.conversions import (
    array_vector3, ns_to_time, point_polar, scan_problem, scan_ranges, time_to_ns, vector3_array,
    vicinity_to_scan)


def test_time_round_trip():
    stamp = ns_to_time(12_345_678_901)
    assert (stamp.sec, stamp.nanosec) == (12, 345_678_901)
    assert time_to_ns(stamp) == 12_345_678_901
    assert time_to_ns(Time(sec=1, nanosec=5)) == 1_000_000_005


def test_vicinity_scan_round_trip():
    vicinity = np.zeros(32)
    vicinity[[0, 5, 31]] = [1.0, 0.25, 0.6]
    scan = vicinity_to_scan(vicinity, math.pi / 32, 3.0, ns_to_time(7), 'base_scan', 0.02)
    assert isinstance(scan, LaserScan)
    ranges = scan_ranges(scan)
    assert ranges.dtype == np.float64
    # Touching is -inf (REP 117: too close), never the 0.0 that drivers mean as invalid.
    assert ranges[1] == math.inf and ranges[0] == -math.inf
    assert ranges[5] == pytest.approx(2.25, rel=1e-6)
    assert scan.angle_max == pytest.approx(math.pi / 32 + 31 * 2 * math.pi / 32)
    back = scan_to_vicinity(ranges, scan.angle_min, scan.angle_increment, scan.range_min,
                            scan.range_max)
    np.testing.assert_allclose(back.values, vicinity, atol=1e-6)
    assert back.full_circle and back.invalid_count == 0
    assert scan_problem(scan, 1000) is None


def bad(**fields):
    scan = vicinity_to_scan(np.full(8, 0.5), 0.0, 3.0, ns_to_time(1), 'laser', 0.1)
    for name, value in fields.items():
        setattr(scan, name, value)
    return scan


@pytest.mark.parametrize('scan, reason', [
    (bad(ranges=[]), 'empty'),
    (bad(angle_increment=0.0), 'angle_increment'),
    (bad(angle_increment=-0.1), 'angle_increment'),
    (bad(angle_increment=float('nan')), 'angle_increment'),
    (bad(angle_min=float('inf')), 'angle_min'),
    (bad(angle_increment=1.0), 'full circle'),
    (bad(range_max=float('nan')), 'range_max'),
    (bad(range_min=5.0), 'range_min'),
])
def test_scan_problems_are_named(scan, reason):
    assert reason in scan_problem(scan, 1000)


def test_too_many_beams():
    scan = bad(ranges=np.ones(20000, dtype=np.float32), angle_increment=1e-4)
    assert 'beams' in scan_problem(scan, 10000)


def test_vectors_and_points():
    vector = array_vector3(np.array([1.0, -2.0, 3.5]))
    np.testing.assert_array_equal(vector3_array(vector), [1.0, -2.0, 3.5])
    assert vector3_array(vector).dtype == np.float64
    distance, bearing = point_polar(Point(x=0.0, y=2.0, z=1.0))
    assert distance == pytest.approx(2.0) and bearing == pytest.approx(math.pi / 2)
