"""
reward_node: the effective-resistance reward on LaserScan topics, simulated or real.

Subscribes ``scan/<category>`` (sensor_msgs/LaserScan, sensor-data QoS) for each
name in ``categories``, groups the scans of one observation by stamp (waiting at
most ``sync_timeout`` seconds of its running time; incomplete sets are dropped and
counted), runs the reward core and publishes, stamped like the scans they came from:

| topic | type | |
|---|---|---|
| ``reff/r_eff`` | std_msgs/Float64 | R_eff(agent, goal); +inf while the goal is not seen |
| ``reff/r_int`` | std_msgs/Float64 | r_int of section 3.2 |
| ``reff/kappa`` | std_msgs/Float64 | algebraic connectivity |
| ``reff/goal_visible`` | std_msgs/Bool | |
| ``reff/reward`` | geometry_msgs/Vector3Stamped | x = R_eff, y = r_int, z = kappa, scan stamp |
| ``reff/r_total`` | std_msgs/Float64 | r_ext + alpha r_int (eq. 1), with step records only |
| ``reff/graph`` | visualization_msgs/MarkerArray | the graph, <= ``graph_rate`` Hz, if heard |
| ``/diagnostics`` | diagnostic_msgs/DiagnosticArray | received, dropped, invalid, with reasons |

For a real robot, set ``categories`` to one name (e.g. ``['obstacles']``, topic
``scan/obstacles``, remappable) and ``goal_category`` to ``''``: the goal then
comes from ``goal_point`` (geometry_msgs/PointStamped), either in the scan frame
(or with no frame_id) or in the world frame of the robot's odometry (``odom``):
the node then follows the robot's pose on ``odom_topic`` (nav_msgs/Odometry) and
the laser's mounting on the base (``laser_x``, ``laser_y``, ``laser_yaw``), and
puts the goal into the scan frame for every scan with the odometry sample nearest
the scan's stamp (:mod:`reff_reward.goal_frames`). A goal it cannot place is
refused for that scan with a counted reason, never read as if in the scan frame.
With ``use_step_records`` (the stack sets it) the node also waits for the
simulator's ``reff/step`` record of each stamp, which says where episodes start,
and follows one simulator session (``session``, or the first record's): another
session's messages, and any older than the newest stamp processed, are dropped
and counted as ``foreign`` (:mod:`reff_ros.lockstep`). Without them, a
backward stamp jump of more than ``restart_jump`` seconds (a bag looping, a
simulator restarting) restarts the r_int history.

Malformed scans (empty, too many beams, bad angles or ranges, stamps going
backwards, beam counts differing across categories) are dropped with a reason in
``/diagnostics``; the node keeps running and never publishes a NaN.
"""

from collections import Counter
from dataclasses import dataclass, replace
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
from rclpy.node import Node
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Bool, Float64
from visualization_msgs.msg import MarkerArray

from reff_reward.effective_resistance_reward import EffectiveResistanceReward, GraphMetrics
from reff_reward.goal_frames import Goal, GoalFrames, Pose2D
from reff_reward.intrinsic_reward import total_reward
from reff_reward.reward_settings import DEFAULTS, RewardSettings
from reff_reward.scan_model import scan_to_vicinity
from reff_reward.scan_set_reward import ScanReading, ScanSetReward, ScanSetSettings
from reff_ros import qos
from reff_ros.conversions import ns_to_time, odometry_pose, scan_problem, scan_ranges, time_to_ns
from reff_ros.lockstep import ObservationGate
from reff_ros.markers import graph_markers
from reff_ros.node_runner import spin_node
from reff_ros.stamp_groups import StampGroups
from reff_ros.step_record import read_record, record_problem

REWARD_PARAMETERS = ('tau', 'alpha', 'beta', 'max_dist')
"""The parameters that make the node's RewardSettings, in its fields' order."""
RUNTIME_PARAMETERS = ('tau', 'alpha', 'beta')
"""Parameters applied while running (they rebuild the reward and restart r_int)."""
PRUNE_PERIOD = 0.05
"""Seconds between the checks for sets past ``sync_timeout``."""
PRUNE_MAX_STEP = 2 * PRUNE_PERIOD
"""The most a pending set ages between two checks: a check that comes later than this
found the node not running, with the set's missing scans perhaps still queued."""


@dataclass(frozen=True)
class RewardNodeConfig:
    """The reward node's parameters."""

    categories: tuple[str, ...]
    goal_category: str
    reward: RewardSettings
    """tau, alpha, beta and max_dist (0: each scan's range_max)."""
    num_bins: int
    sync_timeout: float
    max_beams: int
    use_step_records: bool
    session: str
    reliable: bool
    compute_kappa: bool
    publish_graph: bool
    graph_rate: float
    zero_is_invalid: bool
    restart_jump: float
    odom_topic: str
    odom_tolerance: float
    odom_history: float
    laser_x: float
    laser_y: float
    laser_yaw: float


def seconds_ns(seconds: float) -> int:
    """Return seconds as integer nanoseconds."""
    return int(round(seconds * 1e9))


class RewardNode(Node):
    """The reward core behind LaserScan subscriptions."""

    def __init__(self, **kwargs: object) -> None:
        """Declare parameters, then subscriptions, publishers and timers."""
        super().__init__('reward_node', **kwargs)
        self.config = self._declare_parameters()
        config = self.config
        scan_qos = qos.LOCKSTEP if config.reliable else qos.SENSOR
        self._scan_subscriptions = [
            self.create_subscription(LaserScan, f'scan/{name}',
                                     lambda message, c=c: self._scan_callback(c, message),
                                     scan_qos)
            for c, name in enumerate(config.categories)]
        self._goal_subscription = self.create_subscription(
            PointStamped, 'goal_point', self._goal_callback, qos.RELIABLE)
        self._frames = GoalFrames(
            Pose2D(config.laser_x, config.laser_y, config.laser_yaw),
            seconds_ns(config.odom_tolerance), seconds_ns(config.odom_history),
            seconds_ns(config.restart_jump))
        self._odom_subscription = None
        if not config.goal_category:
            # Only a goal point can be in the world frame; simulated goals are scans.
            self._odom_subscription = self.create_subscription(
                Odometry, config.odom_topic, self._odom_callback, qos.SENSOR)
        self._step_subscription = None
        if config.use_step_records:
            self._step_subscription = self.create_subscription(
                DiagnosticArray, 'reff/step', self._step_callback,
                qos.LOCKSTEP if config.reliable else qos.RELIABLE)
        output_qos = qos.LOCKSTEP if config.reliable else qos.RELIABLE
        self._r_eff_publisher = self.create_publisher(Float64, 'reff/r_eff', output_qos)
        self._r_int_publisher = self.create_publisher(Float64, 'reff/r_int', output_qos)
        self._kappa_publisher = self.create_publisher(Float64, 'reff/kappa', output_qos)
        self._visible_publisher = self.create_publisher(Bool, 'reff/goal_visible', output_qos)
        # r_total needs the step's r_ext, which only the simulator's records carry.
        self._r_total_publisher = (self.create_publisher(Float64, 'reff/r_total', output_qos)
                                   if config.use_step_records else None)
        self._stamped_publisher = self.create_publisher(Vector3Stamped, 'reff/reward',
                                                        output_qos)
        self._graph_publisher = self.create_publisher(MarkerArray, 'reff/graph', qos.RELIABLE)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                            qos.RELIABLE)
        self._groups = StampGroups(range(len(config.categories)))
        self._records: dict[int, tuple[bool, float]] = {}
        self._gate = ObservationGate(config.session)
        self._last_outputs: list[tuple[object, object]] = []
        self._last_stamp = [-1] * len(config.categories)
        self._goal: Goal | None = None
        self._reward = ScanSetReward(self._settings(config))
        # Listed from the start so that /diagnostics always shows them, 0 included.
        self.counts: Counter = Counter(dict.fromkeys(
            ('received', 'processed', 'dropped', 'invalid', 'invalid_readings', 'restarts',
             'foreign', 'repeated'), 0))
        self.reasons: Counter = Counter()
        self.compute_seconds = 0.0
        self._next_graph = 0.0
        self.add_on_set_parameters_callback(self._parameters_callback)
        self._warm_up()
        self._prune_timer = self.create_timer(PRUNE_PERIOD, self._prune_callback)
        self._diagnostics_timer = self.create_timer(1.0, self._diagnostics_callback)
        goal = config.goal_category or 'goal_point'
        self.get_logger().info(f'listening on scan/{{{",".join(config.categories)}}}, goal from '
                               f'{goal}')

    def _declare_parameters(self) -> RewardNodeConfig:
        def read_only(text: str, **extra: object) -> ParameterDescriptor:
            return ParameterDescriptor(description=text, read_only=True, **extra)

        positive = [FloatingPointRange(from_value=1e-6, to_value=1e6)]
        specs = [
            ('categories', ['buttons', 'goal', 'hazards', 'gremlins'],
             read_only('LiDAR categories; each is read from scan/<category>')),
            ('goal_category', 'goal', read_only(
                "the category holding the goal; '' to take the goal from goal_point")),
            ('tau', DEFAULTS.tau, ParameterDescriptor(
                description="Algorithm 2's threshold (applied at runtime)",
                floating_point_range=positive)),
            ('alpha', DEFAULTS.alpha, ParameterDescriptor(
                description='weight of r_int in reff/r_total = r_ext + alpha r_int, published '
                            'with use_step_records (applied at runtime)',
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e6)])),
            ('beta', DEFAULTS.beta, ParameterDescriptor(
                description='goal loss penalty / recovery bonus (applied at runtime)',
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e6)])),
            ('max_dist', 0.0, read_only(
                "distance (m) where a vicinity reaches 0; 0 uses each scan's range_max",
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e4)])),
            ('num_bins', 0, read_only('max-pool each scan into this many bins; 0 keeps all',
                                      integer_range=[IntegerRange(from_value=0,
                                                                  to_value=100000, step=1)])),
            ('sync_timeout', 0.5, read_only(
                'seconds to wait for all scans (and the step record) of one stamp',
                floating_point_range=positive)),
            ('max_beams', 10000, read_only('scans with more beams are dropped', integer_range=[
                IntegerRange(from_value=1, to_value=10_000_000, step=1)])),
            ('use_step_records', False, read_only(
                "wait for the simulator's reff/step record of each stamp (episode starts)")),
            ('session', '', read_only(
                "with use_step_records: name of the simulator session to follow; '' follows "
                "the first step record's session")),
            ('reliable', False, read_only('reliable deep queues (lockstep runs)')),
            ('compute_kappa', True, read_only('compute the algebraic connectivity')),
            ('publish_graph', True, read_only('publish the graph as a MarkerArray')),
            ('graph_rate', 5.0, read_only(
                'most graph MarkerArrays per second (building them costs more than the reward)',
                floating_point_range=[FloatingPointRange(from_value=0.01, to_value=1000.0)])),
            ('zero_is_invalid', True, read_only(
                '0.0 readings are invalid (no return) even when range_min is 0, as real '
                'drivers mean them')),
            ('restart_jump', 1.0, read_only(
                'seconds a stamp may go back before it is a restart (bag loop, simulator '
                'restart): the r_int history restarts; smaller steps back are dropped; '
                'not used with use_step_records',
                floating_point_range=[FloatingPointRange(from_value=1e-3, to_value=1e9)])),
            ('odom_topic', 'odom', read_only(
                'nav_msgs/Odometry of the robot base, for a goal_point in its frame '
                "(goal_category '')")),
            ('odom_tolerance', 0.1, read_only(
                'seconds between a scan and the nearest odometry sample, at most, to place a '
                'world-frame goal in the scan frame',
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e6)])),
            ('odom_history', 2.0, read_only(
                'seconds of odometry kept to match scan stamps',
                floating_point_range=positive)),
            ('laser_x', 0.0, read_only(
                "the scan frame's x (m) in the odometry's child frame (the base)",
                floating_point_range=[FloatingPointRange(from_value=-1e3, to_value=1e3)])),
            ('laser_y', 0.0, read_only(
                "the scan frame's y (m) in the odometry's child frame (the base)",
                floating_point_range=[FloatingPointRange(from_value=-1e3, to_value=1e3)])),
            ('laser_yaw', 0.0, read_only(
                "the scan frame's yaw (rad) on the base; pi for a LiDAR facing backwards",
                floating_point_range=[FloatingPointRange(from_value=-10.0, to_value=10.0)])),
        ]
        values = {name: self.declare_parameter(name, default, descriptor).value
                  for name, default, descriptor in specs}
        values['categories'] = tuple(values['categories'])
        values['reward'] = RewardSettings(*(values.pop(name) for name in REWARD_PARAMETERS))
        config = RewardNodeConfig(**values)
        self._settings(config).reward_config()  # raises ValueError on a bad combination
        return config

    def _warm_up(self) -> None:
        """Load the compiled kernels now, so the first scan is not slow (or timed)."""
        probe = EffectiveResistanceReward(self._settings(self.config).reward_config(), 1,
                                          num_bins=8)
        empty = np.zeros((1, len(self.config.categories), 8))
        override = None if self.config.goal_category else np.zeros((1, 2))
        probe.reset(empty, goal_override=override, keep_graphs=True)
        probe.step(empty, goal_override=override)
        probe.step(empty, goal_override=override, keep_graphs=True)
        scan_to_vicinity(np.ones(4), 0.0, 0.1, 0.0, 2.0, 1.0)

    @staticmethod
    def _settings(config: RewardNodeConfig) -> ScanSetSettings:
        return ScanSetSettings(
            categories=config.categories, goal_category=config.goal_category,
            tau=config.reward.tau, alpha=config.reward.alpha, beta=config.reward.beta,
            max_dist=config.reward.max_dist,
            num_bins=config.num_bins, compute_kappa=config.compute_kappa,
            zero_is_invalid=config.zero_is_invalid)

    # ---------------------------------------------------------------- callbacks
    def _parameters_callback(self, parameters: list) -> SetParametersResult:
        changes = {}
        for parameter in parameters:
            if parameter.name not in RUNTIME_PARAMETERS:
                continue
            changes[parameter.name] = float(parameter.value)
        if not changes:
            return SetParametersResult(successful=True)
        try:
            candidate = replace(self.config, reward=replace(self.config.reward, **changes))
            reward = ScanSetReward(self._settings(candidate))
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self.config = candidate
        # The next observation starts a fresh r_int history under the new values.
        self._reward = reward
        self.get_logger().info(f'applied {changes}; r_int restarts from the next scan')
        return SetParametersResult(successful=True)

    def _goal_callback(self, message: PointStamped) -> None:
        if not (math.isfinite(message.point.x) and math.isfinite(message.point.y)):
            # Keeping the previous goal would score progress toward a place no one asked for.
            self._count_invalid('goal_point not finite')
            self._clear_goal('goal_point not finite')
            return
        if not message.header.frame_id and self._goal is None:
            self.get_logger().info('goal_point has no frame_id: taken in the scan frame')
        self._goal = Goal(message.point.x, message.point.y, message.header.frame_id)

    def _clear_goal(self, why: str) -> None:
        if self._goal is not None:
            self.get_logger().warning(f'goal cleared ({why}): no goal until the next good '
                                      'goal_point')
        self._goal = None

    def _odom_callback(self, message: Odometry) -> None:
        stamp, frame, pose = odometry_pose(message)
        if not pose.is_finite():
            self._count_invalid('odometry pose not finite')
            return
        if self._frames.add_odometry(stamp, frame, pose):
            self.get_logger().warning('odometry stamps jumped back more than restart_jump: '
                                      'the pose history restarts')

    def _step_callback(self, message: DiagnosticArray) -> None:
        stamp = time_to_ns(message.header.stamp)
        problem = record_problem(message)
        if problem is not None:
            self._count_invalid(problem)
            return
        record = read_record(message)
        if self.config.use_step_records and stamp == self._gate.last_answered:
            # The simulator published its pending observation again (a stall): whoever
            # waits for this stamp's reward gets it again.
            self.counts['repeated'] += 1
            for publisher, output in self._last_outputs:
                publisher.publish(output)
            return
        if self._foreign(stamp, record):
            return
        self._records[stamp] = (bool(record.get('episode_start', False)),
                                float(record.get('r_ext', 0.0)))
        self._try_process(stamp)

    def _foreign(self, stamp: int, record: dict | None = None) -> bool:
        """With step records: tell (and count) whether a message is not for this run.

        Another session's or one older than the newest processed stamp is counted as
        foreign; a copy of that stamp's (the simulator re-publishing an observation
        after a stall) is passed over here and answered by its record.
        """
        if not self.config.use_step_records:
            return False
        gate = self._gate
        problem = gate.stamp_problem(stamp)
        if problem is None and record is not None:
            problem = gate.record_problem(record)
        if problem is None and stamp == gate.last_answered:
            return True  # a copy of the newest processed stamp: its record re-sends it
        if problem is None:
            return False
        self.counts['foreign'] += 1
        self.reasons[problem] += 1
        return True

    def _scan_callback(self, category: int, message: LaserScan) -> None:
        self.counts['received'] += 1
        stamp = time_to_ns(message.header.stamp)
        if self._foreign(stamp):
            return
        problem = scan_problem(message, self.config.max_beams, self.config.reward.max_dist,
                               allow_negative_increment=True)
        # With step records, the same stamp again is the simulator re-publishing an
        # observation not yet processed (a stall): it fills the set in.
        again = self.config.use_step_records and stamp == self._last_stamp[category]
        if problem is None and stamp <= self._last_stamp[category] and not again:
            jump = self._last_stamp[category] - stamp
            if not self.config.use_step_records and jump > seconds_ns(self.config.restart_jump):
                self._restart(jump)
            else:
                problem = 'stamp went backwards or repeated'
        if problem is not None:
            self._count_invalid(problem)
            return
        self._last_stamp[category] = stamp
        self._groups.add(stamp, category, message)
        self._try_process(stamp)

    def _restart(self, jump: int) -> None:
        """Start over after time jumped back: a bag looped or the simulator restarted."""
        self.counts['restarts'] += 1
        dropped = self._groups.clear()
        if dropped:
            self.counts['dropped'] += dropped
            self.reasons['incomplete set of scans at a restart'] += dropped
        self._last_stamp = [-1] * len(self.config.categories)
        # A fresh reward: r_int starts again from the next observation.
        self._reward = ScanSetReward(self._settings(self.config))
        self.get_logger().warning(
            f'scan stamps jumped back {jump / 1e9:.3f} s (more than restart_jump): taken as a '
            f'restart; r_int restarts, {dropped} pending set(s) dropped')

    def _prune_callback(self) -> None:
        self._count_dropped(self._groups.expire(self.config.sync_timeout, PRUNE_MAX_STEP))
        oldest = self._groups.oldest()
        for stamp in [s for s in self._records if oldest is None or s < oldest]:
            if stamp < max(self._last_stamp):
                del self._records[stamp]

    def _diagnostics_callback(self) -> None:
        message = DiagnosticArray()
        message.header.stamp = self.get_clock().now().to_msg()
        level = DiagnosticStatus.WARN if self.reasons else DiagnosticStatus.OK
        status = DiagnosticStatus(name='reward_node: inputs', level=level,
                                  hardware_id=self.get_name(),
                                  message=', '.join(f'{k}: {v}' for k, v in
                                                    self.reasons.most_common(3)) or 'ok')
        values = dict(self.counts)
        if self.counts['processed']:
            values['compute_us_mean'] = round(
                1e6 * self.compute_seconds / self.counts['processed'], 1)
        values.update({f'reason: {k}': v for k, v in self.reasons.items()})
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        message.status = [status]
        self._diagnostics_publisher.publish(message)

    # ---------------------------------------------------------------- processing
    def _count_dropped(self, dropped: list[tuple[int, bool]]) -> None:
        """Count the sets dropped unprocessed: (stamp, complete) each."""
        for stamp, complete in dropped:
            self._records.pop(stamp, None)
            self.counts['dropped'] += 1
            self.reasons['no step record for the scans' if complete
                         else 'incomplete set of scans'] += 1

    def _count_invalid(self, reason: str) -> None:
        self.counts['invalid'] += 1
        self.reasons[reason] += 1
        if self.reasons[reason] == 1:
            self.get_logger().warning(f'dropped input: {reason}')

    def _count_goal_refused(self, reason: str) -> None:
        self.counts['goal_refused'] += 1
        self.reasons[reason] += 1
        if self.reasons[reason] == 1:
            self.get_logger().warning(f'goal refused (R_eff +inf for these scans): {reason}')

    def _try_process(self, stamp: int) -> None:
        if not self._groups.is_complete(stamp):
            return
        if self.config.use_step_records and stamp not in self._records:
            return
        scans, older = self._groups.take(stamp)
        start, extrinsic = self._records.pop(stamp, (False, None))
        self._gate.answer(stamp)
        self._count_dropped(older)
        begin = time.perf_counter()
        try:
            result = self._evaluate(scans, start, stamp)
        except ValueError as error:
            self._count_invalid(str(error))
            return
        self.compute_seconds += time.perf_counter() - begin
        self.counts['processed'] += 1
        self._publish(stamp, scans[0].header.frame_id, *result, extrinsic)

    def _evaluate(self, scans: dict, start: bool, stamp: int) -> tuple[GraphMetrics, float]:
        readings = [ScanReading(scan_ranges(s), s.angle_min, s.angle_increment, s.range_min,
                                s.range_max) for s in (scans[c] for c in range(len(scans)))]
        goal_point = refused = None
        if not self.config.goal_category and self._goal is not None:
            goal_point, refused = self._frames.resolve(self._goal, scans[0].header.frame_id,
                                                       stamp)
        # Graph markers cost more than the reward: build them only for a listener.
        keep = (self.config.publish_graph and time.monotonic() >= self._next_graph
                and self._graph_publisher.get_subscription_count() > 0)
        if keep:
            self._next_graph = time.monotonic() + 1.0 / self.config.graph_rate
        result = self._reward.evaluate(readings, start, goal_point, keep_graphs=keep)
        self.counts['invalid_readings'] += result.invalid_readings
        if refused is not None:
            self._count_goal_refused(refused)
        if not self.config.goal_category and goal_point is None:
            self.counts['scans_without_goal'] += 1
        return result.metrics, result.intrinsic

    def _publish(self, stamp: int, frame_id: str, metrics: GraphMetrics,
                 intrinsic: float, extrinsic: float | None) -> None:
        resistance = float(metrics.resistance[0])
        kappa = float(metrics.kappa[0])
        if not math.isfinite(intrinsic) or math.isnan(resistance) or not math.isfinite(kappa):
            self._count_invalid('non-finite result withheld')
            return
        self._r_eff_publisher.publish(Float64(data=resistance))
        self._r_int_publisher.publish(Float64(data=intrinsic))
        self._kappa_publisher.publish(Float64(data=kappa))
        self._visible_publisher.publish(Bool(data=bool(metrics.goal_visible[0])))
        stamped = Vector3Stamped()
        stamped.header.stamp = ns_to_time(stamp)
        stamped.header.frame_id = frame_id
        stamped.vector.x, stamped.vector.y, stamped.vector.z = resistance, intrinsic, kappa
        self._stamped_publisher.publish(stamped)
        # Only the stamped output is sent again for a copy: a listener can tell it is one.
        self._last_outputs = [(self._stamped_publisher, stamped)]
        if extrinsic is not None:
            total = float(total_reward(extrinsic, intrinsic, self.config.reward.alpha))
            self._r_total_publisher.publish(Float64(data=total))
        if metrics.graphs is not None:
            graph = metrics.graphs.graph(0)
            self._graph_publisher.publish(graph_markers(
                graph.position, graph.categories, graph.edges(), stamped.header))


def main(args: list[str] | None = None) -> None:
    """Run the reward node until Ctrl-C."""
    sys.exit(spin_node(RewardNode, args, 'reward_node'))


if __name__ == '__main__':
    main()
