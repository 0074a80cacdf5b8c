"""The scan model at its boundaries, where mutants of reff_reward.scan_model survived."""

import math

import numpy as np
import pytest

from reff_reward.scan_model import (
    is_full_circle, max_pool_bins, pseudo_lidar_bearings, ranges_to_vicinity, scan_to_vicinity,
    vicinity_from_distance)


def test_vicinity_from_distance_clips_a_negative_distance_to_one():
    np.testing.assert_array_equal(vicinity_from_distance([-1.0, 0.25], 0.5), [1.0, 0.5])


@pytest.mark.parametrize('max_dist', [0.0, -1.0, math.inf, math.nan])
def test_vicinity_from_distance_refuses_a_bad_max_dist(max_dist):
    with pytest.raises(ValueError, match='max_dist must be a positive finite number'):
        vicinity_from_distance([1.0], max_dist)


def test_readings_at_range_min_and_range_max_are_valid():
    values, invalid, beyond = ranges_to_vicinity(np.array([0.5, 2.0]), range_min=0.5,
                                                 range_max=2.0, max_dist=4.0)
    np.testing.assert_array_equal(values, [0.875, 0.5])
    assert (invalid, beyond) == (0, 0)


def test_every_invalid_and_beyond_reading_is_counted():
    ranges = np.array([np.nan, np.nan, 0.01, 7.0, 8.0, 9.0])
    values, invalid, beyond = ranges_to_vicinity(ranges, range_min=0.02, range_max=5.0)
    assert (invalid, beyond) == (3, 3)
    np.testing.assert_array_equal(values, 0.0)


def test_zero_is_a_reading_at_range_min_zero_unless_zero_is_invalid():
    ranges = np.array([0.0, 1.0])
    values, invalid, _ = ranges_to_vicinity(ranges, 0.0, 4.0)
    np.testing.assert_array_equal(values, [1.0, 0.75])
    assert invalid == 0
    values, invalid, _ = ranges_to_vicinity(ranges, 0.0, 4.0, zero_is_invalid=True)
    np.testing.assert_array_equal(values, [0.0, 0.75])
    assert invalid == 1


def test_max_dist_below_one_metre_is_valid():
    values, _, _ = ranges_to_vicinity(np.array([0.25]), 0.0, 5.0, max_dist=0.5)
    np.testing.assert_array_equal(values, [0.5])


def test_ranges_of_any_shape_keep_their_shape():
    values, invalid, beyond = ranges_to_vicinity(np.array([[1.0, np.nan], [9.0, 3.0]]), 0.0,
                                                 4.0)
    np.testing.assert_array_equal(values, [[0.75, 0.0], [0.0, 0.25]])
    assert (invalid, beyond) == (1, 1)


def test_an_unbounded_range_max_needs_max_dist():
    with pytest.raises(ValueError, match='give max_dist, the distance where a vicinity '
                                         'reaches 0'):
        ranges_to_vicinity(np.ones(3), 0.0, math.inf)


def test_one_bin_is_a_valid_pseudo_lidar():
    np.testing.assert_array_equal(pseudo_lidar_bearings(1), [math.pi])
    with pytest.raises(ValueError, match='num_bins must be at least 1, got 0'):
        pseudo_lidar_bearings(0)


def test_full_circle_tolerance_is_half_a_beam():
    # n beams of 2 pi / (n - 0.5) overshoot the circle by exactly half a beam: still full.
    assert is_full_circle(100, 2 * math.pi / 99.5)
    # 0.6 of a beam over, or 0.28 rad short with 0.06 rad beams: not full.
    assert not is_full_circle(100, 2 * math.pi / 99.4)
    assert not is_full_circle(100, 0.06)


def test_max_pool_bins_one_bin_and_one_bin_per_beam():
    values = np.array([0.1, 0.5, 0.2])
    bearings = np.array([-0.1, 0.0, 0.1])
    pooled, pooled_bearings = max_pool_bins(values, bearings, 1, full_circle=False)
    np.testing.assert_array_equal(pooled, [0.5])
    np.testing.assert_allclose(pooled_bearings, [0.0], atol=1e-15)
    pooled, pooled_bearings = max_pool_bins(values, bearings, 3, full_circle=False)
    np.testing.assert_array_equal(pooled, values)
    np.testing.assert_allclose(pooled_bearings, bearings, atol=1e-15)


def test_max_pool_bins_pools_each_scan_of_a_batch_along_its_beams():
    values = np.array([[0.1, 0.5, 0.2, 0.0], [0.7, 0.3, 0.4, 0.6]])
    pooled, _ = max_pool_bins(values, np.linspace(-0.3, 0.3, 4), 2, full_circle=False)
    np.testing.assert_array_equal(pooled, [[0.5, 0.2], [0.7, 0.6]])


def test_only_partial_scans_are_unwrapped():
    bearings = np.array([3.0, 3.1, 3.2, 3.3])
    _, partial = max_pool_bins(np.ones(4), bearings, 2, full_circle=False)
    np.testing.assert_allclose(partial, [3.05, 3.25], atol=1e-12)
    _, full = max_pool_bins(np.ones(4), bearings, 2, full_circle=True)
    np.testing.assert_allclose(full, [3.05, 3.25 - 2 * math.pi], atol=1e-12)


def test_a_full_circle_scan_reports_itself_and_keeps_bearings_on_the_circle():
    ranges = np.array([1.0, np.nan, 9.0, 2.0, 1.0, 1.0, 0.0, 1.0])
    scan = scan_to_vicinity(ranges, 0.0, 2 * math.pi / 8, range_min=0.0, range_max=4.0,
                            num_bins=4, zero_is_invalid=True)
    assert scan.full_circle is True
    assert (scan.invalid_count, scan.beyond_range_count) == (2, 1)
    np.testing.assert_array_equal(scan.values, [0.75, 0.5, 0.75, 0.75])
    # Group means pi/8, 5 pi/8, 9 pi/8 and 13 pi/8, taken back to (-pi, pi].
    np.testing.assert_allclose(scan.bearings, np.array([1, 5, -7, -3]) * math.pi / 8,
                               atol=1e-12)


def test_a_partial_scan_reports_itself():
    scan = scan_to_vicinity(np.array([0.0, 1.0]), 0.0, 0.1, range_min=0.0, range_max=4.0)
    assert scan.full_circle is False
    assert (scan.invalid_count, scan.beyond_range_count) == (0, 0)
    np.testing.assert_array_equal(scan.values, [1.0, 0.75])


def test_a_scan_may_overshoot_the_circle_by_half_a_beam_and_no_more():
    for beams in (8, 100):
        scan_to_vicinity(np.ones(beams), 0.0, 2 * math.pi / (beams - 0.5), 0.0, 2.0)
        scan_to_vicinity(np.ones(beams), 0.0, 2 * math.pi / beams, 0.0, 2.0)
        with pytest.raises(ValueError, match='more than a full circle'):
            scan_to_vicinity(np.ones(beams), 0.0, 2 * math.pi / (beams - 1), 0.0, 2.0)
    with pytest.raises(ValueError, match='more than a full circle'):
        scan_to_vicinity(np.ones(73), 0.0, 0.1, 0.0, 2.0)
