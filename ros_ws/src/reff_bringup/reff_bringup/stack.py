"""
reff_stack: bring up sim_node, reward_node and policy_node as separate processes.

There is no ``ros2 launch`` on PyPI, so this command starts the three node
executables with their parameters, forwards their output with a prefix, and on
Ctrl-C, SIGTERM or SIGHUP (or after ``--duration`` seconds) sends each SIGINT,
waits for a clean exit and only then escalates (on a full ROS install, this
package's ``launch/reff_stack.launch.py`` does the same under ``ros2 launch``).
The nodes die with the stack whatever ends it, SIGKILL included
(:func:`reff_ros.node_runner.die_with_launcher`).
The three nodes share one lockstep session id, so a leftover simulator on the
domain cannot feed them. DDS discovery stays on loopback unless
ROS_AUTOMATIC_DISCOVERY_RANGE is already set.

Without ``--checkpoint`` it writes a randomly initialised policy of the task's
observation layout (useful to check the plumbing; see the PPO commands for
trained ones).
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import (
    load_checkpoint, ObservationLayout, save_checkpoint, trained_simulator)
from reff_reward.reward_settings import DEFAULTS
from reff_ros.lockstep import new_session
from reff_ros.node_runner import EXECUTORS, NODE_EXECUTOR, PARENT_PID_VARIABLE, STACK_SIGNAL
from reff_sim.tasks import task_spec


def node_commands(args: argparse.Namespace, checkpoint: Path,
                  trained: bool = True) -> dict[str, list[str]]:
    """Return the command line of each node.

    With a ``trained`` checkpoint the simulator runs the robot and fade it was trained
    with (a policy is only as good as the dynamics it learnt).
    """
    spec = task_spec(args.task, args.level)
    lockstep = 'true' if args.lockstep else 'false'
    # One session name for the three nodes: reward_node and policy_node follow the
    # simulator started with it, and no other.
    session = new_session()
    categories = '[' + ','.join(f"'{c}'" for c in spec.categories) + ']'

    executor = getattr(args, 'executor', NODE_EXECUTOR)

    # launch/reff_stack.launch.py sets the same parameters (tests/test_bringup.py compares).
    def command(module: str, parameters: dict[str, str]) -> list[str]:
        line = [sys.executable, '-m', module, '--ros-args', '-p', f'executor:={executor}']
        for key, value in parameters.items():
            line += ['-p', f'{key}:={value}']
        return line

    return {
        'sim_node': command('reff_sim.sim_node', dict({
            'task': args.task, 'level': str(args.level), 'seed': str(args.seed),
            'rate': str(args.rate), 'lockstep': lockstep, 'session': session},
            **trained_setting(checkpoint, trained), **({
                'max_episode_steps': str(args.max_episode_steps)}
                if getattr(args, 'max_episode_steps', None) else {}))),
        'reward_node': command('reff_reward_ros.reward_node', {
            'categories': categories, 'use_step_records': 'true', 'reliable': lockstep,
            'max_dist': str(DEFAULTS.max_dist), 'session': session}),
        'policy_node': command('reff_policy.policy_node', dict({
            'checkpoint': str(checkpoint), 'lockstep': lockstep, 'use_step_records': 'true',
            'session': session},
            **_training_parameters(args))),
    }


def trained_setting(checkpoint: Path, trained: bool = True) -> dict[str, str | float]:
    """Return the robot, fade, layouts and cost ``checkpoint`` was trained with.

    ({} if not ``trained``.) A policy is only as good as the dynamics it learnt: the
    simulator runs those.
    """
    if not trained:
        return {}
    return trained_simulator(load_checkpoint(checkpoint)[2])


def _training_parameters(args: argparse.Namespace) -> dict[str, str]:
    if not getattr(args, 'train', False):
        return {}
    return {'mode': 'train', 'output': str(args.output), 'total_steps': str(args.total_steps),
            'rollout_steps': str(args.rollout_steps),
            'minibatch_size': str(min(args.rollout_steps, 512)),
            'use_r_int': 'false' if args.no_r_int else 'true', 'seed': str(args.seed + 1)}


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='reff_stack', description=__doc__.strip().splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--task', default='navigation',
                        choices=['navigation', 'building', 'fading'])
    parser.add_argument('--level', type=int, default=1, choices=[0, 1, 2])
    parser.add_argument('--seed', type=int, default=0,
                        help="the simulator's first seed, the random policy's weights (without "
                             '--checkpoint) and, plus 1, online training')
    parser.add_argument('--rate', type=float, default=50.0, help='sim steps per second')
    parser.add_argument('--lockstep', action='store_true',
                        help='advance one step per policy command (no samples lost)')
    parser.add_argument('--checkpoint', type=Path, default=None,
                        help='policy checkpoint; a random policy if omitted')
    parser.add_argument('--max-episode-steps', type=int, default=None,
                        help="the simulator's time limit (default: the task's 1000)")
    parser.add_argument('--duration', type=float, default=None,
                        help='stop this many seconds after every node is up (default: run until '
                             'Ctrl-C)')
    parser.add_argument('--executor', choices=EXECUTORS, default=NODE_EXECUTOR,
                        help="the nodes' executor: the SingleThreadedExecutor or rclpy's "
                             'experimental EventsExecutor (docs/nodes.md)')
    training = parser.add_argument_group('online training (policy_node mode:=train)')
    training.add_argument('--train', action='store_true',
                          help='train the policy over the topics (needs --lockstep); the '
                               'stack stops when training is done')
    training.add_argument('--total-steps', type=int, default=100_000)
    training.add_argument('--rollout-steps', type=int, default=2048,
                          help="transitions per PPO update (about Table 2's 2048)")
    training.add_argument('--output', type=Path, default=Path('runs/online/policy.pt'),
                          help='checkpoint the training writes')
    training.add_argument('--no-r-int', action='store_true',
                          help='train on r_ext alone (plain PPO)')
    return parser


READY_LINES = {'sim_node': 'categories', 'reward_node': 'listening on',
               'policy_node': 'bins', 'recorder_node': 'recording'}
"""What each node logs once it is up (its start-up line)."""


def _forward(name: str, stream: object, sink: object | None, ready: threading.Event) -> None:
    text = READY_LINES.get(name)
    for line in iter(stream.readline, ''):
        if text is not None and text in line:
            ready.set()
        if sink is None:
            print(f'[{name}] {line}', end='', flush=True)
        else:
            sink.write(line)
            sink.flush()
    ready.set()  # the process ended: nobody should wait for it any longer


class NodeProcesses(dict):
    """The started processes by name, with an event per process set once it is up."""

    def __init__(self) -> None:
        """Start empty."""
        super().__init__()
        self.ready: dict[str, threading.Event] = {}
        self.logs: dict[str, Path] = {}

    def wait_ready(self, names: list[str], timeout: float) -> list[str]:
        """Wait until ``names`` are up (or exited); return those that are still not."""
        deadline = time.monotonic() + timeout
        for name in names:
            self.ready[name].wait(max(0.0, deadline - time.monotonic()))
        return [n for n in names if not self.ready[n].is_set()]


def start_processes(commands: dict[str, list[str]], log_folder: Path | None = None,
                    processes: NodeProcesses | None = None) -> NodeProcesses:
    """Start each command; forward its output with a ``[name]`` prefix, or to a log file.

    Call it from a thread that lives as long as the nodes should (the main thread): the
    kernel signals a node when the thread that started it ends.
    """
    processes = NodeProcesses() if processes is None else processes
    # Each node ends when this process does, however it ends (see die_with_launcher).
    environment = dict(os.environ, **{PARENT_PID_VARIABLE: str(os.getpid())})
    for name, command in commands.items():
        processes[name] = subprocess.Popen(command, stdout=subprocess.PIPE,
                                           stderr=subprocess.STDOUT, text=True,
                                           env=environment)
        processes.ready[name] = threading.Event()
        sink = None
        if log_folder is not None:
            log_folder.mkdir(parents=True, exist_ok=True)
            processes.logs[name] = log_folder / f'{name}.log'
            sink = open(processes.logs[name], 'w', encoding='utf-8')
        threading.Thread(target=_forward, args=(name, processes[name].stdout, sink,
                                                processes.ready[name]),
                         daemon=True).start()
    return processes


def start_stack(commands: dict[str, list[str]], log_folder: Path | None = None,
                timeout: float = 300.0, processes: NodeProcesses | None = None
                ) -> NodeProcesses:
    """Start sim_node and reward_node, and policy_node only once both are up.

    In lockstep nothing moves before the policy's first command, so no step goes
    by before the reward node listens (its first start compiles kernels, which
    can take a minute on a loaded machine).
    """
    first = {n: c for n, c in commands.items() if n != 'policy_node'}
    processes = start_processes(first, log_folder, processes)
    late = processes.wait_ready(list(first), timeout)
    if late:
        print(f'reff_stack: {", ".join(late)} not up after {timeout:g} s; starting the policy '
              'anyway', file=sys.stderr)
    return start_processes({'policy_node': commands['policy_node']}, log_folder, processes)


STACK_WAIT = 2.0
"""Seconds a hung node has to print its threads' stacks before it is killed."""


def stop(processes: dict[str, subprocess.Popen], grace: float = 30.0) -> dict[str, int]:
    """Stop every process, wait up to ``grace`` seconds, then kill; return exit codes.

    A node that is up gets SIGINT. One still starting (it has not logged its start-up
    line: it may still be importing torch) gets SIGTERM, which ends it quietly before
    its handlers are installed and cleanly after; its code then reads 0 as a clean stop
    would. The grace is long because a node that is stopping is not hung: on a loaded
    machine, destroying three nodes and ending three interpreters that loaded torch and
    PyBullet can take more than ten seconds. A node still running after it prints its
    threads' stacks (:data:`STACK_WAIT` s at most) and is killed. Asked to stop again while
    waiting (a second Ctrl-C), it kills what is left.
    """
    ready = getattr(processes, 'ready', {})
    starting = {n for n in processes if n in ready and not ready[n].is_set()}
    for name, process in processes.items():
        if process.poll() is None:
            process.send_signal(signal.SIGTERM if name in starting else signal.SIGINT)
    deadline = time.monotonic() + grace
    codes = {}
    for name, process in processes.items():
        try:
            codes[name] = process.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            # A node already stopping ignores further signals: only SIGKILL ends a hung one,
            # once it has printed where it hangs.
            where = getattr(processes, 'logs', {}).get(name)
            print(f'reff_stack: {name} still running {grace:g} s after the stop signal: its '
                  f"threads' stacks follow in {where or 'its [' + name + '] lines'}, then it "
                  'is killed', file=sys.stderr, flush=True)
            try:
                process.send_signal(STACK_SIGNAL)
                process.wait(timeout=STACK_WAIT)
            except subprocess.TimeoutExpired:
                pass
            except KeyboardInterrupt:
                _kill_all(processes)
            process.kill()
            codes[name] = process.wait()
        except KeyboardInterrupt:
            _kill_all(processes)
            codes[name] = process.wait()
        if name in starting and codes[name] == -signal.SIGTERM:
            codes[name] = 0
    return codes


def _kill_all(processes: dict[str, subprocess.Popen]) -> None:
    for process in processes.values():
        if process.poll() is None:
            process.kill()


def write_random_policy(path: Path, task: str, level: int, seed: int) -> Path:
    """Write the randomly initialised policy the stack runs (or trains) without a checkpoint.

    Its weights follow ``seed``, so that one ``--seed`` repeats an online training run.
    """
    spec = task_spec(task, level)
    layout = ObservationLayout(spec.task, spec.categories, 32, level=spec.level)
    torch.manual_seed(seed)
    save_checkpoint(path, ActorCritic(layout.size), layout, {'note': 'randomly initialised'})
    return path


def main(argv: list[str] | None = None) -> int:
    """Run the stack until Ctrl-C or the duration passes; return non-zero if a node failed."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.train and not args.lockstep:
        parser.error('--train needs --lockstep (one step per command, nothing lost)')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # Ctrl-C, SIGTERM and SIGHUP (a closed terminal) stop the stack cleanly, even where
    # the caller started it with SIGINT ignored.
    for number in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(number, signal.default_int_handler)
    with tempfile.TemporaryDirectory(prefix='reff_stack_') as scratch:
        checkpoint = args.checkpoint
        if checkpoint is None:
            checkpoint = write_random_policy(Path(scratch) / 'random_policy.pt', args.task,
                                             args.level, args.seed)
        processes = NodeProcesses()
        failed = None
        try:
            start_stack(node_commands(args, checkpoint, trained=args.checkpoint is not None),
                        processes=processes)
            # The duration counts from a running stack: on a busy machine the policy
            # node's start (torch) can take longer than a short --duration.
            processes.wait_ready(['policy_node'], 300.0)
            begin = time.monotonic()
            while args.duration is None or time.monotonic() - begin < args.duration:
                failed = next((n for n, p in processes.items() if p.poll() is not None), None)
                if failed == 'policy_node' and args.train and processes[failed].returncode == 0:
                    print(f'reff_stack: training done; checkpoint {args.output}')
                    failed = None
                    break
                if failed:
                    print(f'reff_stack: {failed} exited with {processes[failed].returncode}',
                          file=sys.stderr)
                    break
                time.sleep(0.1)
        except KeyboardInterrupt:
            pass
        codes = stop(processes)
    print('reff_stack: stopped ' + ', '.join(f'{n} ({c})' for n, c in codes.items()))
    return 1 if failed or any(code not in (0, -signal.SIGINT) for code in codes.values()) else 0


if __name__ == '__main__':
    sys.exit(main())
