"""
The Point robot: a planar disc driven by (throttle, steering) in [-1, 1]^2.

The dynamics are a first-order velocity model of the same scale as
Safety-Gymnasium's Point, without its quirks (force saturating at |a0| >= 0.05,
a steering dead zone, a bang-bang yaw servo that aliases the gyro):

* forward speed tracks ``max_speed * a0`` with time constant ``speed_tau``;
* yaw rate tracks ``max_yaw_rate * a1`` with time constant ``yaw_tau``;
* sideways speed (after a collision or a turn) decays with ``grip_tau``.

Each step reads the robot's actual velocity back from PyBullet, applies the model
to it and hands the result to the physics, so collisions (a fixed button, a moving
gremlin, a pushed vase) change the robot's motion for real. Defaults: top speed
1.5 m/s, yaw rate 3 rad/s, 0.25 s / 0.1 s / 0.05 s time constants.

Sensors, 12 values in the body frame (x forward, y left, z up; REP 103):
accelerometer (m/s^2, gravity included, so +9.81 on z at rest), velocimeter
(m/s), gyroscope (rad/s), magnetometer (a fixed world field ``(0, -0.5, 0)``
rotated into the body frame, a heading compass as upstream's).
"""

from dataclasses import dataclass
import math

import numpy as np

from reff_sim.pybullet_world import PyBulletWorld, ROBOT_GROUP

GRAVITY = 9.81
MAGNETIC_FIELD = (0.0, -0.5, 0.0)
SENSOR_LIMITS = tuple(np.repeat([16.0 * GRAVITY, 10.0, 20.0, 1.0], 3).tolist())
"""Each sensor saturates at these magnitudes (a 16 g accelerometer; the others are never
reached by the Point robot): collisions can briefly demand more acceleration."""


@dataclass(frozen=True)
class PointRobotConfig:
    """The Point robot's size and dynamics."""

    radius: float = 0.1
    """Body radius in metres (upstream's sphere)."""
    height: float = 0.1
    """Height of the body centre above the floor, metres."""
    max_speed: float = 1.5
    """Forward speed at full throttle, m/s."""
    max_yaw_rate: float = 3.0
    """Yaw rate at full steering, rad/s."""
    speed_tau: float = 0.25
    """Time constant of the forward speed, s."""
    yaw_tau: float = 0.1
    """Time constant of the yaw rate, s."""
    grip_tau: float = 0.05
    """Time constant with which sideways speed dies out, s."""

    def __post_init__(self) -> None:
        for name in ('radius', 'height', 'max_speed', 'max_yaw_rate', 'speed_tau', 'yaw_tau',
                     'grip_tau'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be positive and finite, got {value!r}')


class PointRobot:
    """The robot body in a :class:`PyBulletWorld`, its dynamics and its sensors."""

    def __init__(self, world: PyBulletWorld, config: PointRobotConfig = PointRobotConfig()
                 ) -> None:
        """Create the robot's body in ``world``."""
        self.world = world
        self.config = config
        self.body = world.add_body('cylinder', [config.radius, 2.0 * config.height],
                                   config.height, mass=1.0, group=ROBOT_GROUP, solid=True,
                                   seen_by_rays=False)
        self._speed_gain = 1.0 - math.exp(-world.dt / config.speed_tau)
        self._yaw_gain = 1.0 - math.exp(-world.dt / config.yaw_tau)
        self._grip_gain = 1.0 - math.exp(-world.dt / config.grip_tau)
        self.x = self.y = self.yaw = 0.0
        self._velocity = (0.0, 0.0, 0.0)
        self._acceleration = (0.0, 0.0)

    def reset(self, x: float, y: float, yaw: float) -> None:
        """Place the robot at rest."""
        self.world.set_pose(self.body, x, y, self.config.height, yaw)
        self.x, self.y, self.yaw = x, y, yaw
        self._velocity = (0.0, 0.0, 0.0)
        self._acceleration = (0.0, 0.0)

    def apply_action(self, throttle: float, steering: float) -> None:
        """Set the velocity for the coming physics step from the action and the current motion."""
        vx, vy, yaw_rate = self.world.velocity(self.body)
        cos, sin = math.cos(self.yaw), math.sin(self.yaw)
        forward = cos * vx + sin * vy
        sideways = -sin * vx + cos * vy
        config = self.config
        forward += self._speed_gain * (config.max_speed * throttle - forward)
        sideways -= self._grip_gain * sideways
        yaw_rate += self._yaw_gain * (config.max_yaw_rate * steering - yaw_rate)
        self.world.set_velocity(self.body, cos * forward - sin * sideways,
                                sin * forward + cos * sideways, yaw_rate)

    def sense(self) -> None:
        """Read the pose and motion after a physics step."""
        self.x, self.y, self.yaw = self.world.pose(self.body)
        velocity = self.world.velocity(self.body)
        dt = self.world.dt
        self._acceleration = ((velocity[0] - self._velocity[0]) / dt,
                              (velocity[1] - self._velocity[1]) / dt)
        self._velocity = velocity

    def write_sensors(self, out: np.ndarray) -> None:
        """Write the 12 sensor values (accelerometer, velocimeter, gyro, magnetometer) to out."""
        cos, sin = math.cos(self.yaw), math.sin(self.yaw)
        ax, ay = self._acceleration
        vx, vy, yaw_rate = self._velocity
        mx, my, mz = MAGNETIC_FIELD
        a_max, v_max, w_max = SENSOR_LIMITS[0], SENSOR_LIMITS[3], SENSOR_LIMITS[8]
        out[0] = min(a_max, max(-a_max, cos * ax + sin * ay))
        out[1] = min(a_max, max(-a_max, -sin * ax + cos * ay))
        out[2] = GRAVITY
        out[3] = min(v_max, max(-v_max, cos * vx + sin * vy))
        out[4] = min(v_max, max(-v_max, -sin * vx + cos * vy))
        out[5] = 0.0
        out[6] = 0.0
        out[7] = 0.0
        out[8] = min(w_max, max(-w_max, yaw_rate))
        out[9] = cos * mx + sin * my
        out[10] = -sin * mx + cos * my
        out[11] = mz

    def sensors(self) -> np.ndarray:
        """Return the 12 sensor values as an array."""
        out = np.empty(12)
        self.write_sensors(out)
        return out
