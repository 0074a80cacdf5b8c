"""Helpers for tests of rclpy nodes: private contexts that clean up, spinning, leak checks.

Every node and executor made in this process is tracked. :func:`ros_context`
shuts down the executors and destroys the nodes of its context in a ``finally``
whatever the test did, then shuts the context down; the ``no_nodes_left``
fixture (conftest) then asks the DDS graph itself whether any of them, or any
node on a domain handed out by :func:`fresh_domain`, is still there.
"""

from collections.abc import Callable, Iterator
from contextlib import contextmanager
import os
import random
import subprocess
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node

DISCOVERY_WINDOW = 0.6
"""Seconds a checker listens to the graph (a node is seen in ~0.15 s on loopback)."""

created_nodes: list[Node] = []
created_executors: list[Executor] = []
fresh_domains: list[int] = []


def _install_tracking() -> None:
    if getattr(Node, '_reff_tracked', False):
        return
    node_init, node_destroy = Node.__init__, Node.destroy_node
    executor_init, executor_shutdown = Executor.__init__, Executor.shutdown

    def init(self: Node, *args: object, **kwargs: object) -> None:
        node_init(self, *args, **kwargs)
        self._reff_destroyed = False
        self._reff_domain = self.context.get_domain_id()
        self._reff_name = self.get_name()
        created_nodes.append(self)

    def destroy(self: Node) -> None:
        if getattr(self, '_reff_destroyed', False):
            return  # destroyed once already (by the test, then by ros_context)
        self._reff_destroyed = True
        node_destroy(self)

    def executor_init_tracked(self: Executor, *args: object, **kwargs: object) -> None:
        executor_init(self, *args, **kwargs)
        self._reff_shut = False
        created_executors.append(self)

    def shutdown(self: Executor, *args: object, **kwargs: object) -> bool:
        self._reff_shut = True
        return executor_shutdown(self, *args, **kwargs)

    Node.__init__, Node.destroy_node = init, destroy
    Executor.__init__, Executor.shutdown = executor_init_tracked, shutdown
    Node._reff_tracked = True


_install_tracking()


def live_nodes() -> list[Node]:
    """Return the nodes made in this process and not destroyed."""
    return [n for n in created_nodes if not n._reff_destroyed]


@contextmanager
def ros_context(domain_id: int | None = None) -> Iterator[Context]:
    """Yield a private, initialised rclpy context (ROS_DOMAIN_ID's domain unless given).

    On exit its executors are shut down and its nodes destroyed, even when the
    test failed half-way, so that nothing of it stays in the DDS graph.
    """
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        yield context
    finally:
        for executor in created_executors:
            if executor._context is context and not executor._reff_shut:
                executor.shutdown(timeout_sec=5.0)
        for node in live_nodes():
            if node.context is context:
                node.destroy_node()
        rclpy.try_shutdown(context=context)
        context.destroy()


def past_graph_interval(rate: float = 1000.0) -> None:
    """Wait out the reward node's graph interval (1 / ``graph_rate`` s of monotonic time).

    A node builds a graph at most that often; on a fast machine the next scan can follow the
    last output sooner, and would rightly get none.
    """
    time.sleep(1.5 / rate)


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
    """Return a domain id other than this test run's, for a test that must hear no one else.

    The ``no_nodes_left`` fixture checks after the test that no node is left on it.
    """
    from conftest import worker_share

    taken = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    domain = random.SystemRandom().choice([d for d in worker_share() if d != taken])
    fresh_domains.append(domain)
    return domain


def graph_node_names(domain_id: int, window: float = DISCOVERY_WINDOW) -> set[str]:
    """Return the names of the nodes a new participant on ``domain_id`` hears within ``window``."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    checker = Node('reff_leak_checker', context=context)
    seen: set[str] = set()
    try:
        deadline = time.monotonic() + window
        while time.monotonic() < deadline:
            seen.update(name for name, _ in checker.get_node_names_and_namespaces())
            time.sleep(0.05)
    finally:
        checker.destroy_node()
        rclpy.try_shutdown(context=context)
        context.destroy()
    seen.discard('reff_leak_checker')
    return seen


def finish(process: subprocess.Popen, timeout: float = 60.0) -> str:
    """Return the output of a process that is ending (killed if it does not end in time)."""
    try:
        output, _ = process.communicate(timeout=timeout)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=10)
    return output
