"""
recorder_node: record ROS 2 topics into a rosbag2 MCAP bag (``bags/<name>/``).

Subscribes, as serialized bytes (nothing is decoded), to the chosen topics as
they appear: by default the stack's (``/scan/*``, IMU, odometry, ``cmd_vel``,
``/clock``, the ``reff/*`` records and rewards, ``/diagnostics``), with
``all_topics`` everything, or exactly ``topics``. Each subscription takes the
QoS its publishers offer (reliable only if all of them are), and the offered
profiles are stored with the topic. Chunks are written out at least every
``flush_period`` seconds; Ctrl-C closes a complete bag; a killed recorder leaves
a file that ``reff_bag_recover`` completes. A destination that exists, cannot be
written or has less than ``min_free_space`` MiB free fails at start; a write
error later (a full disk) stops the recording, keeps what was written and exits
non-zero. ``/diagnostics`` reports received, written and dropped messages (and
the messages received on each topic, as ``received <topic>``) and the
recorder's CPU use.

    reff_record -o bags/run1 [TOPIC ...] [--all]
    ros2 run reff_bags recorder_node --ros-args -p output:=bags/run1
"""

import argparse
from collections import Counter
from datetime import datetime
from functools import partial
import re
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter

from reff_bags.bag_writer import BagWriter
from reff_bags.message_definitions import message_class
from reff_bags.qos_profiles import profile_to_dict, subscription_profile
from reff_ros import qos
from reff_ros.node_runner import make_executor, run_node

DRAIN_LIMIT = 1000
"""Messages of one topic taken per callback at most (then the executor runs the timers)."""
STACK_TOPICS = re.compile(
    r'^/(scan/[^/]+|imu/data_raw|imu/mag|odom|cmd_vel|clock|goal_point|diagnostics'
    r'|reff/(step|episode|world|r_eff|r_int|r_total|kappa|goal_visible|reward))$')
"""The stack's topics, recorded by default (``reff/graph`` markers are left out)."""


class RecorderNode(Node):
    """Subscribes to topics as they appear and writes what arrives into one bag."""

    def __init__(self, **kwargs: object) -> None:
        """Declare parameters and open the bag (ValueError if the destination is unusable)."""
        super().__init__('recorder_node', **kwargs)
        stamp = datetime.now().strftime('%Y%m%d_%H%M%S')
        self.output = self._parameter('output', f'bags/reff_{stamp}',
                                      'bag folder to create (refused if it exists)')
        self.topics = self._parameter('topics', [''], "topics to record; empty: the stack's")
        self.topics = [self.resolve_topic_name(t) for t in self.topics if t]
        self.all_topics = self._parameter('all_topics', False, 'record every topic')
        self.exclude = re.compile(self._parameter(
            'exclude', '', 'regular expression of topics not to record') or '(?!)')
        period = self._parameter('discovery_period', 0.5, 'seconds between topic lookups',
                                 floating_point_range=[FloatingPointRange(
                                     from_value=0.05, to_value=60.0)])
        flush_period = self._parameter('flush_period', 1.0, 'seconds between chunk writes',
                                       floating_point_range=[FloatingPointRange(
                                           from_value=0.05, to_value=600.0)])
        chunk_size = self._parameter('chunk_size', 256 * 1024, 'chunk size in bytes',
                                     integer_range=[IntegerRange(
                                         from_value=1024, to_value=2**30, step=1)])
        min_free = self._parameter('min_free_space', 16, 'MiB that must be free at start',
                                   integer_range=[IntegerRange(
                                       from_value=0, to_value=2**30, step=1)])
        self.depth = self._parameter('queue_depth', 1000, 'subscription queue depth',
                                     integer_range=[IntegerRange(
                                         from_value=1, to_value=100000, step=1)])
        self.writer = BagWriter(self.output, chunk_size=chunk_size,
                                min_free_bytes=min_free * 2**20)
        self.received = 0
        self.received_by_channel: Counter = Counter()
        self.failed: str | None = None
        self._channels: dict[str, int] = {}
        self._subscriptions_by_topic = {}
        self._cpu_start = time.process_time()
        self._wall_start = time.monotonic()
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                  qos.RELIABLE)
        # Wall-clock timers even with use_sim_time: a simulation whose clock stands still
        # must not stop discovery, flushing (what a crash keeps) or diagnostics.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(period, self._discover, clock=steady)
        self.create_timer(flush_period, self._flush, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self._discover()
        chosen = ('every topic' if self.all_topics
                  else ', '.join(self.topics) or "the stack's topics")
        self.get_logger().info(f'recording {chosen} into {self.writer.folder}')

    def _parameter(self, name: str, default: object, text: str, **ranges: object) -> object:
        # A string-array parameter needs a non-empty default to get its type; [''] is "none".
        return self.declare_parameter(name, default, ParameterDescriptor(
            description=text, read_only=True, **ranges)).value

    def wanted(self, topic: str) -> bool:
        """Return whether ``topic`` is to be recorded."""
        if self.exclude.search(topic):
            return False
        if self.topics:
            return topic in self.topics
        return self.all_topics or bool(STACK_TOPICS.match(topic))

    def _discover(self) -> None:
        if self.failed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subscriptions_by_topic or not self.wanted(topic):
                continue
            if topic == '/diagnostics':
                # Our own diagnostics publisher makes the topic exist; record others' only.
                others = [p for p in self.get_publishers_info_by_topic(topic)
                          if p.node_name != self.get_name()]
                if not others:
                    continue
            self._subscribe(topic, types[0])

    def _subscribe(self, topic: str, type_name: str) -> None:
        publishers = self.get_publishers_info_by_topic(topic)
        offered = [p.qos_profile for p in publishers if p.node_name != self.get_name()]
        if not offered:
            return
        try:
            message_type = message_class(type_name)
            channel = self.writer.add_topic(topic, type_name,
                                            [profile_to_dict(p) for p in offered])
        except (ValueError, ImportError, AttributeError) as error:
            self.get_logger().warning(f'not recording {topic} ({type_name}): {error}')
            self._subscriptions_by_topic[topic] = None
            return
        self._channels[topic] = channel
        self._subscriptions_by_topic[topic] = self.create_subscription(
            message_type, topic, partial(self._on_message, channel, topic),
            subscription_profile(offered, self.depth), raw=True)
        self.get_logger().info(f'recording {topic} [{type_name}]')

    def _on_message(self, channel: int, topic: str, data: bytes, info: dict) -> None:
        self._record(channel, data, info)
        # Then whatever else this topic has waiting, up to DRAIN_LIMIT, without a round
        # through the executor per message (which bounded the recorder at a few thousand
        # messages a second); the limit keeps the timers (flush, discovery) on time.
        subscription = self._subscriptions_by_topic.get(topic)
        if subscription is None:
            return
        try:
            with subscription.handle:
                for _ in range(DRAIN_LIMIT):
                    taken = subscription.handle.take_message(subscription.msg_type, True)
                    if taken is None or self.failed:
                        return
                    self._record(channel, *taken)
        except InvalidHandle:
            pass  # destroyed meanwhile (a failed recording)

    def _record(self, channel: int, data: bytes, info: dict) -> None:
        log_time = self.get_clock().now().nanoseconds
        self.received += 1
        self.received_by_channel[channel] += 1
        if self.failed:
            return
        try:
            self.writer.write(channel, data, log_time,
                              int(info.get('source_timestamp') or 0) or None)
        except OSError as error:
            self._fail(f'writing {self.writer.path} failed: {error.strerror or error}')

    def _flush(self) -> None:
        if self.failed:
            return
        try:
            self.writer.flush()
        except OSError as error:
            self._fail(f'writing {self.writer.path} failed: {error.strerror or error}')

    def _fail(self, reason: str) -> None:
        self.failed = reason
        self.get_logger().error(f'{reason}; recording stopped, {self.writer.message_count} '
                                'messages kept (run reff_bag_recover on the bag)')
        for subscription in self._subscriptions_by_topic.values():
            if subscription is not None:
                self.destroy_subscription(subscription)
        self._subscriptions_by_topic = dict.fromkeys(self._subscriptions_by_topic)

    def counts(self) -> dict[str, float]:
        """Return received, written and dropped messages and the CPU share used so far."""
        wall = max(1e-9, time.monotonic() - self._wall_start)
        return {'received': self.received, 'written': self.writer.message_count,
                'dropped': self.received - self.writer.message_count,
                'topics': len(self._channels),
                'cpu_percent': 100.0 * (time.process_time() - self._cpu_start) / wall}

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(
            name='recorder_node', hardware_id=str(self.writer.folder),
            level=DiagnosticStatus.ERROR if self.failed else DiagnosticStatus.OK,
            message=self.failed or 'recording')
        status.values = [KeyValue(key=k, value=f'{v:.1f}' if isinstance(v, float) else str(v))
                         for k, v in self.counts().items()]
        status.values += [KeyValue(key=f'received {topic}',
                                   value=str(self.received_by_channel[channel]))
                          for topic, channel in sorted(self._channels.items())]
        message = DiagnosticArray(status=[status])
        message.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(message)

    def destroy_node(self) -> None:
        """Close the bag, then the node."""
        self.close()
        super().destroy_node()

    def close(self) -> None:
        """Close the bag (complete .mcap and metadata.yaml) and log the counts."""
        counts = self.counts()
        if not self.writer.closed:
            try:
                self.writer.close()
            except OSError as error:
                self.failed = self.failed or f'closing the bag failed: {error.strerror}'
        # Printed, not logged: after Ctrl-C the context (and /rosout) is already shut down.
        print(f'recorder_node: {self.writer.folder}: {counts["written"]} messages on '
              f'{counts["topics"]} topics written, {counts["received"]} received, '
              f'{counts["dropped"]} dropped; CPU {counts["cpu_percent"]:.1f}% of one core',
              flush=True)


def run_recorder(args: list[str] | None = None,
                 overrides: list[Parameter] | None = None) -> int:
    """Record until Ctrl-C (or SIGTERM); return 0, 1 when the recording failed, 2 if unusable."""
    def record(node: RecorderNode) -> int:
        # The EventsExecutor hands a raw subscription's callback no message info, so the
        # recorder would lose every message (and each publication time).
        executor = make_executor(node, refused={
            'events': "rclpy's EventsExecutor gives raw subscriptions no message info"})
        while rclpy.ok() and not node.failed:
            executor.spin_once(timeout_sec=0.1)
        return 0

    code, node = run_node(lambda: RecorderNode(parameter_overrides=overrides or []), record,
                          args, 'recorder_node')
    return 1 if code == 0 and node is not None and node.failed else code


def main(args: list[str] | None = None) -> None:
    """Run the recorder node (``ros2 run reff_bags recorder_node``)."""
    sys.exit(run_recorder(args))


def record_main(argv: list[str] | None = None) -> None:
    """``reff_record``: the recorder with ros2-bag-like options."""
    parser = argparse.ArgumentParser(prog='reff_record', description=__doc__.strip()
                                     .splitlines()[0].split(': ', 1)[1])
    parser.add_argument('topics', nargs='*', help="topics to record (default: the stack's)")
    parser.add_argument('-o', '--output', default=None, help='bag folder to create')
    parser.add_argument('-a', '--all', action='store_true', help='record every topic')
    # Options left out leave the node's parameters (its defaults, or --ros-args -p) alone.
    parser.add_argument('-x', '--exclude', default=None, help='regex of topics to leave out')
    parser.add_argument('--chunk-size', type=int, default=None, help='bytes (default 262144)')
    parser.add_argument('--flush-period', type=float, default=None,
                        help='seconds (default 1.0)')
    parser.add_argument('--min-free-space', type=int, default=None, help='MiB (default 16)')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='stamp messages with /clock time instead of wall time')
    argv = sys.argv[1:] if argv is None else list(argv)
    # Everything from --ros-args on is rcl's: argparse would take its values for topics.
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    args, unknown = parser.parse_known_args(argv[:split])
    ros_args = unknown + argv[split:]
    given = {'topics': args.topics or None, 'all_topics': args.all or None,
             'exclude': args.exclude, 'chunk_size': args.chunk_size,
             'flush_period': args.flush_period, 'min_free_space': args.min_free_space,
             'use_sim_time': args.use_sim_time or None}
    overrides = [Parameter(name, value=value) for name, value in given.items()
                 if value is not None]
    if args.output:
        overrides.append(Parameter('output', value=args.output))
    sys.exit(run_recorder(ros_args or None, overrides))


if __name__ == '__main__':
    main()
