"""
policy_node: a trained policy driving the robot over ROS 2 topics.

Loads a checkpoint (:mod:`reff_policy.checkpoint`), subscribes the observation
streams the checkpoint expects (``scan/<category>`` for its categories,
``imu/data_raw``, ``imu/mag``, ``odom``), assembles one observation per stamp
exactly as the Gymnasium env lays it out, and publishes ``cmd_vel``
(geometry_msgs/Twist, linear.x m/s and angular.z rad/s) with the deterministic
mean action, once per observation (the control rate is the sensor rate), never
for an observation older than the last one answered. With ``lockstep`` (the
stack sets it) the streams are reliable and deep and each command is a
geometry_msgs/TwistStamped carrying the stamp of the observation it answers
(:mod:`reff_ros.lockstep`); observations of another simulator session are
dropped and counted, and an observation the simulator publishes again (after a
stall) gets the same command again. With
``use_step_records`` (the stack sets it) it also waits for the simulator's
``reff/step`` record of each stamp and sends nothing for the final observation
of an episode: the simulator starts the next episode by itself, and a command
sent then would shift every later action by one step.

``mode:=train`` trains the policy online instead (:mod:`reff_policy.online_ppo`):
it samples actions, takes each step's reward from the step record
(``r_ext``) plus ``alpha`` times the reward node's r_int (``reff/reward``,
stamped like the scans; ``use_r_int``), updates every ``rollout_steps``
transitions with the trainer's PPO update, writes ``output`` after every
``checkpoint_every`` updates and at the end, then stops commanding and exits.
Run it with sim_node in lockstep (``reff_stack --lockstep --train``).

It refuses, with a clear message, a checkpoint whose categories differ from the
``categories`` parameter, and scans whose beam count differs from the
checkpoint's bins.
"""

from pathlib import Path
import sys

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Imu, LaserScan, MagneticField
import torch

from reff_policy.checkpoint import load_checkpoint
from reff_policy.config import TrainConfig
from reff_policy.online_ppo import OnlinePPO
from reff_reward.reward_settings import RewardSettings
from reff_reward.scan_model import scan_to_vicinity
from reff_ros import qos
from reff_ros.conversions import ns_to_time, scan_problem, scan_ranges, time_to_ns, vector3_array
from reff_ros.lockstep import ObservationGate
from reff_ros.node_runner import spin_node
from reff_ros.stamp_groups import StampGroups
from reff_ros.step_record import read_record, record_problem
# The action scale and magnetometer unit are the simulator's, so a policy trained in it
# reads and drives the topics exactly as it read and drove the env.
from reff_sim.contract import action_to_velocity, sensor_vector


class PolicyNode(Node):
    """Runs a checkpoint on the observation topics."""

    def __init__(self, **kwargs: object) -> None:
        """Declare parameters, load the checkpoint, then subscriptions and the publisher."""
        super().__init__('policy_node', **kwargs)
        checkpoint = self.declare_parameter('checkpoint', '', ParameterDescriptor(
            description='path of the policy checkpoint', read_only=True)).value
        categories = self.declare_parameter('categories', [''], ParameterDescriptor(
            description="the LiDAR categories the topics carry; [''] takes the checkpoint's",
            read_only=True)).value
        reliable = self.declare_parameter('reliable', False, ParameterDescriptor(
            description='reliable deep queues', read_only=True)).value
        self.lockstep = self.declare_parameter('lockstep', False, ParameterDescriptor(
            description='answer a lockstep simulator: reliable deep queues, TwistStamped '
                        'commands stamped with the observation they answer',
            read_only=True)).value
        reliable = reliable or self.lockstep
        session = self.declare_parameter('session', '', ParameterDescriptor(
            description="name of the simulator session to answer; '' follows the first step "
                        "record's session", read_only=True)).value
        self.use_step_records = self.declare_parameter(
            'use_step_records', False, ParameterDescriptor(
                description="wait for each stamp's reff/step record; no command at episode ends",
                read_only=True)).value
        self.mode = self.declare_parameter('mode', 'run', ParameterDescriptor(
            description="'run' (mean action) or 'train' (online PPO)", read_only=True)).value
        if self.mode not in ('run', 'train'):
            raise ValueError(f"mode must be 'run' or 'train', got {self.mode!r}")
        if not checkpoint:
            raise ValueError('policy_node needs the checkpoint parameter')
        self.model, self.layout, _ = load_checkpoint(Path(checkpoint))
        train = self._declare_training_parameters() if self.mode == 'train' else None
        torch.set_num_threads(1)
        wanted = tuple(c for c in categories if c)
        if wanted and wanted != self.layout.categories:
            raise ValueError(
                f'checkpoint {checkpoint} expects LiDAR categories {self.layout.categories} '
                f'but the topics carry {wanted}')
        stream_qos = qos.LOCKSTEP if reliable else qos.SENSOR
        self._scan_subscriptions = [
            self.create_subscription(LaserScan, f'scan/{name}',
                                     lambda m, c=c: self._store(('scan', c), m), stream_qos)
            for c, name in enumerate(self.layout.categories)]
        self._imu_subscription = self.create_subscription(
            Imu, 'imu/data_raw', lambda m: self._store('imu', m), stream_qos)
        self._mag_subscription = self.create_subscription(
            MagneticField, 'imu/mag', lambda m: self._store('mag', m), stream_qos)
        self._odom_subscription = self.create_subscription(
            Odometry, 'odom', lambda m: self._store('odom', m), stream_qos)
        self._cmd_publisher = self.create_publisher(
            TwistStamped if self.lockstep else Twist, 'cmd_vel',
            qos.LOCKSTEP if reliable else qos.RELIABLE)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                            qos.RELIABLE)
        self._needed = {('scan', c) for c in range(len(self.layout.categories))} | {
            'imu', 'mag', 'odom'}
        # Lockstep needs the records: they say which observations end an episode (no
        # answer) and carry the session.
        if self.mode == 'train' or self.lockstep:
            self.use_step_records = True
        record_qos = qos.LOCKSTEP if reliable else qos.RELIABLE
        if self.use_step_records:
            self._step_subscription = self.create_subscription(
                DiagnosticArray, 'reff/step', lambda m: self._store('record', m), record_qos)
            self._needed.add('record')
        self.learner = None
        self.finished = False
        if train is not None:
            config, self.output, self.alpha, self.use_r_int, self.checkpoint_every = train
            self.learner = OnlinePPO(self.model, self.layout, config)
            self.model.train()
            if self.use_r_int:
                self._reward_subscription = self.create_subscription(
                    Vector3Stamped, 'reff/reward', lambda m: self._store('reward', m),
                    record_qos)
                self._needed.add('reward')
        self._groups = StampGroups(self._needed)
        self._last_observation: np.ndarray | None = None
        self.gate = ObservationGate(session)
        self._last_command: tuple[int, object] | None = None
        self.actions_sent = 0
        self.resent = 0
        self.refused = 0
        self._diagnostics_timer = self.create_timer(1.0, self._diagnostics_callback)
        self.get_logger().info(f'{checkpoint}: {self.layout.name}, categories '
                               f'{", ".join(self.layout.categories)}, {self.layout.num_bins} bins')

    def _declare_training_parameters(self) -> tuple[TrainConfig, Path, float, bool, int]:
        defaults = TrainConfig()

        def declare(name: str, default: object, text: str, **ranges: object) -> object:
            return self.declare_parameter(name, default, ParameterDescriptor(
                description=text, read_only=True, **ranges)).value

        def positive(limit: int) -> dict:
            return {'integer_range': [IntegerRange(from_value=1, to_value=limit, step=1)]}

        output = Path(declare('output', 'runs/online/policy.pt', 'checkpoint to write'))
        total_steps = declare('total_steps', 100_000, 'transitions to learn from',
                              **positive(10**9))
        # One environment: about Table 2's 2048 transitions per update, as the trainer's
        # 20 x 103.
        rollout = declare('rollout_steps', 2048, 'transitions per update', **positive(10**7))
        minibatch = declare('minibatch_size', defaults.minibatch_size, 'minibatch size',
                            **positive(10**7))
        epochs = declare('epochs', defaults.epochs, 'epochs per update', **positive(100))
        rate = declare('learning_rate', defaults.learning_rate, 'Adam learning rate',
                       floating_point_range=[FloatingPointRange(from_value=1e-7,
                                                                to_value=1.0)])
        seed = declare('seed', 1, 'seed of the action sampling and minibatch order')
        alpha = declare('alpha', defaults.reward.alpha, 'weight of r_int in the training reward',
                        floating_point_range=[FloatingPointRange(from_value=0.0,
                                                                 to_value=1e6)])
        use_r_int = declare('use_r_int', True, "add alpha * the reward node's r_int")
        every = declare('checkpoint_every', 1, 'write the checkpoint every N updates',
                        **positive(10**6))
        config = TrainConfig(task=self.layout.task, level=self.layout.level,
                             method='reff' if use_r_int else 'ppo', seed=seed,
                             total_steps=total_steps, num_envs=1, rollout_steps=rollout,
                             minibatch_size=min(minibatch, rollout), epochs=epochs,
                             learning_rate=rate, reward=RewardSettings(alpha=alpha),
                             output=str(output.parent))
        return config, output, alpha, use_r_int, every

    def _store(self, key: object, message: object) -> None:
        stamp = time_to_ns(message.header.stamp)
        problem = self.gate.stamp_problem(stamp)
        if problem is None and key == 'record':
            problem = record_problem(message) or self.gate.record_problem(read_record(message))
        if problem is None and stamp == self.gate.last_answered:
            # The simulator published this observation again (a stall): answer it the same.
            if key == 'record' and self._last_command and self._last_command[0] == stamp:
                self._cmd_publisher.publish(self._last_command[1])
                self.resent += 1
            return
        if problem is not None:
            self.gate.drop(problem)
            return
        if self._groups.add(stamp, key, message):
            entry, _ = self._groups.take(stamp)
            self.gate.answer(stamp)
            self._act(stamp, entry)

    def _diagnostics_callback(self) -> None:
        message = DiagnosticArray()
        message.header.stamp = self.get_clock().now().to_msg()
        dropped = self.gate.dropped
        status = DiagnosticStatus(
            name='policy_node: observations', hardware_id=self.get_name(),
            level=DiagnosticStatus.WARN if dropped or self.refused else DiagnosticStatus.OK,
            message=', '.join(f'{k}: {v}' for k, v in dropped.most_common(3)) or 'ok')
        values = {'session': self.gate.session or '', 'commands': self.actions_sent,
                  'resent': self.resent, 'refused': self.refused,
                  'dropped': sum(dropped.values())}
        values.update({f'dropped: {k}': v for k, v in dropped.items()})
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        message.status = [status]
        self._diagnostics_publisher.publish(message)

    def observation(self, entry: dict) -> np.ndarray | None:
        """Return the env-layout observation of one stamp, or None if it cannot be used."""
        lidar = []
        for c in range(len(self.layout.categories)):
            scan = entry[('scan', c)]
            problem = scan_problem(scan, 100000)
            if problem is None and len(scan.ranges) != self.layout.num_bins:
                problem = (f'scan/{self.layout.categories[c]} has {len(scan.ranges)} beams, '
                           f'the checkpoint expects {self.layout.num_bins}')
            if problem is not None:
                self.refused += 1
                if self.refused == 1:
                    self.get_logger().error(f'refusing observations: {problem}')
                return None
            lidar.append(scan_to_vicinity(scan_ranges(scan), scan.angle_min,
                                          scan.angle_increment, scan.range_min,
                                          scan.range_max).values)
        imu, mag, odom = entry['imu'], entry['mag'], entry['odom']
        sensors = sensor_vector(
            vector3_array(imu.linear_acceleration), vector3_array(odom.twist.twist.linear),
            vector3_array(imu.angular_velocity), vector3_array(mag.magnetic_field))
        return np.concatenate([sensors, np.concatenate(lidar)]).astype(np.float32)

    def _act(self, stamp: int, entry: dict) -> None:
        record = read_record(entry['record']) if self.use_step_records else None
        ended = record is not None and (record['terminated'] or record['truncated'])
        observation = self.observation(entry)
        if observation is None:
            return
        if self.learner is not None:
            self._learn(stamp, entry, record, observation)
            return
        if ended:
            return  # the simulator starts the next episode without a command
        action = self.model.act_deterministic(torch.from_numpy(observation)[None])[0].numpy()
        self._command(stamp, entry['odom'].child_frame_id, action)

    def _command(self, stamp: int, frame_id: str, action: np.ndarray) -> None:
        twist = Twist()
        twist.linear.x, twist.angular.z = action_to_velocity(action)
        command = twist
        if self.lockstep:
            command = TwistStamped(twist=twist)
            command.header.stamp = ns_to_time(stamp)
            command.header.frame_id = frame_id
        self._cmd_publisher.publish(command)
        self._last_command = (stamp, command)
        self.actions_sent += 1

    def _learn(self, stamp: int, entry: dict, record: dict, observation: np.ndarray) -> None:
        learner = self.learner
        if self.finished:
            return
        if learner.waiting:
            if record['episode_start']:
                # A reset mid-episode (the reset service): cut the old episode there.
                learner.feedback(0.0, False, True, self._last_observation)
            else:
                reward = float(record['r_ext'])
                if self.use_r_int:
                    reward += self.alpha * float(entry['reward'].vector.y)
                learner.feedback(reward, bool(record['terminated']), bool(record['truncated']),
                                 observation)
        self._last_observation = observation
        if record['terminated'] or record['truncated']:
            return
        if learner.finished:
            self._finish()
            return
        before = learner.update
        action = learner.act(observation)
        if learner.update != before:
            losses = learner.last_losses
            returns = learner.episode_returns[-10:]
            self.get_logger().info(
                f'update {learner.update}: {learner.global_step} steps, '
                f'{len(learner.episode_returns)} episodes, return (last 10) '
                f'{np.mean(returns) if returns else float("nan"):.3f}, value loss '
                f'{losses["value_loss"]:.4f}, std {losses["action_std"]:.3f}')
            if learner.update % self.checkpoint_every == 0:
                learner.save(self.output)
            if learner.finished:
                self._finish()
                return
        self._command(stamp, entry['odom'].child_frame_id, action)

    def _finish(self) -> None:
        path = self.learner.save(self.output)
        self.finished = True
        self.get_logger().info(f'training done after {self.learner.update} updates '
                               f'({self.learner.global_step} steps); wrote {path}')


def main(args: list[str] | None = None) -> None:
    """Run the policy node until Ctrl-C."""
    sys.exit(spin_node(PolicyNode, args, 'policy_node'))


if __name__ == '__main__':
    main()
