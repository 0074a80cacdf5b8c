"""Hostile but legal inputs to reward_node, each with the exact count of every reason."""

from collections.abc import Iterator
from contextlib import contextmanager
import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import MarkerArray

from reff_reward.scan_model import scan_to_vicinity
from reff_reward.scan_set_reward import ScanReading, ScanSetReward, ScanSetSettings
from reff_reward_ros.reward_node import RewardNode
from reff_ros import qos
from reff_ros.conversions import ns_to_time, scan_problem
from ros_helpers import past_graph_interval, Probe, ros_context, spin_until

SECOND = 1_000_000_000
STEP = 1.0 / 64.0
"""Beam spacing exact in float32, so a scan and its flip have bit-identical bearings."""
UPSIDE_DOWN_MIN = float(np.float32(math.pi))
GOAL = (1.0, 0.5)


def make_scan(ranges, angle_min=0.0, increment=STEP, range_min=0.05, range_max=10.0,
              frame='laser'):
    scan = LaserScan()
    scan.header.frame_id = frame
    scan.angle_min = float(angle_min)
    scan.angle_increment = float(increment)
    scan.angle_max = float(angle_min + (len(ranges) - 1) * increment)
    scan.scan_time = 0.1
    scan.range_min, scan.range_max = float(range_min), float(range_max)
    scan.ranges = np.asarray(ranges, dtype=np.float32)
    return scan


def blobs(beams: int, shift: int = 0) -> np.ndarray:
    """Three objects at distinct distances (no ties for the representative), nothing else."""
    ranges = np.full(beams, np.inf)
    for start, width, distance in ((10, 12, 1.2), (90, 20, 2.1), (200, 8, 0.7)):
        ranges[(start + shift) % beams:(start + shift) % beams + width] = (
            distance + 0.01 * np.arange(width))
    return ranges


def flipped(scan: LaserScan) -> LaserScan:
    """Return the same beams listed the other way round, with a positive increment."""
    count = len(scan.ranges)
    return make_scan(np.asarray(scan.ranges)[::-1],
                     scan.angle_min + (count - 1) * scan.angle_increment,
                     -scan.angle_increment, scan.range_min, scan.range_max, scan.header.frame_id)


class Bench:
    """One reward node, a publisher per category, and the node's outputs.

    Each bench has its own namespace, so two benches in one test never hear each other.
    """

    def __init__(self, context, namespace: str, categories=('obstacles',),
                 **overrides) -> None:
        parameters = {'categories': list(categories), 'goal_category': '', 'max_dist': 3.0,
                      'graph_rate': 1000.0}
        parameters.update(overrides)
        self.executor = SingleThreadedExecutor(context=context)
        self.made: list[Node] = []
        try:
            self.reward = RewardNode(context=context, namespace=namespace, parameter_overrides=[
                Parameter(name, value=value) for name, value in parameters.items()])
            self.made.append(self.reward)
            self.node = Node('bench', context=context)
            self.made.append(self.node)
            self.probe = Probe(context)
            self.made.append(self.probe.node)
            self.scans = {c: self.node.create_publisher(LaserScan, f'/{namespace}/scan/{c}',
                                                        qos.SENSOR) for c in categories}
            self.goals = self.node.create_publisher(PointStamped, f'/{namespace}/goal_point',
                                                    qos.RELIABLE)
            self.outputs = self.probe.listen(Vector3Stamped, f'/{namespace}/reff/reward',
                                             qos.RELIABLE)
            self.graphs = self.probe.listen(MarkerArray, f'/{namespace}/reff/graph',
                                            qos.RELIABLE)
            self.diagnostics = self.probe.listen(DiagnosticArray, '/diagnostics', qos.RELIABLE)
            for node in self.made:
                self.executor.add_node(node)
            publishers = [*self.scans.values(), self.goals]
            reward = self.reward
            assert spin_until(self.executor, lambda: all(
                p.get_subscription_count() for p in publishers)
                and reward._stamped_publisher.get_subscription_count()
                and reward._graph_publisher.get_subscription_count())
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        for node in self.made:
            node.destroy_node()
        self.executor.shutdown()

    def goal(self, x: float, y: float, frame: str = 'laser') -> None:
        message = PointStamped()
        message.header.frame_id = frame
        message.point.x, message.point.y = x, y
        invalid = self.reward.counts['invalid']
        self.goals.publish(message)
        if math.isfinite(x) and math.isfinite(y):
            assert spin_until(self.executor, lambda: self.reward._goal is not None
                              and (self.reward._goal.x, self.reward._goal.y) == (x, y))
        else:
            assert spin_until(self.executor,
                              lambda: self.reward.counts['invalid'] == invalid + 1)

    def send(self, scan: LaserScan, stamp: int, category: str = 'obstacles',
             output: bool = True) -> Vector3Stamped | None:
        """Publish one scan; wait until the node took it (and published its output)."""
        received, count = self.reward.counts['received'], len(self.outputs)
        scan.header.stamp = ns_to_time(stamp)
        self.scans[category].publish(scan)
        assert spin_until(self.executor, lambda: self.reward.counts['received'] == received + 1)
        if not output:
            return None
        assert spin_until(self.executor, lambda: len(self.outputs) == count + 1)
        return self.outputs[-1]

    def no_nan(self) -> bool:
        return all(not math.isnan(v) for m in self.outputs
                   for v in (m.vector.x, m.vector.y, m.vector.z))


@contextmanager
def benches() -> Iterator:
    """Yield a bench maker in a private context; every bench is closed (finally) before it."""
    with ros_context() as context:
        made: list[Bench] = []

        def make(*args, **kwargs) -> Bench:
            made.append(Bench(context, f'bench{len(made)}', *args, **kwargs))
            return made[-1]

        try:
            yield make
        finally:
            for bench in made:
                bench.close()


@pytest.mark.parametrize('beams', [402, 300], ids=['full circle', '268 degrees'])
def test_an_upside_down_lidar_gives_the_r_eff_of_its_flipped_scan(beams):
    upside_down = make_scan(blobs(beams), UPSIDE_DOWN_MIN, -STEP)
    upright = flipped(upside_down)
    assert upright.angle_increment > 0 and scan_problem(upside_down, 10000) is not None
    assert scan_problem(upside_down, 10000, allow_negative_increment=True) is None
    # The bearings follow the increment: the same beams, listed the other way round.
    down = scan_to_vicinity(upside_down.ranges, upside_down.angle_min,
                            upside_down.angle_increment, 0.05, 10.0, 3.0)
    up = scan_to_vicinity(upright.ranges, upright.angle_min, upright.angle_increment, 0.05,
                          10.0, 3.0)
    np.testing.assert_array_equal(down.bearings, up.bearings[::-1])
    assert down.full_circle == up.full_circle == (beams == 402)
    with benches() as bench:
        node = bench()
        node.goal(*GOAL)
        outputs, nodes = [], []
        for k, scan in enumerate([upside_down, upright] * 2):
            graphs = len(node.graphs)
            past_graph_interval()
            outputs.append(node.send(scan, SECOND + k))
            assert spin_until(node.executor, lambda: len(node.graphs) == graphs + 1)
            nodes.append(sorted((round(p.x, 9), round(p.y, 9))
                                for p in node.graphs[-1].markers[0].points))
        assert node.reward.counts['processed'] == 4 and node.reward.counts['invalid'] == 0
        assert not node.reward.reasons and node.no_nan()
    r_eff = [m.vector.x for m in outputs]
    kappa = [m.vector.z for m in outputs]
    assert math.isfinite(r_eff[0])
    assert r_eff[0] == r_eff[1] == r_eff[2] == r_eff[3]
    assert kappa[0] == kappa[1]
    # The graph's nodes sit at the same places in the scan frame.
    assert nodes[0] == nodes[1] and len(nodes[0]) == 5  # agent, goal, three objects
    # And the reward core alone agrees (offline re-scoring uses it).
    core = ScanSetReward(ScanSetSettings(('obstacles',), goal_category='', max_dist=3.0))
    assert [float(core.evaluate([ScanReading.of(s)], True, GOAL).metrics.resistance[0])
            for s in (upside_down, upright)] == r_eff[:2]


def test_range_max_inf_is_read_with_max_dist_and_refused_without():
    ranges = blobs(300)
    unbounded = make_scan(ranges, range_max=math.inf)
    with benches() as bench:
        node = bench()
        node.goal(*GOAL)
        read = node.send(unbounded, SECOND)
        bounded = node.send(make_scan(ranges, range_max=10.0), SECOND + 1)
        assert read.vector.x == bounded.vector.x and math.isfinite(read.vector.x)
        assert node.reward.counts['processed'] == 2 and not node.reward.reasons
        no_limit = bench(max_dist=0.0)
        no_limit.send(make_scan(ranges, range_max=math.inf), SECOND, output=False)
        no_limit.send(make_scan(ranges, range_max=10.0), SECOND + 1)
        assert dict(no_limit.reward.reasons) == {
            'range_max inf is not finite and no max_dist is set': 1}
        assert no_limit.reward.counts['invalid'] == 1
        assert no_limit.reward.counts['processed'] == 1
        assert node.reward.counts['received'] == 2  # the benches do not hear each other
        assert node.no_nan() and no_limit.no_nan()


def test_zero_readings_are_invalid_whatever_range_min_says():
    ranges = blobs(300)
    ranges[150:157] = 0.0  # a driver's "no reading", seven beams
    as_no_return = ranges.copy()
    as_no_return[150:157] = np.inf
    as_touching = ranges.copy()
    as_touching[150:157] = -np.inf  # REP 117: too close to measure
    with benches() as bench:
        node = bench()
        node.goal(*GOAL)
        zeros = [node.send(make_scan(ranges, range_min=0.0), SECOND + k) for k in range(3)]
        reference = node.send(make_scan(as_no_return, range_min=0.0), 2 * SECOND)
        assert node.reward.counts['invalid_readings'] == 21
        assert all(z.vector.x == reference.vector.x for z in zeros)
        assert node.reward.counts['processed'] == 4 and not node.reward.reasons
        literal = bench(zero_is_invalid=False)
        literal.goal(*GOAL)
        touching = literal.send(make_scan(ranges, range_min=0.0), SECOND)
        expected = literal.send(make_scan(as_touching, range_min=0.0), SECOND + 1)
        assert literal.reward.counts['invalid_readings'] == 0
        assert touching.vector.x == expected.vector.x != reference.vector.x
        assert node.no_nan() and literal.no_nan()
    settings = ScanSetSettings(('obstacles',), goal_category='', max_dist=3.0)
    assert settings.zero_is_invalid
    result = ScanSetReward(settings).evaluate([ScanReading.of(make_scan(ranges, range_min=0.0))],
                                              True, GOAL)
    assert result.invalid_readings == 7
    assert float(result.metrics.resistance[0]) == reference.vector.x


def test_a_nan_goal_leaves_no_goal_not_the_previous_one(capfd):
    scan = make_scan(blobs(300))
    with benches() as bench:
        node = bench(beta=5.0)
        node.goal(*GOAL)
        first = node.send(scan, SECOND)
        node.goal(math.nan, 0.5)
        lost = [node.send(scan, SECOND + k) for k in (1, 2)]
        node.goal(*GOAL)
        back = node.send(scan, SECOND + 3)
        assert math.isfinite(first.vector.x) and first.vector.x == back.vector.x
        assert [m.vector.x for m in lost] == [math.inf, math.inf]
        assert [m.vector.y for m in lost] == [-5.0, 0.0]  # the goal lost, then still lost
        assert back.vector.y == 5.0  # and found again
        assert dict(node.reward.reasons) == {'goal_point not finite': 1}
        assert node.reward.counts['invalid'] == 1
        assert node.reward.counts['scans_without_goal'] == 2
        assert node.reward.counts['processed'] == 4 and node.no_nan()
    logged = capfd.readouterr().err
    assert 'goal cleared (goal_point not finite)' in logged, logged


def test_a_large_stamp_jump_back_is_a_restart_and_small_ones_are_dropped():
    with benches() as bench:
        node = bench()
        node.goal(*GOAL)
        r_int = []
        for k, stamp in enumerate((10.0, 10.1, 10.2)):
            r_int.append(node.send(make_scan(blobs(300, shift=k)),
                                   int(stamp * SECOND)).vector.y)
        # Small steps back or a repeat: dropped, with their reason.
        node.send(make_scan(blobs(300)), int(10.15 * SECOND), output=False)
        node.send(make_scan(blobs(300)), int(10.2 * SECOND), output=False)
        # The bag looped: 7 s back is a restart, and the scans after it are used.
        for k, stamp in enumerate((3.0, 3.1, 3.2)):
            r_int.append(node.send(make_scan(blobs(300, shift=k)),
                                   int(stamp * SECOND)).vector.y)
        reward = node.reward
        assert dict(reward.reasons) == {'stamp went backwards or repeated': 2}
        assert (reward.counts['received'], reward.counts['processed'], reward.counts['invalid'],
                reward.counts['dropped'], reward.counts['restarts']) == (8, 6, 2, 0, 1)
        # r_int restarts at the restart: 0 there, as at the first scan.
        assert r_int[0] == r_int[3] == 0.0 and r_int[1:3] == r_int[4:6] != [0.0, 0.0]
        assert spin_until(node.executor, lambda: any(
            ('restarts', '1') in {(v.key, v.value) for v in m.status[0].values}
            for m in node.diagnostics), 3.0)
        assert node.no_nan()


def test_a_restart_drops_the_sets_still_pending():
    with benches() as bench:
        node = bench(categories=('a', 'b'))
        node.goal(*GOAL)
        scan = make_scan(blobs(300))
        node.send(scan, 10 * SECOND, 'a', output=False)
        node.send(scan, 10 * SECOND, 'b')
        node.send(scan, 10 * SECOND + SECOND // 10, 'a', output=False)  # its b never comes
        node.send(scan, 2 * SECOND, 'a', output=False)
        restarted = node.send(scan, 2 * SECOND, 'b')
        assert restarted.vector.y == 0.0 and math.isfinite(restarted.vector.x)
        # Past sync_timeout: nothing more is dropped, the pending set went at the restart.
        spin_until(node.executor, lambda: False, 0.8)
        reward = node.reward
        assert dict(reward.reasons) == {'incomplete set of scans at a restart': 1}
        assert (reward.counts['processed'], reward.counts['dropped'], reward.counts['invalid'],
                reward.counts['restarts']) == (2, 1, 0, 1)
        assert node.no_nan()


def test_with_step_records_a_jump_back_is_not_a_restart():
    with benches() as bench:
        node = bench(use_step_records=True)
        scan = make_scan(blobs(300))
        node.send(scan, 10 * SECOND, output=False)
        node.send(scan, 2 * SECOND, output=False)
        reward = node.reward
        assert dict(reward.reasons) == {'stamp went backwards or repeated': 1}
        assert reward.counts['restarts'] == 0 and reward.counts['invalid'] == 1
