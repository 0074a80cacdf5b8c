"""Helpers for tests of rclpy nodes: a private context and spinning until a condition holds."""

from collections.abc import Callable, Iterator
from contextlib import contextmanager
import os
import random
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


@contextmanager
def ros_context(domain_id: int | None = None) -> Iterator[Context]:
    """Yield a private, initialised rclpy context (ROS_DOMAIN_ID's domain unless given)."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        yield context
    finally:
        rclpy.shutdown(context=context)


def spin_until(executor: SingleThreadedExecutor, condition: Callable[[], bool],
               timeout: float = 10.0) -> bool:
    """Spin ``executor`` until ``condition()`` is true or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.01)
    return condition()


class Probe:
    """A node that records what arrives on topics."""

    def __init__(self, context: Context, name: str = 'probe') -> None:
        self.node = Node(name, context=context)
        self.messages: dict[str, list] = {}

    def listen(self, message_type: type, topic: str, qos: object) -> list:
        received = self.messages.setdefault(topic, [])
        self.node.create_subscription(message_type, topic, received.append, qos)
        return received


def fresh_domain() -> int:
    """Return a domain id other than this test run's, for a test that must hear no one else."""
    taken = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    return random.SystemRandom().choice([d for d in range(1, 102) if d != taken])
