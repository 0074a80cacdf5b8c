"""What docs/nodes.md and the node docstrings promise, each tested as written.

reward_node: ``reff/graph`` only when subscribed and at most ``graph_rate`` Hz (nothing with
``publish_graph`` false), ``sync_timeout`` for incomplete sets and their count in
``/diagnostics``, ``num_bins`` max-pooling. policy_node: the mean action, once per
observation and never for one older than the last answered. Checkpoints are read with
``weights_only``: a pickle that would run code is refused.
"""

import math
import pickle

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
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
from visualization_msgs.msg import MarkerArray

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import load_checkpoint, ObservationLayout, save_checkpoint
from reff_policy.policy_node import PolicyNode
from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.graph import GraphConfig
from reff_reward.scan_model import scan_to_vicinity
from reff_reward_ros import reward_node
from reff_reward_ros.reward_node import RewardNode
from reff_ros import qos, stamp_groups
from reff_ros.conversions import ns_to_time, scan_ranges, vicinity_to_scan
from ros_helpers import Probe, ros_context, spin_until

SECOND = 1_000_000_000
CATEGORIES = ['obstacles', 'goal']


def vicinities(shift: int = 0) -> np.ndarray:
    """(2, 32): obstacle returns on every other beam of 0-7, the goal at beams 12-13."""
    values = np.zeros((2, 32))
    values[0, 0:8:2] = 0.5
    values[1, 12 + shift:14 + shift] = [0.6, 0.55]
    return values


def scans_of(values: np.ndarray, stamp: int) -> list[LaserScan]:
    return [vicinity_to_scan(v, 0.0, 3.0, ns_to_time(stamp), 'laser', 0.02) for v in values]


class FakeTime:
    """Stands in for the reward node's ``time`` module: monotonic() is set by the test."""

    def __init__(self) -> None:
        self.now = 1000.0
        self.perf_counter = __import__('time').perf_counter

    def monotonic(self) -> float:
        return self.now


class Bench:
    """A reward node on ``scan/obstacles`` and ``scan/goal``, fed scan sets by the test."""

    def __init__(self, context, **parameters) -> None:
        settings = {'categories': CATEGORIES, 'max_dist': 3.0}
        settings.update(parameters)
        self.reward = RewardNode(context=context, parameter_overrides=[
            Parameter(name, value=value) for name, value in settings.items()])
        self.source = Node('source', context=context)
        self.topics = [self.source.create_publisher(LaserScan, f'scan/{c}', qos.LOCKSTEP)
                       for c in CATEGORIES]
        self.probe = Probe(context)
        self.diagnostics = self.probe.listen(DiagnosticArray, '/diagnostics', qos.RELIABLE)
        self.executor = SingleThreadedExecutor(context=context)
        for node in (self.reward, self.source, self.probe.node):
            self.executor.add_node(node)
        # The reward node's scan subscriptions are best effort: they still get reliable
        # writers' samples; each one is awaited below.
        assert spin_until(self.executor, lambda: all(
            t.get_subscription_count() for t in self.topics))

    def send(self, scan: LaserScan, category: int) -> None:
        received = self.reward.counts['received']
        for _ in range(20):
            self.topics[category].publish(scan)
            if spin_until(self.executor,
                          lambda: self.reward.counts['received'] == received + 1, 2.0):
                return
        raise AssertionError('a scan never reached the reward node')

    def send_set(self, values: np.ndarray, stamp: int) -> None:
        processed = self.reward.counts['processed']
        for category, scan in enumerate(scans_of(values, stamp)):
            self.send(scan, category)
        assert self.reward.counts['processed'] == processed + 1

    def reported(self) -> dict[str, str]:
        """Return the newest reward_node /diagnostics values."""
        for message in reversed(self.diagnostics):
            if message.status[0].name == 'reward_node: inputs':
                return {v.key: v.value for v in message.status[0].values}
        return {}


@pytest.fixture
def clock(monkeypatch) -> FakeTime:
    fake = FakeTime()
    monkeypatch.setattr(reward_node, 'time', fake)
    monkeypatch.setattr(stamp_groups, 'time', fake)  # where the node's groups keep arrivals
    return fake


@pytest.fixture
def built(monkeypatch) -> list:
    """Every graph MarkerArray the reward node builds."""
    made = []
    build = reward_node.graph_markers

    def counting(positions, categories, edges, header):
        made.append(header.stamp)
        return build(positions, categories, edges, header)

    monkeypatch.setattr(reward_node, 'graph_markers', counting)
    return made


def test_graph_markers_only_for_a_listener_and_at_most_graph_rate(clock, built):
    with ros_context() as context:
        bench = Bench(context, graph_rate=2.0)
        stamp = 10 * SECOND
        # Nobody listens: no graph is built, however many scans come and however slowly.
        for k in range(6):
            clock.now += 1.0
            stamp += SECOND // 50
            bench.send_set(vicinities(k % 2), stamp)
        assert built == []
        graphs = bench.probe.listen(MarkerArray, 'reff/graph', qos.RELIABLE)
        assert spin_until(bench.executor,
                          lambda: bench.reward._graph_publisher.get_subscription_count() == 1)
        # A listener: a graph at most every 1 / graph_rate = 0.5 s. Sets 0.125 s apart from
        # t = 0 to 2.0 s give graphs at 0, 0.5, 1.0, 1.5 and 2.0 s: 5 of 17.
        start = clock.now = 2048.0
        sent = []
        for k in range(17):
            clock.now = start + 0.125 * k
            stamp += SECOND // 50
            sent.append(stamp)
            bench.send_set(vicinities(k % 2), stamp)
        assert spin_until(bench.executor, lambda: len(graphs) == 5)
        expected = [ns_to_time(sent[k]) for k in (0, 4, 8, 12, 16)]
        assert built == expected
        assert [m.markers[0].header.stamp for m in graphs] == expected
        # The markers: the node spheres and the weighted edges, in the scan frame.
        nodes, edges = graphs[0].markers
        assert (nodes.ns, edges.ns) == ('reff_nodes', 'reff_edges')
        assert nodes.header.frame_id == 'laser' and len(nodes.points) == 1 + 4 + 1
        assert len(edges.points) % 2 == 0 and edges.points


def test_publish_graph_false_builds_no_graph_even_for_a_listener(clock, built):
    with ros_context() as context:
        bench = Bench(context, publish_graph=False)
        graphs = bench.probe.listen(MarkerArray, 'reff/graph', qos.RELIABLE)
        assert spin_until(bench.executor,
                          lambda: bench.reward._graph_publisher.get_subscription_count() == 1)
        for k in range(5):
            clock.now += 1.0
            bench.send_set(vicinities(), (10 + k) * SECOND)
        spin_until(bench.executor, lambda: bool(graphs), 0.3)
        assert built == [] and graphs == []


def run_prune_timer(reward: RewardNode, clock: FakeTime, seconds: float) -> None:
    """Let ``seconds`` pass with the node's prune timer firing on time."""
    for _ in range(round(seconds / reward_node.PRUNE_PERIOD)):
        clock.now += reward_node.PRUNE_PERIOD
        reward._prune_callback()


def test_an_incomplete_set_waits_sync_timeout_then_is_dropped_and_counted(clock):
    with ros_context() as context:
        bench = Bench(context, sync_timeout=0.3)
        reward = bench.reward
        first, second = scans_of(vicinities(), 10 * SECOND)
        # The obstacles scan at t = 0; the goal's 0.25 s later still completes the set.
        bench.send(first, 0)
        run_prune_timer(reward, clock, 0.25)
        assert reward.counts['dropped'] == 0 and len(reward._groups) == 1
        bench.send(second, 1)
        assert reward.counts['processed'] == 1 and not reward._groups
        # The next set's goal scan never comes: past 0.3 s the set is dropped and counted.
        first, second = scans_of(vicinities(), 11 * SECOND)
        bench.send(first, 0)
        run_prune_timer(reward, clock, 0.35)
        assert (reward.counts['dropped'], reward.counts['processed']) == (1, 1)
        assert dict(reward.reasons) == {'incomplete set of scans': 1}
        # The late goal scan starts a set of its own, which times out the same way.
        bench.send(second, 1)
        assert reward.counts['processed'] == 1
        run_prune_timer(reward, clock, 0.35)
        assert reward.counts['dropped'] == 2 and not reward._groups
        # /diagnostics says so, reason and count, with every other count.
        assert spin_until(bench.executor, lambda: bench.reported().get('dropped') == '2', 3.0)
        report = bench.reported()
        assert report['reason: incomplete set of scans'] == '2'
        assert (report['received'], report['processed'], report['invalid']) == ('4', '1', '0')
        assert bench.diagnostics[-1].status[0].message == 'incomplete set of scans: 2'


def test_scans_whose_step_record_never_comes_are_dropped_with_that_reason(clock):
    with ros_context() as context:
        bench = Bench(context, sync_timeout=0.3, use_step_records=True)
        reward = bench.reward
        for category, scan in enumerate(scans_of(vicinities(), 10 * SECOND)):
            bench.send(scan, category)
        run_prune_timer(reward, clock, 0.25)
        assert reward.counts['dropped'] == 0 and reward._groups.is_complete(10 * SECOND)
        run_prune_timer(reward, clock, 0.1)
        assert (reward.counts['dropped'], reward.counts['processed']) == (1, 0)
        assert dict(reward.reasons) == {'no step record for the scans': 1}


def test_a_starved_node_keeps_a_set_whose_scans_wait_in_its_queue(clock):
    # A loaded machine: the node does not run for 0.6 s (more than sync_timeout) after
    # the set's first scan, while its second waits, untaken. The prune timer's first
    # call after that finds the set pending but no older than two periods.
    with ros_context() as context:
        bench = Bench(context, sync_timeout=0.3)
        reward = bench.reward
        first, second = scans_of(vicinities(), 10 * SECOND)
        bench.send(first, 0)
        clock.now += 0.6
        reward._prune_callback()
        assert reward.counts['dropped'] == 0 and len(reward._groups) == 1
        bench.send(second, 1)
        assert (reward.counts['processed'], reward.counts['dropped']) == (1, 0)


def on_the_wire(scan: LaserScan) -> LaserScan:
    return deserialize_message(serialize_message(scan), LaserScan)


def test_num_bins_max_pools_each_scan_before_the_graph():
    values = vicinities()
    sets = [values, vicinities(shift=2)]
    outputs = {}
    for bins in (8, 0):
        with ros_context() as context:
            bench = Bench(context, num_bins=bins)
            heard = bench.probe.listen(Float64, 'reff/r_eff', qos.RELIABLE)
            assert spin_until(bench.executor,
                              lambda: bench.reward._r_eff_publisher.get_subscription_count())
            for k, frame in enumerate(sets):
                bench.send_set(frame, (10 + k) * SECOND)
            assert spin_until(bench.executor, lambda: len(heard) == 2)
            outputs[bins] = [m.data for m in heard]
    # By hand: groups of 4 beams keep their largest vicinity and their mean bearing.
    expected = []
    core = None
    for frame in sets:
        readings = [scan_to_vicinity(scan_ranges(s), s.angle_min, s.angle_increment,
                                     s.range_min, s.range_max)
                    for s in map(on_the_wire, scans_of(frame, 0))]
        beams = np.stack([r.values for r in readings])
        pooled = beams.reshape(2, 8, 4).max(axis=2)
        bearings = readings[0].bearings.reshape(8, 4)
        centre = np.arctan2(np.sin(bearings).mean(axis=1), np.cos(bearings).mean(axis=1))
        if core is None:
            core = EffectiveResistanceReward(
                RewardConfig(tuple(CATEGORIES), graph=GraphConfig(max_dist=3.0, wrap=True)),
                bearings=centre)
            expected.append(float(core.reset(pooled[None]).resistance[0]))
        else:
            expected.append(float(core.step(pooled[None]).metrics.resistance[0]))
    assert outputs[8] == pytest.approx(expected, rel=1e-12)
    # Pooled, the four returns 0.5 on alternate beams are one object; per beam, four: the
    # R_eff differs.
    assert all(abs(a - b) > 1e-3 for a, b in zip(outputs[8], outputs[0]))


# ---------------------------------------------------------------- policy_node

POLICY_CATEGORIES = ('buttons', 'goal', 'hazards', 'gremlins')
MAX_SPEED, MAX_YAW_RATE = 1.5, 3.0


@pytest.fixture
def wide_checkpoint(tmp_path):
    """Return a random policy with a wide Gaussian (std e): a sample is far from its mean."""
    torch.manual_seed(4)
    layout = ObservationLayout.of_task('navigation1', POLICY_CATEGORIES, 32)
    model = ActorCritic(layout.size)
    with torch.no_grad():
        model.log_std.fill_(1.0)
    path = tmp_path / 'wide.pt'
    save_checkpoint(path, model, layout)
    return path


def observation(stamp: int, seed: int) -> tuple[list[tuple[str, object]], np.ndarray]:
    """One observation's messages and the env-layout vector policy_node should build."""
    rng = np.random.default_rng(seed)
    time = ns_to_time(stamp)
    lidar = np.where(rng.random((4, 32)) < 0.3, rng.uniform(0.2, 0.9, (4, 32)), 0.0)
    messages = [(f'scan/{name}', vicinity_to_scan(v, 0.0, 3.0, time, 'base_scan', 0.02))
                for name, v in zip(POLICY_CATEGORIES, lidar)]
    sensors = rng.uniform(-1, 1, 12)
    imu, mag, odom = Imu(), MagneticField(), Odometry()
    imu.header.stamp = mag.header.stamp = odom.header.stamp = time
    (imu.linear_acceleration.x, imu.linear_acceleration.y,
     imu.linear_acceleration.z) = sensors[0:3]
    odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.linear.z = sensors[3:6]
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = sensors[6:9]
    # The magnetometer in tesla; the policy reads it in the env's units (x 1e4).
    field = sensors[9:12] * 1e-4
    mag.magnetic_field.x, mag.magnetic_field.y, mag.magnetic_field.z = field
    messages += [('imu/data_raw', imu), ('imu/mag', mag), ('odom', odom)]
    return messages, np.concatenate([sensors, lidar.ravel()]).astype(np.float32)


def test_policy_node_sends_the_mean_action_once_and_never_for_an_older_observation(
        wide_checkpoint):
    model, _, _ = load_checkpoint(wide_checkpoint)
    with ros_context() as context:
        policy = PolicyNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(wide_checkpoint)),
            Parameter('reliable', value=True)])
        probe = Probe(context)
        commands = probe.listen(Twist, 'cmd_vel', qos.LOCKSTEP)
        diagnostics = probe.listen(DiagnosticArray, '/diagnostics', qos.RELIABLE)
        source = Node('observation_source', context=context)
        kinds = {f'scan/{n}': LaserScan for n in POLICY_CATEGORIES}
        kinds.update({'imu/data_raw': Imu, 'imu/mag': MagneticField, 'odom': Odometry})
        publishers = {topic: source.create_publisher(kind, topic, qos.LOCKSTEP)
                      for topic, kind in kinds.items()}
        executor = SingleThreadedExecutor(context=context)
        for node in (policy, probe.node, source):
            executor.add_node(node)
        assert spin_until(executor, lambda: all(
            p.get_subscription_count() for p in publishers.values()))

        def send(stamp: int, seed: int) -> np.ndarray:
            messages, vector = observation(stamp, seed)
            for topic, message in messages:
                publishers[topic].publish(message)
            return vector

        expected = []
        for stamp, seed in ((2 * SECOND, 1), (3 * SECOND, 2)):
            vector = send(stamp, seed)
            assert spin_until(executor, lambda: len(commands) == len(expected) + 1)
            with torch.no_grad():
                mean = model.act_deterministic(torch.from_numpy(vector)[None])[0].numpy()
                sampled = model(torch.from_numpy(vector)[None])[0].sample()[0].numpy()
            expected.append((float(mean[0]) * MAX_SPEED, float(mean[1]) * MAX_YAW_RATE))
            assert np.abs(sampled - mean).max() > 0.05  # a sample would not pass as the mean
        got = [(c.linear.x, c.angular.z) for c in commands]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)
        # An observation older than the last answered (3 s): each of its 7 messages dropped,
        # no command. The last answered one again: ignored, no second command.
        send(1 * SECOND, 3)
        assert spin_until(executor, lambda: sum(policy.gate.dropped.values()) == 7)
        assert dict(policy.gate.dropped) == {'older than the last answered': 7}
        send(3 * SECOND, 2)
        send(4 * SECOND, 4)
        assert spin_until(executor, lambda: len(commands) == 3)
        spin_until(executor, lambda: len(commands) > 3, 0.3)
        assert len(commands) == policy.actions_sent == 3 and policy.refused == 0

        def reported() -> dict:
            return {v.key: v.value for m in diagnostics[-1:] for v in m.status[0].values}

        assert spin_until(executor, lambda: reported().get('commands') == '3', 3.0)
        assert reported()['dropped: older than the last answered'] == '7'
        assert (reported()['refused'], reported()['dropped']) == ('0', '7')
        for node in (policy, probe.node, source):
            node.destroy_node()


def test_policy_node_refuses_to_start_without_a_usable_checkpoint(tmp_path, wide_checkpoint):
    with ros_context() as context:
        with pytest.raises(ValueError, match='needs the checkpoint parameter'):
            PolicyNode(context=context)
        with pytest.raises(ValueError, match=f'no checkpoint at {tmp_path / "none.pt"}'):
            PolicyNode(context=context, parameter_overrides=[
                Parameter('checkpoint', value=str(tmp_path / 'none.pt'))])
        with pytest.raises(ValueError, match="mode must be 'run' or 'train'"):
            PolicyNode(context=context, parameter_overrides=[
                Parameter('checkpoint', value=str(wide_checkpoint)),
                Parameter('mode', value='drive')])


class RunsCode:
    """Unpickling this calls ``open(path, 'w')``: a stand-in for any code a pickle can run."""

    def __init__(self, path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, 'w'))


def test_a_checkpoint_holding_a_pickled_object_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / 'pwned'
    layout = ObservationLayout.of_task('navigation1', POLICY_CATEGORIES, 32)
    good = tmp_path / 'good.pt'
    save_checkpoint(good, ActorCritic(layout.size), layout)
    payload = torch.load(good, weights_only=True)
    payload['extra'] = {'note': RunsCode(marker)}
    hostile = tmp_path / 'hostile.pt'
    torch.save(payload, hostile)
    # The file really would run code for a loader that allowed pickles.
    torch.load(hostile, weights_only=False)
    assert marker.exists()
    marker.unlink()
    with pytest.raises(pickle.UnpicklingError, match='Weights only load failed'):
        load_checkpoint(hostile)
    assert not marker.exists()
    with ros_context() as context:
        with pytest.raises(pickle.UnpicklingError):
            PolicyNode(context=context, parameter_overrides=[
                Parameter('checkpoint', value=str(hostile))])
    assert not marker.exists()
    assert math.isfinite(load_checkpoint(good)[0].log_std.sum().item())
