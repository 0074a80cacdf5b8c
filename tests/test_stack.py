"""Across processes over DDS: the stack command, and the reward node on a real recording."""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Twist, Vector3Stamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan
import torch

from reff_reward_ros.reward_node import RewardNode
from reff_ros import qos
from reff_ros.lockstep import in_session
from reff_ros.step_record import read_record
from ros_helpers import fresh_domain, Probe, ros_context, spin_until

BIN = Path(sys.executable).parent


def stamp(message: object) -> int:
    return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec


def rewards_within(rewards: list, records: list) -> list[int]:
    """Return the stamps of the rewards heard between the first and last record heard."""
    if not records:
        return []
    first, last = stamp(records[0]), stamp(records[-1])
    return [stamp(m) for m in rewards if first <= stamp(m) <= last]


def test_stack_runs_three_processes_over_dds_and_stops_cleanly():
    # Its own domain: no process left over from another test can join this graph.
    domain = fresh_domain()
    stack = subprocess.Popen([str(BIN / 'reff_stack'), '--rate', '50'], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True,
                             env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
    # Read the stack's output as it comes, so that a full pipe never stalls the nodes.
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(stack.stdout.readline, '')),
                              daemon=True)
    reader.start()
    try:
        with ros_context(domain) as context:
            probe = Probe(context)
            rewards = probe.listen(Vector3Stamped, 'reff/reward', qos.RELIABLE)
            commands = probe.listen(Twist, 'cmd_vel', qos.RELIABLE)
            records = probe.listen(DiagnosticArray, 'reff/step', qos.RELIABLE)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(probe.node)
            # Generous: a fresh clone compiles the kernels in all three processes first. The
            # three topics are matched one by one, so wait for rewards the records span too.
            assert spin_until(executor, lambda: len(commands) >= 25 and len(
                rewards_within(rewards, records)) >= 20, 240.0), (len(rewards), len(commands))
            probe.node.destroy_node()
        steps = [read_record(m) for m in records]
        record_stamps = [stamp(m) for m in records]
        # One simulator session: every record names it and every stamp carries its tag.
        sessions = {r['session'] for r in steps}
        assert len(sessions) == 1, sessions
        session = sessions.pop()
        assert all(in_session(s, session) for s in record_stamps)
        # Simulated time: one 20 ms tick per step (a reset takes one too).
        assert all((b - a) % 20_000_000 == 0 and b > a
                   for a, b in zip(record_stamps, record_stamps[1:]))
        # reward_node answers the simulator's observations, in order, each once.
        reward_stamps = [stamp(m) for m in rewards]
        assert reward_stamps == sorted(set(reward_stamps))
        # (The probe heard the records from its start until it stopped listening.)
        heard = rewards_within(rewards, records)
        assert len(heard) >= 20 and set(heard) <= set(record_stamps)
        for message in rewards:
            r_eff, r_int, kappa = message.vector.x, message.vector.y, message.vector.z
            assert math.isfinite(r_int) and math.isfinite(kappa) and kappa >= 0.0
            assert r_eff > 0.0 and not math.isnan(r_eff)  # +inf while the goal is unseen
        # The random policy's mean action, clipped to [-1, 1], scaled to m/s and rad/s.
        assert all(abs(c.linear.x) <= 1.5 and abs(c.angular.z) <= 3.0 for c in commands)
        assert len({(c.linear.x, c.angular.z) for c in commands}) > 1  # it reacts to them
    finally:
        stack.send_signal(signal.SIGINT)
        stack.wait(timeout=120)
        reader.join(timeout=10)
    output = ''.join(lines)
    assert stack.returncode == 0, output
    assert 'stopped sim_node (0), reward_node (0), policy_node (0)' in output, output


def read_real_scans(bag: Path) -> list[LaserScan]:
    scans = []
    path = next(bag.glob('*.mcap'))
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, _, _, decoded in reader.iter_decoded_messages(topics=['/scan']):
            scan = LaserScan()
            scan.header.stamp.sec = decoded.header.stamp.sec
            scan.header.stamp.nanosec = decoded.header.stamp.nanosec
            scan.header.frame_id = decoded.header.frame_id
            for name in ('angle_min', 'angle_max', 'angle_increment', 'time_increment',
                         'scan_time', 'range_min', 'range_max'):
                setattr(scan, name, getattr(decoded, name))
            scan.ranges = np.asarray(decoded.ranges, dtype=np.float32)
            scans.append(scan)
    return scans


def test_reward_node_on_the_real_recording(real_scans):
    scans = read_real_scans(real_scans / 'ccny_scan_tools_demo_ros2')
    with ros_context(fresh_domain()) as context:
        reward = RewardNode(context=context, parameter_overrides=[
            Parameter('categories', value=['obstacles']), Parameter('goal_category', value=''),
            Parameter('publish_graph', value=True)])
        probe = Probe(context)
        outputs = probe.listen(Vector3Stamped, 'reff/reward', qos.RELIABLE)
        player = Node('player', context=context)
        scan_topic = player.create_publisher(LaserScan, 'scan/obstacles', qos.SENSOR)
        goal_topic = player.create_publisher(PointStamped, 'goal_point', qos.RELIABLE)
        executor = SingleThreadedExecutor(context=context)
        for node in (reward, probe.node, player):
            executor.add_node(node)
        spin_until(executor, lambda: scan_topic.get_subscription_count() > 0, 5.0)
        goal = PointStamped()
        goal.header.frame_id = 'laser'
        goal.point.x, goal.point.y = 1.5, 0.0
        goal_topic.publish(goal)
        assert spin_until(executor, lambda: reward._goal is not None, 5.0)
        period = 0.025  # 4x the recording's 10 Hz: a fast driver, and a shorter test
        resent = 0
        for k, scan in enumerate(scans):
            due = time.monotonic() + period
            scan_topic.publish(scan)
            # Best effort, as a LiDAR driver publishes: a scan lost on the way never reached
            # the node (received stays put) and is sent again, as the next one would come.
            while not spin_until(executor, lambda: reward.counts['received'] == k + 1, 2.0):
                resent += 1
                assert resent <= 20, f'scan {k}: {resent} scans lost on loopback'
                scan_topic.publish(scan)
            # The first scans may compile kernels (a fresh clone): wait as long as needed.
            assert spin_until(executor, lambda: len(outputs) == k + 1, 60.0), f'scan {k}'
            while time.monotonic() < due:
                executor.spin_once(timeout_sec=0.005)
        assert len(outputs) == len(scans) == 360
        assert reward.counts['received'] == reward.counts['processed'] == 360
        assert reward.counts['dropped'] == 0 and reward.counts['invalid'] == 0
        assert reward.counts['invalid_readings'] == 13342
        assert [stamp(m) for m in outputs] == [stamp(s) for s in scans]
        values = np.array([[m.vector.x, m.vector.y, m.vector.z] for m in outputs])
        # The figures scan_trace prints for this recording (docs/demo.md) with the same goal.
        resistance, intrinsic, kappa = values.T
        assert round(float(resistance[0]), 4) == 0.8618 and intrinsic[0] == 0.0
        assert round(float(kappa[0]), 4) == 1.1579
        assert (round(float(np.median(resistance)), 4), round(float(resistance.min()), 4),
                round(float(resistance.max()), 4)) == (0.8475, 0.7068, 1.0881)
        assert round(float(intrinsic.sum()), 4) == 0.0064
        assert round(float(np.median(kappa)), 4) == 1.2943
        for node in (reward, probe.node, player):
            node.destroy_node()


def _alive(pid: int) -> bool:
    """Tell whether ``pid`` runs (a zombie waiting to be reaped does not)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as stat:
            return stat.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


# SIGHUP takes the same path as SIGTERM (a handled signal); it runs with the slow tests.
@pytest.mark.parametrize('how', [signal.SIGKILL, signal.SIGTERM,
                                 pytest.param(signal.SIGHUP, marks=pytest.mark.slow)],
                         ids=['SIGKILL', 'SIGTERM', 'SIGHUP'])
def test_the_nodes_die_with_the_stack_however_it_ends(how):
    domain = fresh_domain()
    stack = subprocess.Popen([str(BIN / 'reff_stack'), '--lockstep'], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True,
                             env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(stack.stdout.readline, '')),
                              daemon=True)
    reader.start()
    children: list[int] = []
    try:
        deadline = time.monotonic() + 240.0
        while not any('[policy_node]' in line and 'bins' in line for line in lines):
            assert time.monotonic() < deadline and stack.poll() is None, ''.join(lines)
            time.sleep(0.1)
        children = [int(pid) for pid in subprocess.run(
            ['pgrep', '-P', str(stack.pid)], capture_output=True, text=True).stdout.split()]
        assert len(children) == 3, children
        stack.send_signal(how)
        deadline = time.monotonic() + 15.0
        while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [pid for pid in children if _alive(pid)], ''.join(lines)
        if how != signal.SIGKILL:
            stack.wait(timeout=30)
    finally:
        for pid in children:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if stack.poll() is None:
            stack.kill()
        stack.wait(timeout=30)
        reader.join(timeout=10)
    if how != signal.SIGKILL:
        # Asked to stop, the stack stops its nodes cleanly and says so.
        assert 'stopped sim_node (0), reward_node (0), policy_node (0)' in ''.join(lines)


def test_the_simulator_runs_the_robot_and_fade_a_checkpoint_was_trained_with(tmp_path):
    import argparse
    import json

    from reff_bringup.stack import node_commands
    from reff_policy.actor_critic import ActorCritic
    from reff_policy.checkpoint import ObservationLayout, save_checkpoint

    layout = ObservationLayout.of_task('fading1', ('goal', 'hazards', 'vases'), 32)
    args = argparse.Namespace(task='fading', level=1, seed=0, rate=50.0, lockstep=True,
                              max_episode_steps=None)

    def sim_parameters(extra: dict, trained: bool = True) -> list[str]:
        path = tmp_path / 'policy.pt'
        save_checkpoint(path, ActorCritic(layout.size), layout, extra)
        return node_commands(args, path, trained)['sim_node']

    new = sim_parameters({'config': json.dumps({'robot_model': 'upstream',
                                                'fade_mode': 'render',
                                                'layout_mode': 'upstream',
                                                'cost_coefficient': 1})})
    assert {'robot_model:=upstream', 'fade_mode:=render', 'layout_mode:=upstream',
            'cost_coefficient:=1.0'} <= set(new)
    # Checkpoints from before the options: the first-order robot, the LiDAR fade, the
    # whole-extent layouts, the cost at 0.1.
    old = sim_parameters({})
    assert {'robot_model:=first_order', 'fade_mode:=lidar', 'layout_mode:=unshrunk',
            'cost_coefficient:=0.1'} <= set(old)
    # A random policy (no checkpoint given) runs the simulator's defaults.
    assert not any(p.startswith(('robot_model', 'fade_mode', 'layout_mode', 'cost_coefficient'))
                   for p in sim_parameters({}, False))


def test_the_stacks_random_policy_follows_its_seed(tmp_path):
    from reff_bringup.stack import write_random_policy
    from reff_policy.checkpoint import load_checkpoint

    def weights(seed: int, name: str) -> list:
        model, _, _ = load_checkpoint(write_random_policy(tmp_path / name, 'navigation', 1, seed))
        return [p.detach() for p in model.parameters()]

    first, again, other = weights(3, 'a.pt'), weights(3, 'b.pt'), weights(4, 'c.pt')
    assert all(torch.equal(a, b) for a, b in zip(first, again))
    assert not all(torch.equal(a, b) for a, b in zip(first, other))


def train_online(tmp_path: Path, executor: str) -> dict:
    output = tmp_path / f'{executor}.pt'
    run = subprocess.run(
        [str(BIN / 'reff_stack'), '--lockstep', '--train', '--total-steps', '512',
         '--rollout-steps', '256', '--max-episode-steps', '60', '--seed', '5',
         '--executor', executor, '--output', str(output)],
        capture_output=True, text=True, timeout=300,
        env=dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain())))
    assert run.returncode == 0, run.stdout + run.stderr
    return torch.load(output, weights_only=True)['state_dict']


@pytest.mark.slow
def test_online_training_over_topics_repeats_with_one_seed_under_either_executor(tmp_path):
    """Lockstep makes the run independent of timing: the same weights, whichever executor."""
    from reff_bringup.stack import write_random_policy
    single, events = train_online(tmp_path, 'single_threaded'), train_online(tmp_path, 'events')
    assert single.keys() == events.keys()
    assert all(torch.equal(single[k], events[k]) for k in single)
    # And it learnt: the weights moved from the seed's random policy.
    start = torch.load(write_random_policy(tmp_path / 'start.pt', 'navigation', 1, 5),
                       weights_only=True)['state_dict']
    assert not all(torch.equal(start[k], single[k]) for k in start)


HANGING_NODE = """
import signal, time
from reff_ros.node_runner import init_for_main
init_for_main()
signal.signal(signal.SIGINT, signal.SIG_IGN)
def stuck_in_its_clean_up():
    while True:
        time.sleep(0.05)
print('up', flush=True)
stuck_in_its_clean_up()
"""


def start_hanging_node() -> dict:
    from reff_bringup.stack import NodeProcesses
    processes = NodeProcesses()
    processes['hanging_node'] = subprocess.Popen(
        [sys.executable, '-c', HANGING_NODE], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, env=dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain())))
    assert processes['hanging_node'].stdout.readline() == 'up\n'
    return processes


def test_a_node_that_does_not_stop_prints_where_it_hangs_then_is_killed(capsys):
    from reff_bringup.stack import stop
    processes = start_hanging_node()
    begin = time.monotonic()
    assert stop(processes, grace=1.0) == {'hanging_node': -signal.SIGKILL}
    assert time.monotonic() - begin < 10.0
    assert 'hanging_node still running 1 s after the stop signal' in capsys.readouterr().err
    # The node executable's own set-up (init_for_main) made it answer SIGUSR1 so.
    assert 'stuck_in_its_clean_up' in processes['hanging_node'].stdout.read()


def test_a_second_ctrl_c_while_a_hung_node_prints_its_stacks_kills_it():
    from reff_bringup import stack
    processes = start_hanging_node()
    # Ctrl-C again while stop() waits for the stacks: nothing is left running.
    timer = threading.Timer(1.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        timer.start()
        codes = stack.stop(processes, grace=1.0)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert codes == {'hanging_node': -signal.SIGKILL}
    assert processes['hanging_node'].poll() == -signal.SIGKILL
