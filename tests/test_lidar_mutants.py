"""The pseudo-LiDAR where a bearing rounds to a full turn, and LiDAR type errors."""

import numpy as np
import pytest

from reff_sim.lidar import lidar_bearings, pseudo_lidar


def test_a_bearing_just_below_zero_lands_in_the_last_bin():
    # atan2(-1e-17, 1) % 2 pi rounds to 2 pi exactly: the last bin, aliased onto bin 0.
    out = np.zeros((1, 32))
    pseudo_lidar(0.0, 0.0, 0.0, np.array([[1.0, -1e-17]]), np.array([0]), 32, 3.0, True, out)
    expected = np.zeros(32)
    expected[[0, 31]] = 2.0 / 3.0
    np.testing.assert_allclose(out[0], expected, rtol=1e-12)


def test_an_unknown_lidar_type_is_named():
    with pytest.raises(ValueError, match="unknown LiDAR type 'sonar'"):
        lidar_bearings('sonar', 8)
