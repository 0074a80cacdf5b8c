"""QoS profiles of the stack's streams, chosen per stream."""

from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy)

SENSOR = qos_profile_sensor_data
"""Scans, IMU, odometry: best effort, keep last 5; freshness over completeness."""
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""Rewards, actions, episode and step records: every message matters."""
LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Streams of a lockstep run, where no sample may be lost: reliable, deep, and kept for
late joiners (a node started after the simulator still gets its first observation). A
reliable writer that keeps the last N drops its oldest unacknowledged sample for a reader
N behind: 1000 is five seconds of a lockstep run for a reader outside the loop (the reward
node, a recorder) starved on a loaded machine."""
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Configuration-like outputs that late joiners should still get."""
