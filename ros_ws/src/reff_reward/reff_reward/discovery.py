"""Keep DDS discovery on this machine unless the user chose otherwise."""

import os


def localhost_by_default() -> None:
    """Set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST when the environment does not set it.

    Call before ``rclpy.init``. On a real robot, set the variable (e.g. SUBNET) to
    talk to other machines.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
