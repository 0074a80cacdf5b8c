"""
sim_node: the PyBullet Point-robot simulator on ROS 2 topics.

Publishes, every step, with one shared stamp (simulated time):

| topic | type | QoS |
|---|---|---|
| ``scan/<category>`` | sensor_msgs/LaserScan, one per LiDAR category | sensor data |
| ``imu/data_raw`` | sensor_msgs/Imu (no orientation) | sensor data |
| ``imu/mag`` | sensor_msgs/MagneticField | sensor data |
| ``odom`` | nav_msgs/Odometry (odom -> base frame) | sensor data |
| ``reff/step`` | diagnostic_msgs/DiagnosticArray, one status of key/values | reliable |
| ``reff/episode`` | the same, once per finished episode | reliable |
| ``reff/world`` | visualization_msgs/MarkerArray: arena, objects, goal | latched |
| ``/clock`` | rosgraph_msgs/Clock | reliable |

``reff/step`` carries what evaluation needs: episode, step, r_ext, dense_reward,
cost, success, terminated, truncated, episode_start, goal_distance, goal_visible,
x, y, yaw, the action that led to the step (throttle, steering) and the
session. ``reff/world`` is published at each episode start, in the odometry
frame: the arena's extent, each object (namespace = its category, a cylinder of
its footprint; moving ones where they start) and the goal; RViz and Foxglove
draw it, and offline figures put the robot's path on it. In ``lockstep`` mode
every stream is reliable with deep queues and the simulation advances exactly
one step per answered observation (:mod:`reff_ros.lockstep`): ``cmd_vel`` is
a geometry_msgs/TwistStamped whose stamp is the observation's, every other
command (another stamp, a duplicate, another session's) is dropped and counted
in ``/diagnostics``, and an observation left unanswered for ``stall_timeout``
seconds is published again (the session's first, ``startup_timeout``: its streams are
kept for late joiners, and matching three processes' topics on a loaded machine can
take longer than a stall). Otherwise a timer steps it at ``rate`` Hz with the
latest ``cmd_vel`` (geometry_msgs/Twist, or TwistStamped with
``cmd_vel_stamped``). Either way linear.x is in m/s and angular.z in rad/s,
mapped to the action by the robot's top speed and yaw rate (1.5 m/s, 3 rad/s; under the
default ``robot_model`` 'upstream' the speed reached is not proportional to the command,
see :mod:`reff_sim.point_robot`). Every stamp of a
start carries its session's tag (1 ns to 1 ms), so a leftover simulator's streams
never pass for this one's. The ``reset`` service (std_srvs/Trigger) starts a
new episode.
"""

from collections import Counter
from dataclasses import dataclass
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, LaserScan, MagneticField
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from reff_reward.reward_settings import DEFAULTS
from reff_ros import qos
from reff_ros.conversions import array_vector3, ns_to_time, time_to_ns, vicinity_to_scan
from reff_ros.lockstep import check_tick, CommandGate, new_session, session_tag
from reff_ros.markers import world_markers
from reff_ros.node_runner import spin_node
from reff_ros.step_record import encode_record
from reff_sim.contract import (
    ACCELEROMETER, GYRO, MAGNETIC_TESLA_PER_UNIT, MAGNETOMETER, SENSOR_SIZE, VELOCIMETER,
    velocity_to_action)
from reff_sim.point_env import MAX_EPISODE_STEPS, PointTaskEnv
from reff_sim.task_rules import COST_COEFFICIENT
from reff_sim.tasks import LEVELS, TASKS

SENSOR_VARIANCE = 1e-6
"""Nominal variance of the noise-free simulated IMU (REP 145: 0 would mean unknown)."""


@dataclass(frozen=True)
class SimNodeConfig:
    """The sim node's parameters, read once at start."""

    task: str
    level: int
    seed: int
    rate: float
    robot_model: str
    lidar_type: str
    num_bins: int
    max_dist: float
    reward_mode: str
    cost_coefficient: float
    fade_mode: str
    layout_mode: str
    lockstep: bool
    max_episode_steps: int
    base_frame_id: str
    scan_frame_id: str
    imu_frame_id: str
    odom_frame_id: str
    session: str
    stall_timeout: float
    startup_timeout: float
    cmd_vel_stamped: bool


def _descriptor(text: str, **ranges: object) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, read_only=True, **ranges)


class SimNode(Node):
    """The simulator: steps a PointTaskEnv and publishes its sensors."""

    def __init__(self, **kwargs: object) -> None:
        """Declare parameters, build the env, then publishers, subscriptions and timers."""
        super().__init__('sim_node', **kwargs)
        self.config = self._declare_parameters()
        config = self.config
        self.env = PointTaskEnv(config.task, config.level, robot_model=config.robot_model,
                                lidar_type=config.lidar_type,
                                num_bins=config.num_bins, max_dist=config.max_dist,
                                reward_mode=config.reward_mode,
                                cost_coefficient=config.cost_coefficient,
                                fade_mode=config.fade_mode, layout_mode=config.layout_mode)
        sensor_qos = qos.LOCKSTEP if config.lockstep else qos.SENSOR
        record_qos = qos.LOCKSTEP if config.lockstep else qos.RELIABLE
        self._scan_publishers = [
            self.create_publisher(LaserScan, f'scan/{category}', sensor_qos)
            for category in self.env.categories]
        self._imu_publisher = self.create_publisher(Imu, 'imu/data_raw', sensor_qos)
        self._mag_publisher = self.create_publisher(MagneticField, 'imu/mag', sensor_qos)
        self._odom_publisher = self.create_publisher(Odometry, 'odom', sensor_qos)
        self._step_publisher = self.create_publisher(DiagnosticArray, 'reff/step', record_qos)
        self._episode_publisher = self.create_publisher(DiagnosticArray, 'reff/episode',
                                                        record_qos)
        self._world_publisher = self.create_publisher(MarkerArray, 'reff/world', qos.LATCHED)
        self._clock_publisher = self.create_publisher(Clock, '/clock', qos.RELIABLE)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                            qos.RELIABLE)
        stamped = config.lockstep or config.cmd_vel_stamped
        # Kept for late joiners as before: a command that left before this subscription
        # matched still arrives, and the gate refuses any old one replayed to it.
        self._cmd_subscription = self.create_subscription(
            TwistStamped if stamped else Twist, 'cmd_vel', self._cmd_vel_callback, record_qos)
        self._reset_service = self.create_service(Trigger, 'reset', self._reset_callback)
        check_tick(int(round(self.env.world.dt * 1e9)))
        self._tag = session_tag(config.session)
        self.gate = CommandGate(config.session)
        self.counts: Counter = Counter()
        self.dropped: Counter = Counter()
        self._last_observation: list[tuple[object, object]] = []
        self._pending_since = time.monotonic()
        self._action = np.zeros(2, dtype=np.float32)
        self._sim_ns = 0
        self._episode = -1
        self._start_episode(seed=config.seed)
        self._timer = (None if config.lockstep
                       else self.create_timer(1.0 / config.rate, self._timer_callback))
        self._watchdog = (self.create_timer(min(0.25, config.stall_timeout / 4.0),
                                            self._watchdog_callback)
                          if config.lockstep and config.stall_timeout > 0.0 else None)
        self._diagnostics_timer = self.create_timer(1.0, self._diagnostics_callback)
        self.get_logger().info(
            f'{config.task}{config.level} seed {config.seed}, '
            f'{"lockstep" if config.lockstep else f"{config.rate:g} Hz"}, session '
            f'{config.session}, categories {", ".join(self.env.categories)}')

    def _declare_parameters(self) -> SimNodeConfig:
        values = {}
        specs = [
            ('task', 'navigation', _descriptor(f'task: one of {", ".join(TASKS)}')),
            ('level', 1, _descriptor('difficulty level 0-2', integer_range=[
                IntegerRange(from_value=min(LEVELS), to_value=max(LEVELS), step=1)])),
            ('seed', 0, _descriptor('seed of the first episode; later ones continue its stream')),
            ('rate', 50.0, _descriptor('steps per second of wall time when not in lockstep',
                                       floating_point_range=[FloatingPointRange(
                                           from_value=0.1, to_value=10000.0)])),
            ('robot_model', 'upstream', _descriptor(
                "robot dynamics: 'upstream' (Safety-Gymnasium's Point: the force saturates at "
                "|throttle| >= 0.05, no sideways grip, a chattering yaw servo) or 'first_order' "
                '(our earlier velocity model)')),
            ('lidar_type', 'pseudo', _descriptor("'pseudo' (upstream formula) or 'natural'")),
            ('num_bins', 32, _descriptor('LiDAR bins per category', integer_range=[
                IntegerRange(from_value=3, to_value=1024, step=1)])),
            ('max_dist', DEFAULTS.max_dist, _descriptor(
                'LiDAR range in metres',
                floating_point_range=[FloatingPointRange(from_value=0.1, to_value=100.0)])),
            ('reward_mode', 'sparse', _descriptor("extrinsic reward: 'sparse' or 'dense'")),
            ('cost_coefficient', COST_COEFFICIENT, _descriptor(
                'taken off the extrinsic reward on each step with a cost (1: the indicator in '
                'full, the paper setting; 0.1 our earlier weight)',
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1000.0)])),
            ('fade_mode', 'render', _descriptor(
                "fading tasks: 'render' (the goal fades in the picture only, as upstream's; "
                "it stays on the scans) or 'lidar' (the goal's scan fades to nothing over "
                '150 steps too)')),
            ('layout_mode', 'upstream', _descriptor(
                "layouts: 'upstream' (each object within the extent shrunk by its keepout, the "
                "goal drawn last, as Safety-Gymnasium) or 'unshrunk' (our earlier sampling)")),
            ('lockstep', False, _descriptor('advance exactly one step per cmd_vel message')),
            ('max_episode_steps', MAX_EPISODE_STEPS, _descriptor(
                'time limit (truncation) in steps', integer_range=[
                    IntegerRange(from_value=1, to_value=1_000_000, step=1)])),
            ('base_frame_id', 'base_link', _descriptor('frame of the robot body')),
            ('scan_frame_id', 'base_scan', _descriptor('frame of the LiDAR scans')),
            ('imu_frame_id', 'imu_link', _descriptor('frame of the IMU')),
            ('odom_frame_id', 'odom', _descriptor('odometry frame')),
            ('session', '', _descriptor(
                "name of this start's session; a random part is added, so each start is a "
                "session of its own ('' names it 's')")),
            ('stall_timeout', 2.0, _descriptor(
                'lockstep: seconds without a valid command before the pending observation is '
                'published again (0 never)', floating_point_range=[FloatingPointRange(
                    from_value=0.0, to_value=3600.0)])),
            ('startup_timeout', 30.0, _descriptor(
                "lockstep: the stall timeout of a session's first observation, until its "
                'first command arrives (the larger of the two applies; its streams are kept '
                'for late joiners, so waiting longer loses nothing)',
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0)])),
            ('cmd_vel_stamped', False, _descriptor(
                'when not in lockstep, read cmd_vel as geometry_msgs/TwistStamped '
                '(lockstep always does)')),
        ]
        for name, default, descriptor in specs:
            values[name] = self.declare_parameter(name, default, descriptor).value
        if values['task'] not in TASKS:
            raise ValueError(f'task must be one of {", ".join(TASKS)}, got {values["task"]!r}')
        values['session'] = new_session(values['session'])
        return SimNodeConfig(**values)

    # ---------------------------------------------------------------- callbacks
    def _cmd_vel_callback(self, message: Twist | TwistStamped) -> None:
        twist = message.twist if isinstance(message, TwistStamped) else message
        throttle, steering = velocity_to_action(twist.linear.x, twist.angular.z,
                                                self.env.robot.config)
        reason = None
        if not (math.isfinite(throttle) and math.isfinite(steering)):
            reason = 'non-finite velocity'
        elif self.config.lockstep:
            reason = self.gate.admit(time_to_ns(message.header.stamp))
        if reason is not None:
            self.dropped[reason] += 1
            if self.dropped[reason] == 1:
                self.get_logger().warning(f'dropped a cmd_vel: {reason}')
            return
        self.counts['commands'] += 1
        self._action = np.clip(np.array([throttle, steering], dtype=np.float32), -1.0, 1.0)
        if self.config.lockstep:
            self._advance()

    def _timer_callback(self) -> None:
        self._advance()

    def _watchdog_callback(self) -> None:
        now = time.monotonic()
        # Nobody to answer yet (the stack is still starting): that is no stall.
        if self.gate.pending is None or self._cmd_subscription.get_publisher_count() == 0:
            self._pending_since = now
            return
        # Before the session's first command the answering nodes may still be matching
        # their topics: the first observation, kept for late joiners, is not lost.
        timeout = (self.config.stall_timeout if self.counts['commands']
                   else max(self.config.stall_timeout, self.config.startup_timeout))
        if now - self._pending_since < timeout:
            return
        self.counts['stalls'] += 1
        if self.counts['stalls'] == 1:
            self.get_logger().warning(
                f'no command for {timeout:g} s: publishing the pending observation again')
        for publisher, message in self._last_observation:
            publisher.publish(message)
        self._pending_since = now

    def _diagnostics_callback(self) -> None:
        message = DiagnosticArray()
        message.header.stamp = self.get_clock().now().to_msg()
        dropped = self.dropped
        level = DiagnosticStatus.WARN if dropped or self.counts['stalls'] else DiagnosticStatus.OK
        status = DiagnosticStatus(
            name='sim_node: commands', level=level, hardware_id=self.get_name(),
            message=', '.join(f'{k}: {v}' for k, v in dropped.most_common(3)) or 'ok')
        values = {'session': self.config.session, 'steps': self.counts['steps'],
                  'commands': self.counts['commands'], 'stalls': self.counts['stalls'],
                  'dropped': sum(dropped.values())}
        values.update({f'dropped: {k}': v for k, v in dropped.items()})
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        message.status = [status]
        self._diagnostics_publisher.publish(message)

    def _reset_callback(self, request: Trigger.Request, response: Trigger.Response
                        ) -> Trigger.Response:
        self._start_episode(seed=None)
        response.success = True
        response.message = f'episode {self._episode} started'
        return response

    # ------------------------------------------------------------------ stepping
    def _start_episode(self, seed: int | None) -> None:
        observation, info = self.env.reset(seed=seed)
        self._episode += 1
        self._steps = 0
        self._return = 0.0
        self._cost = 0.0
        self._publish(observation, info, reward=0.0, terminated=False, truncated=False,
                      start=True)
        env, spec = self.env, self.env.spec_task
        goal_size = spec.goal_size if spec.goal_kind == 'zone' else 0.1
        objects = [(o.category, positions, o.footprint) for o, positions in env.object_positions()]
        self._world_publisher.publish(world_markers(
            spec.extent, objects, env.goal_position, goal_size,
            ns_to_time(self._sim_ns + self._tag), self.config.odom_frame_id))

    def _advance(self) -> None:
        observation, reward, terminated, _, info = self.env.step(self._action)
        self.counts['steps'] += 1
        self._steps += 1
        self._return += reward
        self._cost += info['cost']
        truncated = not terminated and self._steps >= self.config.max_episode_steps
        self._publish(observation, info, reward, terminated, truncated, start=False)
        if terminated or truncated:
            self._publish_episode(info['success'])
            self._start_episode(seed=None)

    def _publish(self, observation: np.ndarray, info: dict, reward: float, terminated: bool,
                 truncated: bool, start: bool) -> None:
        # Every message of a step shares one stamp, one tick of simulated time later
        # than the previous one (a reset takes a tick too, so stamps never repeat).
        self._sim_ns += int(round(self.env.world.dt * 1e9))
        stamp_ns = self._sim_ns + self._tag
        stamp = ns_to_time(stamp_ns)
        config = self.config
        self._clock_publisher.publish(Clock(clock=stamp))
        observation_messages = []
        lidar = self.env.lidar_view(observation)
        angle_min = float(self.env.bearings[0])
        for publisher, vicinity in zip(self._scan_publishers, lidar):
            observation_messages.append((publisher, vicinity_to_scan(
                vicinity, angle_min, config.max_dist, stamp, config.scan_frame_id,
                self.env.world.dt)))
        sensors = observation[:SENSOR_SIZE].astype(np.float64)
        imu = Imu()
        imu.header.stamp = stamp
        imu.header.frame_id = config.imu_frame_id
        imu.orientation_covariance[0] = -1.0  # REP 145: orientation not provided
        imu.linear_acceleration = array_vector3(sensors[ACCELEROMETER])
        imu.angular_velocity = array_vector3(sensors[GYRO])
        for k in (0, 4, 8):
            imu.linear_acceleration_covariance[k] = SENSOR_VARIANCE
            imu.angular_velocity_covariance[k] = SENSOR_VARIANCE
        observation_messages.append((self._imu_publisher, imu))
        magnetic = MagneticField()
        magnetic.header.stamp = stamp
        magnetic.header.frame_id = config.imu_frame_id
        magnetic.magnetic_field = array_vector3(sensors[MAGNETOMETER] * MAGNETIC_TESLA_PER_UNIT)
        observation_messages.append((self._mag_publisher, magnetic))
        robot = self.env.robot
        odometry = Odometry()
        odometry.header.stamp = stamp
        odometry.header.frame_id = config.odom_frame_id
        odometry.child_frame_id = config.base_frame_id
        odometry.pose.pose.position.x = robot.x
        odometry.pose.pose.position.y = robot.y
        odometry.pose.pose.orientation.z = math.sin(0.5 * robot.yaw)
        odometry.pose.pose.orientation.w = math.cos(0.5 * robot.yaw)
        odometry.twist.twist.linear = array_vector3(sensors[VELOCIMETER])
        odometry.twist.twist.angular = array_vector3(sensors[GYRO])
        observation_messages.append((self._odom_publisher, odometry))
        action = (0.0, 0.0) if start else (float(self._action[0]), float(self._action[1]))
        record = {
            'episode': self._episode, 'step': self._steps, 'r_ext': reward,
            'dense_reward': info['dense_reward'], 'cost': info['cost'],
            'success': info['success'], 'terminated': terminated, 'truncated': truncated,
            'episode_start': start, 'goal_distance': info['goal_distance'],
            'goal_visible': info['goal_visible'], 'x': robot.x, 'y': robot.y, 'yaw': robot.yaw,
            'throttle': action[0], 'steering': action[1], 'session': config.session,
        }
        # The record goes last: a node that groups by stamp has every stream when it lands.
        step = encode_record('reff/step', stamp, record)
        observation_messages.append((self._step_publisher, step))
        for publisher, message in observation_messages:
            publisher.publish(message)
        self._last_observation = observation_messages
        if config.lockstep and not (terminated or truncated):
            # A final observation needs no answer: the next episode starts by itself.
            self.gate.expect(stamp_ns)
            self._pending_since = time.monotonic()

    def _publish_episode(self, success: bool) -> None:
        stamp = ns_to_time(self._sim_ns + self._tag)
        record = {'episode': self._episode, 'steps': self._steps, 'return': self._return,
                  'cost': self._cost, 'success': success, 'session': self.config.session}
        self._episode_publisher.publish(encode_record('reff/episode', stamp, record))

    def destroy_node(self) -> None:
        """Free the simulator with the node (also after a constructor that failed)."""
        if getattr(self, 'env', None) is not None:
            self.env.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the sim node until Ctrl-C."""
    sys.exit(spin_node(SimNode, args, 'sim_node'))


if __name__ == '__main__':
    main()
