"""In-process node tests: private rclpy context, loopback DDS, the test run's own domain."""

import math
import os
from pathlib import Path
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import ObservationLayout, save_checkpoint
from reff_policy.policy_node import PolicyNode
from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.graph import GraphConfig
from reff_reward.scan_model import scan_to_vicinity
from reff_reward_ros.reward_node import RewardNode
from reff_ros import qos
from reff_ros.conversions import ns_to_time, scan_ranges, vicinity_to_scan
from reff_ros.step_record import read_record
from reff_sim.point_env import PointTaskEnv
from reff_sim.sim_node import SimNode
from ros_helpers import fresh_domain, Probe, ros_context, spin_until

CATEGORIES = ['buttons', 'goal', 'hazards', 'gremlins']


def lockstep_nodes(context, seed):
    sim = SimNode(context=context, parameter_overrides=[
        Parameter('task', value='navigation'), Parameter('level', value=1),
        Parameter('seed', value=seed), Parameter('lockstep', value=True),
        # This test is about what the topics carry, not stalls: on a loaded machine the
        # watchdog's re-published observations would show up as repeated records.
        Parameter('stall_timeout', value=120.0)])
    reward = RewardNode(context=context, parameter_overrides=[
        Parameter('categories', value=CATEGORIES), Parameter('use_step_records', value=True),
        Parameter('reliable', value=True), Parameter('max_dist', value=3.0),
        Parameter('publish_graph', value=False)])
    return sim, reward


def test_lockstep_topics_match_the_in_process_env_and_reward():
    seed, steps = 5, 120
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 2)).astype(np.float32)
    with ros_context() as context:
        sim, reward = lockstep_nodes(context, seed)
        probe = Probe(context)
        outputs = probe.listen(Vector3Stamped, 'reff/reward', qos.LOCKSTEP)
        scans = probe.listen(LaserScan, 'scan/goal', qos.LOCKSTEP)
        records = probe.listen(DiagnosticArray, 'reff/step', qos.LOCKSTEP)
        driver = Node('driver', context=context)
        commands = driver.create_publisher(TwistStamped, 'cmd_vel', qos.LOCKSTEP)
        executor = SingleThreadedExecutor(context=context)
        for node in (sim, reward, probe.node, driver):
            executor.add_node(node)
        # Each late joiner's history comes on its own: wait for the scans' too.
        assert spin_until(executor, lambda: len(outputs) == len(scans) == len(records) == 1)
        for k, action in enumerate(actions):
            # Each command answers the newest observation: it carries that record's stamp.
            command = TwistStamped()
            command.header.stamp = records[-1].header.stamp
            command.twist.linear.x = float(action[0]) * 1.5
            command.twist.angular.z = float(action[1]) * 3.0
            commands.publish(command)
            assert spin_until(executor, lambda: len(outputs) == len(scans) == len(records)
                              == k + 2), f'step {k}'
        assert reward.counts['dropped'] == 0 and reward.counts['invalid'] == 0
        assert spin_until(executor, lambda: len(records) == steps + 1)
        steps_seen = [read_record(m) for m in records]
        assert steps_seen[0]['episode_start'] and steps_seen[0]['step'] == 0
        assert [r['step'] for r in steps_seen] == list(range(steps + 1))
        assert all(isinstance(r['r_ext'], float) for r in steps_seen)
        topic_r_int = [m.vector.y for m in outputs]
        topic_goal = [scan_to_vicinity(scan_ranges(s), s.angle_min, s.angle_increment,
                                       s.range_min, s.range_max).values for s in scans]
        for node in (sim, reward, probe.node, driver):
            node.destroy_node()

    env = PointTaskEnv('navigation', 1)
    core = EffectiveResistanceReward(RewardConfig(tuple(CATEGORIES),
                                                  graph=GraphConfig(max_dist=3.0)),
                                     bearings=env.bearings)
    observation, _ = env.reset(seed=seed)
    core.reset(env.lidar_view(observation)[None].astype(np.float64))
    expected_r_int = [0.0]
    expected_goal = [env.lidar_view(observation)[1]]
    for action in actions:
        observation, *_ = env.step(action)
        step = core.step(env.lidar_view(observation)[None].astype(np.float64))
        expected_r_int.append(float(step.intrinsic[0]))
        expected_goal.append(env.lidar_view(observation)[1])
    env.close()
    np.testing.assert_allclose(topic_goal, expected_goal, atol=1e-6)
    np.testing.assert_allclose(topic_r_int, expected_r_int, atol=1e-6)
    assert np.count_nonzero(expected_r_int) > steps // 2


def fuzz_scans():
    good = vicinity_to_scan(np.r_[np.full(4, 0.5), np.zeros(28)], 0.1, 3.0, ns_to_time(0),
                            'laser', 0.02)

    def variant(**fields):
        scan = LaserScan()
        for name in ('header', 'angle_min', 'angle_max', 'angle_increment', 'time_increment',
                     'scan_time', 'range_min', 'range_max', 'ranges', 'intensities'):
            setattr(scan, name, getattr(good, name))
        for name, value in fields.items():
            setattr(scan, name, value)
        return scan

    return {
        'nan': variant(ranges=np.full(32, np.nan, dtype=np.float32)),
        'negative': variant(ranges=np.full(32, -1.0, dtype=np.float32)),
        'empty': variant(ranges=np.zeros(0, dtype=np.float32)),
        'huge': variant(ranges=np.ones(100000, dtype=np.float32), angle_increment=6e-5),
        'short': variant(ranges=np.ones(16, dtype=np.float32)),
        'zero_increment': variant(angle_increment=0.0),
        'negative_increment': variant(angle_increment=-0.2),
        'good': good,
    }


def deliver(executor, reward, topic, message) -> None:
    """Publish ``message`` until the node received it (best effort may lose one)."""
    received = reward.counts['received']
    for _ in range(20):
        topic.publish(message)
        if spin_until(executor, lambda: reward.counts['received'] == received + 1, 2.0):
            return
    raise AssertionError('a scan was lost 20 times on loopback')


def test_malformed_scans_never_crash_and_never_publish_nan():
    with ros_context() as context:
        reward = RewardNode(context=context, parameter_overrides=[
            Parameter('categories', value=['obstacles', 'goal']),
            Parameter('max_dist', value=3.0)])
        probe = Probe(context)
        r_int = probe.listen(Float64, 'reff/r_int', qos.RELIABLE)
        r_eff = probe.listen(Float64, 'reff/r_eff', qos.RELIABLE)
        kappa = probe.listen(Float64, 'reff/kappa', qos.RELIABLE)
        diagnostics = probe.listen(DiagnosticArray, '/diagnostics', qos.RELIABLE)
        publisher = Node('fuzzer', context=context)
        topics = [publisher.create_publisher(LaserScan, f'scan/{c}', qos.SENSOR)
                  for c in ('obstacles', 'goal')]
        executor = SingleThreadedExecutor(context=context)
        for node in (reward, probe.node, publisher):
            executor.add_node(node)
        assert spin_until(executor, lambda: all(t.get_subscription_count() for t in topics))
        assert spin_until(executor, lambda: reward._r_int_publisher.get_subscription_count())
        cases = fuzz_scans()
        rng = np.random.default_rng(0)
        stamp = 1_000_000
        names = list(cases) * 6
        rng.shuffle(names)
        for name in names:
            stamp += 20_000_000
            for k, topic in enumerate(topics):
                # 'short' only on one category: beam counts differ across categories.
                message = cases[name] if (name != 'short' or k == 0) else cases['good']
                message.header.stamp = ns_to_time(stamp)
                deliver(executor, reward, topic, message)
        # A good set, then one stamped earlier: the second is dropped as going backwards.
        for offset in (20_000_000, -10_000_000):
            for topic in topics:
                message = cases['good']
                message.header.stamp = ns_to_time(stamp + offset)
                deliver(executor, reward, topic, message)
        # 48 sets of 2 scans, 6 of each case, then 2 more sets.
        assert reward.counts['received'] == 100
        # Per scan: 'empty', 'huge', 'zero_increment' and 'negative_increment' (32 beams 0.2 rad
        # apart: more than a full circle) drop both scans of their set, the late set both;
        # per set: 'short' reaches the core, which refuses the beam counts.
        assert dict(reward.reasons) == {
            'empty ranges': 12, '100000 beams, more than the 10000 allowed': 12,
            'angle_increment 0.0 is not a non-zero finite number': 12,
            '32 beams -0.20000000298023224 rad apart span more than a full circle': 12,
            'scans of one stamp differ in beam count or angles': 6,
            'stamp went backwards or repeated': 2}
        assert reward.counts['invalid'] == 56 and reward.counts['dropped'] == 0
        # 'nan', 'negative' and 'good' are used, 6 sets each, and the last good set: 19
        # results. NaN and negative readings count as invalid readings: 32 beams, 2 scans,
        # 12 sets.
        assert reward.counts['processed'] == 19
        assert reward.counts['invalid_readings'] == 32 * 2 * 12
        assert spin_until(executor, lambda: len(r_int) == len(r_eff) == len(kappa) == 19)
        assert all(not math.isnan(m.data) for m in r_int + r_eff + kappa)
        assert all(math.isfinite(m.data) for m in r_int + kappa)
        # /diagnostics lists each count and each reason with its number.
        expected = {'received': '100', 'processed': '19', 'invalid': '56', 'dropped': '0',
                    'invalid_readings': '768', 'restarts': '0', 'reason: empty ranges': '12',
                    'reason: scans of one stamp differ in beam count or angles': '6',
                    'reason: stamp went backwards or repeated': '2'}

        def reported() -> dict:
            return {v.key: v.value for m in diagnostics[-1:] for v in m.status[0].values
                    if m.status[0].name == 'reward_node: inputs'}

        assert spin_until(executor, lambda: expected.items() <= reported().items(), 3.0), (
            reported())
        assert diagnostics[-1].status[0].level == DiagnosticStatus.WARN
        for node in (reward, probe.node, publisher):
            node.destroy_node()


def test_runtime_parameters_are_applied_or_refused():
    with ros_context() as context:
        reward = RewardNode(context=context)
        applied = reward.set_parameters([Parameter('tau', value=0.12),
                                         Parameter('beta', value=2.0)])
        assert all(result.successful for result in applied)
        assert reward.config.reward.tau == 0.12 and reward.config.reward.beta == 2.0
        refused = reward.set_parameters([Parameter('tau', value=0.0)])
        assert not refused[0].successful and reward.config.reward.tau == 0.12
        assert reward.get_parameter('tau').value == 0.12
        # alpha and beta: 0 to 1e6; a negative one is refused and nothing changes.
        assert reward.set_parameters([Parameter('alpha', value=0.0)])[0].successful
        assert reward.config.reward.alpha == 0.0
        for name in ('alpha', 'beta'):
            assert not reward.set_parameters([Parameter(name, value=-1.0)])[0].successful
        assert (reward.config.reward.alpha, reward.config.reward.beta) == (0.0, 2.0)
        for name, value in (('categories', ['a']), ('max_dist', 2.0), ('num_bins', 8),
                            ('sync_timeout', 1.0), ('graph_rate', 1.0)):
            read_only = reward.set_parameters([Parameter(name, value=value)])
            assert not read_only[0].successful, name
            held = reward.config.reward if name == 'max_dist' else reward.config
            assert getattr(held, name) != value, name
        reward.destroy_node()


def test_bad_parameters_fail_at_start_with_a_clear_error():
    with ros_context() as context:
        with pytest.raises(ValueError, match='unknown goal category'):
            RewardNode(context=context, parameter_overrides=[
                Parameter('categories', value=['a', 'b']), Parameter('goal_category',
                                                                     value='goal')])
        with pytest.raises(ValueError, match='task must be one of'):
            SimNode(context=context, parameter_overrides=[Parameter('task', value='maze')])


@pytest.mark.parametrize('module, parameter, reason', [
    ('reff_sim.sim_node', 'task:=maze', 'task must be one of'),
    ('reff_sim.sim_node', 'level:=7', 'Parameter level out of range'),
    ('reff_reward_ros.reward_node', 'max_dist:=-1.0', 'Parameter max_dist out of range'),
    ('reff_policy.policy_node', 'checkpoint:=/nonexistent.pt', 'nonexistent.pt'),
    ('reff_sim.sim_node', 'executor:=bogus', 'executor must be one of'),
    ('reff_reward_ros.reward_node', 'executor:=5', 'executor'),
    ('reff_bags.player_node', 'ack_timeout:=-1.0', 'Parameter ack_timeout out of range')])
def test_an_executable_given_a_bad_parameter_says_why_in_a_line_and_exits_2(
        module, parameter, reason):
    bag = Path(__file__).resolve().parents[1] / 'bags' / 'sample_navigation1'
    extra = ['-p', f'bag:={bag}'] if 'player' in module else []
    done = subprocess.run([sys.executable, '-m', module, '--ros-args', '-p', parameter, *extra],
                          capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain())))
    name = module.rsplit('.', 1)[1]
    assert done.returncode == 2, done.stderr
    assert f'{name}: ' in done.stderr and reason in done.stderr, done.stderr
    assert 'Traceback' not in done.stderr


@pytest.fixture
def random_checkpoint(tmp_path):
    layout = ObservationLayout.of_task('navigation1', tuple(CATEGORIES), 32)
    path = tmp_path / 'policy.pt'
    save_checkpoint(path, ActorCritic(layout.size), layout)
    return path


def test_policy_node_drives_the_simulator_in_lockstep(random_checkpoint):
    with ros_context() as context:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('seed', value=1)])
        policy = PolicyNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(random_checkpoint)),
            Parameter('lockstep', value=True)])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(sim)
        executor.add_node(policy)
        assert spin_until(executor, lambda: policy.actions_sent >= 30, 20.0)
        # Every command answered the observation it was for, and each moved the sim a step.
        assert spin_until(executor, lambda: sim.counts['steps'] == policy.actions_sent, 5.0)
        assert sim.dropped == {} and sim.counts['stalls'] == 0
        sim.destroy_node()
        policy.destroy_node()


def test_policy_node_refuses_a_checkpoint_for_other_topics(random_checkpoint):
    with ros_context() as context:
        with pytest.raises(ValueError, match='expects LiDAR categories'):
            PolicyNode(context=context, parameter_overrides=[
                Parameter('checkpoint', value=str(random_checkpoint)),
                Parameter('categories', value=['goal', 'hazards', 'vases'])])
