"""Keep DDS discovery on this machine unless the user chose otherwise, and run nodes."""

from collections.abc import Callable
import os

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def localhost_by_default() -> None:
    """Set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST when the environment does not set it.

    Call before ``rclpy.init``. On a real robot, set the variable (e.g. SUBNET) to
    talk to other machines.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None) -> None:
    """Run one node until Ctrl-C with the Jazzy init/shutdown idiom (style rule 2)."""
    localhost_by_default()
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
