"""A goal fixed in the world on a real robot: odometry, the laser mounting, the docs commands."""

import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import PointStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import MarkerArray

from conftest import REPO
from reff_reward.goal_frames import (
    frame_name, Goal, goal_in_scan_frame, GoalFrames, Pose2D, PoseHistory, wrap_angle,
    yaw_from_quaternion)
from reff_reward.scan_set_reward import ScanReading, ScanSetReward, ScanSetSettings
from reff_reward_ros.reward_node import RewardNode
from reff_ros import qos
from reff_ros.conversions import ns_to_time, odometry_pose
from ros_helpers import fresh_domain, past_graph_interval, Probe, ros_context, spin_until

BEAMS = 360
# LaserScan carries float32 angles and limits: these survive the trip unchanged.
ANGLE_MIN = float(np.float32(-math.pi))
INCREMENT = float(np.float32(2.0 * math.pi / BEAMS))
RANGE_MIN, RANGE_MAX, MAX_DIST = float(np.float32(0.05)), 10.0, 4.0
GOAL = (3.0, 1.5)
"""The goal in the odometry frame."""
OBSTACLES = np.array([[1.2, -0.6], [2.0, 1.9], [0.5, 1.2], [3.4, 0.4], [-0.8, -0.5]])
RADIUS = 0.2
MOUNT = Pose2D(0.15, -0.05, math.pi)
"""A LiDAR 15 cm ahead of the base centre, 5 cm right, facing backwards."""
STEPS = 30
SECOND = 1_000_000_000


def base_pose(k: float) -> Pose2D:
    """Return the robot's pose in odom at step k: driving toward the goal while turning."""
    s = k / (STEPS - 1)
    return Pose2D(2.6 * s, 1.3 * s + 0.3 * math.sin(3 * s), 0.4 + 1.5 * math.sin(2 * math.pi * s))


def render_scan(base: Pose2D) -> np.ndarray:
    """Ray-cast the world-fixed round obstacles from the laser's pose (float32, +inf: no hit)."""
    laser = base.compose(MOUNT)
    angles = ANGLE_MIN + np.arange(BEAMS) * INCREMENT + laser.yaw
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    ranges = np.full(BEAMS, np.inf)
    for centre in OBSTACLES:
        offset = centre - np.array([laser.x, laser.y])
        along = directions @ offset
        disc = along ** 2 - (offset @ offset - RADIUS ** 2)
        near = along - np.sqrt(np.maximum(disc, 0.0))
        hit = (disc >= 0.0) & (near > 0.0) & (near < ranges)
        ranges = np.where(hit, near, ranges)
    return ranges.astype(np.float32)


def quaternion(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def odometry_message(stamp: int, pose: Pose2D, frame: str = 'odom') -> Odometry:
    message = Odometry()
    message.header.stamp = ns_to_time(stamp)
    message.header.frame_id = frame
    message.child_frame_id = 'base_link'
    message.pose.pose.position.x, message.pose.pose.position.y = pose.x, pose.y
    q = message.pose.pose.orientation
    q.x, q.y, q.z, q.w = quaternion(pose.yaw)
    return message


def scan_message(stamp: int, ranges: np.ndarray, frame: str = 'laser') -> LaserScan:
    scan = LaserScan()
    scan.header.stamp = ns_to_time(stamp)
    scan.header.frame_id = frame
    scan.angle_min = ANGLE_MIN
    scan.angle_increment = INCREMENT
    scan.angle_max = ANGLE_MIN + (BEAMS - 1) * INCREMENT
    scan.scan_time = 0.1
    scan.range_min, scan.range_max = RANGE_MIN, RANGE_MAX
    scan.ranges = ranges
    return scan


def goal_message(x: float, y: float, frame: str) -> PointStamped:
    message = PointStamped()
    message.header.frame_id = frame
    message.point.x, message.point.y = x, y
    return message


# ---------------------------------------------------------------- ROS-free maths
def test_goal_in_the_scan_frame_follows_the_robot():
    bearings, distances = [], []
    for k in range(STEPS):
        base = base_pose(k)
        x, y = goal_in_scan_frame(*GOAL, base, MOUNT)
        # Independently: the laser's origin and heading in odom, then the goal relative to it.
        rotation = np.array([[math.cos(base.yaw), -math.sin(base.yaw)],
                             [math.sin(base.yaw), math.cos(base.yaw)]])
        origin = np.array([base.x, base.y]) + rotation @ np.array([MOUNT.x, MOUNT.y])
        offset = np.array(GOAL) - origin
        distance = float(np.hypot(*offset))
        bearing = wrap_angle(math.atan2(offset[1], offset[0]) - base.yaw - MOUNT.yaw)
        assert math.hypot(x, y) == pytest.approx(distance, abs=1e-12)
        assert wrap_angle(math.atan2(y, x) - bearing) == pytest.approx(0.0, abs=1e-12)
        assert x == pytest.approx(distance * math.cos(bearing), abs=1e-12)
        assert y == pytest.approx(distance * math.sin(bearing), abs=1e-12)
        bearings.append(bearing)
        distances.append(distance)
    # The drive is worth testing: the goal nears and swings round the laser.
    assert distances[0] > 3.0 and distances[-1] < 0.3
    assert np.all(np.diff(distances) < 0)
    assert np.ptp(np.unwrap(bearings)) > 2.5


def test_mounting_and_quaternions():
    assert goal_in_scan_frame(1.0, 0.0, Pose2D(), Pose2D(0.0, 0.0, math.pi / 2)) == (
        pytest.approx(0.0, abs=1e-15), pytest.approx(-1.0))
    assert goal_in_scan_frame(2.0, 1.0, Pose2D(1.0, 1.0, 0.0), Pose2D()) == (1.0, 0.0)
    for yaw in (-3.0, -0.5, 0.0, 1.0, 3.1):
        assert yaw_from_quaternion(*quaternion(yaw)) == pytest.approx(yaw, abs=1e-12)
        # Drivers' quaternions are not always of unit length; the yaw must not care.
        scaled = [2.5 * c for c in quaternion(yaw)]
        assert yaw_from_quaternion(*scaled) == pytest.approx(yaw, abs=1e-12)
    stamp, frame, pose = odometry_pose(odometry_message(7 * SECOND + 3, Pose2D(1.0, -2.0, 0.7)))
    assert (stamp, frame) == (7 * SECOND + 3, 'odom')
    assert (pose.x, pose.y, pose.yaw) == (1.0, -2.0, pytest.approx(0.7, abs=1e-12))
    assert frame_name('/laser') == 'laser' and frame_name('laser') == 'laser'


def test_pose_history_takes_the_nearest_sample_and_restarts_on_a_jump_back():
    history = PoseHistory(horizon_ns=2 * SECOND, restart_jump_ns=SECOND)
    for k in range(10):
        assert not history.add(10 * SECOND + k * SECOND // 10, Pose2D(float(k)))
    assert history.nearest(10 * SECOND + 240_000_000, 50_000_000).x == 2.0
    assert history.nearest(10 * SECOND + 260_000_000, 50_000_000).x == 3.0
    assert history.nearest(12 * SECOND, 50_000_000) is None  # beyond the tolerance
    assert history.nearest(9 * SECOND, SECOND).x == 0.0
    # Samples older than the horizon go; a repeated stamp replaces its sample.
    history.add(12 * SECOND + SECOND // 2, Pose2D(99.0))
    assert len(history) == 6 and history.nearest(10 * SECOND, SECOND // 3) is None
    history.add(12 * SECOND + SECOND // 2, Pose2D(98.0))
    assert len(history) == 6 and history.nearest(12 * SECOND + SECOND // 2, 0).x == 98.0
    # A small step back is kept in order; a large one is a restart.
    assert not history.add(12 * SECOND + 450_000_000, Pose2D(50.0))
    assert len(history) == 7 and history.nearest(12 * SECOND + 440_000_000, SECOND).x == 50.0
    assert history.add(SECOND, Pose2D(1.0))
    assert len(history) == 1 and history.nearest(SECOND, 0).x == 1.0


def test_goal_frames_place_a_goal_or_say_why_not():
    frames = GoalFrames(MOUNT, tolerance_ns=SECOND // 10, horizon_ns=2 * SECOND,
                        restart_jump_ns=SECOND)
    world = Goal(*GOAL, '/odom')
    assert frames.resolve(world, 'laser', 0) == (
        None, "goal_point frame 'odom' is not the scan frame 'laser' and no odometry has arrived")
    assert frames.resolve(Goal(1.0, 2.0, '/laser'), 'laser', 0) == ((1.0, 2.0), None)
    assert frames.resolve(Goal(1.0, 2.0, ''), '/laser', 0) == ((1.0, 2.0), None)
    frames.add_odometry(5 * SECOND, '/odom', base_pose(3))
    assert frames.resolve(world, 'laser', 5 * SECOND + 60_000_000) == (
        goal_in_scan_frame(*GOAL, base_pose(3), MOUNT), None)
    assert frames.resolve(world, 'laser', 5 * SECOND + 200_000_000) == (
        None, 'no odometry within 0.1 s of the scan (odom_tolerance)')
    assert frames.resolve(Goal(1.0, 2.0, 'map'), 'laser', 5 * SECOND) == (
        None, "goal_point frame 'map' is neither the scan frame 'laser' nor the odometry frame "
        "'odom'")
    with pytest.raises(ValueError, match='mounting must be finite'):
        GoalFrames(Pose2D(math.nan), 0, 1, 1)


# ---------------------------------------------------------------- through the node
def world_goal_node(context, **overrides):
    parameters = {'categories': ['obstacles'], 'goal_category': '', 'max_dist': MAX_DIST,
                  'laser_x': MOUNT.x, 'laser_y': MOUNT.y, 'laser_yaw': MOUNT.yaw,
                  'graph_rate': 1000.0}
    parameters.update(overrides)
    return RewardNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()])


class Driver:
    """A world-goal reward node, publishers of scans, odometry and goals, and its outputs."""

    def __init__(self, context, **overrides) -> None:
        self.executor = SingleThreadedExecutor(context=context)
        self.made: list[Node] = []
        try:
            self.reward = world_goal_node(context, **overrides)
            self.made.append(self.reward)
            self.node = Node('driver', context=context)
            self.made.append(self.node)
            self.probe = Probe(context)
            self.made.append(self.probe.node)
            self.scans = self.node.create_publisher(LaserScan, 'scan/obstacles', qos.SENSOR)
            self.odometry = self.node.create_publisher(Odometry, 'odom', qos.SENSOR)
            self.goals = self.node.create_publisher(PointStamped, 'goal_point', qos.RELIABLE)
            self.outputs = self.probe.listen(Vector3Stamped, 'reff/reward', qos.RELIABLE)
            self.graphs = self.probe.listen(MarkerArray, 'reff/graph', qos.RELIABLE)
            for node in self.made:
                self.executor.add_node(node)
            publishers = (self.scans, self.odometry, self.goals)
            reward = self.reward
            assert spin_until(self.executor, lambda: all(
                p.get_subscription_count() for p in publishers)
                and reward._graph_publisher.get_subscription_count()
                and reward._stamped_publisher.get_subscription_count())
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        for node in self.made:
            node.destroy_node()
        self.executor.shutdown()

    def goal(self, x: float, y: float, frame: str) -> None:
        self.goals.publish(goal_message(x, y, frame))
        assert spin_until(self.executor, lambda: self.reward._goal == Goal(x, y, frame))

    def odom(self, stamp: int, pose: Pose2D) -> None:
        self.odometry.publish(odometry_message(stamp, pose))
        assert spin_until(self.executor,
                          lambda: self.reward._frames.history.nearest(stamp, 0) is not None)

    def scan(self, stamp: int, ranges: np.ndarray, frame: str = 'laser') -> Vector3Stamped:
        count = len(self.outputs)
        self.scans.publish(scan_message(stamp, ranges, frame))
        assert spin_until(self.executor, lambda: len(self.outputs) == count + 1)
        return self.outputs[-1]


def test_a_world_fixed_goal_is_followed_through_odometry_and_r_eff_falls():
    expected = ScanSetReward(ScanSetSettings(('obstacles',), goal_category='', max_dist=MAX_DIST))
    with ros_context() as context:
        driver = Driver(context)
        reward = driver.reward
        try:
            driver.goal(*GOAL, '/odom')
            r_eff, r_int, wanted_r_eff, goals = [], [], [], []
            for k in range(STEPS):
                stamp = 5 * SECOND + k * SECOND // 10
                base = base_pose(k)
                # Odometry at 20 Hz: the scan's stamp has one sample exactly, one 50 ms away.
                driver.odom(stamp - SECOND // 20, base_pose(k - 0.5))
                driver.odom(stamp, base)
                ranges = render_scan(base)
                graphs = len(driver.graphs)
                past_graph_interval()
                output = driver.scan(stamp, ranges)
                assert output.header.stamp == ns_to_time(stamp)
                assert spin_until(driver.executor, lambda: len(driver.graphs) == graphs + 1)
                # What the node must have computed: the goal placed with the sample at the
                # scan's stamp, as it arrives in Odometry (yaw through a quaternion).
                seen = Pose2D(base.x, base.y, yaw_from_quaternion(*quaternion(base.yaw)))
                goal = goal_in_scan_frame(*GOAL, seen, MOUNT)
                offline = expected.evaluate([ScanReading.of(scan_message(stamp, ranges))],
                                            k == 0, goal)
                wanted_r_eff.append(float(offline.metrics.resistance[0]))
                assert output.vector.y == offline.intrinsic
                r_eff.append(output.vector.x)
                r_int.append(output.vector.y)
                # The graph's goal node (node 1) sits where the goal is in the scan frame.
                points = driver.graphs[-1].markers[0].points
                goals.append((points[1].x, points[1].y))
                np.testing.assert_allclose(goals[-1], goal, atol=1e-9)
            assert reward.counts['processed'] == STEPS and reward.counts['invalid'] == 0
            assert not reward.reasons and reward.counts['scans_without_goal'] == 0
        finally:
            driver.close()
    assert r_eff == wanted_r_eff
    assert np.all(np.isfinite(r_eff)) and np.all(np.diff(r_eff) < 0)
    assert r_eff[0] > 2.0 * r_eff[-1]
    assert r_int[0] == 0.0 and all(value > 0.0 for value in r_int[1:])
    # The goal swung round the laser as the robot turned: its bearing followed the robot.
    bearings = np.unwrap([math.atan2(y, x) for x, y in goals])
    assert np.ptp(bearings) > 2.5
    # Read as if in the scan frame (the old behaviour), the same goal would not fall like this.
    naive = ScanSetReward(ScanSetSettings(('obstacles',), goal_category='', max_dist=MAX_DIST))
    naive_r_eff = [float(naive.evaluate([ScanReading.of(scan_message(0, render_scan(
        base_pose(k))))], k == 0, GOAL).metrics.resistance[0]) for k in range(STEPS)]
    assert not np.all(np.diff(naive_r_eff) < 0)


def test_goals_the_node_cannot_place_are_refused_with_counted_reasons():
    ranges = render_scan(base_pose(0))
    with ros_context() as context:
        driver = Driver(context)
        reward = driver.reward
        try:
            # A goal in odom before any odometry: refused, never read in the scan frame.
            driver.goal(*GOAL, 'odom')
            for k in range(3):
                assert driver.scan(SECOND + k * SECOND // 10, ranges).vector.x == math.inf
            # '/laser' is the scan's frame 'laser' (tf2 drops the leading '/').
            driver.goal(1.0, 0.5, '/laser')
            assert math.isfinite(driver.scan(2 * SECOND, ranges).vector.x)
            # A frame that is neither the scan's nor the odometry's: refused per scan.
            driver.odom(3 * SECOND, base_pose(0))
            driver.goal(1.0, 0.5, 'map')
            for k in range(4):
                assert driver.scan(3 * SECOND + k, ranges).vector.x == math.inf
            # In odom, but the odometry is 0.5 s away from the scans (tolerance 0.1 s).
            driver.goal(*GOAL, 'odom')
            for k in range(2):
                assert driver.scan(3 * SECOND + SECOND // 2 + k, ranges).vector.x == math.inf
            # A NaN pose is dropped and counted, not stored.
            driver.odometry.publish(odometry_message(4 * SECOND, Pose2D(math.nan, 0.0, 0.0)))
            assert spin_until(driver.executor, lambda: reward.counts['invalid'] == 1)
            # And once odometry is near: placed.
            driver.odom(4 * SECOND, base_pose(0))
            assert math.isfinite(driver.scan(4 * SECOND, ranges).vector.x)
            assert dict(reward.reasons) == {
                'odometry pose not finite': 1,
                "goal_point frame 'odom' is not the scan frame 'laser' and no odometry has "
                'arrived': 3,
                "goal_point frame 'map' is neither the scan frame 'laser' nor the odometry frame "
                "'odom'": 4,
                'no odometry within 0.1 s of the scan (odom_tolerance)': 2}
            assert reward.counts['goal_refused'] == 9
            assert reward.counts['scans_without_goal'] == 9
            assert reward.counts['processed'] == 11 and reward.counts['invalid'] == 1
            assert all(not math.isnan(v) for m in driver.outputs
                       for v in (m.vector.x, m.vector.y, m.vector.z))
        finally:
            driver.close()


# ---------------------------------------------------- docs/nodes.md's commands
def documented_block(marker: str) -> str:
    """Return the first bash block after ``marker`` in docs/nodes.md, as printed."""
    text = (REPO / 'docs' / 'nodes.md').read_text()
    assert marker in text, marker
    match = re.search(r'```bash\n(.*?)```', text[text.index(marker):], re.DOTALL)
    return match.group(1)


def reward_node_command() -> str:
    executable = Path(sys.executable).parent / 'reward_node'
    if executable.is_file():
        return str(executable)
    return f'{sys.executable} -m reff_reward_ros.reward_node'


def run_until_listening(script: str, timeout: float = 120.0) -> tuple[int, str]:
    """Run ``script`` in bash until the node says it listens; SIGINT; (exit code, output)."""
    environment = dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain()),
                       ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    process = subprocess.Popen(['bash', '-c', script], env=environment, cwd=REPO,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(process.stdout.readline, '')),
                              daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + timeout
        while (time.monotonic() < deadline and process.poll() is None
               and not any('listening on scan/' in line for line in lines)):
            time.sleep(0.05)
        if process.poll() is None:
            assert any('listening on scan/' in line for line in lines), ''.join(lines)
            os.killpg(process.pid, signal.SIGINT)
        code = process.wait(timeout=30)
        reader.join(timeout=5)
        return code, ''.join(lines)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10)
        # Nothing of the command may outlive it.
        with pytest.raises(ProcessLookupError):
            os.killpg(process.pid, 0)


@pytest.mark.parametrize('marker, banner', [
    ('**On a real robot**', 'goal from goal_point'),
    ('**With the goal fixed in the world**', 'goal from goal_point'),
])
def test_the_documented_real_robot_commands_run_as_printed(marker, banner):
    block = documented_block(marker)
    assert block.count('ros2 run reff_reward_ros reward_node') == 1, block
    script = block.replace('ros2 run reff_reward_ros reward_node', reward_node_command())
    code, output = run_until_listening(script)
    assert code == 0, output
    assert banner in output, output
    assert "Couldn't parse" not in output and 'Traceback' not in output, output


def test_unquoted_empty_goal_category_is_what_bash_breaks():
    # docs/nodes.md says why it quotes goal_category:='': bash drops the quotes otherwise.
    code, output = run_until_listening(
        f"{reward_node_command()} --ros-args -p goal_category:='' -p max_dist:=3.0")
    assert code != 0 and "Couldn't parse parameter override rule" in output, output


def test_the_frame_maths_is_free_of_ros():
    code = ('import sys\nimport reff_reward.goal_frames\n'
            "assert not [m for m in sys.modules if m.split('.')[0] == 'rclpy']\nprint('ok')\n")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.stdout.strip() == 'ok', result.stderr
