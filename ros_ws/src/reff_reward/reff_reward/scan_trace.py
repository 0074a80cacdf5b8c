"""
scan_trace: run the reward core over a recorded LaserScan topic and print its trace.

It reads a rosbag2 MCAP recording (a bag folder with metadata.yaml, or a bare
.mcap file), turns each scan into vicinities (REP 117 values and the 0.0 readings
of real drivers handled by :mod:`reff_reward.scan_model`), builds the graph of
Algorithm 1 with the scan's obstacles as one category and a fixed goal point in
the scan frame, and prints R_eff, r_int and kappa per scan with a summary.
No ROS installation is needed: messages are decoded by ``mcap_ros2``.
"""

import argparse
from collections.abc import Iterator
from dataclasses import dataclass
import math
from pathlib import Path
import sys
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import yaml

from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.graph import GraphConfig
from reff_reward.intrinsic_reward import RewardWeights
from reff_reward.scan_model import scan_to_vicinity, ScanVicinity, vicinity_from_distance

LASER_SCAN = 'sensor_msgs/msg/LaserScan'


@dataclass(frozen=True)
class RecordedScan:
    """One LaserScan read from a bag, as plain values."""

    stamp: float
    """header.stamp in seconds."""
    frame_id: str
    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float


def mcap_files(bag: Path) -> list[Path]:
    """Return the .mcap files of a bag folder (from its metadata.yaml) or of a bare file."""
    if bag.is_file():
        return [bag]
    metadata = bag / 'metadata.yaml'
    if not metadata.is_file():
        raise ValueError(f'{bag} is neither an .mcap file nor a bag folder with metadata.yaml')
    with open(metadata, encoding='utf-8') as stream:
        info = yaml.safe_load(stream)
    try:
        names = info['rosbag2_bagfile_information']['relative_file_paths']
    except (KeyError, TypeError) as error:
        raise ValueError(f'{metadata} has no rosbag2_bagfile_information.relative_file_paths'
                         ) from error
    return [bag / name for name in names]


def read_scans(bag: Path, topic: str | None = None) -> Iterator[tuple[str, RecordedScan]]:
    """Yield ``(topic, scan)`` for each LaserScan in the bag, on ``topic`` or on all."""
    for path in mcap_files(bag):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, channel, _, message in reader.iter_decoded_messages():
                if schema is None or schema.name != LASER_SCAN:
                    continue
                if topic is not None and channel.topic != topic:
                    continue
                stamp = message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec
                yield channel.topic, RecordedScan(
                    stamp=stamp, frame_id=message.header.frame_id,
                    ranges=np.asarray(message.ranges, dtype=np.float64),
                    angle_min=message.angle_min, angle_increment=message.angle_increment,
                    range_min=message.range_min, range_max=message.range_max)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='scan_trace', description=__doc__.strip().splitlines()[0].split(': ', 1)[1],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('bag', type=Path, help='bag folder (metadata.yaml + .mcap) or .mcap file')
    parser.add_argument('--topic', default=None,
                        help='LaserScan topic; the first one in the bag if omitted')
    parser.add_argument('--goal', type=float, nargs=2, default=(1.5, 0.0), metavar=('X', 'Y'),
                        help='fixed goal point in the scan frame, metres')
    parser.add_argument('--max-dist', type=float, default=None,
                        help='distance where a vicinity reaches 0, metres; the scan range_max '
                             'if omitted')
    parser.add_argument('--bins', type=int, default=None,
                        help='max-pool the beams into this many bins; every beam if omitted')
    parser.add_argument('--tau', type=float, default=0.1, help="Algorithm 2's threshold")
    parser.add_argument('--alpha', type=float, default=10.0, help='weight of r_int')
    parser.add_argument('--beta', type=float, default=5.0, help='goal loss/recovery reward')
    parser.add_argument('--every', type=int, default=10, help='print every N-th scan')
    parser.add_argument('--limit', type=int, default=None, help='stop after N scans')
    return parser


class ScanTrace:
    """The reward core fed one scan at a time, with the goal at a fixed point."""

    def __init__(self, first: RecordedScan, args: argparse.Namespace) -> None:
        """Configure the reward from the first scan's geometry and the options."""
        self.beams = first.ranges.size
        self.angle_min = first.angle_min
        self.angle_increment = first.angle_increment
        self.max_dist = args.max_dist if args.max_dist is not None else first.range_max
        self.bins = args.bins
        probe = self.vicinity(first)
        config = RewardConfig(
            categories=('obstacles',), goal_category=None,
            graph=GraphConfig(tau=args.tau, max_dist=self.max_dist, wrap=probe.full_circle),
            weights=RewardWeights(alpha=args.alpha, beta=args.beta))
        self.reward = EffectiveResistanceReward(config, 1, bearings=probe.bearings)
        goal_x, goal_y = args.goal
        goal_vicinity = float(vicinity_from_distance(math.hypot(goal_x, goal_y), self.max_dist))
        self.goal = np.array([[goal_vicinity, math.atan2(goal_y, goal_x)]])
        self.started = False

    def vicinity(self, scan: RecordedScan) -> ScanVicinity:
        """Return the scan's vicinities; ValueError if its geometry changed."""
        if (scan.ranges.size != self.beams or scan.angle_min != self.angle_min
                or scan.angle_increment != self.angle_increment):
            raise ValueError(f'scan geometry changed: {scan.ranges.size} beams from '
                             f'{scan.angle_min} by {scan.angle_increment}, expected '
                             f'{self.beams} from {self.angle_min} by {self.angle_increment}')
        return scan_to_vicinity(scan.ranges, scan.angle_min, scan.angle_increment,
                                scan.range_min, scan.range_max, self.max_dist, self.bins)

    def step(self, scan: RecordedScan) -> tuple[ScanVicinity, float, float, float, bool, int]:
        """Return (vicinity, R_eff, r_int, kappa, goal visible, nodes) for one scan."""
        sensed = self.vicinity(scan)
        values = sensed.values[None, None, :]
        if not self.started:
            metrics = self.reward.reset(values, goal_override=self.goal, keep_graphs=True)
            intrinsic = 0.0
            self.started = True
        else:
            result = self.reward.step(values, goal_override=self.goal, keep_graphs=True)
            metrics = result.metrics
            intrinsic = float(result.intrinsic[0])
        nodes = int(metrics.graphs.valid[0].sum())
        return (sensed, float(metrics.resistance[0]), intrinsic, float(metrics.kappa[0]),
                bool(metrics.goal_visible[0]), nodes)


def main(argv: list[str] | None = None) -> int:
    """Print the R_eff trace of a recorded LaserScan topic."""
    args = build_parser().parse_args(argv)
    if args.every < 1:
        print('scan_trace: --every must be at least 1', file=sys.stderr)
        return 2
    try:
        scans = read_scans(args.bag, args.topic)
        trace: ScanTrace | None = None
        rows = []
        invalid = dropped = 0
        elapsed = 0.0
        for index, (topic, scan) in enumerate(scans):
            if args.limit is not None and index >= args.limit:
                break
            if trace is None:
                trace = ScanTrace(scan, args)
                span = math.degrees(abs(scan.angle_increment) * scan.ranges.size)
                print(f'reff scan trace of {args.bag} topic {topic}: {scan.ranges.size} beams '
                      f'over {span:.1f} deg, range {scan.range_min:.2f}-{scan.range_max:.2f} m, '
                      f'frame {scan.frame_id!r}')
                print(f'goal point ({args.goal[0]:.2f}, {args.goal[1]:.2f}) m; tau {args.tau}, '
                      f'alpha {args.alpha}, beta {args.beta}, max_dist {trace.max_dist:.2f} m, '
                      f'wrap {trace.reward.config.graph.wrap}')
                print(f'{"t [s]":>8} {"nodes":>5} {"goal":>4} {"R_eff":>9} {"r_int":>9} '
                      f'{"kappa":>8}')
                start_stamp = scan.stamp
            begin = time.perf_counter()
            try:
                sensed, resistance, intrinsic, kappa, visible, nodes = trace.step(scan)
            except ValueError as error:
                dropped += 1
                print(f'dropped scan {index}: {error}', file=sys.stderr)
                continue
            if rows:
                # The first scan also pays for compiling the kernels: leave it out.
                elapsed += time.perf_counter() - begin
            invalid += sensed.invalid_count
            rows.append((resistance, intrinsic, kappa))
            if index % args.every == 0:
                seen = 'yes' if visible else 'no'
                print(f'{scan.stamp - start_stamp:8.3f} {nodes:5d} {seen:>4} '
                      f'{resistance:9.4f} {intrinsic:+9.4f} {kappa:8.4f}')
    except ValueError as error:
        print(f'scan_trace: {error}', file=sys.stderr)
        return 2
    if not rows:
        print(f'scan_trace: no LaserScan messages found in {args.bag}', file=sys.stderr)
        return 1
    table = np.array(rows)
    resistance, intrinsic, kappa = table.T
    print(f'{len(rows)} scans, {dropped} dropped, {invalid} invalid readings (NaN or below '
          f'range_min) mapped to vicinity 0')
    print(f'R_eff median {np.median(resistance):.4f} (min {resistance.min():.4f}, max '
          f'{resistance.max():.4f}); cumulative r_int {intrinsic.sum():+.4f}; kappa median '
          f'{np.median(kappa):.4f}')
    if len(rows) > 1:
        print(f'reward core: {1e6 * elapsed / (len(rows) - 1):.0f} us per scan after the first '
              '(scan -> vicinity -> graph -> R_eff, r_int, kappa)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
