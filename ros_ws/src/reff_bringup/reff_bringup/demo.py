"""
reff_demo: run the trained stack end to end, record it, evaluate the bag, draw the result.

1. starts recorder_node, then sim_node, reward_node and policy_node (the shipped
   reff checkpoint for navigation1) as separate processes talking over DDS on
   loopback, in lockstep so that nothing is lost;
2. follows the episodes as they run and stops everything after ``--episodes``;
3. evaluates the bag offline (success, timesteps, goal visibility, R_eff, r_int,
   kappa, Table 4's ratio), prints a table and writes the report and figures:
   the world with the robot's path and the LiDAR graph over it, the R_eff,
   cumulative r_int and kappa traces, and the percentile bands.
"""

import argparse
import os
from pathlib import Path
import shutil
import signal
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from reff_bags.bag_metrics import evaluate_bag, RunReport
from reff_bags.bag_reader import BagReader
from reff_bags.bag_report import markdown, write_report
from reff_bags.bag_traces import RunLoader, split_episodes
from reff_bags.run_figures import graphs_at, read_worlds, trace_figure, world_figure
from reff_bringup.stack import node_commands, start_processes, start_stack, stop
from reff_policy.benchmark import cached_evaluation
from reff_policy.checkpoint import load_checkpoint
from reff_reward.scan_set_reward import ScanSetSettings
from reff_ros import qos
from reff_ros.step_record import read_record
from reff_sim.tasks import LEVELS, TASKS

TASK_NAMES = [f'{t}{level}' for t in TASKS for level in LEVELS]
"""The nine tasks, by name."""
NINE_TASK_RUNS = (Path('results/nine_cost1_2M/runs'), Path('results/nine_2M/runs'))
"""The nine-task grid's runs, in the paper's setting (the cost in full) then its start with the
cost at 0.1: the task's best-evaluated reff seed there is the checkpoint the demo ships."""
PILOT_CHECKPOINTS = {
    'navigation1': Path('results/pilot_2M/runs/navigation1__reff__1/final.pt'),
    'fading1': Path('results/pilot_2M/runs/fading1__reff__1/final.pt'),
}
"""Seed 1 of the pilot grid (the paper's setting, 2M steps), shipped until the nine-task
grid's run of the task is committed."""
EVALUATION_EPISODES = 200
"""The grid's cached evaluation of a run (section 5's 200 episodes)."""


def evaluated_success(folder: Path) -> float | None:
    """Return the success rate of a committed run's cached evaluation, or None without one."""
    records = cached_evaluation(folder, EVALUATION_EPISODES)
    return float(np.mean(records['success'])) if records and records['success'] else None


def shipped_checkpoint(name: str, root: Path = Path('.')) -> Path | None:
    """Return the reff checkpoint the demo runs for task ``name``, or None if none is shipped.

    Relative to the repository root ``root`` (where ``make demo`` runs; elsewhere give
    --checkpoint): of the nine-task grid's committed reff runs of the task (each with its
    metrics.csv beside it and its config inside), the seed with the highest evaluated success
    (the lowest seed on a tie), the grid in the paper's setting first; else the pilot's. A seed
    that fails is not what a demo should show: navigation0's seed 1 times out on 87.5% of its
    evaluation episodes, its seed 3 on none.
    """
    for runs in NINE_TASK_RUNS:
        scored = []
        for folder in sorted((root / runs).glob(f'{name}__reff__*')):
            seed = folder.name.rsplit('__', 1)[1]
            success = evaluated_success(folder)
            if seed.isdigit() and success is not None:
                scored.append((-success, int(seed), folder.name))
        if scored:
            return runs / min(scored)[2] / 'final.pt'
    pilot = PILOT_CHECKPOINTS.get(name)
    return pilot if pilot is not None and (root / pilot).is_file() else None


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='reff_demo', description=__doc__.strip().splitlines()[0].split(': ', 1)[1],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--task', default='navigation',
                        choices=['navigation', 'building', 'fading'])
    parser.add_argument('--level', type=int, default=1, choices=[0, 1, 2])
    parser.add_argument('--episodes', type=int, default=3, help='episodes to run')
    parser.add_argument('--seed', type=int, default=0, help="the simulator's first seed")
    parser.add_argument('--checkpoint', type=Path, default=None,
                        help='policy checkpoint, whose task must be --task/--level (default: '
                             "the task's shipped one: the nine-task grid's best-evaluated reff "
                             "seed, else the pilot grid's)")
    parser.add_argument('--bag', type=Path, default=None,
                        help='bag folder to record (default bags/demo_<task><level>; '
                             'a previous demo bag there is replaced)')
    parser.add_argument('--output', type=Path, default=None,
                        help='report and figures (default reports/demo_<task><level>)')
    parser.add_argument('--max-episode-steps', type=int, default=1000,
                        help="the simulator's time limit")
    parser.add_argument('--timeout', type=float, default=240.0,
                        help='stop after this many seconds even if episodes remain')
    parser.add_argument('--graphs', type=int, default=3,
                        help='LiDAR graphs drawn over each episode (at evenly spaced steps)')
    return parser


class EpisodeWatcher:
    """Follows the run over DDS: step records for progress, episode records to stop."""

    def __init__(self, every: int) -> None:
        """Create a private rclpy context and node listening to the sim's records."""
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('reff_demo_watcher', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.every = every
        self.episodes: list[dict] = []
        self.steps = 0
        self.node.create_subscription(DiagnosticArray, 'reff/step', self._on_step, qos.LOCKSTEP)
        self.node.create_subscription(DiagnosticArray, 'reff/episode', self._on_episode,
                                      qos.LOCKSTEP)
        # The commands, and how many of them the recorder says it has: the demo stops the
        # nodes only once the bag holds every command (a recorder that joins cmd_vel late
        # gets its history, which takes a moment to arrive).
        self.commands = 0
        self.recorded_commands = 0
        self.node.create_subscription(TwistStamped, 'cmd_vel', self._on_command, qos.LOCKSTEP)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      qos.RELIABLE)

    def _on_command(self, message: object) -> None:
        self.commands += 1

    def _on_diagnostics(self, message: object) -> None:
        for status in message.status:
            if status.name == 'recorder_node':
                for pair in status.values:
                    if pair.key == 'received /cmd_vel':
                        self.recorded_commands = int(pair.value)

    def wait_for_recorder(self, timeout: float) -> bool:
        """Spin until the recorder reports the commands heard here so far; say if it did.

        The run goes on meanwhile: the recorder's count, a second old, chases the ones
        heard until now, not the ones still coming.
        """
        self.spin(0.1)
        heard = self.commands
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.recorded_commands >= heard:
                return True
            self.spin(0.1)
        return False

    def _on_step(self, message: object) -> None:
        record = read_record(message)
        self.steps += 1
        if record['step'] and record['step'] % self.every == 0:
            seen = 'seen' if record['goal_visible'] else 'not seen'
            print(f'  episode {record["episode"]}  step {record["step"]:4d}  goal '
                  f'{record["goal_distance"]:.2f} m away ({seen})', flush=True)

    def _on_episode(self, message: object) -> None:
        record = read_record(message)
        self.episodes.append(record)
        outcome = 'reached the goal' if record['success'] else 'did not reach the goal'
        print(f'  episode {record["episode"]} {outcome} in {record["steps"]} steps '
              f'(return {record["return"]:+.2f}, cost {record["cost"]:.0f})', flush=True)

    def spin(self, seconds: float) -> None:
        """Process what arrives for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Shut the watcher's context down."""
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


RECORDER_WAIT = 60.0
"""Seconds the demo waits, before stopping the nodes, for the recorder to find cmd_vel and
then to hold every command: the bag must have them all."""


def _wait_for_line(path: Path, text: str, process: object, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.is_file() and text in path.read_text(encoding='utf-8', errors='replace'):
            return True
        if process.poll() is not None:
            return False
        time.sleep(0.1)
    return False


def evaluate_and_draw(bag: Path, output: Path, max_steps: int, graphs: int, name: str
                      ) -> tuple[RunReport, list[Path]]:
    """Evaluate the recorded bag and draw its figures; return the report and the files.

    A run stopped before the recorder heard anything gives a report of no episodes.
    """
    report, series = evaluate_bag(bag, max_steps=max_steps, empty_ok=True)
    written = write_report(report, series, output)
    reader = BagReader(bag)
    loader = RunLoader(reader, None)
    rows, scans = loader.load(with_scans=True)
    episodes = [e for e in split_episodes([rows[s] for s in sorted(rows)], True)
                if e[-1].terminated or e[-1].truncated]
    written.append(trace_figure(output / 'traces.png', episodes))
    worlds = read_worlds(BagReader(bag))
    moments = {}
    for episode in episodes:
        picks = np.linspace(0, len(episode) - 1, max(1, graphs)).round().astype(int)
        moments[episode[-1].episode] = [episode[k].stamp_ns for k in sorted(set(picks))]
    drawn = {}
    if moments and loader.categories:  # a bag stopped early may hold records but no scans
        settings = ScanSetSettings(categories=loader.categories, goal_category='goal')
        drawn = graphs_at(scans, [s for stamps in moments.values() for s in stamps], settings,
                          rows)
    for episode in episodes:
        start = episode[0].stamp_ns
        world = worlds.get(start) or next(
            (w for s, w in sorted(worlds.items(), reverse=True) if s <= start), None)
        number = episode[-1].episode
        outcome = 'goal reached' if any(r.success for r in episode) else 'goal not reached'
        written.append(world_figure(
            output / f'world_episode_{number}.png', episode, world,
            {s: drawn[s] for s in moments[number] if s in drawn}, loader.categories,
            f'{name}, episode {number}: {outcome} in {len(episode) - 1} steps'))
    return report, written


def run_demo(args: argparse.Namespace) -> int:
    """Run, record, evaluate and draw; return the exit status."""
    name = f'{args.task}{args.level}'
    bag = args.bag or Path('bags') / f'demo_{name}'
    output = args.output or Path('reports') / f'demo_{name}'
    args.checkpoint = args.checkpoint or shipped_checkpoint(name)
    if args.checkpoint is None:
        shipped = [t for t in TASK_NAMES if shipped_checkpoint(t) is not None]
        print(f'reff_demo: no shipped checkpoint for {name} (there are for '
              f'{", ".join(shipped) or "none"}); give one with --checkpoint', file=sys.stderr)
        return 2
    if not args.checkpoint.is_file():
        print(f'reff_demo: no checkpoint at {args.checkpoint}', file=sys.stderr)
        return 2
    trained_for = load_checkpoint(args.checkpoint)[1].name
    if trained_for != name:
        print(f'reff_demo: {args.checkpoint} was trained on {trained_for}, not {name}',
              file=sys.stderr)
        return 2
    if bag.exists():
        if not (bag / 'metadata.yaml').is_file() and any(bag.iterdir()):
            print(f'reff_demo: {bag} exists and is not a bag; choose another --bag',
                  file=sys.stderr)
            return 2
        shutil.rmtree(bag)
    output.mkdir(parents=True, exist_ok=True)
    logs = output / 'logs'
    begin = time.monotonic()
    print(f'[1/4] starting recorder_node ({bag}), then sim_node, reward_node and policy_node '
          f'for {name} with {args.checkpoint} (lockstep; node logs in {logs})', flush=True)
    recorder = start_processes({'recorder_node': [
        sys.executable, '-m', 'reff_bags.recorder_node', '--ros-args',
        '-p', f'output:={bag}', '-p', 'flush_period:=0.5', '-p', 'discovery_period:=0.1']},
        logs)
    if recorder.wait_ready(['recorder_node'], 120.0) or recorder['recorder_node'].poll():
        stop(recorder)
        print(f'reff_demo: the recorder did not start; see {logs / "recorder_node.log"}',
              file=sys.stderr)
        return 1
    watcher = EpisodeWatcher(every=100)
    stack_args = argparse.Namespace(task=args.task, level=args.level, seed=args.seed,
                                    rate=50.0, lockstep=True,
                                    max_episode_steps=args.max_episode_steps)
    print('      waiting for sim_node and reward_node to come up (a first start compiles '
          'their kernels), then starting policy_node', flush=True)
    nodes = start_stack(node_commands(stack_args, args.checkpoint.resolve()), logs)
    print(f'[2/4] running {args.episodes} episode(s)', flush=True)
    failed = None
    try:
        while len(watcher.episodes) < args.episodes:
            watcher.spin(0.2)
            failed = next((n for n, p in nodes.items() if p.poll() is not None), None)
            if failed:
                print(f'reff_demo: {failed} exited early; see {logs / (failed + ".log")}',
                      file=sys.stderr)
                break
            if time.monotonic() - begin > args.timeout:
                print(f'reff_demo: --timeout {args.timeout:g} s reached after '
                      f'{len(watcher.episodes)} episode(s); evaluating what was recorded',
                      flush=True)
                break
    except KeyboardInterrupt:
        print('reff_demo: interrupted; evaluating what was recorded', flush=True)
    finally:
        # cmd_vel keeps its last 1000 commands for late joiners (lockstep QoS); a very
        # short run may end before the recorder has found it, or before its history has
        # arrived, so give it the chance (its diagnostics count what it received). On a
        # machine loaded with other work both can take more than 10 s; a waiting satisfied
        # returns at once.
        if _wait_for_line(logs / 'recorder_node.log', 'recording /cmd_vel',
                          recorder['recorder_node'], RECORDER_WAIT):
            watcher.wait_for_recorder(RECORDER_WAIT)
        codes = stop(nodes)
        watcher.spin(0.5)
        codes.update(stop(recorder))
        watcher.close()
    print(f'[3/4] stopped: {", ".join(f"{n} ({c})" for n, c in codes.items())}; '
          f'{watcher.steps} steps seen', flush=True)
    report, written = evaluate_and_draw(bag, output, args.max_episode_steps, args.graphs, name)
    print('[4/4] offline evaluation of the bag:', flush=True)
    print(markdown(report).split('\n\n', 2)[2].split('\n\n')[0])
    print(f'reff_demo: bag {bag}; report and figures in {output}: '
          + ', '.join(p.name for p in written))
    print(f'reff_demo: done in {time.monotonic() - begin:.0f} s')
    if failed or report.damage:
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the demo."""
    args = build_parser().parse_args(argv)
    if args.episodes < 1:
        print('reff_demo: --episodes must be at least 1', file=sys.stderr)
        return 2
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # Ctrl-C, SIGTERM and SIGHUP stop it cleanly, even if started with SIGINT ignored.
    for number in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(number, signal.default_int_handler)
    return run_demo(args)


if __name__ == '__main__':
    sys.exit(main())
