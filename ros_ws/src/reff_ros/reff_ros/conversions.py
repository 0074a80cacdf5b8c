"""
Every conversion between ROS messages and NumPy in the stack.

Nodes call these and nothing else to turn messages into arrays and back, so the
conversions are unit-tested in one place (including dtypes). Importing this
module imports message packages, not rclpy.
"""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import LaserScan

from reff_reward.goal_frames import Pose2D, yaw_from_quaternion
from reff_reward.scan_model import distance_from_vicinity, FULL_CIRCLE


def time_to_ns(stamp: Time) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_time(nanoseconds: int) -> Time:
    """Return integer nanoseconds as a builtin_interfaces/Time."""
    return Time(sec=int(nanoseconds // 1_000_000_000), nanosec=int(nanoseconds % 1_000_000_000))


def vicinity_to_scan(vicinity: np.ndarray, angle_min: float, max_dist: float, stamp: Time,
                     frame_id: str, scan_time: float) -> LaserScan:
    """Return a full-circle LaserScan whose ranges give back ``vicinity``.

    A bin with vicinity 0 < v < 1 reads ``max_dist * (1 - v)`` metres; an empty bin
    reads +inf (REP 117: no return within range) and a touching one (v = 1) -inf.
    """
    vicinity = np.asarray(vicinity, dtype=np.float64)
    count = vicinity.shape[0]
    ranges = np.where(vicinity > 0.0, distance_from_vicinity(vicinity, max_dist), np.inf)
    # Touching reads -inf (REP 117: too close to measure), not 0.0, which drivers mean as
    # invalid and the reward node reads as no return.
    ranges = np.where(vicinity >= 1.0, -np.inf, ranges)
    increment = FULL_CIRCLE / count
    scan = LaserScan()
    scan.header.stamp = stamp
    scan.header.frame_id = frame_id
    scan.angle_min = float(angle_min)
    scan.angle_increment = float(increment)
    scan.angle_max = float(angle_min + (count - 1) * increment)
    scan.time_increment = 0.0
    scan.scan_time = float(scan_time)
    scan.range_min = 0.0
    scan.range_max = float(max_dist)
    scan.ranges = ranges.astype(np.float32)
    return scan


def scan_ranges(scan: LaserScan) -> np.ndarray:
    """Return a LaserScan's ranges as float64."""
    return np.asarray(scan.ranges, dtype=np.float64)


def scan_problem(scan: LaserScan, max_beams: int, max_dist: float = 0.0,
                 allow_negative_increment: bool = False) -> str | None:
    """Return why a LaserScan cannot be used, or None when it is well formed.

    Bad readings inside a good scan (NaN, negative, out of range) are not a
    problem here: the scan model counts them and treats them as no return.
    ``range_max = inf`` is usable when ``max_dist`` (> 0) says where vicinities
    reach 0. With ``allow_negative_increment``, decreasing bearings (an upside-down
    LiDAR, legal under REP 117) are accepted; a consumer that reads bins in order
    as fixed directions (a policy's observation) keeps the default.
    """
    beams = len(scan.ranges)
    if beams == 0:
        return 'empty ranges'
    if beams > max_beams:
        return f'{beams} beams, more than the {max_beams} allowed'
    increment = scan.angle_increment
    if not math.isfinite(increment) or increment == 0.0 or (
            increment < 0.0 and not allow_negative_increment):
        kind = 'non-zero' if allow_negative_increment else 'positive'
        return f'angle_increment {increment} is not a {kind} finite number'
    if not math.isfinite(scan.angle_min):
        return f'angle_min {scan.angle_min} is not finite'
    step = abs(increment)
    if beams * step > FULL_CIRCLE + 0.5 * step + 1e-6:
        return f'{beams} beams {increment} rad apart span more than a full circle'
    if math.isnan(scan.range_max) or scan.range_max <= 0.0:
        return f'range_max {scan.range_max} is not a positive number'
    if math.isinf(scan.range_max) and not max_dist > 0.0:
        return f'range_max {scan.range_max} is not finite and no max_dist is set'
    if not (math.isfinite(scan.range_min) and 0.0 <= scan.range_min < scan.range_max):
        return f'range_min {scan.range_min} is not in [0, range_max)'
    return None


def odometry_pose(message: Odometry) -> tuple[int, str, Pose2D]:
    """Return (stamp ns, frame id, planar pose of child_frame_id) of a nav_msgs/Odometry."""
    position = message.pose.pose.position
    q = message.pose.pose.orientation
    pose = Pose2D(float(position.x), float(position.y),
                  yaw_from_quaternion(q.x, q.y, q.z, q.w))
    return time_to_ns(message.header.stamp), message.header.frame_id, pose


def vector3_array(vector: Vector3) -> np.ndarray:
    """Return a geometry_msgs/Vector3 as a float64 array."""
    return np.array([vector.x, vector.y, vector.z], dtype=np.float64)


def array_vector3(values: np.ndarray) -> Vector3:
    """Return three floats as a geometry_msgs/Vector3."""
    return Vector3(x=float(values[0]), y=float(values[1]), z=float(values[2]))


def point_polar(point: Point) -> tuple[float, float]:
    """Return (distance, bearing) of a point in its frame's x-y plane."""
    return math.hypot(point.x, point.y), math.atan2(point.y, point.x)
