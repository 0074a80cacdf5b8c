"""sim_node's sensor topics as docs/nodes.md's table has them, against the env stepped in-process.

Imu (REP 145: no orientation, covariance[0] = -1; gravity in the accelerometer), the
magnetometer in tesla, Odometry odom -> base_link with the pose of the step record and
the body-frame twist, /clock equal to every stamp of its step, and the reset service.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, LaserScan, MagneticField
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from reff_ros import qos
from reff_ros.conversions import time_to_ns
from reff_ros.lockstep import session_name, session_tag
from reff_ros.step_record import read_record
from reff_sim.point_env import PointTaskEnv
from reff_sim.point_robot import PointRobotConfig
from reff_sim.sim_node import SimNode
from ros_helpers import Probe, ros_context, spin_until

SEED, STEPS = 3, 12
ROBOT = PointRobotConfig()
FRAMES = {'base_frame_id': 'robot_base', 'scan_frame_id': 'robot_laser',
          'imu_frame_id': 'robot_imu', 'odom_frame_id': 'robot_odom'}


def stamp(message: object) -> int:
    return time_to_ns(message.header.stamp)


class Run:
    """A lockstep sim_node, a driver answering its observations, and what it publishes."""

    def __init__(self, context) -> None:
        self.sim = SimNode(context=context, parameter_overrides=[
            Parameter('task', value='navigation'), Parameter('level', value=1),
            Parameter('seed', value=SEED), Parameter('lockstep', value=True),
            Parameter('session', value='sensors'),
            *(Parameter(name, value=value) for name, value in FRAMES.items())])
        self.probe = Probe(context)
        listen = self.probe.listen
        self.imu = listen(Imu, 'imu/data_raw', qos.LOCKSTEP)
        self.mag = listen(MagneticField, 'imu/mag', qos.LOCKSTEP)
        self.odom = listen(Odometry, 'odom', qos.LOCKSTEP)
        self.scans = listen(LaserScan, 'scan/goal', qos.LOCKSTEP)
        self.records = listen(DiagnosticArray, 'reff/step', qos.LOCKSTEP)
        self.clock = listen(Clock, '/clock', qos.RELIABLE)
        self.worlds = listen(MarkerArray, 'reff/world', qos.LATCHED)
        self.driver = Node('driver', context=context)
        self.commands = self.driver.create_publisher(TwistStamped, 'cmd_vel', qos.LOCKSTEP)
        self.reset = self.driver.create_client(Trigger, 'reset')
        self.executor = SingleThreadedExecutor(context=context)
        for node in (self.sim, self.probe.node, self.driver):
            self.executor.add_node(node)
        # The first observation is kept for late joiners; /clock is volatile, so wait for
        # its subscription before anything else is published. A late joiner's history comes
        # after the match, stream by stream (tens of ms apart on a loaded machine): wait for
        # every stream's, or a step can overtake it (reff/world keeps one message, so the
        # episode-1 world would replace episode 0's before that reached the probe).
        assert spin_until(self.executor, lambda: all(
            len(messages) == 1 for messages in (
                self.imu, self.mag, self.odom, self.scans, self.records, self.worlds))
            and self.sim._clock_publisher.get_subscription_count() > 0)

    def answer(self, action: np.ndarray) -> None:
        """Send the command for ``action`` on the newest observation; wait for the next."""
        count = len(self.records)
        command = TwistStamped()
        command.header.stamp = self.records[-1].header.stamp
        command.twist.linear.x = float(action[0]) * ROBOT.max_speed
        command.twist.angular.z = float(action[1]) * ROBOT.max_yaw_rate
        self.commands.publish(command)
        assert spin_until(self.executor, lambda: len(self.records) == count + 1 and len(
            self.imu) == len(self.mag) == len(self.odom) == len(self.scans) == count + 1)


def applied(action: np.ndarray) -> np.ndarray:
    """Return the action sim_node steps with for a command of ``action``."""
    throttle = float(action[0]) * ROBOT.max_speed / ROBOT.max_speed
    steering = float(action[1]) * ROBOT.max_yaw_rate / ROBOT.max_yaw_rate
    return np.clip(np.array([throttle, steering], dtype=np.float32), -1.0, 1.0)


def test_imu_magnetometer_and_odometry_are_the_envs_sensors_in_ros_units():
    actions = np.random.default_rng(SEED).uniform(-1, 1, (STEPS, 2)).astype(np.float32)
    with ros_context() as context:
        run = Run(context)
        for action in actions:
            run.answer(action)
        imu, mag, odom, records = run.imu, run.mag, run.odom, run.records
    env = PointTaskEnv('navigation', 1)
    observations = [env.reset(seed=SEED)[0]]
    observations += [env.step(applied(action))[0] for action in actions]
    env.close()
    assert len(imu) == len(mag) == len(odom) == len(records) == STEPS + 1
    for k, observation in enumerate(observations):
        sensors = observation[:12].astype(np.float64)
        record = read_record(records[k])
        assert stamp(imu[k]) == stamp(mag[k]) == stamp(odom[k]) == stamp(records[k])
        # Imu: REP 145 "orientation not provided", accelerometer with gravity, gyroscope.
        message = imu[k]
        assert message.header.frame_id == 'robot_imu'
        assert message.orientation_covariance[0] == -1.0
        assert (message.linear_acceleration.x, message.linear_acceleration.y,
                message.linear_acceleration.z) == tuple(sensors[0:3])
        assert message.linear_acceleration.z == pytest.approx(9.81)
        assert (message.angular_velocity.x, message.angular_velocity.y,
                message.angular_velocity.z) == tuple(sensors[6:9])
        # A known (nominal) variance on the diagonal, no correlation: not "unknown" (0).
        for covariance in (message.linear_acceleration_covariance,
                           message.angular_velocity_covariance):
            assert np.array_equal(np.asarray(covariance).reshape(3, 3), 1e-6 * np.eye(3))
        # MagneticField in tesla: the env's 0.5 units are 50 microtesla.
        field = mag[k].magnetic_field
        assert mag[k].header.frame_id == 'robot_imu'
        np.testing.assert_allclose([field.x, field.y, field.z], sensors[9:12] * 1e-4,
                                   rtol=1e-15, atol=0)
        assert math.hypot(field.x, field.y, field.z) == pytest.approx(50e-6, rel=1e-6)
        # Odometry: odom -> base, the pose of the step record, the body-frame twist.
        message = odom[k]
        assert (message.header.frame_id, message.child_frame_id) == ('robot_odom', 'robot_base')
        pose = message.pose.pose
        assert (pose.position.x, pose.position.y, pose.position.z) == (
            record['x'], record['y'], 0.0)
        q = pose.orientation
        assert (q.x, q.y) == (0.0, 0.0) and q.z ** 2 + q.w ** 2 == pytest.approx(1.0)
        assert 2.0 * math.atan2(q.z, q.w) == pytest.approx(record['yaw'], abs=1e-12)
        twist = message.twist.twist
        assert (twist.linear.x, twist.linear.y, twist.linear.z) == tuple(sensors[3:6])
        assert (twist.angular.x, twist.angular.y, twist.angular.z) == tuple(sensors[6:9])
    # The robot moved and turned under the commands: the checks above saw real motion.
    assert max(abs(m.twist.twist.linear.x) for m in odom) > 0.1
    assert max(abs(m.angular_velocity.z) for m in imu) > 0.1


def test_clock_carries_each_steps_stamp_and_the_reset_service_starts_an_episode():
    with ros_context() as context:
        run = Run(context)
        for _ in range(3):
            run.answer(np.array([0.5, 0.2], dtype=np.float32))
        future = run.reset.call_async(Trigger.Request())
        assert spin_until(run.executor, future.done)
        response = future.result()
        assert response.success and response.message == 'episode 1 started'
        assert spin_until(run.executor, lambda: len(run.records) == 5 and len(run.worlds) == 2)
        run.answer(np.array([0.5, 0.2], dtype=np.float32))
        assert spin_until(run.executor, lambda: len(run.clock) == 5)
        clock = [time_to_ns(m.clock) for m in run.clock]
        records = [read_record(m) for m in run.records]
        record_stamps = [stamp(m) for m in run.records]
        world_stamps = [stamp(m.markers[0]) for m in run.worlds]
        scans = run.scans
        assert {s.header.frame_id for s in scans} == {'robot_laser'}
        scan_stamps = [stamp(s) for s in scans]
        odom_stamps = [stamp(m) for m in run.odom]
    # One /clock per step, equal to every stamp of that step: 20 ms of simulated time apart
    # (the reset takes its tick too), each with the session's tag. (/clock is volatile: the
    # first one went out before the probe listened.)
    session = records[0]['session']
    assert session_name(session) == 'sensors'  # the name given, and a random part
    tag = session_tag(session)
    assert record_stamps == scan_stamps == odom_stamps
    assert record_stamps == [20_000_000 * k + tag for k in range(1, 7)]
    assert clock == record_stamps[1:]
    # The service started episode 1 at once (no command answered it), and it goes on.
    assert [(r['episode'], r['step'], r['episode_start']) for r in records] == [
        (0, 0, True), (0, 1, False), (0, 2, False), (0, 3, False), (1, 0, True),
        (1, 1, False)]
    assert {r['session'] for r in records} == {session} and records[4]['r_ext'] == 0.0
    # reff/world at each episode start, in the odometry frame, stamped like that start.
    assert world_stamps == [record_stamps[0], record_stamps[4]]
    assert {m.header.frame_id for w in run.worlds for m in w.markers} == {'robot_odom'}
