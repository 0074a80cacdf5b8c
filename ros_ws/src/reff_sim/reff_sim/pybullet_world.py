"""
PyBullet behind one wrapper that owns its client.

Every body of the simulator is created, moved, queried and ray-cast through a
:class:`PyBulletWorld`; nothing else imports ``pybullet``. The world is planar:
there is no gravity and no floor, bodies sit at fixed heights, and every shape is
upright, so contacts push sideways only.

Collision groups: the robot is in ``ROBOT_GROUP``; each LiDAR category ``c`` gets
its own bit (``category_group(c)``), which lets a ray test see one category only.
Bodies that the robot passes through (hazards, the goal disc) collide with
nothing but rays (``RAY_GROUP``), so the natural LiDAR still sees them.
"""

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
import ctypes
import math
import os
import sys

import numpy as np


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence the C library's banners ('pybullet build time', 'argv[0]=') on fds 1 and 2."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, 'wb') as devnull:
            os.dup2(devnull.fileno(), 1)
            os.dup2(devnull.fileno(), 2)
        yield
    finally:
        # The banners sit in C's stdio buffers: flush them while the fds are /dev/null.
        ctypes.CDLL(None).fflush(None)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)


with _quiet_stdout():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

RAY_GROUP = 1
"""Bullet's default filter group, which is the group of every ray test."""
ROBOT_GROUP = 1 << 1
_ALL = 0xFFFF


def _yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """Return the heading of an upright body's orientation quaternion."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def category_group(category: int) -> int:
    """Return the collision group bit of LiDAR category ``category``."""
    if not 0 <= category < 13:
        raise ValueError(f'category must be in [0, 13), got {category}')
    return 1 << (category + 2)


class PyBulletWorld:
    """A planar PyBullet world in DIRECT mode, stepping ``dt`` seconds at a time."""

    def __init__(self, dt: float = 0.02) -> None:
        """Connect a private DIRECT client (never a shared GUI or memory server)."""
        if not dt > 0.0:
            raise ValueError(f'dt must be positive, got {dt}')
        with _quiet_stdout():
            self._client: BulletClient | None = BulletClient(connection_mode=pybullet.DIRECT)
        # The hot per-step calls go straight to pybullet with this client's id: the
        # BulletClient proxy builds a partial on every attribute access.
        self._id = self._client._client
        self._orientation: dict[int, tuple[float, ...]] = {}
        self.dt = float(dt)
        self._client.setGravity(0.0, 0.0, 0.0)
        self._client.setTimeStep(self.dt)
        # contactERP 0.9 resolves a penetration within a step or two (default leaves cm).
        # collisionFilterMode 0: two bodies collide when each one's group is in the
        # other's mask (the default, 1, needs only one of the two).
        self._client.setPhysicsEngineParameter(numSolverIterations=10, contactERP=0.9,
                                               collisionFilterMode=0,
                                               deterministicOverlappingPairs=1)

    @property
    def client(self) -> BulletClient:
        """Return the live client; RuntimeError once closed."""
        if self._client is None:
            raise RuntimeError('the PyBullet world is closed')
        return self._client

    def close(self) -> None:
        """Disconnect; calling it again does nothing."""
        if self._client is not None:
            self._client.disconnect()
            # Tell the BulletClient it is gone, so its own __del__ does not try again.
            self._client._client = -1
            self._client = None

    def __del__(self) -> None:
        """Disconnect a world that was never closed."""
        try:
            self.close()
        except (AttributeError, TypeError, pybullet.error):
            pass  # Interpreter shutdown: pybullet may already be torn down.

    @property
    def closed(self) -> bool:
        """Tell whether :meth:`close` was called."""
        return self._client is None

    def add_body(self, shape: str, size: Sequence[float], height: float, mass: float,
                 group: int, solid: bool, seen_by_rays: bool = True) -> int:
        """Create an upright body and return its id.

        :param shape: 'sphere' (size = [radius]), 'cylinder' (size = [radius, length])
            or 'box' (size = half extents [x, y, z]).
        :param height: z of the body's centre.
        :param mass: kg; 0 makes it static (or kinematic, moved by :meth:`set_pose`).
        :param group: the body's collision group bit.
        :param solid: collide with the robot; otherwise only rays see it.
        :param seen_by_rays: rays may hit it (False for the robot itself).
        """
        client = self.client
        if shape == 'sphere':
            collision = client.createCollisionShape(pybullet.GEOM_SPHERE, radius=size[0])
        elif shape == 'cylinder':
            collision = client.createCollisionShape(pybullet.GEOM_CYLINDER, radius=size[0],
                                                    height=size[1])
        elif shape == 'box':
            collision = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=list(size))
        else:
            raise ValueError(f"shape must be 'sphere', 'cylinder' or 'box', got {shape!r}")
        body = client.createMultiBody(baseMass=mass, baseCollisionShapeIndex=collision,
                                      basePosition=[0.0, 0.0, height])
        mask = _ALL if solid else RAY_GROUP
        if not seen_by_rays:
            mask &= ~RAY_GROUP
        client.setCollisionFilterGroupMask(body, -1, group, mask)
        client.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0,
                              lateralFriction=0.0, restitution=0.0)
        return body

    def set_pose(self, body: int, x: float, y: float, z: float, yaw: float) -> None:
        """Place a body at (x, y, z) with heading ``yaw``, at rest."""
        client = self.client
        orientation = (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))
        self._orientation[body] = orientation
        client.resetBasePositionAndOrientation(body, (x, y, z), orientation)
        client.resetBaseVelocity(body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def move_kinematic(self, body: int, x: float, y: float, z: float) -> None:
        """Move a massless body, keeping the heading of its last set_pose."""
        pybullet.resetBasePositionAndOrientation(body, (x, y, z), self._orientation[body],
                                                 physicsClientId=self._id)

    def move_kinematic_many(self, bodies: Sequence[int], positions: np.ndarray) -> None:
        """:meth:`move_kinematic` each body to its row (x, y, z) of ``positions``."""
        orientation = self._orientation
        for body, position in zip(bodies, positions.tolist()):
            pybullet.resetBasePositionAndOrientation(body, position, orientation[body],
                                                     physicsClientId=self._id)

    def pose(self, body: int) -> tuple[float, float, float]:
        """Return (x, y, yaw) of a body (upright bodies: yaw from the quaternion)."""
        position, (qx, qy, qz, qw) = pybullet.getBasePositionAndOrientation(
            body, physicsClientId=self._id)
        return position[0], position[1], _yaw(qx, qy, qz, qw)

    def velocity(self, body: int) -> tuple[float, float, float]:
        """Return a body's planar world-frame velocity: vx, vy and the yaw rate."""
        linear, angular = pybullet.getBaseVelocity(body, physicsClientId=self._id)
        return linear[0], linear[1], angular[2]

    def set_velocity(self, body: int, vx: float, vy: float, yaw_rate: float) -> None:
        """Set a body's planar velocity in the world frame."""
        pybullet.resetBaseVelocity(body, (vx, vy, 0.0), (0.0, 0.0, yaw_rate),
                                   physicsClientId=self._id)

    def poses(self, bodies: Sequence[int], out: np.ndarray) -> None:
        """Write (x, y, yaw) of each body into the rows of ``out`` (a batch :meth:`pose`)."""
        for row, body in enumerate(bodies):
            position, (qx, qy, qz, qw) = pybullet.getBasePositionAndOrientation(
                body, physicsClientId=self._id)
            out[row, 0] = position[0]
            out[row, 1] = position[1]
            out[row, 2] = _yaw(qx, qy, qz, qw)

    def velocities(self, bodies: Sequence[int], out: np.ndarray) -> None:
        """Write (vx, vy, yaw rate) of each body into the rows of ``out``."""
        for row, body in enumerate(bodies):
            (vx, vy, _), (_, _, spin) = pybullet.getBaseVelocity(body, physicsClientId=self._id)
            out[row, 0] = vx
            out[row, 1] = vy
            out[row, 2] = spin

    def set_velocities(self, bodies: Sequence[int], velocities: np.ndarray) -> None:
        """Set each body's planar velocity from the rows (vx, vy, yaw rate) of ``velocities``."""
        for body, (vx, vy, spin) in zip(bodies, velocities.tolist()):
            pybullet.resetBaseVelocity(body, (vx, vy, 0.0), (0.0, 0.0, spin),
                                       physicsClientId=self._id)

    def contacts(self) -> list[tuple[int, int]]:
        """Return the (body, body) pairs of every contact point after the last step."""
        return [(contact[1], contact[2])
                for contact in pybullet.getContactPoints(physicsClientId=self._id)]

    def step(self) -> None:
        """Advance the physics by ``dt``."""
        if self._client is None:
            raise RuntimeError('the PyBullet world is closed')
        pybullet.stepSimulation(physicsClientId=self._id)

    def touching(self, body: int) -> set[int]:
        """Return the ids of the bodies in contact with ``body`` after the last step."""
        return {contact[2] for contact in pybullet.getContactPoints(
            bodyA=body, physicsClientId=self._id)}

    def cast_rays(self, origin: np.ndarray, ends: np.ndarray, group: int) -> np.ndarray:
        """Cast rays from ``origin`` to each of ``ends`` (N, 3), seeing only ``group``.

        :returns: (N,) hit fraction along each ray, 1.0 where nothing was hit.
        """
        hits = self.client.rayTestBatch([list(origin)] * len(ends), ends.tolist(),
                                        collisionFilterMask=group)
        return np.array([hit[2] if hit[0] >= 0 else 1.0 for hit in hits])
