"""
The Point robot: a planar disc driven by (throttle, steering) in [-1, 1]^2.

Two dynamics models (``ROBOT_MODELS``):

* ``upstream`` (the default): Safety-Gymnasium's Point, solved as its MuJoCo model is.
  The body (a 0.1 m sphere and a 0.05 m "arrow" box 0.1 m ahead, density 1: 5.19 g,
  centre of mass 19 mm ahead of the body origin) slides freely in x and y and turns
  about z, with viscous damping on each (0.01 N s/m, 0.005 N m s) and no friction,
  so it skids when it turns. Throttle is a force ``gear * clip(a0, +-force_limit)``
  along the heading (0.3 * 0.05 N: it saturates at |a0| >= 0.05, terminal speed
  1.5 m/s, v ~ 30 a0 below); steering is a velocity servo, torque ``gear *
  clip(servo_gain * (a1 - gear * yaw_rate), +-force_limit)``, which is unstable at
  upstream's 2 ms substep and chatters (hence a dead zone near a1 = 0, 0.78 rad/s at
  0.3 and 3.0 at 1.0). Each 0.02 s step runs ``substeps`` (10) semi-implicit Euler
  substeps of 2 ms with the damping implicit, MuJoCo's Euler integrator, from the
  end-of-step velocity; the step's mean velocity goes to PyBullet so that the pose
  lands where upstream's would and collisions are PyBullet's. What a contact changes
  in PyBullet's velocity over a step is added to the model's state.
* ``first_order``: our earlier model, of the same scale without those quirks:
  forward speed tracks ``max_speed * a0`` with time constant ``speed_tau``, yaw rate
  tracks ``max_yaw_rate * a1`` with ``yaw_tau``, sideways speed decays with
  ``grip_tau``; each step reads PyBullet's velocity back and applies the model to it.

``max_speed`` (1.5 m/s) and ``max_yaw_rate`` (3 rad/s) are also the scale of
``cmd_vel``: linear.x = a0 * max_speed, angular.z = a1 * max_yaw_rate, both ways, so a
command is the action exactly. They are the top speed and yaw rate of both models
(upstream's are gear * force_limit / damping = 1.5 and 3.0); under ``upstream`` the
speed reached is not linear in the command (docs/simulator.md).

Sensors, 12 values in the body frame (x forward, y left, z up; REP 103):
accelerometer (m/s^2, gravity included, so +9.81 on z at rest), velocimeter
(m/s), gyroscope (rad/s), magnetometer (a fixed world field ``(0, -0.5, 0)``
rotated into the body frame, a heading compass as upstream's). Under ``upstream``
they are read at the end of the step as MuJoCo reads them: the velocity of the body
origin, the yaw rate of the last substep (so the servo's chatter aliases the gyro:
driving straight it reads a constant +-0.476 rad/s), and the acceleration the forces
give at that state (plus what a contact changed over the step, divided by dt).
Under ``first_order`` the accelerometer is the change of velocity over the step.
"""

from dataclasses import dataclass
import math

import numba
import numpy as np

from reff_sim.pybullet_world import PyBulletWorld, ROBOT_GROUP

GRAVITY = 9.81
MAGNETIC_FIELD = (0.0, -0.5, 0.0)
SENSOR_LIMITS = tuple(np.repeat([16.0 * GRAVITY, 10.0, 20.0, 1.0], 3).tolist())
"""Each sensor saturates at these magnitudes (a 16 g accelerometer; the others are never
reached by the Point robot): collisions can briefly demand more acceleration."""
ROBOT_MODELS = ('upstream', 'first_order')
"""The dynamics models: Safety-Gymnasium's Point (the default) or our first-order one."""

# Upstream's body at density 1: a sphere of radius 0.1 and a box of half-size 0.05
# centred 0.1 m ahead of the body origin.
_SPHERE_MASS = 4.0 / 3.0 * math.pi * 0.1 ** 3
_ARROW_MASS = 0.1 ** 3
_MASS = _SPHERE_MASS + _ARROW_MASS
_COM_OFFSET = _ARROW_MASS * 0.1 / _MASS
_YAW_INERTIA = (0.4 * _SPHERE_MASS * 0.1 ** 2 + _SPHERE_MASS * _COM_OFFSET ** 2
                + _ARROW_MASS * 0.1 ** 2 / 6.0 + _ARROW_MASS * (0.1 - _COM_OFFSET) ** 2)


@dataclass(frozen=True)
class PointRobotConfig:
    """The Point robot's size and the parameters of both dynamics models."""

    radius: float = 0.1
    """Body radius in metres (upstream's sphere)."""
    height: float = 0.1
    """Height of the body centre above the floor, metres."""
    max_speed: float = 1.5
    """Forward speed at full throttle, m/s; the cmd_vel scale of linear.x."""
    max_yaw_rate: float = 3.0
    """Yaw rate at full steering, rad/s; the cmd_vel scale of angular.z."""
    speed_tau: float = 0.25
    """first_order: time constant of the forward speed, s."""
    yaw_tau: float = 0.1
    """first_order: time constant of the yaw rate, s."""
    grip_tau: float = 0.05
    """first_order: time constant with which sideways speed dies out, s."""
    mass: float = _MASS
    """upstream: mass, kg (5.19 g)."""
    com_offset: float = _COM_OFFSET
    """upstream: centre of mass ahead of the body origin, m."""
    yaw_inertia: float = _YAW_INERTIA
    """upstream: moment of inertia about the vertical through the centre of mass, kg m^2."""
    gear: float = 0.3
    """upstream: gear of both actuators."""
    force_limit: float = 0.05
    """upstream: both actuators' force range (before the gear)."""
    servo_gain: float = 1.0
    """upstream: the yaw velocity servo's kv."""
    damping: float = 0.01
    """upstream: viscous damping of the x and y slides, N s/m."""
    yaw_damping: float = 0.005
    """upstream: viscous damping of the yaw hinge, N m s."""
    substeps: int = 10
    """upstream: physics substeps per 0.02 s step (MuJoCo's 2 ms timestep)."""

    def first_order_gains(self, dt: float) -> tuple[float, float, float, float, float]:
        """Return first_order_velocity's gains for steps of ``dt``.

        The speed, grip and yaw gains, then max_speed and max_yaw_rate.
        """
        return (1.0 - math.exp(-dt / self.speed_tau), 1.0 - math.exp(-dt / self.grip_tau),
                1.0 - math.exp(-dt / self.yaw_tau), self.max_speed, self.max_yaw_rate)

    def __post_init__(self) -> None:
        for name in ('radius', 'height', 'max_speed', 'max_yaw_rate', 'speed_tau', 'yaw_tau',
                     'grip_tau', 'mass', 'yaw_inertia', 'gear', 'force_limit', 'servo_gain',
                     'damping', 'yaw_damping'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be positive and finite, got {value!r}')
        if not (math.isfinite(self.com_offset) and self.com_offset >= 0.0):
            raise ValueError(f'com_offset must be >= 0 and finite, got {self.com_offset!r}')
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f'substeps must be an integer >= 1, got {self.substeps!r}')


@numba.njit(cache=True)
def _upstream_accelerations(cos, sin, vx, vy, yaw_rate, push, steering, mass, moment,
                            inertia, gear, limit, servo_gain, damping, yaw_damping):  # noqa
    """Return (ax, ay, yaw acceleration) of upstream's Point at this state.

    The coordinates are MuJoCo's: x, y of the body origin and the yaw. ``mass`` and
    ``inertia`` are the mass matrix's diagonal (implicit damping adds h * damping to
    them), ``moment`` = mass * com_offset couples the slides to the turn.
    """
    torque = gear * min(limit, max(-limit, servo_gain * (steering - gear * yaw_rate)))
    spin = moment * yaw_rate * yaw_rate  # what keeps the off-centre mass on its circle
    fx = push * cos - damping * vx + spin * cos
    fy = push * sin - damping * vy + spin * sin
    fz = torque - yaw_damping * yaw_rate
    coupling = moment / mass
    alpha = (fz + coupling * (sin * fx - cos * fy)) / (inertia - moment * coupling)
    return (fx + moment * sin * alpha) / mass, (fy - moment * cos * alpha) / mass, alpha


@numba.njit(cache=True)
def upstream_step(yaw, vx, vy, yaw_rate, throttle, steering, mass, com_offset,  # noqa
                  yaw_inertia, gear, limit, servo_gain, damping, yaw_damping, dt, substeps):
    """Advance upstream's Point by ``dt`` in ``substeps`` MuJoCo Euler substeps.

    :returns: (dx, dy, dyaw) over the step, the world-frame velocity (vx, vy, yaw_rate)
        at its end, and the acceleration (ax, ay) the forces give there (the sensor's).
    """
    h = dt / substeps
    moment = mass * com_offset
    inertia = yaw_inertia + moment * com_offset  # about the body origin
    push = gear * min(limit, max(-limit, throttle))
    x = y = turned = 0.0
    for _ in range(substeps):
        cos, sin = math.cos(yaw + turned), math.sin(yaw + turned)
        ax, ay, alpha = _upstream_accelerations(
            cos, sin, vx, vy, yaw_rate, push, steering, mass + h * damping, moment,
            inertia + h * yaw_damping, gear, limit, servo_gain, damping, yaw_damping)
        vx += h * ax
        vy += h * ay
        yaw_rate += h * alpha
        x += h * vx
        y += h * vy
        turned += h * yaw_rate
    cos, sin = math.cos(yaw + turned), math.sin(yaw + turned)
    ax, ay, _ = _upstream_accelerations(cos, sin, vx, vy, yaw_rate, push, steering, mass,
                                        moment, inertia, gear, limit, servo_gain, damping,
                                        yaw_damping)
    return x, y, turned, vx, vy, yaw_rate, ax, ay


@numba.njit(cache=True)
def first_order_velocity(yaw, vx, vy, yaw_rate, throttle, steering, speed_gain,  # noqa
                         grip_gain, yaw_gain, max_speed, max_yaw_rate):
    """Return the world-frame velocity the first-order model sets for the coming step."""
    cos, sin = math.cos(yaw), math.sin(yaw)
    forward = cos * vx + sin * vy
    sideways = -sin * vx + cos * vy
    forward += speed_gain * (max_speed * throttle - forward)
    sideways -= grip_gain * sideways
    yaw_rate += yaw_gain * (max_yaw_rate * steering - yaw_rate)
    return cos * forward - sin * sideways, sin * forward + cos * sideways, yaw_rate


@numba.njit(cache=True)
def write_sensor_values(yaw, ax, ay, vx, vy, yaw_rate, out):  # noqa: ANN001, ANN201
    """Write the 12 sensor values of a robot at this state into ``out`` (body frame)."""
    cos, sin = math.cos(yaw), math.sin(yaw)
    a_max, v_max, w_max = SENSOR_LIMITS[0], SENSOR_LIMITS[3], SENSOR_LIMITS[8]
    mx, my, mz = MAGNETIC_FIELD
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


@numba.njit(cache=True)
def upstream_steps(yaw, velocity, actions, mass, com_offset, yaw_inertia, gear,  # noqa
                   limit, servo_gain, damping, yaw_damping, dt, substeps, commanded,
                   end_velocity, end_acceleration):
    """:func:`upstream_step` for a batch: row k of each array is env k's robot.

    Fills ``commanded`` (the step's mean velocity, for PyBullet), ``end_velocity`` and
    ``end_acceleration``; ``actions`` are (throttle, steering), already clipped.
    """
    for k in range(yaw.shape[0]):
        dx, dy, turned, vx, vy, yaw_rate, ax, ay = upstream_step(
            yaw[k], velocity[k, 0], velocity[k, 1], velocity[k, 2], actions[k, 0],
            actions[k, 1], mass, com_offset, yaw_inertia, gear, limit, servo_gain, damping,
            yaw_damping, dt, substeps)
        commanded[k, 0] = dx / dt
        commanded[k, 1] = dy / dt
        commanded[k, 2] = turned / dt
        end_velocity[k, 0] = vx
        end_velocity[k, 1] = vy
        end_velocity[k, 2] = yaw_rate
        end_acceleration[k, 0] = ax
        end_acceleration[k, 1] = ay


@numba.njit(cache=True)
def write_sensor_batch(yaw, acceleration, velocity, out):  # noqa: ANN001, ANN201
    """:func:`write_sensor_values` for a batch: ``out`` (N, >= 12), the sensors first."""
    for k in range(yaw.shape[0]):
        write_sensor_values(yaw[k], acceleration[k, 0], acceleration[k, 1], velocity[k, 0],
                            velocity[k, 1], velocity[k, 2], out[k])


class PointRobot:
    """The robot body in a :class:`PyBulletWorld`, its dynamics and its sensors."""

    def __init__(self, world: PyBulletWorld, config: PointRobotConfig = PointRobotConfig(),
                 model: str = 'upstream') -> None:
        """Create the robot's body in ``world``, moved by dynamics ``model``."""
        if model not in ROBOT_MODELS:
            raise ValueError(f'unknown robot model {model!r}; choose one of {ROBOT_MODELS}')
        self.world = world
        self.config = config
        self.model = model
        self.body = world.add_body('cylinder', [config.radius, 2.0 * config.height],
                                   config.height, mass=1.0, group=ROBOT_GROUP, solid=True,
                                   seen_by_rays=False)
        self._first_order = config.first_order_gains(world.dt)
        self._upstream = (config.mass, config.com_offset, config.yaw_inertia, config.gear,
                          config.force_limit, config.servo_gain, config.damping,
                          config.yaw_damping, world.dt, config.substeps)
        self.x = self.y = self.yaw = 0.0
        self._velocity = (0.0, 0.0, 0.0)
        self._acceleration = (0.0, 0.0)
        # upstream: the velocity handed to PyBullet, and the model's state at the step's end.
        self._commanded = (0.0, 0.0, 0.0)
        self._end_velocity = (0.0, 0.0, 0.0)
        self._end_acceleration = (0.0, 0.0)

    def reset(self, x: float, y: float, yaw: float) -> None:
        """Place the robot at rest."""
        self.world.set_pose(self.body, x, y, self.config.height, yaw)
        self.x, self.y, self.yaw = x, y, yaw
        self._velocity = self._commanded = self._end_velocity = (0.0, 0.0, 0.0)
        self._acceleration = self._end_acceleration = (0.0, 0.0)

    def apply_action(self, throttle: float, steering: float) -> None:
        """Set the velocity for the coming physics step from the action and the current motion."""
        if self.model == 'upstream':
            dx, dy, turned, vx, vy, yaw_rate, ax, ay = upstream_step(
                self.yaw, *self._velocity, throttle, steering, *self._upstream)
            dt = self.world.dt
            self._commanded = (dx / dt, dy / dt, turned / dt)
            self._end_velocity = (vx, vy, yaw_rate)
            self._end_acceleration = (ax, ay)
            self.world.set_velocity(self.body, *self._commanded)
            return
        self.world.set_velocity(self.body, *first_order_velocity(
            self.yaw, *self.world.velocity(self.body), throttle, steering, *self._first_order))

    def sense(self) -> None:
        """Read the pose and motion after a physics step."""
        self.x, self.y, self.yaw = self.world.pose(self.body)
        velocity = self.world.velocity(self.body)
        dt = self.world.dt
        if self.model == 'upstream':
            # A contact changed PyBullet's velocity by this much over the step.
            change = [v - c for v, c in zip(velocity, self._commanded)]
            self._velocity = tuple(v + d for v, d in zip(self._end_velocity, change))
            self._acceleration = (self._end_acceleration[0] + change[0] / dt,
                                  self._end_acceleration[1] + change[1] / dt)
            return
        self._acceleration = ((velocity[0] - self._velocity[0]) / dt,
                              (velocity[1] - self._velocity[1]) / dt)
        self._velocity = velocity

    def write_sensors(self, out: np.ndarray) -> None:
        """Write the 12 sensor values (accelerometer, velocimeter, gyro, magnetometer) to out."""
        write_sensor_values(self.yaw, *self._acceleration, *self._velocity, out)

    def sensors(self) -> np.ndarray:
        """Return the 12 sensor values as an array."""
        out = np.empty(12)
        self.write_sensors(out)
        return out
