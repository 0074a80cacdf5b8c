"""
scan_trace: run the reward core over a recorded LaserScan topic and print its trace.

It reads a rosbag2 MCAP recording (a bag folder with metadata.yaml, or a bare
.mcap file), turns each scan into vicinities (REP 117 values and the 0.0 readings
of real drivers handled by :mod:`reff_reward.scan_model`), builds the graph of
Algorithm 1 with the scan's obstacles as one category and a fixed goal point in
the scan frame, and prints R_eff, r_int and kappa per scan with a summary.
No ROS installation is needed: messages are decoded by ``mcap_ros2``. A damaged
chunk is skipped (reading goes on with the next one); the trace then says how
many chunks and messages were lost and exits 1.
"""

import argparse
from collections.abc import Iterator
from dataclasses import dataclass
import math
from pathlib import Path
import struct
import sys
import time
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, MessageIndex, Schema
from mcap.stream_reader import breakup_chunk, StreamReader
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


_READ_ERRORS = (McapError, ValueError, EOFError, struct.error, zlib.error, RuntimeError,
                IndexError, KeyError)
"""What damaged MCAP bytes raise while they are read (lz4 raises RuntimeError)."""


@dataclass
class ChunkLoss:
    """A damaged chunk :func:`read_scans` skipped (or, with ``chunks`` 0, an unreadable rest)."""

    path: Path
    offset: int
    reason: str
    messages: int | None = None
    """None where no index said how many messages it held."""
    chunks: int = 1

    def describe(self) -> str:
        """Say what was lost, where and why."""
        counted = 'messages unknown' if self.messages is None else f'{self.messages} messages'
        if not self.chunks:
            return f'{self.path}: lost the rest of the file from byte {self.offset}: {self.reason}'
        return (f'{self.path}: lost {self.chunks} chunk{"" if self.chunks == 1 else "s"} '
                f'({counted}) at offset {self.offset}: {self.reason}')


def _why(error: Exception) -> str:
    return str(error) or type(error).__name__


def _indexed_messages(stream, offsets: dict[int, int]) -> int | None:
    """Return how many messages the message index records at ``offsets`` list."""
    total = 0
    try:
        for offset in offsets.values():
            stream.seek(offset + 9)  # past the record's opcode and length
            total += len(MessageIndex.read(ReadDataStream(stream)).records)
    except _READ_ERRORS:
        return None
    return total if offsets else None


def _file_records(path: Path, losses: list[ChunkLoss]) -> Iterator[Schema | Channel | Message]:
    """Yield a file's records chunk by chunk, skipping damaged chunks (added to ``losses``).

    MCAP chunks stand alone: the summary's chunk index says where each one is, and a
    file without a summary (a killed recording) is read front to back.
    """
    with open(path, 'rb') as stream:
        try:
            summary = make_reader(stream).get_summary()
        except _READ_ERRORS:
            summary = None
        if summary is not None and summary.chunk_indexes:
            yield from summary.schemas.values()
            yield from summary.channels.values()
            for index in sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset):
                try:
                    stream.seek(index.chunk_start_offset + 9)
                    records = breakup_chunk(Chunk.read(ReadDataStream(stream)),
                                            validate_crc=True)
                except _READ_ERRORS as error:
                    losses.append(ChunkLoss(path, index.chunk_start_offset, _why(error),
                                            _indexed_messages(stream,
                                                              index.message_index_offsets)))
                    continue
                yield from records
            return
        stream.seek(0)
        pending = None  # a lost chunk, counted by the message index records after it
        end = 8  # the magic's
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                start, end = end, stream.tell()
                if isinstance(record, Chunk):
                    try:
                        records = breakup_chunk(record, validate_crc=True)
                    except _READ_ERRORS as error:
                        pending = ChunkLoss(path, start, _why(error))
                        losses.append(pending)
                        continue
                    pending = None
                    yield from records
                elif isinstance(record, MessageIndex) and pending is not None:
                    pending.messages = (pending.messages or 0) + len(record.records)
                elif isinstance(record, (Schema, Channel, Message)):
                    yield record
        except _READ_ERRORS as error:
            losses.append(ChunkLoss(path, end, f'unreadable ({_why(error)}; a recording cut '
                                    'off, or damage that breaks the record framing)',
                                    chunks=0))


def read_scans(bag: Path, topic: str | None = None, losses: list[ChunkLoss] | None = None
               ) -> Iterator[tuple[str, RecordedScan]]:
    """Yield ``(topic, scan)`` for each LaserScan on ``topic``, or on the bag's first one.

    Without ``topic``, the topic of the first LaserScan message is traced: scans of
    two sensors interleaved would make one trace of neither.

    Damaged chunks are skipped, and added to ``losses`` when it is given.
    """
    losses = [] if losses is None else losses
    factory = DecoderFactory()
    for path in mcap_files(bag):
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        decoders: dict[int, object] = {}
        for record in _file_records(path, losses):
            if isinstance(record, Schema):
                schemas[record.id] = record
                continue
            if isinstance(record, Channel):
                channels[record.id] = record
                continue
            channel = channels.get(record.channel_id)
            schema = schemas.get(channel.schema_id) if channel is not None else None
            if schema is None or schema.name != LASER_SCAN:
                continue
            if topic is None:
                topic = channel.topic
            if channel.topic != topic:
                continue
            if channel.id not in decoders:
                decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
            message = decoders[channel.id](record.data)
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
    losses: list[ChunkLoss] = []
    try:
        scans = read_scans(args.bag, args.topic, losses)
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
    for loss in losses:
        print(f'scan_trace: {loss.describe()}', file=sys.stderr)
    if losses:
        known = sum(loss.messages or 0 for loss in losses)
        unknown = any(loss.messages is None or not loss.chunks for loss in losses)
        chunks = sum(loss.chunks for loss in losses)
        print(f'scan_trace: skipped {chunks} damaged chunk{"" if chunks == 1 else "s"} '
              f'({known}{" or more" if unknown else ""} messages lost); the trace covers '
              'every intact chunk', file=sys.stderr)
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
    return 1 if losses else 0


if __name__ == '__main__':
    sys.exit(main())
