"""
The observation and action contract between the simulator, its node and a policy.

An observation is the 12 robot sensors followed by one block of LiDAR bins per
category. The sensors, each a 3-vector in the robot's body frame:

| slice | sensor | unit |
|---|---|---|
| ``ACCELEROMETER`` 0:3 | accelerometer, gravity included | m/s^2 |
| ``VELOCIMETER`` 3:6 | velocimeter | m/s |
| ``GYRO`` 6:9 | gyroscope | rad/s |
| ``MAGNETOMETER`` 9:12 | magnetometer (a fixed world field) | ``MAGNETIC_TESLA_PER_UNIT`` T |

An action is (throttle, steering) in [-1, 1]. On ``cmd_vel`` it is a velocity
command scaled by the robot's top speed and yaw rate (:func:`action_to_velocity`
and back), both ways, whichever robot model turns it into motion.
"""

import numpy as np

from reff_sim.point_robot import PointRobotConfig

ACCELEROMETER = slice(0, 3)
VELOCIMETER = slice(3, 6)
GYRO = slice(6, 9)
MAGNETOMETER = slice(9, 12)
SENSOR_SIZE = 12

MAGNETIC_TESLA_PER_UNIT = 1e-4
"""The magnetometer's field, 1 in the observation, is published as 100 uT (Earth-like)."""

DEFAULT_ROBOT = PointRobotConfig()


def action_to_velocity(action: np.ndarray, robot: PointRobotConfig = DEFAULT_ROBOT
                       ) -> tuple[float, float]:
    """Return the ``cmd_vel`` (linear.x m/s, angular.z rad/s) of a (throttle, steering)."""
    return float(action[0]) * robot.max_speed, float(action[1]) * robot.max_yaw_rate


def velocity_to_action(linear: float, angular: float,
                       robot: PointRobotConfig = DEFAULT_ROBOT) -> tuple[float, float]:
    """Return the (throttle, steering) of a ``cmd_vel`` (unclipped; may be non-finite)."""
    return linear / robot.max_speed, angular / robot.max_yaw_rate


def sensor_vector(accelerometer: np.ndarray, velocimeter: np.ndarray, gyro: np.ndarray,
                  magnetic_field_tesla: np.ndarray) -> np.ndarray:
    """Return the 12 observation sensors from SI readings (the field in tesla)."""
    sensors = np.empty(SENSOR_SIZE)
    sensors[ACCELEROMETER] = accelerometer
    sensors[VELOCIMETER] = velocimeter
    sensors[GYRO] = gyro
    sensors[MAGNETOMETER] = np.asarray(magnetic_field_tesla) / MAGNETIC_TESLA_PER_UNIT
    return sensors
