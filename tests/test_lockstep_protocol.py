"""The lockstep protocol: its gates by hand, then the real stack soaked and disturbed.

The soak and chaos runs start ``reff_stack --lockstep`` (three node processes over DDS)
with one fixed random policy, on a domain of their own, and listen to its step
records, commands and diagnostics from this process. ``REFF_SOAK_STEPS`` sets the
soak's length (the default suite runs a short one; docs/lockstep.md reports 20,000).
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import Imu, LaserScan, MagneticField

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import ObservationLayout, save_checkpoint
from reff_ros import qos
from reff_ros.conversions import ns_to_time, time_to_ns
from reff_ros.lockstep import (
    check_tick, CommandGate, in_session, new_session, ObservationGate, session_name,
    session_tag, TAG_MODULUS)
from reff_ros.step_record import read_record
from reff_sim.point_env import PointTaskEnv
from reff_sim.task_rules import COST_COEFFICIENT
from ros_helpers import fresh_domain, Probe, ros_context, spin_until

BIN = Path(sys.executable).parent
CATEGORIES = ('buttons', 'goal', 'hazards', 'gremlins')
SEED = 3
EPISODE_STEPS = 400
SOAK_STEPS = int(os.environ.get('REFF_SOAK_STEPS', '1000'))
DT_NS = 20_000_000


# ------------------------------------------------------------------ the gates by hand
def test_session_tags_mark_every_stamp_of_a_session():
    session = 'sabc'
    tag = session_tag(session)
    assert 1 <= tag < TAG_MODULUS and session_tag(session) == tag
    assert in_session(5 * DT_NS + tag, session)
    assert not in_session(5 * DT_NS + tag + 1, session)
    assert not in_session(5 * DT_NS, session)
    # Every start is a session of its own, whatever name it was given.
    sessions = {new_session('run') for _ in range(50)}
    assert len(sessions) == 50 and {session_name(s) for s in sessions} == {'run'}
    assert session_name(new_session()) == 's' and session_name('a-b-c') == 'a-b'
    # A tick of whole milliseconds keeps the tag: the stamp modulo TAG_MODULUS is the tag.
    check_tick(DT_NS)
    for tick in (DT_NS + 1000, 0):
        with pytest.raises(ValueError, match='whole number of milliseconds'):
            check_tick(tick)


def test_command_gate_takes_exactly_one_answer_per_observation():
    session = 'sgate'
    tag = session_tag(session)
    gate = CommandGate(session)
    assert gate.admit(DT_NS + tag) == 'future stamp'  # nothing published yet
    gate.expect(DT_NS + tag)
    assert gate.admit(2 * DT_NS + tag) == 'future stamp'
    assert gate.admit(DT_NS + tag + 1) == 'another session'
    assert gate.admit(DT_NS + tag) is None
    assert gate.admit(DT_NS + tag) == 'duplicate'
    gate.expect(2 * DT_NS + tag)
    assert gate.admit(DT_NS + tag) == 'duplicate'
    gate.expect(3 * DT_NS + tag)  # the 2 * DT_NS observation was final: never answered
    assert gate.admit(2 * DT_NS + tag) == 'stale stamp'
    assert gate.admit(0 * DT_NS + tag) == 'stale stamp'
    assert gate.admit(3 * DT_NS + tag) is None
    assert gate.admit(4 * DT_NS + tag) == 'future stamp'  # nothing is pending


def test_observation_gate_adopts_one_session_and_never_goes_back():
    gate = ObservationGate()
    tag = session_tag('smine')
    assert gate.stamp_problem(DT_NS + 7) is None  # no session known yet
    assert gate.record_problem({'session': 'smine'}) is None
    assert gate.session == 'smine'
    assert gate.record_problem({'session': 'sother'}) == 'another session'
    # Given a name, it follows the first session of that name, and that one only.
    named = ObservationGate('run')
    assert named.record_problem({'session': 'other-1a'}) == 'another session'
    assert named.session is None
    assert named.record_problem({'session': 'run-2b'}) is None and named.session == 'run-2b'
    assert named.record_problem({'session': 'run-3c'}) == 'another session'
    assert gate.stamp_problem(DT_NS + 7 + (tag != 7)) == 'another session'
    gate.answer(3 * DT_NS + tag)
    assert gate.stamp_problem(2 * DT_NS + tag) == 'older than the last answered'
    assert gate.stamp_problem(3 * DT_NS + tag) is None  # the same one again: a re-send
    assert gate.stamp_problem(4 * DT_NS + tag) is None
    assert ObservationGate('sgiven').record_problem({'session': 'smine'}) == 'another session'
    assert gate.record_problem({}) is None  # a simulator without sessions


# ------------------------------------------------------------------ the real stack
class StackRun:
    """``reff_stack --lockstep`` on a fresh domain, heard by a probe in this process."""

    def __init__(self, checkpoint: Path, *extra: str) -> None:
        self.domain = fresh_domain()
        self.lines: list[str] = []
        self.stack = subprocess.Popen(
            [str(BIN / 'reff_stack'), '--lockstep', '--seed', str(SEED), '--checkpoint',
             str(checkpoint), '--max-episode-steps', str(EPISODE_STEPS), *extra],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=dict(os.environ, ROS_DOMAIN_ID=str(self.domain), PYTHONUNBUFFERED='1'))
        threading.Thread(target=lambda: self.lines.extend(iter(self.stack.stdout.readline, '')),
                         daemon=True).start()

    def stop(self) -> str:
        if self.stack.poll() is None:
            self.stack.send_signal(signal.SIGINT)
        try:
            self.stack.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.stack.kill()
            self.stack.wait()
        time.sleep(0.2)
        return ''.join(self.lines)


def listen(context: object) -> tuple[Probe, dict]:
    probe = Probe(context, 'soak_probe')
    streams = {
        'records': probe.listen(DiagnosticArray, 'reff/step', qos.LOCKSTEP),
        'diagnostics': probe.listen(DiagnosticArray, '/diagnostics', qos.RELIABLE),
    }
    return probe, streams


def latest_status(diagnostics: list, name: str) -> dict:
    """Return the newest /diagnostics values of the status called ``name``."""
    for message in reversed(diagnostics):
        for status in message.status:
            if status.name == name:
                return {pair.key: pair.value for pair in status.values}
    return {}


def replay_in_process(records: list[dict]) -> list[dict]:
    """Step PointTaskEnv with the actions the records say were applied; return its records."""
    env = PointTaskEnv('navigation', 1)
    expected = []
    observation, info = env.reset(seed=SEED)
    steps = 0
    keys = ('r_ext', 'cost', 'success', 'goal_distance', 'goal_visible')
    for record in records:
        if record['episode_start']:
            if expected:
                observation, info = env.reset()
            steps = 0
            expected.append({'terminated': False, 'truncated': False, 'x': env.robot.x,
                             'y': env.robot.y, 'r_ext': 0.0,
                             **{k: info[k] for k in keys[1:]}})
            continue
        action = np.array([record['throttle'], record['steering']], dtype=np.float32)
        observation, reward, terminated, _, info = env.step(action)
        steps += 1
        expected.append({'terminated': terminated,
                         'truncated': not terminated and steps >= EPISODE_STEPS,
                         'x': env.robot.x, 'y': env.robot.y, 'r_ext': reward,
                         **{k: info[k] for k in keys[1:]}})
    env.close()
    return expected


def check_complete(records: list[dict]) -> tuple[int, int]:
    """Assert the probe heard every record, in order; return (observations, episode ends)."""
    for before, after in zip(records, records[1:]):
        if before['terminated'] or before['truncated']:
            assert after['episode_start'] and after['episode'] == before['episode'] + 1
        else:
            assert (after['episode'], after['step']) == (before['episode'], before['step'] + 1)
    return len(records), sum(r['terminated'] or r['truncated'] for r in records)


def check_answered_once(diagnostics: list) -> dict:
    """Every observation answered exactly once, by the simulator's own count; return it.

    The gate applies one command per pending observation and counts every other: so
    one command per step, none dropped (no second answer, none for a final observation)
    and no stall (no observation left unanswered) is exactly the claim.
    """
    sim = latest_status(diagnostics, 'sim_node: commands')
    assert sim['stalls'] == '0' and int(sim['commands']) == int(sim['steps']), sim
    policy = latest_status(diagnostics, 'policy_node: observations')
    assert (policy['resent'], policy['refused']) == ('0', '0'), policy
    return sim


@pytest.fixture(scope='module')
def fixed_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import torch
    torch.manual_seed(11)
    path = tmp_path_factory.mktemp('policy') / 'random.pt'
    # Trained, it says, with the default robot, layouts and cost: the stack runs the simulator
    # with them, and the in-process replay uses the same defaults.
    layout = ObservationLayout.of_task('navigation1', CATEGORIES, 32)
    save_checkpoint(path, ActorCritic(layout.size), layout,
                    {'config': json.dumps({'robot_model': 'upstream', 'fade_mode': 'render',
                                           'layout_mode': 'upstream',
                                           'cost_coefficient': COST_COEFFICIENT})})
    return path


def run_stack(checkpoint: Path, steps: int, disturb: object = None) -> dict:
    """Run the stack until ``steps`` records; ``disturb(context, streams)`` may meddle."""
    run = StackRun(checkpoint)
    try:
        with ros_context(run.domain) as context:
            probe, streams = listen(context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(probe.node)
            records = streams['records']
            assert spin_until(executor, lambda: len(records) >= 1, 240.0), ''.join(run.lines)
            begin, first = time.monotonic(), len(records)
            spy = disturb(context, executor, streams) if disturb else None
            assert spin_until(executor, lambda: len(records) >= steps, steps / 10.0 + 60.0), (
                len(records), ''.join(run.lines[-20:]))
            seconds = time.monotonic() - begin
            rate = (len(records) - first) / seconds
            # Let every node's 1 Hz diagnostics report the end state.
            spin_until(executor, lambda: False, 2.5)
            result = {'records': list(records), 'diagnostics': list(streams['diagnostics']),
                      'rate': rate, 'spy': spy}
            executor.shutdown()
    finally:
        output = run.stop()
    assert 'stopped sim_node (0), reward_node (0), policy_node (0)' in output, output[-3000:]
    result['output'] = output
    return result


@pytest.fixture(scope='module')
def undisturbed(fixed_policy: Path) -> dict:
    return run_stack(fixed_policy, SOAK_STEPS)


def test_soak_every_observation_answered_once_and_records_match_the_env(undisturbed):
    records = [read_record(m) for m in undisturbed['records']]
    observations, finals = check_complete(records)
    sim = check_answered_once(undisturbed['diagnostics'])
    assert sim['dropped'] == '0' and int(sim['steps']) >= SOAK_STEPS - 1, sim
    policy = latest_status(undisturbed['diagnostics'], 'policy_node: observations')
    assert policy['dropped'] == '0', policy
    reward = latest_status(undisturbed['diagnostics'], 'reward_node: inputs')
    # Shown whole on failure: the reasons say which path dropped a set.
    assert (reward['dropped'], reward['invalid'], reward['foreign']) == ('0', '0', '0'), (
        str(reward))
    assert int(reward['processed']) >= SOAK_STEPS
    assert [r['step'] for r in records[:3]] == [0, 1, 2] and records[0]['episode_start']
    assert finals >= SOAK_STEPS // EPISODE_STEPS - 1
    expected = replay_in_process(records)
    for k, (got, want) in enumerate(zip(records, expected)):
        assert {key: got[key] for key in want} == want, f'record {k}'
    print(f'soak: {observations} observations, {finals} episode ends, '
          f'{undisturbed["rate"]:.0f} steps/s, stalls {sim["stalls"]}, '
          f'dropped commands {sim["dropped"]}')


class Stranger:
    """A foreign node on the run's domain.

    It sends stale, future and foreign-session commands, and replays old
    observations on transient-local publishers.
    """

    def __init__(self, context: object, executor: SingleThreadedExecutor, streams: dict
                 ) -> None:
        self.node = Node('stranger', context=context)
        executor.add_node(self.node)
        self.sent = {'commands': 0, 'observations': 0}
        records = streams['records']
        spin_until(executor, lambda: len(records) >= 60, 60.0)
        history = {time_to_ns(m.header.stamp): m for m in records}
        stamps = sorted(history)
        session = read_record(records[-1])['session']
        commands = self.node.create_publisher(TwistStamped, 'cmd_vel', qos.LOCKSTEP)
        streams_out = {name: self.node.create_publisher(kind, name, qos.LOCKSTEP)
                       for name, kind in [(f'scan/{c}', LaserScan) for c in CATEGORIES]
                       + [('imu/data_raw', Imu), ('imu/mag', MagneticField),
                          ('odom', Odometry)]}
        steps_out = self.node.create_publisher(DiagnosticArray, 'reff/step', qos.LOCKSTEP)
        spin_until(executor, lambda: commands.get_subscription_count() >= 1
                   and steps_out.get_subscription_count() >= 3, 20.0)
        newest = stamps[-1]
        # Future stamps far enough ahead that the running simulator cannot reach them.
        for stamp in (stamps[5], stamps[20], newest + 10**7 * DT_NS, newest + 10**8 * DT_NS,
                      newest + 1, stamps[30] + 1):
            command = TwistStamped()
            command.header.stamp = ns_to_time(stamp)
            command.twist.linear.x = 1.5
            commands.publish(command)
            self.sent['commands'] += 1
        # Old observations, as a leftover participant's history would hand them over:
        # the full set of streams of ten answered stamps, records included.
        self.replayed = stamps[10:20]
        for stamp in self.replayed:
            record = history[stamp]
            for name, publisher in streams_out.items():
                message = publisher.msg_type()
                message.header.stamp = record.header.stamp
                if isinstance(message, LaserScan):
                    message.angle_increment, message.range_max = 0.196, 3.0
                    message.ranges = np.full(32, np.inf, dtype=np.float32)
                publisher.publish(message)
            steps_out.publish(record)
            self.sent['observations'] += 1
        # A record of another session with a fresh-looking stamp.
        foreign = DiagnosticArray()
        foreign.header.stamp = ns_to_time(newest + 10**7 * DT_NS + 1)
        foreign.status = [DiagnosticStatus(name='reff/step', values=[
            pair if pair.key != 'session' else KeyValue(key='session', value='sforeign')
            for pair in records[-1].status[0].values])]
        steps_out.publish(foreign)
        self.session = session


def test_chaos_a_stranger_changes_nothing_and_every_foreign_message_is_counted(
        fixed_policy, undisturbed):
    steps = min(SOAK_STEPS, 1500)
    disturbed = run_stack(fixed_policy, steps, Stranger)
    stranger = disturbed['spy']
    # The probe hears the stranger too: keep the simulator's records, once each.
    own, seen = [], set()
    for message in disturbed['records']:
        stamp = time_to_ns(message.header.stamp)
        if in_session(stamp, stranger.session) and stamp not in seen:
            seen.add(stamp)
            own.append(message)
    # A stall (the simulator publishing an observation again) would add a duplicate: say so.
    stalls = latest_status(disturbed['diagnostics'], 'sim_node: commands').get('stalls')
    assert len(own) == len(disturbed['records']) - 11, f'stalls: {stalls}'
    records = [read_record(m) for m in own]
    reference = [read_record(m) for m in undisturbed['records']]
    assert len(records) >= steps
    # The same seed and policy: the disturbed run is the undisturbed one, step for step.
    keys = [k for k in reference[0] if k != 'session']
    for k, (got, want) in enumerate(zip(records, reference)):
        assert {key: got[key] for key in keys} == {key: want[key] for key in keys}, f'record {k}'
    check_complete(records)
    sim = check_answered_once(disturbed['diagnostics'])
    assert int(sim['dropped']) == stranger.sent['commands'] == 6, sim
    assert (sim.get('dropped: stale stamp'), sim.get('dropped: future stamp'),
            sim.get('dropped: another session')) == ('2', '2', '2'), sim
    assert sim['stalls'] == '0'
    policy = latest_status(disturbed['diagnostics'], 'policy_node: observations')
    # Eight streams per replayed observation (four scans, IMU, field, odometry, record),
    # and the foreign record.
    assert policy.get('dropped: older than the last answered') == str(8 * 10), policy
    assert policy.get('dropped: another session') == '1', policy
    # The reward node hears the four scans and the record of each replayed observation.
    reward = latest_status(disturbed['diagnostics'], 'reward_node: inputs')
    assert reward.get('reason: older than the last answered') == str(5 * 10), reward
    assert reward.get('reason: another session') == '1', reward
    assert (reward['foreign'], reward['dropped'], reward['invalid']) == ('51', '0', '0'), reward
    print(f'chaos: {len(records)} records identical to the undisturbed run; sim dropped '
          f'{sim["dropped"]} foreign commands, policy dropped {policy["dropped"]} and the '
          f'reward node {reward["foreign"]} foreign messages')


# ------------------------------------------------------------------ a lost message
def test_a_lost_command_does_not_hang_the_run(fixed_policy):
    """The sim re-publishes an unanswered observation; the policy answers it the same again."""
    from rclpy.parameter import Parameter

    from reff_policy.policy_node import PolicyNode
    from reff_reward_ros.reward_node import RewardNode
    from reff_sim.sim_node import SimNode

    with ros_context() as context:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('seed', value=SEED),
            Parameter('stall_timeout', value=0.5), Parameter('startup_timeout', value=1.5)])
        reward = RewardNode(context=context, parameter_overrides=[
            Parameter('categories', value=list(CATEGORIES)), Parameter('reliable', value=True),
            Parameter('use_step_records', value=True), Parameter('max_dist', value=3.0),
            Parameter('publish_graph', value=False)])
        probe = Probe(context)
        records = probe.listen(DiagnosticArray, 'reff/step', qos.LOCKSTEP)
        rewards = probe.listen(Vector3Stamped, 'reff/reward', qos.LOCKSTEP)
        driver = Node('silent_driver', context=context)
        commands = driver.create_publisher(TwistStamped, 'cmd_vel', qos.LOCKSTEP)
        executor = SingleThreadedExecutor(context=context)
        for node in (sim, reward, probe.node, driver):
            executor.add_node(node)
        # Before the session's first command the longer startup timeout applies: no stall yet.
        spin_until(executor, lambda: sim.counts['stalls'] > 0, 1.0)
        assert sim.counts['stalls'] == 0 and len(records) <= 1
        # The driver "loses" its answer to the first observation: the sim publishes it again,
        # and the reward node sends that stamp's reward again for whoever waits on it.
        assert spin_until(executor, lambda: len(records) >= 2 and len(rewards) >= 2, 10.0)
        assert sim.counts['stalls'] >= 1 and sim.counts['steps'] == 0
        assert time_to_ns(records[1].header.stamp) == time_to_ns(records[0].header.stamp)
        assert rewards[1] == rewards[0] and reward.counts['repeated'] >= 1
        assert reward.counts['processed'] == 1 and reward.counts['invalid'] == 0
        command = TwistStamped()
        command.header.stamp = records[0].header.stamp
        commands.publish(command)
        assert spin_until(executor, lambda: sim.counts['steps'] == 1, 10.0)
        commands.publish(command)  # and a late copy of the same answer is no second step
        assert spin_until(executor, lambda: sim.dropped['duplicate'] == 1, 10.0)
        assert sim.counts['steps'] == 1
        driver.destroy_node()

        # policy_node keeps the command it chose and sends it again for a re-published record.
        policy = PolicyNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(fixed_policy)), Parameter('lockstep', value=True),
            Parameter('use_step_records', value=True)])
        answers = probe.listen(TwistStamped, 'cmd_vel', qos.LOCKSTEP)
        executor.add_node(policy)
        assert spin_until(executor, lambda: policy.actions_sent >= 5, 20.0)
        executor.remove_node(sim)  # hold the sim still, and let what is in flight land
        sent = -1
        while sent != policy.actions_sent:
            sent = policy.actions_sent
            spin_until(executor, lambda: False, 0.5)
        # The policy joined late, so it may already have resent for a copy in the records'
        # history (the sim's stall above) or a stall of its own: count from here.
        resent = policy.resent
        assert spin_until(executor, lambda: len(answers) == sent + resent, 5.0)
        last = answers[-1]
        pending = sim._last_observation[-1][1]
        assert time_to_ns(last.header.stamp) == time_to_ns(pending.header.stamp)
        for publisher, message in sim._last_observation:
            publisher.publish(message)
        assert spin_until(executor, lambda: policy.resent == resent + 1, 10.0), (
            policy.gate.dropped)
        assert spin_until(executor, lambda: len(answers) == sent + resent + 1, 10.0)
        assert policy.actions_sent == sent
        again = answers[-1]
        assert again.header.stamp == last.header.stamp and again.twist == last.twist


def test_malformed_records_and_a_restarted_sim_of_the_same_name_are_refused(fixed_policy):
    """Nothing on reff/step can stop a node; a new start under the same name is a stranger."""
    from rclpy.parameter import Parameter

    from reff_policy.policy_node import PolicyNode
    from reff_reward_ros.reward_node import RewardNode
    from reff_sim.sim_node import SimNode

    with ros_context() as context:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('seed', value=SEED),
            Parameter('session', value='run')])
        policy = PolicyNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(fixed_policy)), Parameter('lockstep', value=True),
            Parameter('session', value='run')])
        reward = RewardNode(context=context, parameter_overrides=[
            Parameter('categories', value=list(CATEGORIES)), Parameter('reliable', value=True),
            Parameter('use_step_records', value=True), Parameter('session', value='run'),
            Parameter('max_dist', value=3.0), Parameter('publish_graph', value=False)])
        stranger = Node('record_forger', context=context)
        forged = stranger.create_publisher(DiagnosticArray, 'reff/step', qos.LOCKSTEP)
        executor = SingleThreadedExecutor(context=context)
        for node in (sim, policy, reward, stranger):
            executor.add_node(node)
        assert spin_until(executor, lambda: sim.counts['steps'] >= 20, 30.0)
        bad = []
        for values in ([], [KeyValue(key='episode', value='1')],
                       [KeyValue(key=k, value=v) for k, v in (
                           ('episode', 'x'), ('step', '1'), ('r_ext', '0.0'),
                           ('terminated', 'False'), ('truncated', 'False'),
                           ('episode_start', 'False'))]):
            message = DiagnosticArray()
            # In the session and ahead of it: only the content is wrong.
            message.header.stamp = ns_to_time(10**6 * DT_NS + session_tag(sim.config.session))
            if values:
                message.status = [DiagnosticStatus(name='reff/step', values=values)]
            bad.append(message)
        for message in bad:
            forged.publish(message)
        assert spin_until(executor, lambda: sum(
            n for k, n in reward.reasons.items() if k.startswith('step record')) == 3, 10.0)
        assert spin_until(executor, lambda: sum(
            n for k, n in policy.gate.dropped.items() if k.startswith('step record')) == 3, 10.0)
        assert spin_until(executor, lambda: sim.counts['steps'] >= 40, 30.0)  # it goes on
        # A second start called 'run' (a respawned simulator) is not the session followed.
        steps = sim.counts['steps']
        executor.remove_node(sim)
        sim.destroy_node()
        again = SimNode(context=context, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('seed', value=SEED),
            Parameter('session', value='run')])
        executor.add_node(again)
        assert spin_until(executor, lambda: policy.gate.dropped['another session'] >= 6, 10.0)
        assert spin_until(executor, lambda: reward.reasons['another session'] >= 5, 10.0)
        spin_until(executor, lambda: False, 1.0)
        assert again.counts['steps'] == 0 and again.counts['commands'] == 0
        assert policy.actions_sent in (steps, steps + 1)  # the last may have been in flight
        assert reward.counts['invalid'] == 3
