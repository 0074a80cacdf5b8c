"""The scan model: ranges to vicinities (REP 117), bearings, pooling."""

import math

import numpy as np
import pytest

from reff_reward.scan_model import (
    distance_from_vicinity, is_full_circle, max_pool_bins, pseudo_lidar_bearings,
    ranges_to_vicinity, scan_to_vicinity, vicinity_from_distance)


def test_vicinity_map_matches_the_pseudo_lidar_formula():
    distance = np.array([0.0, 0.75, 1.5, 3.0, 4.0])
    np.testing.assert_allclose(vicinity_from_distance(distance, 3.0),
                               [1.0, 0.75, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(distance_from_vicinity([1.0, 0.75, 0.5], 3.0), [0.0, 0.75, 1.5])


def test_rep117_special_values_and_counts():
    ranges = np.array([np.inf, -np.inf, np.nan, 0.0, 0.01, 1.0, 6.0, 2.0])
    values, invalid, beyond = ranges_to_vicinity(ranges, range_min=0.02, range_max=5.6,
                                                 max_dist=4.0)
    np.testing.assert_allclose(values, [0.0, 1.0, 0.0, 0.0, 0.0, 0.75, 0.0, 0.5])
    assert invalid == 3  # NaN, 0.0 and 0.01 (below range_min)
    assert beyond == 1
    assert values.dtype == np.float64


def test_max_dist_defaults_to_range_max():
    values, _, _ = ranges_to_vicinity(np.array([2.8]), 0.0, 5.6)
    assert values[0] == pytest.approx(0.5)


def test_bearings_follow_the_scan_geometry():
    scan = scan_to_vicinity(np.ones(4), angle_min=-0.3, angle_increment=0.1, range_min=0.0,
                            range_max=2.0)
    np.testing.assert_allclose(scan.bearings, [-0.3, -0.2, -0.1, 0.0], atol=1e-15)
    assert not scan.full_circle
    np.testing.assert_allclose(scan.values, 0.5)


def test_full_circle_detection():
    assert is_full_circle(360, 2 * math.pi / 360)
    assert is_full_circle(32, -2 * math.pi / 32)
    assert not is_full_circle(681, 0.006136)


def test_pseudo_lidar_bins_sit_at_sector_centres():
    bearings = pseudo_lidar_bearings(4)
    np.testing.assert_allclose(bearings, [math.pi / 4, 3 * math.pi / 4, 5 * math.pi / 4,
                                          7 * math.pi / 4])


def test_max_pooling_keeps_the_nearest_reading_of_each_group():
    values = np.array([0.1, 0.5, 0.2, 0.0, 0.3, 0.9])
    bearings = np.linspace(-0.5, 0.5, 6)
    pooled, pooled_bearings = max_pool_bins(values, bearings, 3, full_circle=False)
    np.testing.assert_allclose(pooled, [0.5, 0.2, 0.9])
    np.testing.assert_allclose(pooled_bearings, [-0.4, 0.0, 0.4], atol=1e-12)


def test_pooling_any_beam_count():
    ranges = np.full(681, 2.0)
    ranges[340] = 0.5
    scan = scan_to_vicinity(ranges, -2.0862, 0.006136, 0.02, 5.6, max_dist=3.0, num_bins=32)
    assert scan.values.shape == (32,) and scan.bearings.shape == (32,)
    assert scan.values.max() == pytest.approx(1 - 0.5 / 3.0)
    assert np.all(np.diff(scan.bearings) > 0)


@pytest.mark.parametrize('kwargs, message', [
    ({'ranges': np.zeros((2, 2))}, 'non-empty 1-D'),
    ({'ranges': np.zeros(0)}, 'non-empty 1-D'),
    ({'angle_increment': 0.0}, 'non-zero'),
    ({'angle_increment': math.nan}, 'non-zero'),
    ({'angle_min': math.inf}, 'angle_min'),
    ({'range_min': -1.0}, 'range_min'),
    ({'range_max': 0.0}, 'range_max'),
    ({'max_dist': 0.0}, 'max_dist'),
    ({'num_bins': 0}, 'num_bins'),
    ({'num_bins': 11}, 'num_bins'),
    ({'angle_increment': 1.0}, 'more than a full circle'),
])
def test_bad_scans_raise_value_error(kwargs, message):
    args = {'ranges': np.ones(10), 'angle_min': 0.0, 'angle_increment': 0.1,
            'range_min': 0.0, 'range_max': 5.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        scan_to_vicinity(**args)
