"""
A goal fixed in the world, seen from a moving LiDAR (ROS-free).

The reward needs the goal in the scan frame, but on a real robot the goal is a
place in the world (frame ``odom``). With the robot's pose in the odometry frame
(a ``nav_msgs/Odometry``: ``header.frame_id`` -> ``child_frame_id``, the base)
and the laser's static mounting on the base, the goal in the scan frame is

    p_laser = (T_odom_base * T_base_laser)^-1 * p_odom

in the plane (x, y, yaw). :class:`GoalFrames` keeps the recent poses and, for
each scan, takes the pose nearest the scan's stamp; a goal it cannot place (no
pose near enough, a frame that is neither the scan's nor the odometry's) is
refused with a reason, never read as if it were in the scan frame. Frame names
compare without a leading '/' (tf2's habit: '/laser' and 'laser' are one frame).
"""

from bisect import bisect_left
from dataclasses import dataclass
import math


def frame_name(name: str) -> str:
    """Return a frame id without its leading '/', as tf2 compares them."""
    return name[1:] if name.startswith('/') else name


def wrap_angle(angle: float) -> float:
    """Return ``angle`` in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw (rotation about +z) of a quaternion, normalised or not."""
    # This form is invariant to the quaternion's scale, so drivers' slightly
    # unnormalised quaternions give the right yaw.
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: a frame's origin (x, y) and heading yaw in its parent frame."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def is_finite(self) -> bool:
        """Tell whether every component is finite."""
        return math.isfinite(self.x) and math.isfinite(self.y) and math.isfinite(self.yaw)

    def compose(self, child: 'Pose2D') -> 'Pose2D':
        """Return ``self * child``: ``child`` (given in this frame) in this frame's parent."""
        cos, sin = math.cos(self.yaw), math.sin(self.yaw)
        return Pose2D(self.x + cos * child.x - sin * child.y,
                      self.y + sin * child.x + cos * child.y,
                      wrap_angle(self.yaw + child.yaw))

    def to_local(self, x: float, y: float) -> tuple[float, float]:
        """Return the point (x, y) of the parent frame in this pose's frame."""
        cos, sin = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = x - self.x, y - self.y
        return cos * dx + sin * dy, -sin * dx + cos * dy


def goal_in_scan_frame(goal_x: float, goal_y: float, base: Pose2D,
                       mount: Pose2D) -> tuple[float, float]:
    """Return a world goal (odometry frame) in the scan frame.

    :param goal_x: the goal in the odometry frame, metres.
    :param goal_y: the goal in the odometry frame, metres.
    :param base: the robot base's pose in the odometry frame.
    :param mount: the laser's pose on the base (static).
    """
    return base.compose(mount).to_local(goal_x, goal_y)


class PoseHistory:
    """Recent base poses by stamp (nanoseconds), for the pose nearest a scan's stamp."""

    def __init__(self, horizon_ns: int, restart_jump_ns: int) -> None:
        """Keep poses up to ``horizon_ns`` older than the newest.

        A pose more than ``restart_jump_ns`` older than the newest is a restart of
        the source (a bag looping, a simulator restarting): the history restarts.
        """
        self.horizon_ns = int(horizon_ns)
        self.restart_jump_ns = int(restart_jump_ns)
        self._stamps: list[int] = []
        self._poses: list[Pose2D] = []

    def __len__(self) -> int:
        """Return the number of poses kept."""
        return len(self._stamps)

    def add(self, stamp_ns: int, pose: Pose2D) -> bool:
        """Add a pose; return True when it restarted the history."""
        restarted = bool(self._stamps) and self._stamps[-1] - stamp_ns > self.restart_jump_ns
        if restarted:
            self._stamps.clear()
            self._poses.clear()
        index = bisect_left(self._stamps, stamp_ns)
        if index < len(self._stamps) and self._stamps[index] == stamp_ns:
            self._poses[index] = pose  # one pose per stamp: a repeated stamp replaces it
        else:
            self._stamps.insert(index, stamp_ns)
            self._poses.insert(index, pose)
        oldest = bisect_left(self._stamps, self._stamps[-1] - self.horizon_ns)
        if oldest:
            del self._stamps[:oldest]
            del self._poses[:oldest]
        return restarted

    def nearest(self, stamp_ns: int, tolerance_ns: int) -> Pose2D | None:
        """Return the pose whose stamp is nearest ``stamp_ns``, or None beyond the tolerance."""
        index = bisect_left(self._stamps, stamp_ns)
        best = None
        for k in (index - 1, index):
            if 0 <= k < len(self._stamps):
                gap = abs(self._stamps[k] - stamp_ns)
                if gap <= tolerance_ns and (best is None or gap < best[0]):
                    best = (gap, self._poses[k])
        return None if best is None else best[1]


@dataclass(frozen=True)
class Goal:
    """A goal point as given: (x, y) in ``frame`` ('' for the scan frame)."""

    x: float
    y: float
    frame: str


class GoalFrames:
    """Turns goals given in the scan frame or the odometry frame into the scan frame."""

    def __init__(self, mount: Pose2D, tolerance_ns: int, horizon_ns: int,
                 restart_jump_ns: int) -> None:
        """Configure the laser's mounting and how near a pose must be to a scan."""
        if not mount.is_finite():
            raise ValueError(f'the laser mounting must be finite, got {mount}')
        self.mount = mount
        self.tolerance_ns = int(tolerance_ns)
        self.history = PoseHistory(horizon_ns, restart_jump_ns)
        self.odometry_frame: str | None = None

    def add_odometry(self, stamp_ns: int, frame: str, pose: Pose2D) -> bool:
        """Record the base's pose in odometry frame ``frame``; True when it restarted."""
        self.odometry_frame = frame_name(frame)
        return self.history.add(stamp_ns, pose)

    def resolve(self, goal: Goal, scan_frame: str,
                stamp_ns: int) -> tuple[tuple[float, float] | None, str | None]:
        """Return (the goal in the scan frame, None) or (None, why it is refused)."""
        frame = frame_name(goal.frame)
        scan_frame = frame_name(scan_frame)
        if frame in ('', scan_frame):
            return (goal.x, goal.y), None
        if self.odometry_frame is None:
            return None, (f"goal_point frame '{frame}' is not the scan frame '{scan_frame}' "
                          'and no odometry has arrived')
        if frame != self.odometry_frame:
            return None, (f"goal_point frame '{frame}' is neither the scan frame "
                          f"'{scan_frame}' nor the odometry frame '{self.odometry_frame}'")
        base = self.history.nearest(stamp_ns, self.tolerance_ns)
        if base is None:
            return None, (f'no odometry within {self.tolerance_ns / 1e9:g} s of the scan '
                          '(odom_tolerance)')
        return goal_in_scan_frame(goal.x, goal.y, base, self.mount), None
