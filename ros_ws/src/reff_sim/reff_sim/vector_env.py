"""
PointTaskVectorEnv: N envs of one task in one PyBullet world, stepped as a batch.

The same task as N :class:`reff_sim.point_env.PointTaskEnv` (each under the registered
1000-step ``TimeLimit``) in a ``SyncVectorEnv``, computed for all envs at once: one
physics step per vector step, the robots' dynamics and sensors, the pseudo-LiDAR, the
rewards and costs in compiled or NumPy code over the env axis. Env k's bodies sit
``ENV_SPACING`` metres apart along x, so no two envs ever touch, and no ray of one
reaches another; every position the env reports is in its own arena's frame. The bodies
are the single env's scene (:mod:`reff_sim.scene`) N times over, and the task rules
(:mod:`reff_sim.task_rules`) are the single env's, batched.

With the same seeds and actions it gives the same observations, rewards, costs and
episode ends as the single envs (tests/test_vector_env.py: equal to 1e-5 while nothing
touches, 2e-3 for the natural LiDAR's ray casts; contacts are PyBullet's in both, solved in
one world instead of N). Its
``info`` is laid out as ``SyncVectorEnv``'s of ``RecordEpisodeStatistics``-wrapped envs:
per key an array over envs and a ``_key`` mask; with ``autoreset_mode`` SAME_STEP (the
trainer's) an ended env is reset within the step, its last observation in
``final_obs`` and its last info (with ``episode``: return ``r``, length ``l``, time
``t``) in ``final_info``; with NEXT_STEP (Gymnasium's default) the step after the end
resets it.

Every option of the single env except ``render_mode``: both LiDAR types, robot models,
reward modes, fades and graph LiDARs. ``positions=True`` adds ``position`` and
``goal_position`` (the goal pursued) to every info, as the baselines' ``PositionInfo``
wrapper does. ``goal_source`` gives behaviour goals as the baselines'
``BehaviourGoalWrapper`` does over single envs: at each env's reset, in env order,
``goal_source.choose(robot_xy)`` returns None or a goal (``position``, ``reach_radius``,
``max_steps``, ``terminate``) that the env pursues as :meth:`PointTaskEnv.set_behaviour_goal`
does, and the reset's info says which envs got one (``behaviour_goal``); behaviour goals need
the pseudo LiDAR. Reachable as
``gymnasium.make_vec('reff/Navigation1-v0', num_envs=20,
vectorization_mode='vector_entry_point')`` for every id.
"""

import time
from typing import Any

import gymnasium
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
import numba
import numpy as np

from reff_reward.reward_settings import DEFAULTS
from reff_sim.contract import SENSOR_SIZE
from reff_sim.lidar import natural_lidar, pseudo_lidar
from reff_sim.point_env import MAX_EPISODE_STEPS, PointTaskEnv
from reff_sim.point_robot import (
    first_order_velocity, PointRobotConfig, ROBOT_GROUP, upstream_steps,
    write_sensor_batch)
from reff_sim.pybullet_world import PyBulletWorld
from reff_sim.scene import (
    add_goal_zone, add_object_body, add_scenery, circling_offset, friction_keep,
    object_categories)
from reff_sim.task_rules import COST_COEFFICIENT, cost_names, fade_alpha, step_costs
from reff_sim.tasks import sample_layout, task_spec

ENV_SPACING = 20.0
"""Metres between neighbouring envs' origins: more than two arenas with their scenery (4.5 m
out) and a LiDAR's reach (3 m); no more, since PyBullet's ray tests lose digits far out."""
AUTORESET_MODES = (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP)


@numba.njit(cache=True)
def _pseudo_lidar_batch(x, y, yaw, positions, category, num_bins, max_dist, alias,  # noqa
                        which, out):
    """Fill ``out[k]`` (C, N) with env k's pseudo-LiDAR for each k in ``which``."""
    for k in which:
        pseudo_lidar(x[k], y[k], yaw[k], positions[k], category, num_bins, max_dist, alias,
                     out[k])


def _rows(mask: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Return the env mask shaped to broadcast over ``value``'s trailing axes."""
    return mask.reshape(mask.shape + (1,) * (value.ndim - 1))


def _keep(mask: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Return ``value`` where ``mask``, zero elsewhere."""
    return np.where(_rows(mask, value), value, np.zeros_like(value))


class PointTaskVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` envs of one task and level in one PyBullet world."""

    metadata = {'autoreset_mode': AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, task: str = 'navigation', level: int = 1,
                 max_episode_steps: int = MAX_EPISODE_STEPS, lidar_type: str = 'pseudo',
                 num_bins: int = 32, max_dist: float = DEFAULTS.max_dist,
                 reward_mode: str = 'sparse', sparse_every: int = 25,
                 sparse_scale: float = 10.0, goal_bonus: float = 1.0,
                 cost_coefficient: float = COST_COEFFICIENT, fade_steps: int | None = 150,
                 fade_mode: str = 'render', robot: PointRobotConfig = PointRobotConfig(),
                 robot_model: str = 'upstream', graph_lidar: str = 'observed',
                 layout_mode: str = 'upstream', positions: bool = False,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
                 render_mode: str | None = None, goal_source: object | None = None,
                 sparse_bonus: str = 'always') -> None:
        """Build ``num_envs`` worlds of ``task`` at ``level``; the options are PointTaskEnv's."""
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f'num_envs must be an integer >= 1, got {num_envs!r}')
        if not (isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise ValueError(f'max_episode_steps must be an integer >= 1, got '
                             f'{max_episode_steps!r}')
        if render_mode is not None:
            raise ValueError('the batched env does not render; use SyncVectorEnv of '
                             "PointTaskEnv(render_mode='rgb_array')")
        if goal_source is not None and lidar_type != 'pseudo':
            raise ValueError('behaviour goals need the pseudo LiDAR (the natural LiDAR only '
                             'sees bodies)')
        autoreset_mode = AutoresetMode(autoreset_mode)
        if autoreset_mode not in AUTORESET_MODES:
            raise ValueError(f'autoreset_mode must be one of {AUTORESET_MODES}, got '
                             f'{autoreset_mode}')
        # The single env checks every option (and names the bad one); it also gives the spaces.
        probe = PointTaskEnv(task, level, lidar_type, num_bins, max_dist, reward_mode,
                             sparse_every, sparse_scale, goal_bonus, cost_coefficient,
                             fade_steps, fade_mode, robot, None, robot_model, graph_lidar,
                             layout_mode, sparse_bonus)
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.categories = probe.categories
        self.goal_category = probe.goal_category
        self.bearings = probe.bearings
        self.fade_steps = probe.fade_steps
        self.reward_rule = probe.reward_rule
        probe.close()
        self.num_envs = num_envs
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = dict(self.metadata, autoreset_mode=autoreset_mode)
        self.autoreset_mode = autoreset_mode
        self.spec_task = task_spec(task, level)
        self.max_episode_steps = max_episode_steps
        self.lidar_type, self.num_bins, self.max_dist = lidar_type, num_bins, float(max_dist)
        self.fade_mode, self.graph_lidar, self.layout_mode = fade_mode, graph_lidar, layout_mode
        self.robot_config, self.robot_model = robot, robot_model
        self.positions = positions
        self.goal_source = goal_source
        self.cost_names = cost_names(self.spec_task)

        self.world = PyBulletWorld(dt=0.02)
        self._build()
        n, count = num_envs, self._count
        self._rngs = [np.random.default_rng() for _ in range(n)]
        self.pose = np.zeros((n, 3))
        """Each robot's (x, y, yaw) in its arena."""
        self._velocity = np.zeros((n, 3))
        self._acceleration = np.zeros((n, 2))
        self._commanded = np.zeros((n, 3))
        self._end_velocity = np.zeros((n, 3))
        self._end_acceleration = np.zeros((n, 2))
        self.object_positions = np.zeros((n, count + 1, 2))
        """Each env's object centres in ``spec.objects`` order, then its goal."""
        self._spawn = np.zeros((n, count, 2))
        self._steps = np.zeros(n, dtype=np.int64)
        self._time = np.zeros(n)
        self._goal_distance = np.zeros(n)
        self._pursuing = np.zeros(n, dtype=bool)
        """Per env: a behaviour goal stands in for the task goal."""
        self._behaviour_goal = np.zeros((n, 2))
        self._reach_radius = np.zeros(n)
        self._behaviour_steps = np.zeros(n, dtype=np.int64)
        self._terminate_on_reach = np.zeros(n, dtype=bool)
        self._speeds = np.zeros((n, count))
        self._lidar = np.zeros((n, len(self.categories), num_bins))
        self._graph = np.zeros_like(self._lidar) if graph_lidar == 'unaliased' else None
        self._observations = np.zeros((n,) + self.single_observation_space.shape,
                                      dtype=np.float32)
        self._returns = np.zeros(n)
        self._started = np.zeros(n)
        self._needs_reset = np.zeros(n, dtype=bool)
        self._moved: tuple[np.ndarray, np.ndarray] | None = None
        self._ready = False

    # ----------------------------------------------------------------- building
    def _build(self) -> None:
        spec, world = self.spec_task, self.world
        config = self.robot_config
        n = self.num_envs
        self._offsets = np.stack([ENV_SPACING * np.arange(n), np.zeros(n)], axis=1)
        self._robots = [world.add_body('cylinder', [config.radius, 2.0 * config.height],
                                       config.height, mass=1.0, group=ROBOT_GROUP, solid=True,
                                       seen_by_rays=False) for _ in range(n)]
        kinds, heights = [], []
        for index, objects in enumerate(spec.objects):
            kinds += [index] * objects.count
            heights += [objects.height] * objects.count
        categories = object_categories(spec, self.categories)
        self._count = len(kinds)
        self._kind = np.array(kinds, dtype=np.int64)
        self._height = np.array(heights)
        # Bodies only rays see (hazards, the goal zone) exist for the natural LiDAR only:
        # the pseudo-LiDAR reads positions, and PyBullet's step costs time per body.
        rays = self.lidar_type == 'natural'

        def body(k: int, kind: int) -> int:
            objects = spec.objects[kind]
            if not (objects.solid or rays):
                return -1
            return add_object_body(world, objects, categories[k])

        self._bodies = np.array([[body(k, kind) for k, kind in enumerate(kinds)]
                                 for _ in range(n)], dtype=np.int64).reshape(n, self._count)
        self._goal_bodies = None
        if spec.goal_kind == 'zone' and rays:
            self._goal_bodies = [add_goal_zone(world, spec, self.goal_category)
                                 for _ in range(n)]
        self._scenery_owner: dict[int, int] = {}
        if spec.scenery:
            for env in range(n):
                for body in add_scenery(world, len(self.categories), self._offsets[env, 0]):
                    self._scenery_owner[body] = env
        self._lidar_category = np.array(categories + [self.goal_category], dtype=np.int64)
        # Who each body is: its env, and its object index (-1 for robots).
        self._robot_env = {body: env for env, body in enumerate(self._robots)}
        self._object_of = {int(body): (env, k) for env in range(n)
                           for k, body in enumerate(self._bodies[env]) if body >= 0}
        self._moving = np.flatnonzero([spec.objects[kind].moving for kind in kinds])
        self._pushable = np.flatnonzero([spec.objects[kind].mass > 0.0 for kind in kinds])
        self._button_goal = spec.goal_kind == 'button'
        # Pushables at rest and untouched stay exactly where they are (no gravity, no
        # contact): only the awake ones, moving or touched at the last step, are read.
        self._awake = np.zeros((n, self._pushable.size), dtype=bool)
        self._pushable_index = {int(k): p for p, k in enumerate(self._pushable)}

    # ------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env; ``seed`` k seeds env i with k + i (a list: one seed per env)."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f'{len(seeds)} seeds for {self.num_envs} envs')
        for env, value in enumerate(seeds):
            if value is not None:
                self._rngs[env], _ = gymnasium.utils.seeding.np_random(value)
        everyone = np.arange(self.num_envs)
        self._reset_envs(everyone)
        self._choose_goals(everyone)
        self._observe(everyone)
        self._needs_reset[:] = False
        self._ready = True
        return self._observations.copy(), self._with_masks(self._reset_info())

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, Any]]:
        """Advance every env by 0.02 s; in NEXT_STEP mode an env that ended is reset instead."""
        if not self._ready:
            raise RuntimeError('call reset() before step()')
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, 2):
            raise ValueError(f'actions must have shape ({self.num_envs}, 2) (throttle, '
                             f'steering per env), got {actions.shape}')
        if not np.isfinite(actions).all():
            raise ValueError('actions must be finite')
        actions = np.clip(actions, -1.0, 1.0)
        restarting = np.flatnonzero(self._needs_reset)
        self._drive(actions)
        self._time += self.world.dt
        self._move_obstacles()
        self.world.step()
        touching, touching_scenery = self._touching()
        self._floor_friction()
        self._sense()
        self._read_objects()

        robot = self.pose[:, :2]
        distance = self._distance_to(self._pursued_goal())
        progress = self._goal_distance - distance
        self._goal_distance = distance
        if self._button_goal:
            success = touching[:, 0].copy()
        else:
            success = distance <= self.spec_task.goal_size
        # As the single env: a behaviour goal is reached within its radius, and touching the
        # task goal meanwhile is no success; the task goal is back once it is reached or
        # its steps are up.
        pursuing = self._pursuing.copy()
        success &= ~pursuing
        behaviour_reached = pursuing & (distance <= self._reach_radius)
        expired = pursuing & (behaviour_reached | (self._steps + 1 >= self._behaviour_steps))
        if expired.any():
            self._pursuing &= ~expired
            self._goal_distance[expired] = self._distance_to(self.object_positions[:, -1])[expired]
        costs = step_costs(self.spec_task, robot, self.object_positions, touching,
                           self._speeds, touching_scenery)
        cost = np.zeros(self.num_envs)
        for value in costs.values():
            cost = np.maximum(cost, value)
        rewards, dense = self.reward_rule(progress, success | behaviour_reached, self._steps,
                                          cost)
        self._steps += 1
        everyone = np.arange(self.num_envs)
        self._observe(everyone)
        terminated = success | (behaviour_reached & self._terminate_on_reach)
        # As Gymnasium's TimeLimit: the last step truncates, success on it or not.
        truncated = self._steps >= self.max_episode_steps
        info = dict([(f'cost_{name}', costs[name]) for name in self.cost_names]
                    + [('cost', cost), ('dense_reward', dense), ('success', success),
                       ('goal_visible', self._goal_visible()),
                       ('goal_distance', self._goal_distance.copy())])
        if self._graph is not None:
            info['graph_lidar'] = self._graph_lidar()
        info['behaviour_goal_reached'] = behaviour_reached
        if self.positions:
            info.update(self._position_info())
        info = self._with_masks(info)
        self._returns += rewards
        if restarting.size:
            # NEXT_STEP: these envs ended at the last step; this step only resets them.
            self._reset_envs(restarting)
            self._choose_goals(restarting)
            self._observe(restarting)
            rewards[restarting] = 0.0
            terminated[restarting] = truncated[restarting] = False
            restarted = np.zeros(self.num_envs, dtype=bool)
            restarted[restarting] = True
            info = self._merge_reset(info, restarted)
        ended = terminated | truncated
        self._needs_reset[:] = False
        if ended.any():
            info['episode'] = {'r': np.where(ended, self._returns, 0.0),
                               'l': np.where(ended, self._steps, 0),
                               't': np.where(ended, np.round(
                                   time.perf_counter() - self._started, 6), 0.0),
                               '_r': ended.copy(), '_l': ended.copy(), '_t': ended.copy()}
            info['_episode'] = ended.copy()
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                info = self._reset_within_step(info, ended)
            else:
                self._needs_reset = ended.copy()
        return self._observations.copy(), rewards, terminated, truncated, info

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Return attribute ``name`` once per env (SyncVectorEnv's call; one task here)."""
        return (getattr(self, name),) * self.num_envs

    def close_extras(self, **kwargs: Any) -> None:
        """Free the physics; closing twice is fine."""
        self.world.close()

    # ----------------------------------------------------------------- internals
    def _reset_within_step(self, info: dict[str, Any], ended: np.ndarray) -> dict[str, Any]:
        """Reset the ended envs now; their last step goes to final_obs and final_info."""
        which = np.flatnonzero(ended)
        final_obs = np.full(self.num_envs, None, dtype=object)
        for k in which:
            final_obs[k] = self._observations[k].copy()
        final_info = {key: (value if isinstance(value, dict) else
                            value & ended if key.startswith('_') else _keep(ended, value))
                      for key, value in info.items()}
        self._reset_envs(which)
        self._choose_goals(which)
        self._observe(which)
        top = self._merge_reset({key: value for key, value in info.items()
                                 if key not in ('episode', '_episode')}, ended)
        top.update(final_obs=final_obs, _final_obs=ended.copy(), final_info=final_info,
                   _final_info=ended.copy())
        return top

    def _merge_reset(self, info: dict[str, Any], reset: np.ndarray) -> dict[str, Any]:
        """Return ``info`` with the envs in ``reset`` given their reset's info instead.

        As SyncVectorEnv merges: a key the reset does not give is 0 there, its mask False,
        and gone when no env has it.
        """
        fresh = self._reset_info()
        merged = {}
        for key, value in info.items():
            if key.startswith('_'):
                merged[key] = value if key[1:] in fresh else value & ~reset
            elif key in fresh:
                merged[key] = np.where(_rows(reset, value), fresh[key], value)
            else:
                merged[key] = _keep(~reset, value)
        # A key only a reset gives (behaviour_goal) is there for the envs that reset.
        for key, value in fresh.items():
            if key not in info:
                merged[key], merged[f'_{key}'] = _keep(reset, value), reset.copy()
        # A key no env has is not there at all.
        return {key: value for key, value in merged.items()
                if (key if key.startswith('_') else f'_{key}') not in merged
                or merged[key if key.startswith('_') else f'_{key}'].any()}

    @staticmethod
    def _with_masks(info: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Add SyncVectorEnv's ``_key`` mask (every env has it) beside each key."""
        out = {}
        for key, value in info.items():
            out[key] = value
            out[f'_{key}'] = np.ones(len(value), dtype=bool)
        return out

    def _reset_info(self) -> dict[str, np.ndarray]:
        """Return the info a reset gives (every env's; the caller keeps the reset ones)."""
        n = self.num_envs
        info: dict[str, np.ndarray] = {
            'cost': np.zeros(n), 'dense_reward': np.zeros(n), 'success': np.zeros(n, bool),
            'goal_visible': self._goal_visible(), 'goal_distance': self._goal_distance.copy()}
        if self._graph is not None:
            info['graph_lidar'] = self._graph_lidar()
        if self.positions:
            info.update(self._position_info())
        if self.goal_source is not None:
            info['behaviour_goal'] = self._pursuing.copy()
        return info

    def _position_info(self) -> dict[str, np.ndarray]:
        return {'position': self.pose[:, :2].copy(), 'goal_position': self._pursued_goal()}

    def _pursued_goal(self) -> np.ndarray:
        """Return each env's goal pursued: its behaviour goal, else the task goal."""
        return np.where(self._pursuing[:, None], self._behaviour_goal,
                        self.object_positions[:, -1])

    def _distance_to(self, goal: np.ndarray) -> np.ndarray:
        robot = self.pose[:, :2]
        return np.hypot(robot[:, 0] - goal[:, 0], robot[:, 1] - goal[:, 1])

    def _choose_goals(self, which: np.ndarray) -> None:
        """Ask the goal source, env by env, for the behaviour goals of new episodes."""
        if self.goal_source is None:
            return
        for env in which:
            goal = self.goal_source.choose(self.pose[env, :2].copy())
            if goal is None:
                continue
            position = np.asarray(goal.position, dtype=np.float64)
            if position.shape != (2,) or not np.isfinite(position).all():
                raise ValueError(f'a behaviour goal is a finite (x, y), got {position!r}')
            if not (goal.reach_radius > 0 and goal.max_steps >= 1):
                raise ValueError(f'reach_radius must be > 0 and max_steps >= 1, got '
                                 f'{goal.reach_radius} and {goal.max_steps}')
            self._pursuing[env] = True
            self._behaviour_goal[env] = position
            self._reach_radius[env] = float(goal.reach_radius)
            self._behaviour_steps[env] = int(goal.max_steps)
            self._terminate_on_reach[env] = bool(goal.terminate)
            self._goal_distance[env] = float(np.hypot(*(self.pose[env, :2] - position)))

    def _goal_visible(self) -> np.ndarray:
        return self._lidar[:, self.goal_category].any(axis=1)

    def _graph_lidar(self) -> np.ndarray:
        return self._graph.reshape(self.num_envs, -1).astype(np.float32)

    def _reset_envs(self, which: np.ndarray) -> None:
        """Draw a new layout for each env in ``which`` and place its bodies, at rest."""
        spec, world = self.spec_task, self.world
        height = self.robot_config.height
        for env in which:
            agent, layout, goal = sample_layout(spec, self._rngs[env], mode=self.layout_mode)
            ox = self._offsets[env, 0]
            world.set_pose(self._robots[env], agent[0] + ox, agent[1], height, agent[2])
            self.pose[env] = agent
            rows = np.concatenate(layout) if layout else np.zeros((0, 3))
            for k, (x, y, yaw) in enumerate(rows.tolist()):
                if self._bodies[env, k] >= 0:
                    world.set_pose(int(self._bodies[env, k]), x + ox, y, self._height[k], yaw)
            self._spawn[env] = rows[:, :2]
            self.object_positions[env, :-1] = rows[:, :2]
            self.object_positions[env, -1] = goal
            if self._goal_bodies is not None:
                world.set_pose(self._goal_bodies[env], goal[0] + ox, goal[1], 0.1, 0.0)
        self._velocity[which] = self._commanded[which] = self._end_velocity[which] = 0.0
        self._acceleration[which] = self._end_acceleration[which] = 0.0
        self._steps[which] = 0
        self._pursuing[which] = False
        self._time[which] = 0.0
        self._returns[which] = 0.0
        self._speeds[which] = 0.0
        self._awake[which] = False
        self._started[which] = time.perf_counter()
        self._place_moving(which)
        self._read_objects()
        robot = self.pose[which, :2]
        goal = self.object_positions[which, -1]
        self._goal_distance[which] = np.hypot(robot[:, 0] - goal[:, 0],
                                              robot[:, 1] - goal[:, 1])

    def _drive(self, actions: np.ndarray) -> None:
        """Set each robot's velocity for the coming physics step."""
        dt = self.world.dt
        if self.robot_model == 'upstream':
            c = self.robot_config
            upstream_steps(self.pose[:, 2], self._velocity, actions, c.mass, c.com_offset,
                           c.yaw_inertia, c.gear, c.force_limit, c.servo_gain, c.damping,
                           c.yaw_damping, dt, c.substeps, self._commanded,
                           self._end_velocity, self._end_acceleration)
            self.world.set_velocities(self._robots, self._commanded)
            return
        gains = self.robot_config.first_order_gains(dt)
        velocity = np.empty((self.num_envs, 3))
        self.world.velocities(self._robots, velocity)
        for env in range(self.num_envs):
            velocity[env] = first_order_velocity(self.pose[env, 2], *velocity[env].tolist(),
                                                 actions[env, 0], actions[env, 1], *gains)
        self.world.set_velocities(self._robots, velocity)

    def _circling(self, which: np.ndarray) -> np.ndarray:
        """Return the (len(which), 2) offsets of the envs' circling obstacles from spawn."""
        return np.stack(circling_offset(self._time[which], np), axis=1)

    def _move_obstacles(self) -> None:
        self._place_moving(np.arange(self.num_envs))

    def _place_moving(self, which: np.ndarray) -> None:
        if not self._moving.size:
            return
        offset = self._circling(which)
        where = np.empty((which.size, self._moving.size, 3))
        where[:, :, :2] = self._spawn[which][:, self._moving] + offset[:, None, :]
        where[:, :, 0] += self._offsets[which, :1]
        where[:, :, 2] = self._height[self._moving]
        self.world.move_kinematic_many(self._bodies[which][:, self._moving].ravel().tolist(),
                                       where.reshape(-1, 3))

    def _floor_friction(self) -> None:
        """Slow every sliding pushable object by ``FLOOR_DECELERATION`` over the step."""
        if not self._awake.any():
            return
        envs, which = np.nonzero(self._awake)
        bodies = self._bodies[envs, self._pushable[which]].tolist()
        velocity = np.empty((len(bodies), 3))
        self.world.velocities(bodies, velocity)
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        sliding = (speed > 0.0) | (velocity[:, 2] != 0.0)
        if sliding.any():
            keep = friction_keep(speed, self.world.dt)
            velocity[sliding] *= keep[sliding, None]
            self.world.set_velocities([bodies[i] for i in np.flatnonzero(sliding)],
                                      velocity[sliding])
        # The speed as read back after the slowing (what the vase's cost reads).
        self._speeds[envs, self._pushable[which]] = np.hypot(velocity[:, 0], velocity[:, 1])
        self._moved = (envs, which)
        # At rest now: asleep from the next step on, unless something touches it then.
        self._awake[envs, which] = (velocity != 0.0).any(axis=1)

    def _sense(self) -> None:
        """Read each robot's pose and motion after the physics step."""
        dt = self.world.dt
        self.world.poses(self._robots, self.pose)
        self.pose[:, 0] -= self._offsets[:, 0]
        velocity = np.empty((self.num_envs, 3))
        self.world.velocities(self._robots, velocity)
        if self.robot_model == 'upstream':
            # What a contact changed in PyBullet's velocity over the step.
            change = velocity - self._commanded
            self._velocity = self._end_velocity + change
            self._acceleration = self._end_acceleration + change[:, :2] / dt
        else:
            self._acceleration = (velocity[:, :2] - self._velocity[:, :2]) / dt
            self._velocity = velocity

    def _read_objects(self) -> None:
        """Refresh the positions of the objects that move (pushed or circling)."""
        if self._moved is not None:
            envs, which = self._moved
            where = np.empty((envs.size, 3))
            self.world.poses(self._bodies[envs, self._pushable[which]].tolist(), where)
            self.object_positions[envs, self._pushable[which], 0] = (
                where[:, 0] - self._offsets[envs, 0])
            self.object_positions[envs, self._pushable[which], 1] = where[:, 1]
            self._moved = None
        if self._moving.size:
            offset = self._circling(np.arange(self.num_envs))
            moved = self._spawn[:, self._moving] + offset[:, None, :]
            self.object_positions[:, self._moving] = moved
        if self._button_goal:
            self.object_positions[:, -1] = self.object_positions[:, 0]

    def _touching(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (N, K) robot-touches-object and (N,) robot-touches-scenery, from one query.

        Every pushable object in a contact is awake from now on (see ``_floor_friction``).
        """
        touching = np.zeros((self.num_envs, self._count), dtype=bool)
        scenery = np.zeros(self.num_envs, dtype=bool)
        for first, second in self.world.contacts():
            for robot, other in ((first, second), (second, first)):
                env = self._robot_env.get(robot)
                if env is None:
                    continue
                owner = self._object_of.get(other)
                if owner is not None and owner[0] == env:
                    touching[env, owner[1]] = True
                elif self._scenery_owner.get(other) == env:
                    scenery[env] = True
            for body in (first, second):
                owner = self._object_of.get(body)
                if owner is not None and owner[1] in self._pushable_index:
                    self._awake[owner[0], self._pushable_index[owner[1]]] = True
        return touching, scenery

    def _observe(self, which: np.ndarray) -> None:
        """Compute the observations of the envs in ``which``."""
        which = np.asarray(which, dtype=np.int64)
        x, y, yaw = self.pose[:, 0], self.pose[:, 1], self.pose[:, 2]
        positions = self.object_positions
        if self._pursuing.any():
            # The LiDAR shows a behaviour goal where the task goal would be.
            positions = positions.copy()
            positions[:, -1] = self._pursued_goal()
        if self.lidar_type == 'pseudo':
            _pseudo_lidar_batch(x, y, yaw, positions, self._lidar_category,
                                self.num_bins, self.max_dist, True, which, self._lidar)
        else:
            height = self.robot_config.height
            for env in which:
                natural_lidar(self.world, x[env] + self._offsets[env, 0], y[env], height,
                              yaw[env], len(self.categories), self.num_bins, self.max_dist,
                              self._lidar[env])
        if self._graph is not None:
            _pseudo_lidar_batch(x, y, yaw, positions, self._lidar_category,
                                self.num_bins, self.max_dist, False, which, self._graph)
        if self.fade_mode == 'lidar' and self.fade_steps is not None:
            alpha = fade_alpha(self._steps[which], self.fade_steps)
            self._lidar[which, self.goal_category] *= alpha[:, None]
            if self._graph is not None:
                self._graph[which, self.goal_category] *= alpha[:, None]
        out = self._observations
        sensors = np.empty((which.size, SENSOR_SIZE))
        write_sensor_batch(yaw[which], self._acceleration[which], self._velocity[which],
                           sensors)
        out[which, :SENSOR_SIZE] = sensors
        out[which, SENSOR_SIZE:] = self._lidar[which].reshape(which.size, -1)
