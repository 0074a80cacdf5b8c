"""What the nodes promise, checked on their topics against the in-process core.

reward_node applies tau and beta set at runtime to the very next scans (R_eff and
r_int as the core computes them with the new values); policy_node refuses scans
whose beam count is not its checkpoint's, and commands linear.x = action[0] *
max_speed, angular.z = action[1] * max_yaw_rate, which moves the simulator as the
env moves under that action.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, LaserScan, MagneticField
from std_msgs.msg import Float64
import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import load_checkpoint, ObservationLayout, save_checkpoint
from reff_policy.policy_node import PolicyNode
from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.graph import GraphConfig
from reff_reward.intrinsic_reward import RewardWeights
from reff_reward.scan_model import scan_to_vicinity
from reff_reward_ros.reward_node import RewardNode
from reff_ros import qos
from reff_ros.conversions import ns_to_time, scan_ranges, vicinity_to_scan
from reff_ros.step_record import read_record, STEP_FIELDS
from reff_sim.point_env import PointTaskEnv
from reff_sim.point_robot import PointRobotConfig
from reff_sim.sim_node import SimNode
from ros_helpers import Probe, ros_context, spin_until

# ---------------------------------------------------------------- reward_node at runtime

REWARD_CATEGORIES = ('obstacles', 'goal')
BINS, MAX_DIST = 32, 3.0


def scan_set(obstacle: float, goal: float) -> np.ndarray:
    """(2, 32) vicinities: an obstacle whose halves differ by 0.2, the goal at bins 12-13.

    tau 0.1 splits the obstacle in two nodes, tau 0.3 keeps it one; ``goal`` 0 hides it.
    """
    vicinity = np.zeros((2, BINS))
    vicinity[0, 3:6] = obstacle
    vicinity[0, 6:9] = obstacle + 0.2
    vicinity[1, 12:14] = goal
    return vicinity


def on_the_wire(scan: LaserScan) -> LaserScan:
    """Return the scan as a subscriber gets it (float32 angles and ranges)."""
    return deserialize_message(serialize_message(scan), LaserScan)


def core_outputs(scans: list[list[LaserScan]], tau: float, beta: float,
                 alpha: float = 10.0) -> list[tuple[float, float]]:
    """(R_eff, r_int) of the core on these scans: a fresh episode from the first set."""
    readings = [[scan_to_vicinity(scan_ranges(s), s.angle_min, s.angle_increment,
                                  s.range_min, s.range_max)
                 for s in map(on_the_wire, one)] for one in scans]
    config = RewardConfig(REWARD_CATEGORIES, graph=GraphConfig(tau=tau, max_dist=MAX_DIST,
                                                               wrap=readings[0][0].full_circle),
                          weights=RewardWeights(alpha=alpha, beta=beta))
    core = EffectiveResistanceReward(config, bearings=readings[0][0].bearings)
    vicinities = [np.stack([r.values for r in one])[None] for one in readings]
    first = core.reset(vicinities[0])
    outputs = [(float(first.resistance[0]), 0.0)]
    for vicinity in vicinities[1:]:
        step = core.step(vicinity)
        outputs.append((float(step.metrics.resistance[0]), float(step.intrinsic[0])))
    return outputs


def test_reward_node_applies_runtime_tau_and_beta_to_the_next_scans():
    stamps = iter(range(1_000_000_000, 2_000_000_000, 20_000_000))
    with ros_context() as context:
        reward = RewardNode(context=context, parameter_overrides=[
            Parameter('categories', value=list(REWARD_CATEGORIES)),
            Parameter('max_dist', value=MAX_DIST), Parameter('reliable', value=True),
            Parameter('publish_graph', value=False)])
        probe = Probe(context)
        outputs = probe.listen(Vector3Stamped, 'reff/reward', qos.LOCKSTEP)
        publisher = Node('scan_source', context=context)
        topics = [publisher.create_publisher(LaserScan, f'scan/{name}', qos.LOCKSTEP)
                  for name in REWARD_CATEGORIES]
        executor = SingleThreadedExecutor(context=context)
        for node in (reward, probe.node, publisher):
            executor.add_node(node)

        def send(vicinities: list[np.ndarray]) -> list[list[LaserScan]]:
            sent = []
            for vicinity in vicinities:
                stamp = ns_to_time(next(stamps))
                one = [vicinity_to_scan(v, 0.0, MAX_DIST, stamp, 'laser', 0.02)
                       for v in vicinity]
                for topic, scan in zip(topics, one):
                    topic.publish(scan)
                count = len(outputs) + 1
                assert spin_until(executor, lambda: len(outputs) == count), 'no output'
                sent.append(one)
            return sent

        def published(count: int) -> list[tuple[float, float]]:
            return [(m.vector.x, m.vector.y) for m in outputs[-count:]]

        assert spin_until(executor, lambda: all(t.get_subscription_count() for t in topics))
        send([scan_set(0.4, 0.5), scan_set(0.45, 0.55)])
        # tau: the next scans are segmented with it, R_eff and r_int follow (r_int restarts).
        assert all(r.successful for r in reward.set_parameters([Parameter('tau', value=0.3)]))
        scans = send([scan_set(0.4, 0.5), scan_set(0.45, 0.6), scan_set(0.5, 0.6)])
        expected = core_outputs(scans, tau=0.3, beta=5.0)
        assert published(3) == expected
        old = core_outputs(scans, tau=0.1, beta=5.0)
        assert min(abs(a[0] - b[0]) for a, b in zip(expected, old)) > 1e-3
        # beta: the goal lost costs -beta, found again pays +beta, at the new value.
        assert all(r.successful for r in reward.set_parameters([Parameter('beta', value=2.5)]))
        scans = send([scan_set(0.4, 0.5), scan_set(0.4, 0.0), scan_set(0.4, 0.5)])
        expected = core_outputs(scans, tau=0.3, beta=2.5)
        assert [r_int for _, r_int in expected] == [0.0, -2.5, 2.5]
        assert published(3) == expected
        # tau and beta together, in one call.
        assert all(r.successful for r in reward.set_parameters(
            [Parameter('tau', value=0.1), Parameter('beta', value=7.0)]))
        scans = send([scan_set(0.4, 0.5), scan_set(0.45, 0.55), scan_set(0.45, 0.0)])
        expected = core_outputs(scans, tau=0.1, beta=7.0)
        assert expected[2][1] == -7.0
        assert published(3) == expected
        assert reward.counts['dropped'] == 0 and reward.counts['invalid'] == 0


def test_reward_node_publishes_r_total_with_the_runtime_alpha():
    """With step records, reff/r_total is the record's r_ext + alpha r_int, alpha as set now."""
    stamps = iter(range(1_000_000_000, 2_000_000_000, 20_000_000))
    with ros_context() as context:
        reward = RewardNode(context=context, parameter_overrides=[
            Parameter('categories', value=list(REWARD_CATEGORIES)),
            Parameter('max_dist', value=MAX_DIST), Parameter('reliable', value=True),
            Parameter('use_step_records', value=True), Parameter('publish_graph', value=False)])
        probe = Probe(context)
        outputs = probe.listen(Vector3Stamped, 'reff/reward', qos.LOCKSTEP)
        totals = probe.listen(Float64, 'reff/r_total', qos.LOCKSTEP)
        source = Node('scan_source', context=context)
        topics = [source.create_publisher(LaserScan, f'scan/{name}', qos.LOCKSTEP)
                  for name in REWARD_CATEGORIES]
        records = source.create_publisher(DiagnosticArray, 'reff/step', qos.LOCKSTEP)
        executor = SingleThreadedExecutor(context=context)
        for node in (reward, probe.node, source):
            executor.add_node(node)
        assert spin_until(executor, lambda: all(t.get_subscription_count() for t in topics)
                          and records.get_subscription_count())

        def send(vicinity: np.ndarray, r_ext: float, start: bool) -> tuple[float, float]:
            stamp = ns_to_time(next(stamps))
            for topic, v in zip(topics, vicinity):
                topic.publish(vicinity_to_scan(v, 0.0, MAX_DIST, stamp, 'laser', 0.02))
            record = DiagnosticArray()
            record.header.stamp = stamp
            record.status = [DiagnosticStatus(name='reff/step', values=[
                KeyValue(key=key, value=value) for key, value in (
                    ('episode', '0'), ('step', '0'), ('r_ext', repr(r_ext)),
                    ('terminated', 'False'), ('truncated', 'False'),
                    ('episode_start', str(start)))])]
            records.publish(record)
            count = len(totals) + 1
            assert spin_until(executor, lambda: len(totals) == len(outputs) == count)
            return outputs[-1].vector.y, totals[-1].data

        assert send(scan_set(0.4, 0.5), 0.25, True) == (0.0, 0.25)
        r_int, total = send(scan_set(0.4, 0.0), 0.5, False)  # the goal lost: r_int = -beta
        assert (r_int, total) == (-5.0, 0.5 + 10.0 * -5.0)
        assert all(r.successful for r in reward.set_parameters([Parameter('alpha', value=4.0)]))
        # r_int restarts under the new values; the goal found again pays +beta, weighted 4.
        assert send(scan_set(0.4, 0.0), -0.125, False) == (0.0, -0.125)
        r_int, total = send(scan_set(0.4, 0.5), 1.0, False)
        assert (r_int, total) == (5.0, 1.0 + 4.0 * 5.0)
        assert reward.counts['dropped'] == 0 and reward.counts['invalid'] == 0


# ---------------------------------------------------------------- policy_node

POLICY_CATEGORIES = ('buttons', 'goal', 'hazards', 'gremlins')
LAYOUT = ObservationLayout.of_task('navigation1', POLICY_CATEGORIES, 32)
ACTION = (0.3, -0.7)
ROBOT = PointRobotConfig()


@pytest.fixture
def asymmetric_checkpoint(tmp_path):
    """Return a checkpoint whose mean action is (0.3, -0.7) whatever it sees."""
    model = ActorCritic(LAYOUT.size)
    with torch.no_grad():
        model.actor.weight.zero_()
        model.actor.bias.copy_(torch.tensor(ACTION))
    path = tmp_path / 'asymmetric.pt'
    save_checkpoint(path, model, LAYOUT)
    loaded, _, _ = load_checkpoint(path)
    actions = loaded.act_deterministic(torch.randn(5, LAYOUT.size))
    assert actions.tolist() == [[float(np.float32(a)) for a in ACTION]] * 5
    return path


def observation_messages(stamp_ns: int, beams: dict[str, int]) -> list[tuple[str, object]]:
    """One observation's messages: a scan per category (``beams`` of them), IMU, odometry."""
    stamp = ns_to_time(stamp_ns)
    messages = []
    for name in POLICY_CATEGORIES:
        count = beams.get(name, 32)
        vicinity = np.zeros(count)
        vicinity[count // 4] = 0.5
        messages.append((f'scan/{name}', vicinity_to_scan(vicinity, 0.0, 3.0, stamp,
                                                          'base_scan', 0.02)))
    imu = Imu()
    imu.header.stamp = stamp
    imu.linear_acceleration.z = 9.81
    magnetic = MagneticField()
    magnetic.header.stamp = stamp
    magnetic.magnetic_field.x = 5e-5
    odometry = Odometry()
    odometry.header.stamp = stamp
    odometry.child_frame_id = 'base_link'
    messages += [('imu/data_raw', imu), ('imu/mag', magnetic), ('odom', odometry)]
    return messages


class ErrorLog:
    """Wraps a node's logger, keeping what it logs as errors."""

    def __init__(self, logger: object) -> None:
        self.logger = logger
        self.errors: list[str] = []

    def error(self, message: str, **kwargs: object) -> bool:
        self.errors.append(message)
        return self.logger.error(message, **kwargs)

    def __getattr__(self, name: str) -> object:
        return getattr(self.logger, name)


def test_policy_node_refuses_scans_whose_beam_count_is_not_the_checkpoints(
        asymmetric_checkpoint, monkeypatch):
    with ros_context() as context:
        policy = PolicyNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(asymmetric_checkpoint)),
            Parameter('reliable', value=True)])
        log = ErrorLog(policy.get_logger())
        monkeypatch.setattr(policy, 'get_logger', lambda: log)
        probe = Probe(context)
        commands = probe.listen(Twist, 'cmd_vel', qos.LOCKSTEP)
        source = Node('observation_source', context=context)
        publishers = {}
        for topic, kind in [(f'scan/{n}', LaserScan) for n in POLICY_CATEGORIES] + [
                ('imu/data_raw', Imu), ('imu/mag', MagneticField), ('odom', Odometry)]:
            publishers[topic] = source.create_publisher(kind, topic, qos.LOCKSTEP)
        executor = SingleThreadedExecutor(context=context)
        for node in (policy, probe.node, source):
            executor.add_node(node)
        assert spin_until(executor, lambda: all(
            p.get_subscription_count() for p in publishers.values()))
        # The first has the checkpoint's 128 LiDAR values in all, the wrong ones per scan.
        wrong = [{'buttons': 31, 'goal': 33}, dict.fromkeys(POLICY_CATEGORIES, 16),
                 {'hazards': 48}, dict.fromkeys(POLICY_CATEGORIES, 64)]
        for k, beams in enumerate(wrong):
            for topic, message in observation_messages(1_000_000_000 + k * 20_000_000, beams):
                publishers[topic].publish(message)
            assert spin_until(executor, lambda: policy.refused + policy.actions_sent == k + 1)
            assert policy.refused == k + 1 and policy.actions_sent == 0, beams
        assert len(log.errors) == 1 and 'beams' in log.errors[0], log.errors
        # A good observation after them is answered: the only command ever sent.
        for topic, message in observation_messages(2_000_000_000, {}):
            publishers[topic].publish(message)
        assert spin_until(executor, lambda: len(commands) == 1)
        assert policy.actions_sent == 1 and policy.refused == len(wrong)
        assert len(log.errors) == 1
        assert commands[0].linear.x == float(np.float32(ACTION[0])) * ROBOT.max_speed
        assert commands[0].angular.z == float(np.float32(ACTION[1])) * ROBOT.max_yaw_rate


def test_policy_node_commands_throttle_and_steering_and_the_sim_moves_by_them(
        asymmetric_checkpoint):
    steps, seed = 20, 1
    throttle, steering = (float(np.float32(a)) for a in ACTION)
    with ros_context() as context:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('seed', value=seed)])
        policy = PolicyNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(asymmetric_checkpoint)),
            Parameter('lockstep', value=True)])
        probe = Probe(context)
        commands = probe.listen(TwistStamped, 'cmd_vel', qos.LOCKSTEP)
        records = probe.listen(DiagnosticArray, 'reff/step', qos.LOCKSTEP)
        executor = SingleThreadedExecutor(context=context)
        for node in (sim, policy, probe.node):
            executor.add_node(node)
        assert spin_until(executor, lambda: len(records) > steps and len(commands) >= steps,
                          30.0)
        seen = [read_record(m) for m in records[:steps + 1]]
        answered = [(c.header.stamp.sec, c.header.stamp.nanosec) for c in commands[:steps]]
        twists = [(c.twist.linear.x, c.twist.angular.z) for c in commands[:steps]]
        stamps = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in records[:steps]]
    # Each command answers its observation with action[0] * max_speed, action[1] * yaw rate.
    assert answered == stamps
    assert twists == [(throttle * ROBOT.max_speed, steering * ROBOT.max_yaw_rate)] * steps
    assert [r['step'] for r in seen] == list(range(steps + 1))
    assert [tuple(r) for r in seen] == [STEP_FIELDS] * (steps + 1)
    assert [(r['throttle'], r['steering']) for r in seen[1:]] == [(throttle, steering)] * steps
    # The simulator moved as the env does under (0.3, -0.7), not under the swapped action.
    poses = {}
    for action in (ACTION, ACTION[::-1]):
        env = PointTaskEnv('navigation', 1)
        env.reset(seed=seed)
        trace = [(env.robot.x, env.robot.y, env.robot.yaw)]
        for _ in range(steps):
            env.step(np.array(action, dtype=np.float32))
            trace.append((env.robot.x, env.robot.y, env.robot.yaw))
        env.close()
        poses[action] = np.array(trace)
    topic_poses = np.array([(r['x'], r['y'], r['yaw']) for r in seen])
    np.testing.assert_array_equal(topic_poses, poses[ACTION])
    assert np.abs(poses[ACTION][-1] - poses[ACTION[::-1]][-1]).max() > 0.01
    assert np.abs(topic_poses[-1] - topic_poses[0]).max() > 0.01


def test_a_node_spins_on_the_executor_its_parameter_names_and_refuses_a_bad_one():
    from reff_ros.node_runner import make_executor

    with ros_context() as context:
        plain = Node('plain_executor', context=context)
        executor = make_executor(plain)
        assert isinstance(executor, SingleThreadedExecutor)
        assert plain.get_parameter('executor').value == 'single_threaded'
        assert plain.describe_parameter('executor').read_only
        executor.shutdown()
        events = Node('events_executor', context=context, parameter_overrides=[
            Parameter('executor', value='events')])
        executor = make_executor(events)
        assert not isinstance(executor, SingleThreadedExecutor)
        executor.shutdown()
        for name, refused, reason in (('bogus', None, 'must be one of'),
                                      ('events', {'events': 'not here'}, 'not here')):
            node = Node(f'refusing_{name}', context=context, parameter_overrides=[
                Parameter('executor', value=name)])
            with pytest.raises(ValueError, match=reason):
                make_executor(node, refused=refused)
