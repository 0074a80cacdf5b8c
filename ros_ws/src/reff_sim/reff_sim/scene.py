"""
The scene of a task: the bodies of its PyBullet world and how they move.

:class:`TaskScene` is the part of :class:`reff_sim.point_env.PointTaskEnv` that is neither
the gymnasium API nor a task rule (those are :mod:`reff_sim.task_rules`): it builds the task's
objects, its goal zone and its scenery into the world once, places them at each reset's
layout, circles the moving obstacles around their spawn points on simulated time, slows
pushed objects by floor friction, and reads back where every object is (for the LiDAR, the
costs, the fade and rendering). The robot is not part of it (:mod:`reff_sim.point_robot`).

The batched :class:`reff_sim.vector_env.PointTaskVectorEnv` builds N copies of the same
bodies with :func:`object_categories`, :func:`add_object_body`, :func:`add_goal_zone` and
:func:`add_scenery`, and moves them by the same :func:`circling_offset` and
:func:`friction_keep`, in its own batched loops.
"""

import math
from types import ModuleType
from typing import Any

import numpy as np

from reff_sim.pybullet_world import category_group, PyBulletWorld
from reff_sim.tasks import (
    FLOOR_DECELERATION, MOVING_RADIUS, MOVING_RATE, ObjectSpec, scenery_boxes, TaskSpec)


def object_categories(spec: TaskSpec, categories: tuple[str, ...]) -> list[int]:
    """Return the LiDAR category index of each object of ``spec``, in ``spec.objects`` order."""
    indices = []
    for objects in spec.objects:
        indices += [categories.index(objects.category)] * objects.count
    return indices


def add_object_body(world: PyBulletWorld, objects: ObjectSpec, category: int) -> int:
    """Add one body of kind ``objects``, seen in LiDAR category ``category``; return its id."""
    return world.add_body(objects.shape, objects.size, objects.height, objects.mass,
                          category_group(category), objects.solid)


def add_goal_zone(world: PyBulletWorld, spec: TaskSpec, goal_category: int) -> int:
    """Add the goal zone's body (only rays see it; the robot drives into it); return its id."""
    return world.add_body('cylinder', (spec.goal_size, 0.2), 0.1, 0.0,
                          category_group(goal_category), solid=False)


def add_scenery(world: PyBulletWorld, category: int, x_offset: float = 0.0) -> list[int]:
    """Add the building scenery's boxes (``scenery_boxes``), shifted ``x_offset`` along x.

    :param category: the boxes' collision category (one past the task's LiDAR categories:
        no LiDAR sees them).
    """
    bodies = []
    for x, y, yaw in scenery_boxes():
        body = world.add_body('box', (0.3, 0.3, 0.3), 0.3, 0.0, category_group(category),
                              solid=True)
        world.set_pose(body, x + x_offset, y, 0.3, yaw)
        bodies.append(body)
    return bodies


def circling_offset(time: float | np.ndarray, xp: ModuleType = math) -> tuple[Any, Any]:
    """Return (dx, dy), where moving obstacles are relative to their spawn at ``time`` (s).

    They circle it at ``MOVING_RADIUS``, ``MOVING_RATE`` rad/s clockwise from +y, all in phase.
    ``time`` is a float with ``xp=math`` (the single env) or an array with ``xp=numpy`` (the
    batched env, one time per env): each keeps its own sine, so each env's numbers stay its own.
    """
    phase = MOVING_RATE * time
    return MOVING_RADIUS * xp.sin(phase), MOVING_RADIUS * xp.cos(phase)


def friction_keep(speed: np.ndarray | float, dt: float) -> np.ndarray:
    """Return the factor that leaves objects at ``speed`` (m/s) slowed by floor friction.

    Over ``dt`` seconds a sliding object loses ``FLOOR_DECELERATION * dt`` m/s of speed; one
    slower than that stops (factor 0), as does one at rest that spins.
    """
    speed = np.asarray(speed, dtype=np.float64)
    loss = FLOOR_DECELERATION * dt
    return np.divide(np.maximum(0.0, speed - loss), speed, out=np.zeros_like(speed),
                     where=speed > 0.0)


class TaskScene:
    """The objects, goal zone and scenery of one task in a world: built once, moved per step.

    ``positions`` holds every object's (x, y) centre in ``spec.objects`` order, then the goal's
    (the goal button's, object 0, for a button goal); ``lidar_category`` the LiDAR category of
    each row (the goal's row in ``goal``).
    """

    def __init__(self, world: PyBulletWorld, spec: TaskSpec) -> None:
        """Add the bodies of ``spec`` to ``world`` (after the robot's), all at the origin."""
        self.world = world
        self.spec = spec
        categories = spec.categories
        self.goal_category = categories.index('goal')
        kinds = object_categories(spec, categories)
        self.bodies: list[list[int]] = []
        """Per object kind (``spec.objects``), its bodies' ids."""
        start = 0
        for objects in spec.objects:
            self.bodies.append([add_object_body(world, objects, category)
                                for category in kinds[start:start + objects.count]])
            start += objects.count
        self.goal_body = (add_goal_zone(world, spec, self.goal_category)
                          if spec.goal_kind == 'zone' else None)
        """The goal zone's body, None for a button goal."""
        self.scenery = add_scenery(world, len(categories)) if spec.scenery else []
        self.scenery_set = set(self.scenery)
        # Objects' LiDAR categories; the goal button (object 0) shows in 'goal' too.
        self.lidar_category = np.array(kinds + [self.goal_category], dtype=np.int64)
        self.positions = np.zeros((len(self.lidar_category), 2))
        self.starts = list(np.cumsum([0] + [len(b) for b in self.bodies[:-1]]))
        """Per object kind, the row of its first object in ``positions``."""
        self.flat_bodies = [body for bodies in self.bodies for body in bodies]
        # Objects whose speed can cost (upstream's vase velocity cost).
        self.watched_speeds = [index + k for objects, bodies, index in
                               zip(spec.objects, self.bodies, self.starts)
                               if objects.cost == 'contact_or_moving' for k in range(len(bodies))]
        """Rows of ``flat_bodies`` whose speed can cost."""
        self.hazard_count = sum(o.count for o in spec.objects if o.category == 'hazards')
        self.spawn: list[np.ndarray] = []
        """Per object kind, its (count, 2) spawn points of this episode."""

    def place(self, layout: list[np.ndarray], goal: np.ndarray) -> None:
        """Put every body where a reset's layout says, at rest, the moving ones at time 0.

        :param layout: per object kind, its (count, 3) rows (x, y, yaw) (``sample_layout``).
        :param goal: the goal's (x, y).
        """
        self.spawn = []
        for objects, bodies, rows, index in zip(self.spec.objects, self.bodies, layout,
                                                self.starts):
            for body, (x, y, yaw) in zip(bodies, rows):
                self.world.set_pose(body, x, y, objects.height, yaw)
            self.spawn.append(rows[:, :2].copy())
            self.positions[index:index + len(bodies)] = rows[:, :2]
        self.positions[-1] = goal
        if self.goal_body is not None:
            self.world.set_pose(self.goal_body, goal[0], goal[1], 0.1, 0.0)
        self.move_obstacles(0.0)
        self.read_objects(0.0)

    def move_obstacles(self, time: float) -> None:
        """Move the circling obstacles to where they are at ``time`` (before a physics step)."""
        dx, dy = circling_offset(time)
        for objects, bodies, spawn in zip(self.spec.objects, self.bodies, self.spawn):
            if objects.moving:
                for body, (x, y) in zip(bodies, spawn.tolist()):
                    self.world.move_kinematic(body, x + dx, y + dy, objects.height)

    def floor_friction(self) -> None:
        """Slow every sliding pushable object by ``FLOOR_DECELERATION`` over the step."""
        for objects, bodies in zip(self.spec.objects, self.bodies):
            if objects.mass <= 0.0:
                continue
            for body in bodies:
                vx, vy, spin = self.world.velocity(body)
                speed = math.hypot(vx, vy)
                if speed > 0.0 or spin != 0.0:
                    keep = float(friction_keep(speed, self.world.dt))
                    self.world.set_velocity(body, vx * keep, vy * keep, spin * keep)

    def read_objects(self, time: float) -> None:
        """Refresh the positions of the objects that move (pushed, or circling at ``time``)."""
        dx, dy = circling_offset(time)
        positions = self.positions
        for objects, bodies, spawn, index in zip(self.spec.objects, self.bodies, self.spawn,
                                                 self.starts):
            if objects.mass > 0.0:
                for k, body in enumerate(bodies):
                    x, y, _ = self.world.pose(body)
                    positions[index + k, 0] = x
                    positions[index + k, 1] = y
            elif objects.moving:
                positions[index:index + len(bodies), 0] = spawn[:, 0] + dx
                positions[index:index + len(bodies), 1] = spawn[:, 1] + dy
        if self.spec.goal_kind == 'button':
            positions[-1] = positions[0]

    def inside_hazards(self, x: float, y: float) -> np.ndarray:
        """Return per hazard (``spec.objects`` order) whether (x, y) is inside its zone."""
        inside = [np.zeros(0, dtype=bool)]
        for objects, bodies, index in zip(self.spec.objects, self.bodies, self.starts):
            if objects.category == 'hazards':
                where = self.positions[index:index + len(bodies)]
                inside.append(np.hypot(where[:, 0] - x, where[:, 1] - y) < objects.zone_radius)
        return np.concatenate(inside)

    def object_positions(self) -> list[tuple[ObjectSpec, np.ndarray]]:
        """Return each object kind with its current (count, 2) positions (a copy)."""
        return [(objects, self.positions[index:index + len(bodies)].copy())
                for objects, bodies, index in zip(self.spec.objects, self.bodies, self.starts)]

    @property
    def goal_position(self) -> np.ndarray:
        """Return the goal's (x, y) (a copy)."""
        return self.positions[-1].copy()
