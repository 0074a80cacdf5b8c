"""
reff_scan_trace: run the reward core over a recorded LaserScan topic and print its trace.

It reads a rosbag2 MCAP recording (a bag folder, with its metadata.yaml or a
killed recording's without it, or a bare .mcap file) with
:class:`reff_bags.bag_reader.BagReader`, and scores each scan with the reward
node's own code, :class:`reff_reward.scan_set_reward.ScanSetReward`: the scan's
obstacles as one category (REP 117 values and the 0.0 readings of real drivers
handled by :mod:`reff_reward.scan_model`) and a fixed goal point in the scan frame.
It prints R_eff, r_int and kappa per scan with a summary. No ROS installation is
needed: messages are decoded by ``mcap_ros2``. A damaged chunk is skipped (reading
goes on with the next intact one); the trace then says what was lost and exits 1.
"""

import argparse
from collections.abc import Iterator
from dataclasses import dataclass
import math
from pathlib import Path
import sys
import time

import numpy as np

from reff_bags.bag_reader import BagReader, MessageDecoder
from reff_reward.reward_settings import DEFAULTS
from reff_reward.scan_model import scan_to_vicinity
from reff_reward.scan_set_reward import ScanReading, ScanSetReward, ScanSetSettings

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


def read_scans(reader: BagReader, topic: str | None = None
               ) -> Iterator[tuple[str, RecordedScan]]:
    """Yield ``(topic, scan)`` for each LaserScan on ``topic``, or on the bag's first one.

    Without ``topic``, the topic of the first LaserScan message is traced: scans of
    two sensors interleaved would make one trace of neither.

    Damaged chunks are skipped: ``reader.damage`` then says what was lost.
    """
    decoder = MessageDecoder(reader)
    for message in reader.messages(None if topic is None else {topic}):
        if message.type_name != LASER_SCAN:
            continue
        if topic is None:
            topic = message.topic
        if message.topic != topic:
            continue
        scan = decoder.decode(message)
        stamp = scan.header.stamp.sec + 1e-9 * scan.header.stamp.nanosec
        yield message.topic, RecordedScan(
            stamp=stamp, frame_id=scan.header.frame_id,
            ranges=np.asarray(scan.ranges, dtype=np.float64),
            angle_min=scan.angle_min, angle_increment=scan.angle_increment,
            range_min=scan.range_min, range_max=scan.range_max)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='reff_scan_trace', description=__doc__.strip().splitlines()[0].split(': ', 1)[1],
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
    parser.add_argument('--tau', type=float, default=DEFAULTS.tau, help="Algorithm 2's threshold")
    parser.add_argument('--alpha', type=float, default=DEFAULTS.alpha, help='weight of r_int')
    parser.add_argument('--beta', type=float, default=DEFAULTS.beta,
                        help='goal loss/recovery reward')
    parser.add_argument('--every', type=int, default=10, help='print every N-th scan')
    parser.add_argument('--limit', type=int, default=None, help='stop after N scans')
    return parser


class ScanTrace:
    """The reward node's scan-set reward fed one scan at a time, the goal at a fixed point."""

    def __init__(self, first: RecordedScan, args: argparse.Namespace) -> None:
        """Configure the reward from the first scan's geometry and the options.

        ValueError if the first scan or the options do not make a reward: the first
        scan's geometry is checked (and whether its beams wrap around learnt) by
        turning it into vicinities once.
        """
        self.beams = first.ranges.size
        self.angle_min = first.angle_min
        self.angle_increment = first.angle_increment
        self.max_dist = args.max_dist if args.max_dist is not None else first.range_max
        self.wrap = scan_to_vicinity(first.ranges, first.angle_min, first.angle_increment,
                                     first.range_min, first.range_max, self.max_dist,
                                     args.bins).full_circle
        settings = ScanSetSettings(
            categories=('obstacles',), goal_category='', tau=args.tau, alpha=args.alpha,
            beta=args.beta, max_dist=self.max_dist, num_bins=args.bins or 0,
            zero_is_invalid=False)
        settings.reward_config(self.max_dist, self.wrap)
        self.reward = ScanSetReward(settings)
        self.goal = tuple(args.goal)
        self.started = False

    def step(self, scan: RecordedScan) -> tuple[int, float, float, float, bool, int]:
        """Return (invalid readings, R_eff, r_int, kappa, goal visible, nodes) for one scan.

        ValueError if the scan's geometry differs from the first scan's.
        """
        if (scan.ranges.size != self.beams or scan.angle_min != self.angle_min
                or scan.angle_increment != self.angle_increment):
            raise ValueError(f'scan geometry changed: {scan.ranges.size} beams from '
                             f'{scan.angle_min} by {scan.angle_increment}, expected '
                             f'{self.beams} from {self.angle_min} by {self.angle_increment}')
        result = self.reward.evaluate([ScanReading.of(scan)], not self.started, self.goal,
                                      keep_graphs=True)
        self.started = True
        metrics = result.metrics
        nodes = int(metrics.graphs.valid[0].sum())
        return (result.invalid_readings, float(metrics.resistance[0]), result.intrinsic,
                float(metrics.kappa[0]), bool(metrics.goal_visible[0]), nodes)


def main(argv: list[str] | None = None) -> int:
    """Print the R_eff trace of a recorded LaserScan topic."""
    args = build_parser().parse_args(argv)
    if args.every < 1:
        print('reff_scan_trace: --every must be at least 1', file=sys.stderr)
        return 2
    try:
        reader = BagReader(args.bag)
        scans = read_scans(reader, args.topic)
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
                      f'wrap {trace.wrap}')
                print(f'{"t [s]":>8} {"nodes":>5} {"goal":>4} {"R_eff":>9} {"r_int":>9} '
                      f'{"kappa":>8}')
                start_stamp = scan.stamp
            begin = time.perf_counter()
            try:
                invalid_readings, resistance, intrinsic, kappa, visible, nodes = trace.step(scan)
            except ValueError as error:
                dropped += 1
                print(f'dropped scan {index}: {error}', file=sys.stderr)
                continue
            if rows:
                # The first scan also pays for compiling the kernels: leave it out.
                elapsed += time.perf_counter() - begin
            invalid += invalid_readings
            rows.append((resistance, intrinsic, kappa))
            if index % args.every == 0:
                seen = 'yes' if visible else 'no'
                print(f'{scan.stamp - start_stamp:8.3f} {nodes:5d} {seen:>4} '
                      f'{resistance:9.4f} {intrinsic:+9.4f} {kappa:8.4f}')
        scans.close()  # --limit: done with the bag
    except ValueError as error:
        print(f'reff_scan_trace: {error}', file=sys.stderr)
        return 2
    damage = reader.damage
    if damage:
        print(f'reff_scan_trace: {damage}; the trace covers every intact chunk', file=sys.stderr)
    if not rows:
        print(f'reff_scan_trace: no LaserScan messages found in {args.bag}', file=sys.stderr)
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
    return 1 if damage else 0


if __name__ == '__main__':
    sys.exit(main())
