"""
Per-category LiDAR: vicinities in [0, 1] in bins around the robot (A.2.2).

Two types, as in Safety-Gymnasium:

* ``pseudo``: upstream's formula exactly. Each object centre within ``max_dist``
  lights the bin of its ego-frame bearing with ``s = (max_dist - d) / max_dist``
  and, with aliasing, its two neighbours with ``a * s`` and ``(1 - a) * s``, where
  ``a`` is the bearing's fraction across its bin; a bin keeps the maximum over
  objects. Bin ``b`` covers bearings ``[b, b + 1) * 2 pi / N`` from the robot's
  forward axis, counter-clockwise.
* ``natural``: one ray per bin at bearing ``b * 2 pi / N`` from the robot's centre,
  cast with PyBullet's ``rayTestBatch`` against that category's bodies only;
  vicinity ``1 - d / max_dist`` where it hits (upstream uses ``exp(-d)`` and cannot
  see the goal or hazards; here every category has ray-visible bodies).
"""

import math

import numba
import numpy as np

from reff_sim.pybullet_world import category_group, PyBulletWorld

LIDAR_TYPES = ('pseudo', 'natural')


@numba.njit(cache=True)
def pseudo_lidar(x, y, yaw, objects, category, num_bins, max_dist, alias, out):  # noqa
    """Fill ``out`` (C, N) with the pseudo-LiDAR of ``objects`` (K, 2) seen from (x, y, yaw)."""
    out[:, :] = 0.0
    sector = 2.0 * math.pi / num_bins
    cos, sin = math.cos(yaw), math.sin(yaw)
    for k in range(objects.shape[0]):
        dx = objects[k, 0] - x
        dy = objects[k, 1] - y
        ego_x = cos * dx + sin * dy
        ego_y = -sin * dx + cos * dy
        distance = math.hypot(ego_x, ego_y)
        if distance >= max_dist:
            continue
        angle = math.atan2(ego_y, ego_x) % (2.0 * math.pi)
        b = min(int(angle // sector), num_bins - 1)
        strength = (max_dist - distance) / max_dist
        c = category[k]
        out[c, b] = max(out[c, b], strength)
        if alias:
            fraction = (angle - b * sector) / sector
            after = (b + 1) % num_bins
            before = (b - 1) % num_bins
            out[c, after] = max(out[c, after], fraction * strength)
            out[c, before] = max(out[c, before], (1.0 - fraction) * strength)


def lidar_bearings(lidar_type: str, num_bins: int) -> np.ndarray:
    """Return the bearing each bin stands for: sector centres (pseudo) or ray angles (natural)."""
    if lidar_type not in LIDAR_TYPES:
        raise ValueError(f'unknown LiDAR type {lidar_type!r}; choose one of {LIDAR_TYPES}')
    offset = 0.5 if lidar_type == 'pseudo' else 0.0
    return (np.arange(num_bins) + offset) * (2.0 * math.pi / num_bins)


def natural_lidar(world: PyBulletWorld, x: float, y: float, z: float, yaw: float,
                  categories: int, num_bins: int, max_dist: float, out: np.ndarray) -> None:
    """Fill ``out`` (C, N) by casting one ray per bin against each category's bodies."""
    angles = yaw + np.arange(num_bins) * (2.0 * math.pi / num_bins)
    ends = np.stack([x + max_dist * np.cos(angles), y + max_dist * np.sin(angles),
                     np.full(num_bins, z)], axis=1)
    origin = np.array([x, y, z])
    for c in range(categories):
        fraction = world.cast_rays(origin, ends, category_group(c))
        out[c] = np.where(fraction < 1.0, 1.0 - fraction, 0.0)
