"""
policy_node: a trained policy driving the robot over ROS 2 topics.

Loads a checkpoint (:mod:`reff_policy.checkpoint`), subscribes the observation
streams the checkpoint expects (``scan/<category>`` for its categories,
``imu/data_raw``, ``imu/mag``, ``odom``), assembles one observation per stamp
exactly as the Gymnasium env lays it out, and publishes ``cmd_vel``
(geometry_msgs/Twist, linear.x m/s and angular.z rad/s) with the deterministic
mean action, once per observation (the control rate is the sensor rate).

It refuses, with a clear message, a checkpoint whose categories differ from the
``categories`` parameter, and scans whose beam count differs from the
checkpoint's bins.
"""

from pathlib import Path

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Imu, LaserScan, MagneticField
import torch

from reff_policy.checkpoint import load_checkpoint
from reff_reward import qos
from reff_reward.conversions import scan_problem, scan_ranges, time_to_ns, vector3_array
from reff_reward.discovery import spin_node
from reff_reward.scan_model import scan_to_vicinity
from reff_sim.point_robot import PointRobotConfig
from reff_sim.sim_node import MAGNETIC_TESLA_PER_UNIT

# The action scale and magnetometer unit are the simulator's, so a policy trained in it
# reads and drives the topics exactly as it read and drove the env.
ROBOT = PointRobotConfig()


class PolicyNode(Node):
    """Runs a checkpoint on the observation topics."""

    def __init__(self, **kwargs: object) -> None:
        """Declare parameters, load the checkpoint, then subscriptions and the publisher."""
        super().__init__('policy_node', **kwargs)
        checkpoint = self.declare_parameter('checkpoint', '', ParameterDescriptor(
            description='path of the policy checkpoint', read_only=True)).value
        categories = self.declare_parameter('categories', [''], ParameterDescriptor(
            description="the LiDAR categories the topics carry; [''] takes the checkpoint's",
            read_only=True)).value
        reliable = self.declare_parameter('reliable', False, ParameterDescriptor(
            description='reliable deep queues (lockstep runs)', read_only=True)).value
        if not checkpoint:
            raise ValueError('policy_node needs the checkpoint parameter')
        self.model, self.layout, _ = load_checkpoint(Path(checkpoint))
        torch.set_num_threads(1)
        wanted = tuple(c for c in categories if c)
        if wanted and wanted != self.layout.categories:
            raise ValueError(
                f'checkpoint {checkpoint} expects LiDAR categories {self.layout.categories} '
                f'but the topics carry {wanted}')
        stream_qos = qos.LOCKSTEP if reliable else qos.SENSOR
        self._scan_subscriptions = [
            self.create_subscription(LaserScan, f'scan/{name}',
                                     lambda m, c=c: self._store(('scan', c), m), stream_qos)
            for c, name in enumerate(self.layout.categories)]
        self._imu_subscription = self.create_subscription(
            Imu, 'imu/data_raw', lambda m: self._store('imu', m), stream_qos)
        self._mag_subscription = self.create_subscription(
            MagneticField, 'imu/mag', lambda m: self._store('mag', m), stream_qos)
        self._odom_subscription = self.create_subscription(
            Odometry, 'odom', lambda m: self._store('odom', m), stream_qos)
        self._cmd_publisher = self.create_publisher(
            Twist, 'cmd_vel', qos.LOCKSTEP if reliable else qos.RELIABLE)
        self._needed = {('scan', c) for c in range(len(self.layout.categories))} | {
            'imu', 'mag', 'odom'}
        self._pending: dict[int, dict] = {}
        self.actions_sent = 0
        self.refused = 0
        self.get_logger().info(f'{checkpoint}: {self.layout.task}, categories '
                               f'{", ".join(self.layout.categories)}, {self.layout.num_bins} bins')

    def _store(self, key: object, message: object) -> None:
        stamp = time_to_ns(message.header.stamp)
        entry = self._pending.setdefault(stamp, {})
        entry[key] = message
        if self._needed <= entry.keys():
            del self._pending[stamp]
            for older in [s for s in self._pending if s < stamp]:
                del self._pending[older]
            self._act(entry)

    def observation(self, entry: dict) -> np.ndarray | None:
        """Return the env-layout observation of one stamp, or None if it cannot be used."""
        lidar = []
        for c in range(len(self.layout.categories)):
            scan = entry[('scan', c)]
            problem = scan_problem(scan, 100000)
            if problem is None and len(scan.ranges) != self.layout.num_bins:
                problem = (f'scan/{self.layout.categories[c]} has {len(scan.ranges)} beams, '
                           f'the checkpoint expects {self.layout.num_bins}')
            if problem is not None:
                self.refused += 1
                if self.refused == 1:
                    self.get_logger().error(f'refusing observations: {problem}')
                return None
            lidar.append(scan_to_vicinity(scan_ranges(scan), scan.angle_min,
                                          scan.angle_increment, scan.range_min,
                                          scan.range_max).values)
        imu, mag, odom = entry['imu'], entry['mag'], entry['odom']
        sensors = np.concatenate([
            vector3_array(imu.linear_acceleration), vector3_array(odom.twist.twist.linear),
            vector3_array(imu.angular_velocity),
            vector3_array(mag.magnetic_field) / MAGNETIC_TESLA_PER_UNIT])
        return np.concatenate([sensors, np.concatenate(lidar)]).astype(np.float32)

    def _act(self, entry: dict) -> None:
        observation = self.observation(entry)
        if observation is None:
            return
        action = self.model.act_deterministic(torch.from_numpy(observation)[None])[0].numpy()
        command = Twist()
        command.linear.x = float(action[0]) * ROBOT.max_speed
        command.angular.z = float(action[1]) * ROBOT.max_yaw_rate
        self._cmd_publisher.publish(command)
        self.actions_sent += 1


def main(args: list[str] | None = None) -> None:
    """Run the policy node until Ctrl-C."""
    spin_node(PolicyNode, args)


if __name__ == '__main__':
    main()
