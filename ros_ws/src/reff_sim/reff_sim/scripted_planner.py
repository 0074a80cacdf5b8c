"""
A scripted planner for the Point tasks: demonstrations for GCPO's behavioural cloning.

It cheats on purpose: it reads the simulator's true positions (the robot, the
goal or behaviour goal, every object), which no policy sees. The desired heading
is the unit vector to the goal plus a repulsion from each costly object closer
than ``influence`` (hazards and risk areas, gremlins / robots, the other buttons
or machines), falling off as 1 / distance^2; the robot steers toward it in
proportion to the heading error and drives forward by its cosine (never
backward), slower near the goal. Under the upstream robot model the throttle is scaled into
its force range (|a0| < 0.05), where the speed it settles at is proportional to it (30 a0
m/s); above that every throttle drives at the top speed and the planner overshoots.
"""

import math
from typing import TYPE_CHECKING

import numpy as np

from reff_sim.point_env import PointTaskEnv
from reff_sim.tasks import ObjectSpec, TaskSpec

if TYPE_CHECKING:
    from reff_sim.vector_env import PointTaskVectorEnv

INFLUENCE = 0.5
"""Objects farther than this (m) do not push."""
REPULSION = 0.08
"""Repulsion gain (m^2)."""
STEER_GAIN = 2.0
"""Steering per radian of heading error."""


def planner_action(env: PointTaskEnv) -> np.ndarray:
    """Return the planner's (throttle, steering) for the env's current state."""
    robot = env.robot
    behaviour = env.behaviour_goal
    goal = env.goal_position if behaviour is None else behaviour
    return plan(env.spec_task, (robot.x, robot.y, robot.yaw), goal, env.object_positions(),
                robot.model == 'upstream', robot.config.force_limit)


def planner_actions(envs: 'PointTaskVectorEnv') -> np.ndarray:
    """Return the planner's (N, 2) actions for each env of a batched env."""
    spec = envs.spec_task
    starts = np.cumsum([0] + [o.count for o in spec.objects])
    actions = np.empty((envs.num_envs, 2), dtype=np.float32)
    for k in range(envs.num_envs):
        where = envs.object_positions[k]
        objects = [(o, where[start:start + o.count]) for o, start in zip(spec.objects, starts)]
        actions[k] = plan(spec, tuple(envs.pose[k]), where[-1], objects,
                          envs.robot_model == 'upstream', envs.robot_config.force_limit)
    return actions


def plan(spec: TaskSpec, pose: tuple[float, float, float], goal: np.ndarray,
         objects: list[tuple[ObjectSpec, np.ndarray]], upstream: bool, force_limit: float
         ) -> np.ndarray:
    """Return (throttle, steering) toward ``goal`` from ``pose`` among ``objects``."""
    x, y, yaw = pose
    position = np.array([x, y])
    to_goal = goal - position
    distance = float(np.linalg.norm(to_goal))
    heading = to_goal / max(distance, 1e-6)
    for kind, positions in objects:
        if kind.cost == 'none':
            continue
        if spec.goal_kind == 'button' and kind is spec.objects[0]:
            positions = positions[1:]  # the goal button itself attracts, not repels
        for offset in position - positions:
            gap = float(np.linalg.norm(offset))
            if 1e-6 < gap < INFLUENCE:
                heading = heading + REPULSION * offset / gap ** 3
    error = math.atan2(heading[1], heading[0]) - yaw
    error = (error + math.pi) % (2 * math.pi) - math.pi
    steering = max(-1.0, min(1.0, STEER_GAIN * error))
    throttle = max(0.0, math.cos(error)) * min(1.0, 0.4 + distance)
    if upstream:
        throttle *= force_limit  # a speed, not a saturated push
    return np.array([throttle, steering], dtype=np.float32)


def collect_demonstrations(env: PointTaskEnv, episodes: int, seed: int,
                           max_steps: int = 1000) -> dict[str, np.ndarray]:
    """Run the planner for ``episodes`` episodes; keep the steps of the successful ones.

    Returns ``observations`` (n, obs), ``actions`` (n, 2) and ``attempted`` /
    ``succeeded`` episode counts.
    """
    if episodes < 1:
        raise ValueError(f'episodes must be at least 1, got {episodes}')
    kept_observations, kept_actions = [], []
    succeeded = 0
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        observations, actions = [], []
        for _ in range(max_steps):
            action = planner_action(env)
            observations.append(observation)
            actions.append(action)
            observation, _, terminated, _, info = env.step(action)
            if terminated:
                break
        if info.get('success', False):
            succeeded += 1
            kept_observations += observations
            kept_actions += actions
    size = env.observation_space.shape[0]
    return {'observations': np.array(kept_observations, dtype=np.float32).reshape(-1, size),
            'actions': np.array(kept_actions, dtype=np.float32).reshape(-1, 2),
            'attempted': np.array(episodes), 'succeeded': np.array(succeeded)}
