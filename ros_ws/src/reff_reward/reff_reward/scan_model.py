"""
The scan model: LaserScan-like ranges to per-bin vicinities in [0, 1].

A vicinity is 1 when an object touches the sensor and 0 when nothing is within
``max_dist``. The default map is the Safety-Gymnasium pseudo-LiDAR's
``clip(1 - r / max_dist, 0, 1)``, so simulated and real scans feed the graph the
same quantity. Special values follow REP 117:

* ``+inf``: no return within range, vicinity 0;
* ``-inf``: too close to measure, vicinity 1;
* ``NaN`` and finite readings below ``range_min`` (real drivers emit 0.0 there):
  invalid, vicinity 0, counted in ``ScanVicinity.invalid_count``; with
  ``zero_is_invalid``, 0.0 is invalid even when ``range_min`` is 0 (drivers that
  report ``range_min = 0`` still mean "no reading" by 0.0);
* finite readings above ``range_max``: out of the sensor's range, vicinity 0,
  counted in ``ScanVicinity.beyond_range_count``. ``range_max`` may be +inf
  (a driver that states no limit) when ``max_dist`` is given.

Bin ``i`` of a scan lies at bearing ``angle_min + i * angle_increment`` in the
scan frame (REP 103: counter-clockwise from +x); the increment may be negative
(a LiDAR mounted upside down, REP 117), the bearings then decrease.
"""

from dataclasses import dataclass
from functools import lru_cache
import math

import numba
import numpy as np

FULL_CIRCLE = 2.0 * math.pi


@dataclass(frozen=True)
class ScanVicinity:
    """Vicinities of one scan, with the bearing of each bin."""

    values: np.ndarray
    """Vicinity per bin, float64 in [0, 1]."""
    bearings: np.ndarray
    """Bearing of each bin in radians, in the scan frame."""
    full_circle: bool
    """True when the bins cover 360 degrees, so the last bin neighbours bin 0."""
    invalid_count: int
    """Readings that were NaN or below range_min."""
    beyond_range_count: int
    """Finite readings above range_max."""


def vicinity_from_distance(distance: np.ndarray, max_dist: float) -> np.ndarray:
    """Map distances in metres to vicinities, ``clip(1 - d / max_dist, 0, 1)``."""
    if not max_dist > 0.0 or not math.isfinite(max_dist):
        raise ValueError(f'max_dist must be a positive finite number, got {max_dist!r}')
    return np.clip(1.0 - np.asarray(distance, dtype=np.float64) / max_dist, 0.0, 1.0)


def distance_from_vicinity(vicinity: np.ndarray, max_dist: float) -> np.ndarray:
    """Invert :func:`vicinity_from_distance` on (0, 1]: ``max_dist * (1 - v)``."""
    return max_dist * (1.0 - np.asarray(vicinity, dtype=np.float64))


def is_full_circle(num_beams: int, angle_increment: float) -> bool:
    """Tell whether ``num_beams`` beams ``angle_increment`` apart close the circle."""
    span = num_beams * abs(angle_increment)
    return abs(span - FULL_CIRCLE) <= 0.5 * abs(angle_increment) + 1e-9


def pseudo_lidar_bearings(num_bins: int) -> np.ndarray:
    """Return the bearing of each bin of the Safety-Gymnasium pseudo-LiDAR.

    Bin ``b`` collects objects whose bearing lies in ``[b, b + 1) * 2 pi / N``,
    so it is represented by the centre of that sector.
    """
    if num_bins < 1:
        raise ValueError(f'num_bins must be at least 1, got {num_bins}')
    return (np.arange(num_bins, dtype=np.float64) + 0.5) * (FULL_CIRCLE / num_bins)


def ranges_to_vicinity(
    ranges: np.ndarray,
    range_min: float,
    range_max: float,
    max_dist: float | None = None,
    zero_is_invalid: bool = False,
) -> tuple[np.ndarray, int, int]:
    """Map raw ranges to vicinities following REP 117.

    :param ranges: readings in metres, any shape.
    :param range_min: the sensor's minimum valid range.
    :param range_max: the sensor's maximum valid range; may be +inf when
        ``max_dist`` is given.
    :param max_dist: distance at which the vicinity reaches 0; ``range_max`` if None.
    :param zero_is_invalid: count 0.0 readings as invalid whatever ``range_min`` says.
    :returns: (vicinities, invalid_count, beyond_range_count).
    """
    ranges = np.ascontiguousarray(ranges, dtype=np.float64)
    if not (math.isfinite(range_min) and range_min >= 0.0):
        raise ValueError(f'range_min must be finite and >= 0, got {range_min!r}')
    if math.isnan(range_max) or not range_max > range_min:
        raise ValueError(f'range_max must be greater than range_min ({range_min}), '
                         f'got {range_max!r}')
    if max_dist is None:
        if not math.isfinite(range_max):
            raise ValueError(f'range_max is {range_max!r}: give max_dist, the distance '
                             'where a vicinity reaches 0')
        max_dist = range_max
    if not (math.isfinite(max_dist) and max_dist > 0.0):
        raise ValueError(f'max_dist must be a positive finite number, got {max_dist!r}')
    values = np.empty(ranges.shape)
    invalid, beyond = _map_ranges(ranges.reshape(-1), float(range_min), float(range_max),
                                  float(max_dist), bool(zero_is_invalid), values.reshape(-1))
    return values, int(invalid), int(beyond)


@numba.njit(cache=True)
def _map_ranges(ranges, range_min, range_max, max_dist, zero_is_invalid, out):  # noqa: ANN001
    """Apply the REP 117 map of the module docstring; return (invalid, beyond) counts."""
    invalid = 0
    beyond = 0
    for i in range(ranges.shape[0]):
        r = ranges[i]
        if math.isnan(r):
            invalid += 1
            out[i] = 0.0
        elif r == np.inf:
            out[i] = 0.0
        elif r == -np.inf:
            out[i] = 1.0
        elif r < range_min or (zero_is_invalid and r == 0.0):
            invalid += 1
            out[i] = 0.0
        elif r > range_max:
            beyond += 1
            out[i] = 0.0
        else:
            out[i] = min(1.0, max(0.0, 1.0 - r / max_dist))
    return invalid, beyond


@lru_cache(maxsize=64)
def beam_bearings(count: int, angle_min: float, angle_increment: float) -> np.ndarray:
    """Return (read-only, cached) bearings of ``count`` beams from angle_min by angle_increment."""
    bearings = angle_min + angle_increment * np.arange(count, dtype=np.float64)
    bearings.flags.writeable = False
    return bearings


def max_pool_bins(values: np.ndarray, bearings: np.ndarray, num_bins: int,
                  full_circle: bool) -> tuple[np.ndarray, np.ndarray]:
    """Max-pool beams into ``num_bins`` contiguous bins.

    Beams are split into ``num_bins`` groups of as equal a size as possible in
    scan order; each bin keeps the largest vicinity of its group and the mean
    bearing of its group (taken on the circle, so a group may straddle +-pi).
    """
    count = values.shape[-1]
    if not 1 <= num_bins <= count:
        raise ValueError(f'num_bins must be in [1, {count}] for a {count}-beam scan, '
                         f'got {num_bins}')
    edges = np.linspace(0, count, num_bins + 1).astype(np.int64)
    pooled = np.maximum.reduceat(values, edges[:-1], axis=-1)
    sizes = np.diff(edges)
    cos_mean = np.add.reduceat(np.cos(bearings), edges[:-1]) / sizes
    sin_mean = np.add.reduceat(np.sin(bearings), edges[:-1]) / sizes
    pooled_bearings = np.arctan2(sin_mean, cos_mean)
    if not full_circle:
        # Keep bearings monotonic for partial scans that straddle +-pi.
        pooled_bearings = np.unwrap(pooled_bearings)
    return pooled, pooled_bearings


def scan_to_vicinity(
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
    max_dist: float | None = None,
    num_bins: int | None = None,
    zero_is_invalid: bool = False,
) -> ScanVicinity:
    """Turn one LaserScan-like reading into vicinities at known bearings.

    :param ranges: 1-D readings in metres, beam ``i`` at ``angle_min + i * angle_increment``.
    :param angle_min: bearing of the first beam in radians.
    :param angle_increment: angle between beams in radians; non-zero, negative when
        the bearings decrease (an upside-down LiDAR).
    :param range_min: minimum valid range in metres.
    :param range_max: maximum valid range in metres (+inf allowed with ``max_dist``).
    :param max_dist: distance at which the vicinity reaches 0; ``range_max`` if None.
    :param num_bins: max-pool the beams into this many bins; keep every beam if None.
    :param zero_is_invalid: count 0.0 readings as invalid whatever ``range_min`` says.
    """
    ranges = np.asarray(ranges, dtype=np.float64)
    if ranges.ndim != 1 or ranges.size == 0:
        raise ValueError(f'ranges must be a non-empty 1-D array, got shape {ranges.shape}')
    if not math.isfinite(angle_min):
        raise ValueError(f'angle_min must be finite, got {angle_min!r}')
    if not (math.isfinite(angle_increment) and angle_increment != 0.0):
        raise ValueError(f'angle_increment must be finite and non-zero, got {angle_increment!r}')
    if ranges.size * abs(angle_increment) > FULL_CIRCLE + 0.5 * abs(angle_increment) + 1e-9:
        raise ValueError(
            f'{ranges.size} beams {angle_increment} rad apart span more than a full circle')
    values, invalid, beyond = ranges_to_vicinity(ranges, range_min, range_max, max_dist,
                                                 zero_is_invalid)
    bearings = beam_bearings(ranges.size, float(angle_min), float(angle_increment))
    full = is_full_circle(ranges.size, angle_increment)
    if num_bins is not None and num_bins != ranges.size:
        values, bearings = max_pool_bins(values, bearings, num_bins, full)
    return ScanVicinity(values=values, bearings=bearings, full_circle=full,
                        invalid_count=invalid, beyond_range_count=beyond)
