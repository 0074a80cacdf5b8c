"""
player_node: publish a bag's topics at the rate they were recorded, with ``/clock``.

Plays any rosbag2 MCAP bag (ours, ``ros2 bag record``'s, rosbags' conversions of
ROS 1 bags). Each topic is offered the QoS its publishers offered when recorded
(``qos_override`` forces ``reliable`` or ``best_effort``), and messages are
published as the recorded CDR bytes, undecoded. Options: ``rate`` (a factor on
the recorded timing), ``loop``, ``start_offset`` (seconds into the bag),
``remap`` (``from:=to`` pairs), ``topics`` (a subset), ``delay`` and
``wait_for_subscribers`` before the first message, and ``ack_timeout`` (how long
to wait at the end for every reliable subscriber to acknowledge what it was sent:
the last messages are otherwise lost with the process; a stop request cuts it
short). ``/clock`` carries the bag's time (the recorded ``/clock`` topic is then
not replayed). A damaged chunk of a
bag is skipped (a warning says what it lost, as it is met) and playing goes on
with the next intact one; at the end the node says what was lost and exits
non-zero. With ``loop`` a damaged bag is played over and over, its damaged
chunks skipped on every pass: each loss is warned about once (on the first pass
that meets it), each pass ends with a line saying what it played and skipped,
and on Ctrl-C the node says what was lost and exits non-zero.

    reff_play BAG [--rate 2] [--loop] [--start-offset 5] [--remap /scan:=/scan/obstacles]
    ros2 run reff_bags player_node --ros-args -p bag:=bags/run1
"""

import argparse
from pathlib import Path
import sys
import time

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from reff_bags.bag_reader import BagReader
from reff_bags.mcap_scan import summarise
from reff_bags.message_definitions import message_class
from reff_bags.qos_profiles import playback_profile
from reff_ros import qos
from reff_ros.conversions import ns_to_time
from reff_ros.node_runner import run_node

CLOCK_TOPIC = '/clock'
ACK_SLICE = 0.1
"""Longest single wait for acknowledgements, s: a stop request waits no longer."""


def parse_remaps(pairs: list[str]) -> dict[str, str]:
    """Return ``{from: to}`` of ``from:=to`` strings; ValueError for a malformed one."""
    remaps = {}
    for pair in pairs:
        if not pair:
            continue
        source, separator, target = pair.partition(':=')
        if not separator or not source or not target:
            raise ValueError(f'a remap is FROM:=TO, got {pair!r}')
        remaps[source] = target
    return remaps


class PlayerNode(Node):
    """Publishes one bag's messages on their recorded schedule."""

    def __init__(self, **kwargs: object) -> None:
        """Declare parameters, open the bag and create a publisher per topic."""
        super().__init__('player_node', **kwargs)

        def parameter(name: str, default: object, text: str, **ranges: object) -> object:
            return self.declare_parameter(name, default, ParameterDescriptor(
                description=text, read_only=True, **ranges)).value

        self.bag = Path(parameter('bag', '', 'bag folder or .mcap file to play'))
        self.rate = parameter('rate', 1.0, 'playback speed factor', floating_point_range=[
            FloatingPointRange(from_value=0.01, to_value=1000.0)])
        self.loop = parameter('loop', False, 'start over at the end')
        self.start_offset = parameter('start_offset', 0.0, 'seconds into the bag to start at',
                                      floating_point_range=[FloatingPointRange(
                                          from_value=0.0, to_value=1e9)])
        remaps = parse_remaps(parameter('remap', [''], 'topic remaps, FROM:=TO'))
        chosen = {t for t in parameter('topics', [''], 'topics to play; empty: all') if t}
        self.publish_clock = parameter('clock', True, 'publish /clock with the bag time')
        self.delay = parameter('delay', 0.0, 'seconds to wait before playing',
                               floating_point_range=[FloatingPointRange(
                                   from_value=0.0, to_value=3600.0)])
        self.wait_for_subscribers = parameter(
            'wait_for_subscribers', False, 'wait until every topic has a subscriber')
        self.wait_timeout = parameter('wait_timeout', 10.0, 'longest wait for subscribers, s')
        self.ack_timeout = parameter(
            'ack_timeout', 5.0, 'longest wait at the end for reliable subscribers to '
            'acknowledge every message, s (0: do not wait)',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0)])
        override = parameter('qos_override', '', "'', 'reliable' or 'best_effort'")
        if override not in ('', 'reliable', 'best_effort'):
            raise ValueError(f"qos_override must be '', 'reliable' or 'best_effort', got "
                             f'{override!r}')
        if not str(self.bag) or str(self.bag) == '.':
            raise ValueError('the bag parameter is required')
        self.reader = BagReader(self.bag)
        self.reader.learn_topics()
        self._topic_publishers = {}
        for name, topic in sorted(self.reader.topics.items()):
            if chosen and name not in chosen:
                continue
            if self.publish_clock and name == CLOCK_TOPIC:
                continue
            try:
                message_type = message_class(topic.type_name)
            except (ValueError, ImportError, AttributeError) as error:
                self.get_logger().warning(f'not playing {name} ({topic.type_name}): {error}')
                continue
            profile = playback_profile(topic.offered_qos_profiles)
            if override:
                profile.reliability = ReliabilityPolicy[override.upper()]
            self._topic_publishers[name] = self.create_publisher(
                message_type, remaps.get(name, name), profile)
        self._clock_publisher = (self.create_publisher(Clock, CLOCK_TOPIC, qos.RELIABLE)
                                 if self.publish_clock else None)
        self.published = 0
        self.passes = 0
        """Passes played to the end."""
        self._warned: set[tuple[Path, int]] = set()
        self.get_logger().info(
            f'playing {self.bag}: {len(self._topic_publishers)} topics at {self.rate:g}x'
            + (', looping' if self.loop else ''))

    def _sleep_until(self, deadline: float) -> None:
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            rclpy.spin_once(self, timeout_sec=min(remaining, 0.02))

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self.wait_timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self._topic_publishers.values()):
                return
            rclpy.spin_once(self, timeout_sec=0.05)
        lonely = [n for n, p in self._topic_publishers.items() if p.get_subscription_count() == 0]
        self.get_logger().warning(f'playing without subscribers on {", ".join(lonely)}')

    def play(self) -> int:
        """Play the bag (repeatedly with ``loop``); return 0, or 1 if it is damaged.

        With ``loop`` a damaged bag loops too, until Ctrl-C; a pass that plays no
        message (nothing intact, or ``start_offset`` past the end) ends the loop.
        """
        if self.delay:
            self._sleep_until(time.monotonic() + self.delay)
        if self.wait_for_subscribers:
            self._wait_for_subscribers()
        damage = None
        try:
            while rclpy.ok():
                before = self.published
                self._play_once()
                if not rclpy.ok():
                    damage = damage or self.reader.damage
                    break
                self.passes += 1
                damage = self.reader.damage or damage
                if not self.loop:
                    break
                played = self.published - before
                losses = self.reader.losses
                skipped = (f', skipped what is damaged ({summarise(losses)})'
                           if any(loss.lost_data for loss in losses) else '')
                self.get_logger().info(
                    f'pass {self.passes}: played {played} messages{skipped}'
                    + ('; starting over' if played else '; nothing to play: not looping'))
                if not played:
                    break
        except KeyboardInterrupt:
            damage = damage or self.reader.damage
            if not damage:
                raise
        else:  # played to the end (a stop request skips this and exits at once)
            try:
                self._wait_for_acknowledgements()
            except KeyboardInterrupt:  # stopped while waiting: the summary still follows
                pass
        if damage:
            passes = (f' in {self.passes} pass{"" if self.passes == 1 else "es"}'
                      if self.loop else '')
            self.get_logger().error(f'played {self.published} messages{passes}; {damage}')
            return 1
        self.get_logger().info(f'played {self.published} messages')
        return 0

    def _wait_for_acknowledgements(self) -> None:
        # A reliable writer's last samples may still be unacknowledged (queued, or
        # lost and due for a resend) when play ends; exiting then discards them.
        if not self.ack_timeout or not rclpy.ok():
            return
        deadline = time.monotonic() + self.ack_timeout
        publishers = dict(self._topic_publishers)
        if self._clock_publisher is not None:
            publishers[CLOCK_TOPIC] = self._clock_publisher
        unacknowledged = []
        said = False
        for name, publisher in sorted(publishers.items()):
            # Short waits: the call holds the interpreter, and a stop request is acted on
            # only between them.
            while not publisher.wait_for_all_acked(Duration(seconds=min(
                    ACK_SLICE, max(0.0, deadline - time.monotonic())))):
                if time.monotonic() >= deadline:
                    unacknowledged.append(name)
                    break
                if not said:
                    said = True
                    self.get_logger().info(
                        f'waiting up to {deadline - time.monotonic():.1f} s for every '
                        f'subscriber to acknowledge {name}')
        if unacknowledged:
            self.get_logger().warning(
                f'not acknowledged by every subscriber within {self.ack_timeout:g} s: '
                + ', '.join(unacknowledged))

    def _report_losses(self) -> None:
        """Warn about each loss as it is met, once in all passes (every pass meets it)."""
        for loss in self.reader.losses:
            if (loss.path, loss.offset) not in self._warned:
                self._warned.add((loss.path, loss.offset))
                self.get_logger().warning(f'{loss.path.name}: {loss.describe()}; playing on')

    def _play_once(self) -> None:
        first_ns = None
        start_wall = time.monotonic()
        offset_ns = int(self.start_offset * 1e9)
        last_clock = -1
        for message in self.reader.messages(set(self._topic_publishers)):
            self._report_losses()
            if first_ns is None:
                first_ns = message.log_time_ns
            bag_ns = message.log_time_ns - first_ns
            if bag_ns < offset_ns:
                continue
            self._sleep_until(start_wall + (bag_ns - offset_ns) * 1e-9 / self.rate)
            if self._clock_publisher is not None and message.log_time_ns > last_clock:
                self._clock_publisher.publish(Clock(clock=ns_to_time(message.log_time_ns)))
                last_clock = message.log_time_ns
            self._topic_publishers[message.topic].publish(message.data)
            self.published += 1
            if not rclpy.ok():
                return
        self._report_losses()


def run_player(args: list[str] | None = None,
               overrides: list[Parameter] | None = None) -> int:
    """Play until the bag ends or Ctrl-C; 0 when it played, 1 if damaged, 2 if unusable."""
    return run_node(lambda: PlayerNode(parameter_overrides=overrides or []), PlayerNode.play,
                    args, 'player_node')[0]


def main(args: list[str] | None = None) -> None:
    """Run the player node (``ros2 run reff_bags player_node``)."""
    sys.exit(run_player(args))


def play_main(argv: list[str] | None = None) -> None:
    """``reff_play``: the player with ros2-bag-like options."""
    parser = argparse.ArgumentParser(prog='reff_play', description=__doc__.strip()
                                     .splitlines()[0].split(': ', 1)[1])
    parser.add_argument('bag', help='bag folder or .mcap file')
    parser.add_argument('-r', '--rate', type=float, default=1.0, help='speed factor')
    parser.add_argument('-l', '--loop', action='store_true', help='start over at the end')
    parser.add_argument('--start-offset', type=float, default=0.0, help='seconds into the bag')
    parser.add_argument('--remap', nargs='*', default=[], metavar='FROM:=TO')
    parser.add_argument('--topics', nargs='*', default=[], help='topics to play (default all)')
    parser.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    parser.add_argument('--delay', type=float, default=0.0, help='seconds before playing')
    parser.add_argument('--wait-for-subscribers', action='store_true',
                        help='wait (up to --wait-timeout s) until every topic has a subscriber')
    parser.add_argument('--wait-timeout', type=float, default=10.0)
    parser.add_argument('--qos-override', choices=['', 'reliable', 'best_effort'], default='')
    parser.add_argument('--ack-timeout', type=float, default=5.0,
                        help='longest wait at the end for reliable subscribers to acknowledge '
                             'every message, s (0: do not wait)')
    args, ros_args = parser.parse_known_args(argv)
    overrides = [Parameter('bag', value=args.bag), Parameter('rate', value=args.rate),
                 Parameter('loop', value=args.loop),
                 Parameter('start_offset', value=args.start_offset),
                 Parameter('remap', value=args.remap or ['']),
                 Parameter('topics', value=args.topics or ['']),
                 Parameter('clock', value=not args.no_clock),
                 Parameter('delay', value=args.delay),
                 Parameter('wait_for_subscribers', value=args.wait_for_subscribers),
                 Parameter('wait_timeout', value=args.wait_timeout),
                 Parameter('qos_override', value=args.qos_override),
                 Parameter('ack_timeout', value=args.ack_timeout)]
    sys.exit(run_player(ros_args or None, overrides))


if __name__ == '__main__':
    main()
