"""
QoS as rosbag2 stores it, and the QoS a recorder or player should use.

rosbag2's rules, which we follow: the recorder subscribes reliable only when every
publisher of a topic offers reliable (a reliable subscription would not match a
best-effort publisher) and transient-local only when every publisher offers it;
the player offers each topic the QoS its publishers offered when it was recorded.
"""

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy)

from reff_bags.rosbag2_metadata import INFINITE_DURATION

_INFINITE_NS = INFINITE_DURATION['sec'] * 10**9 + INFINITE_DURATION['nsec']
_POLICIES = {
    'history': HistoryPolicy, 'reliability': ReliabilityPolicy,
    'durability': DurabilityPolicy, 'liveliness': LivelinessPolicy}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


def _duration_dict(duration: Duration) -> dict:
    nanoseconds = duration.nanoseconds
    if nanoseconds <= 0 or nanoseconds >= _INFINITE_NS:
        return dict(INFINITE_DURATION)
    return {'sec': nanoseconds // 10**9, 'nsec': nanoseconds % 10**9}


def profile_to_dict(profile: QoSProfile) -> dict:
    """Return the rosbag2 v9 dict of an rclpy QoS profile (enum names, infinite as rosbag2)."""
    return {
        'history': profile.history.name.lower(),
        'depth': int(profile.depth),
        'reliability': profile.reliability.name.lower(),
        'durability': profile.durability.name.lower(),
        'deadline': _duration_dict(profile.deadline),
        'lifespan': _duration_dict(profile.lifespan),
        'liveliness': profile.liveliness.name.lower(),
        'liveliness_lease_duration': _duration_dict(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def dict_to_profile(values: dict) -> QoSProfile:
    """Return the rclpy profile of a rosbag2 QoS dict; unknown or missing keys keep defaults."""
    arguments = {}
    for key, policy in _POLICIES.items():
        name = str(values.get(key, '')).upper()
        if name in policy.__members__ and name != 'UNKNOWN':
            arguments[key] = policy[name]
    depth = int(values.get('depth', 0) or 0)
    arguments['depth'] = depth if depth > 0 else 10
    for key in _DURATIONS:
        duration = values.get(key) or {}
        nanoseconds = int(duration.get('sec', 0)) * 10**9 + int(duration.get('nsec', 0))
        if 0 < nanoseconds < _INFINITE_NS:
            arguments[key] = Duration(nanoseconds=nanoseconds)
    arguments['avoid_ros_namespace_conventions'] = bool(
        values.get('avoid_ros_namespace_conventions', False))
    return QoSProfile(**arguments)


def subscription_profile(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """Return the QoS that matches every offered profile while keeping as much as they give."""
    reliable = bool(offered) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


def playback_profile(recorded: list[dict]) -> QoSProfile:
    """Return the QoS a player offers for a topic: what its first publisher offered.

    A topic recorded without QoS gets rosbag2's default (reliable, volatile, keep
    last 10), which best-effort and reliable subscribers both match.
    """
    if not recorded:
        return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    return dict_to_profile(recorded[0])
