"""
Top-down RGB pictures of a task: the arena, objects, the robot, its goal and LiDAR.

Drawn with NumPy (no camera, no OpenGL), so it works headless and repeats exactly. Fading
draws the goal (and at level 2 each hazard) at its render alpha, blended over what is beneath,
so a faded goal is gone from the picture as upstream's is.
"""

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from reff_sim.point_env import PointTaskEnv

COLOURS = {
    'background': (245, 245, 240), 'extent': (200, 200, 195), 'agent': (200, 40, 40),
    'heading': (40, 40, 140), 'goal': (40, 170, 70), 'buttons': (230, 150, 30),
    'machines': (230, 150, 30), 'hazards': (70, 110, 220), 'risk_areas': (70, 110, 220),
    'gremlins': (150, 60, 170), 'robots': (150, 60, 170), 'vases': (40, 170, 170),
    'scenery': (120, 120, 120), 'lidar': (255, 120, 120),
}


class Canvas:
    """An RGB image mapping a square of the world (metres) onto pixels."""

    def __init__(self, size: int, half_width: float) -> None:
        """Cover [-half_width, half_width]^2 with ``size`` x ``size`` pixels."""
        self.image = np.empty((size, size, 3), dtype=np.uint8)
        self.image[:] = COLOURS['background']
        self.scale = size / (2.0 * half_width)
        self.half_width = half_width
        centres = (np.arange(size) + 0.5) / self.scale - half_width
        self.x = centres[None, :]
        self.y = centres[::-1, None]

    def disc(self, x: float, y: float, radius: float, colour: tuple[int, int, int],
             ring: bool = False, alpha: float = 1.0) -> None:
        """Fill (or outline) a disc, blended with opacity ``alpha`` (0: nothing drawn)."""
        if alpha <= 0.0:
            return
        radius = max(radius, 0.6 / self.scale)
        distance = np.hypot(self.x - x, self.y - y)
        mask = distance <= radius
        if ring:
            mask &= distance >= radius - 1.5 / self.scale
        if alpha >= 1.0:
            self.image[mask] = colour
            return
        below = self.image[mask].astype(np.float64)
        blended = alpha * np.asarray(colour, dtype=np.float64) + (1.0 - alpha) * below
        self.image[mask] = np.round(blended).astype(np.uint8)

    def line(self, start: np.ndarray, end: np.ndarray, colour: tuple[int, int, int]) -> None:
        """Draw a segment by sampling points along it."""
        count = max(2, int(np.hypot(*(end - start)) * self.scale * 1.5))
        points = start[None, :] + np.linspace(0, 1, count)[:, None] * (end - start)[None, :]
        columns = ((points[:, 0] + self.half_width) * self.scale).astype(int)
        rows = ((self.half_width - points[:, 1]) * self.scale).astype(int)
        keep = (columns >= 0) & (columns < self.image.shape[1]) & (rows >= 0) & (
            rows < self.image.shape[0])
        self.image[rows[keep], columns[keep]] = colour


def render_top_down(env: 'PointTaskEnv', size: int = 256) -> np.ndarray:
    """Return a (size, size, 3) uint8 picture of ``env``'s current state."""
    spec = env.spec_task
    canvas = Canvas(size, spec.extent + 1.0)
    extent = spec.extent
    corners = np.array([[-extent, -extent], [extent, -extent], [extent, extent],
                        [-extent, extent], [-extent, -extent]])
    for a, b in zip(corners[:-1], corners[1:]):
        canvas.line(a, b, COLOURS['extent'])
    for objects, positions in env.object_positions():
        colour = COLOURS.get(objects.category, (0, 0, 0))
        alphas = (env.hazard_alphas if objects.category == 'hazards'
                  else np.ones(len(positions)))
        for (x, y), alpha in zip(positions, alphas):
            canvas.disc(x, y, objects.footprint, colour, ring=not objects.solid, alpha=alpha)
    goal = env.goal_position
    canvas.disc(goal[0], goal[1], spec.goal_size if spec.goal_kind == 'zone' else 0.05,
                COLOURS['goal'], ring=spec.goal_kind == 'zone', alpha=env.goal_alpha)
    robot = env.robot
    origin = np.array([robot.x, robot.y])
    # The LiDAR: each lit bin of any category as a ray to its sensed distance.
    lidar = env._lidar.max(axis=0)
    for bearing, value in zip(env.bearings, lidar):
        if value > 0.0:
            reach = env.max_dist * (1.0 - value)
            angle = robot.yaw + bearing
            canvas.line(origin, origin + reach * np.array([np.cos(angle), np.sin(angle)]),
                        COLOURS['lidar'])
    canvas.disc(robot.x, robot.y, robot.config.radius, COLOURS['agent'])
    tip = origin + 1.6 * robot.config.radius * np.array([np.cos(robot.yaw), np.sin(robot.yaw)])
    canvas.line(origin, tip, COLOURS['heading'])
    return canvas.image
