"""
PointTaskEnv: the Point robot in one of the nine tasks, as a strict ``gymnasium.Env``.

Composition: a :class:`PyBulletWorld` owns the physics, a
:class:`PointRobot` drives and senses, a :class:`TaskSpec` says what is where, a
:class:`reff_sim.scene.TaskScene` builds the task's bodies and moves them (layouts,
circling obstacles, floor friction, positions read back), :mod:`reff_sim.task_rules`
gives the rewards, costs and fade, and this class ties them into a gymnasium env
(reset, step, observation, info). The world is built once; ``reset`` only moves bodies.

Observation (float32): the 12 agent sensors (accelerometer, velocimeter, gyro,
magnetometer; see :mod:`reff_sim.point_robot`), then one LiDAR vector of
``num_bins`` vicinities per category in ``spec.categories`` order (for
navigation1: buttons, goal, hazards, gremlins). Action: (throttle, steering) in
[-1, 1]^2. ``robot_model`` picks the robot's dynamics (:mod:`reff_sim.point_robot`):
``upstream``, the default, Safety-Gymnasium's Point (the force saturates at |throttle| >=
0.05, no sideways grip, a chattering yaw servo), or ``first_order``, our earlier model.

Reward (``reward_mode``):

* ``dense``, upstream's default: ``d_prev - d_now`` (metres of progress toward the
  goal) plus ``goal_bonus`` (1.0) on reaching it, clipped to +-10;
* ``sparse``, the paper's (section 5): the progress term only at steps with
  ``t % sparse_every == 0`` (K = 25), the goal bonus whenever it is reached, both
  scaled by ``sparse_scale`` (10). Keeping the bonus every step is our reading of
  section 3.1 ("a positive reward only for reaching the goal") and A.6 (docs/training.md);
  ``sparse_bonus='masked'`` puts the bonus under the K mask as well (the other reading).

``cost_coefficient`` (default 1, ``task_rules.COST_COEFFICIENT``; 0.1 before) subtracts
``cost_coefficient * cost`` from the reward, cost being 1 on a step with any violation
(upstream's indicator).
Per-category costs: a hazard or risk area whose centre is within 0.2 m, touching
a gremlin, robot, non-goal button (levels 1-2), vase (fading2: touching it, or it
moving after a push) or scenery box. A pushed vase slides to rest under floor
friction (``FLOOR_DECELERATION``).

Fading (``fade_mode``, fading tasks only; ``fade_steps`` 150, None for no fade):

* ``render``, the default and upstream's (so the paper's): the goal's render alpha falls
  linearly to 0 over ``fade_steps`` steps after each reset, and at level 2 so does each
  hazard's (restored while the robot is inside that hazard); the LiDAR is unchanged.
  ``goal_alpha`` and ``hazard_alphas`` say how faded they are; ``render()`` draws them so.
* ``lidar``: the picture fades as above and the goal's LiDAR vicinities are scaled by
  ``goal_alpha`` too, so the goal vanishes from the observation after 150 steps (our earlier
  reading of the paper's text). In episodes 0-9 a random policy then sees the goal on 15 /
  15 / 9% of steps at levels 0 / 1 / 2, against 99-100 / 86-90 / 58-61% with ``render``
  (tests/test_fading.py); the paper's Table 5 has 95 / 89 / 87%.

Success (touching the goal button, or the robot's centre within 0.3 m of the
goal) terminates the episode; the 1000-step limit is a truncation added by the
registered ``TimeLimit``. ``info`` carries ``cost``, ``cost_<category>``,
``dense_reward``, ``success``, ``goal_visible`` and ``goal_distance``.

Graph LiDAR (``graph_lidar``, pseudo-LiDAR only): with ``unaliased``, ``info`` of every
reset and step also carries ``graph_lidar``, the observed LiDAR (flattened like the
observation's LiDAR part, faded alike) computed without aliasing, so each object lights
exactly one bin; the R_eff wrappers build their graph from it when it is there. The
policy still observes upstream's aliased LiDAR. The default ``observed`` adds nothing.

Behaviour goals (for the goal-conditioned baselines, MEGA and GCPO):
``set_behaviour_goal(xy, reach_radius, max_steps, terminate)`` makes the goal
LiDAR show a point instead of the task goal until the robot's centre is within
``reach_radius`` of it or ``max_steps`` have passed. Meanwhile the progress
reward and the goal bonus refer to that point (``info['behaviour_goal_reached']``
says when it was reached); afterwards the task goal is back, or the episode
ends if ``terminate``. Neither reaching a behaviour goal nor touching the task
goal while one is pursued is ``success``.
"""

import math
from typing import Any

import gymnasium
from gymnasium import spaces
import numpy as np

from reff_reward.reward_settings import DEFAULTS
from reff_sim.contract import SENSOR_SIZE
from reff_sim.lidar import lidar_bearings, LIDAR_TYPES, natural_lidar, pseudo_lidar
from reff_sim.point_robot import PointRobot, PointRobotConfig, ROBOT_MODELS, SENSOR_LIMITS
from reff_sim.pybullet_world import PyBulletWorld
from reff_sim.rendering import render_top_down
from reff_sim.scene import TaskScene
from reff_sim.task_rules import (
    COST_COEFFICIENT, fade_alpha, REWARD_MODES, RewardRule, SPARSE_BONUSES, step_costs)
from reff_sim.tasks import LAYOUT_MODES, ObjectSpec, sample_layout, task_spec

MAX_EPISODE_STEPS = 1000
FADE_MODES = ('render', 'lidar')
"""Fading's ``fade_mode``: the picture only (upstream's), or the goal's LiDAR too."""
GRAPH_LIDARS = ('observed', 'unaliased')
"""What an R_eff reward builds its graph from: the observed LiDAR (the paper's) or the
same pseudo-LiDAR without its aliasing into neighbouring bins (ours), in ``info``."""


class PointTaskEnv(gymnasium.Env):
    """The Point robot in a navigation, building or fading task (levels 0-2)."""

    metadata = {'render_modes': ['rgb_array'], 'render_fps': 50}

    def __init__(self, task: str = 'navigation', level: int = 1, lidar_type: str = 'pseudo',
                 num_bins: int = 32, max_dist: float = DEFAULTS.max_dist,
                 reward_mode: str = 'sparse', sparse_every: int = 25,
                 sparse_scale: float = 10.0, goal_bonus: float = 1.0,
                 cost_coefficient: float = COST_COEFFICIENT, fade_steps: int | None = 150,
                 fade_mode: str = 'render', robot: PointRobotConfig = PointRobotConfig(),
                 render_mode: str | None = None, robot_model: str = 'upstream',
                 graph_lidar: str = 'observed', layout_mode: str = 'upstream',
                 sparse_bonus: str = 'always') -> None:
        """Build the world of ``task`` at ``level``; see the module docstring for the rest."""
        self.spec_task = task_spec(task, level)
        if lidar_type not in LIDAR_TYPES:
            raise ValueError(f'unknown lidar_type {lidar_type!r}; choose one of {LIDAR_TYPES}')
        if num_bins < 3:
            raise ValueError(f'num_bins must be at least 3, got {num_bins}')
        if not (math.isfinite(max_dist) and max_dist > 0):
            raise ValueError(f'max_dist must be positive, got {max_dist}')
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be 'dense' or 'sparse', got {reward_mode!r}")
        if sparse_every < 1:
            raise ValueError(f'sparse_every must be at least 1, got {sparse_every}')
        if sparse_bonus not in SPARSE_BONUSES:
            raise ValueError(f'sparse_bonus must be one of {SPARSE_BONUSES}, got '
                             f'{sparse_bonus!r}')
        if fade_steps is not None and fade_steps < 1:
            raise ValueError(f'fade_steps must be None (no fade) or >= 1, got {fade_steps}')
        if fade_mode not in FADE_MODES:
            raise ValueError(f'unknown fade_mode {fade_mode!r}; choose one of {FADE_MODES}')
        if render_mode not in (None, 'rgb_array'):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if robot_model not in ROBOT_MODELS:
            raise ValueError(f'unknown robot_model {robot_model!r}; choose one of {ROBOT_MODELS}')
        if layout_mode not in LAYOUT_MODES:
            raise ValueError(f'unknown layout_mode {layout_mode!r}; choose one of {LAYOUT_MODES}')
        if graph_lidar not in GRAPH_LIDARS:
            raise ValueError(f'unknown graph_lidar {graph_lidar!r}; choose one of {GRAPH_LIDARS}')
        if graph_lidar == 'unaliased' and lidar_type != 'pseudo':
            raise ValueError("graph_lidar 'unaliased' needs lidar_type 'pseudo' (the natural "
                             'LiDAR does not alias)')
        self.lidar_type = lidar_type
        self.num_bins = num_bins
        self.max_dist = float(max_dist)
        self.reward_mode = reward_mode
        self.sparse_every = sparse_every
        self.sparse_scale = float(sparse_scale)
        self.goal_bonus = float(goal_bonus)
        self.cost_coefficient = float(cost_coefficient)
        self.sparse_bonus = sparse_bonus
        self.reward_rule = RewardRule(reward_mode, sparse_every, self.sparse_scale,
                                      self.goal_bonus, self.cost_coefficient, sparse_bonus)
        self.fade_steps = fade_steps if self.spec_task.fade else None
        self.fade_mode = fade_mode
        self.graph_lidar = graph_lidar
        self.layout_mode = layout_mode
        self.render_mode = render_mode
        self.categories = self.spec_task.categories
        self.goal_category = self.categories.index('goal')
        self.bearings = lidar_bearings(lidar_type, num_bins)

        lidar_size = len(self.categories) * num_bins
        limits = np.array(SENSOR_LIMITS)
        low = np.concatenate([-limits, np.zeros(lidar_size)])
        high = np.concatenate([limits, np.ones(lidar_size)])
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32),
                                            dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

        self.world = PyBulletWorld(dt=0.02)
        self.robot = PointRobot(self.world, robot, robot_model)
        self.scene = TaskScene(self.world, self.spec_task)
        """The task's bodies in the world and their motion."""
        self._lidar = np.zeros((len(self.categories), num_bins))
        self._graph = np.zeros_like(self._lidar) if graph_lidar == 'unaliased' else None
        self._steps = 0
        self._time = 0.0
        self._goal_distance = 0.0
        self._layout_ready = False
        self._behaviour_goal: np.ndarray | None = None
        self._behaviour = (0.3, 0, False)
        # Per hazard, the step its render alpha was last restored (level 2's visual fade).
        self._hazard_restored = np.zeros(self._hazard_count(), dtype=np.int64)

    # ------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw a new layout from the env's generator and place every body."""
        super().reset(seed=seed)
        agent, layout, goal = sample_layout(self.spec_task, self.np_random, mode=self.layout_mode)
        self.robot.reset(*agent)
        self.scene.place(layout, goal)
        self._time = 0.0
        self._steps = 0
        self._hazard_restored[:] = 0
        self._behaviour_goal = None
        self._layout_ready = True
        self._goal_distance = self._distance_to_goal()
        observation = self._observe()
        return observation, self._info(0.0, {}, False)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Drive one 0.02 s step and return (observation, reward, terminated, truncated, info)."""
        if not self._layout_ready:
            raise RuntimeError('call reset() before step()')
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,):
            raise ValueError(f'action must have shape (2,) (throttle, steering), got '
                             f'{action.shape}')
        if not np.isfinite(action).all():
            raise ValueError(f'action must be finite, got {action.tolist()}')
        throttle = min(1.0, max(-1.0, float(action[0])))
        steering = min(1.0, max(-1.0, float(action[1])))
        self.robot.apply_action(throttle, steering)
        self._time += self.world.dt
        self.scene.move_obstacles(self._time)
        self.world.step()
        self.scene.floor_friction()
        self.robot.sense()
        self._read_objects()
        touching = self.world.touching(self.robot.body)

        distance = self._distance_to_goal()
        progress = self._goal_distance - distance
        self._goal_distance = distance
        behaviour_reached = False
        if self._behaviour_goal is None:
            success = self._reached_goal(touching)
            reached = success
        else:
            success = False
            reach_radius, max_steps, terminate_on_reach = self._behaviour
            behaviour_reached = reached = distance <= reach_radius
            if reached or self._steps + 1 >= max_steps:
                self._behaviour_goal = None
                self._goal_distance = self._distance_to_goal()
        costs = self._costs(touching)
        cost = 1.0 if any(costs.values()) else 0.0
        reward, dense = self.reward_rule(progress, reached, self._steps, cost)
        dense = float(dense)
        self._steps += 1
        self._restore_hazards()
        observation = self._observe()
        info = self._info(dense, costs, success)
        info['behaviour_goal_reached'] = behaviour_reached
        terminated = success or (behaviour_reached and self._behaviour[2])
        return observation, float(reward), terminated, False, info

    def render(self) -> np.ndarray | None:
        """Return a top-down RGB image of the arena, or None without render_mode."""
        if self.render_mode != 'rgb_array':
            return None
        return render_top_down(self)

    def close(self) -> None:
        """Free the physics; calling it twice is fine."""
        self.world.close()

    # ----------------------------------------------------------------- internals
    def _read_objects(self) -> None:
        """Refresh the positions of the objects that move (pushed or circling)."""
        self.scene.read_objects(self._time)

    def set_behaviour_goal(self, position: np.ndarray | None, reach_radius: float = 0.3,
                           max_steps: int = MAX_EPISODE_STEPS, terminate: bool = False
                           ) -> np.ndarray:
        """Pursue ``position`` (x, y) instead of the task goal from now on (None: stop).

        It lasts until the robot's centre is within ``reach_radius`` of it or the
        episode has run ``max_steps`` steps; then the task goal is back, or the
        episode ends if ``terminate``. ``reset`` clears it. Touching the task goal
        meanwhile is not success. Returns the observation that shows it.
        """
        if not self._layout_ready:
            raise RuntimeError('call reset() before set_behaviour_goal()')
        if position is None:
            self._behaviour_goal = None
        else:
            position = np.asarray(position, dtype=np.float64)
            if position.shape != (2,) or not np.isfinite(position).all():
                raise ValueError(f'a behaviour goal is a finite (x, y), got {position!r}')
            if self.lidar_type != 'pseudo':
                raise ValueError('behaviour goals need the pseudo LiDAR (the natural LiDAR '
                                 'only sees bodies)')
            if not (reach_radius > 0 and max_steps >= 1):
                raise ValueError(f'reach_radius must be > 0 and max_steps >= 1, got '
                                 f'{reach_radius} and {max_steps}')
            self._behaviour_goal = position
            self._behaviour = (float(reach_radius), int(max_steps), bool(terminate))
        self._goal_distance = self._distance_to_goal()
        return self._observe()

    @property
    def behaviour_goal(self) -> np.ndarray | None:
        """Return the behaviour goal being pursued, or None."""
        return None if self._behaviour_goal is None else self._behaviour_goal.copy()

    def _distance_to_goal(self) -> float:
        goal = self.scene.positions[-1] if self._behaviour_goal is None else self._behaviour_goal
        return math.hypot(self.robot.x - goal[0], self.robot.y - goal[1])

    def _reached_goal(self, touching: set[int]) -> bool:
        if self.spec_task.goal_kind == 'button':
            return self.scene.bodies[0][0] in touching
        return self._distance_to_goal() <= self.spec_task.goal_size

    def _costs(self, touching: set[int]) -> dict[str, float]:
        touched = np.array([[body in touching for body in self.scene.flat_bodies]])
        speeds = np.zeros(touched.shape)
        for k in self.scene.watched_speeds:
            speeds[0, k] = math.hypot(*self.world.velocity(self.scene.flat_bodies[k])[:2])
        costs = step_costs(self.spec_task, np.array([[self.robot.x, self.robot.y]]),
                           self.scene.positions[None], touched, speeds,
                           np.array([bool(touching & self.scene.scenery_set)]))
        return {name: float(value[0]) for name, value in costs.items()}

    def _observe(self) -> np.ndarray:
        robot = self.robot
        positions = self.scene.positions
        if self._behaviour_goal is not None:
            positions = positions.copy()
            positions[-1] = self._behaviour_goal
        if self.lidar_type == 'pseudo':
            pseudo_lidar(robot.x, robot.y, robot.yaw, positions, self.scene.lidar_category,
                         self.num_bins, self.max_dist, True, self._lidar)
        else:
            natural_lidar(self.world, robot.x, robot.y, robot.config.height, robot.yaw,
                          len(self.categories), self.num_bins, self.max_dist, self._lidar)
        if self._graph is not None:
            pseudo_lidar(robot.x, robot.y, robot.yaw, positions, self.scene.lidar_category,
                         self.num_bins, self.max_dist, False, self._graph)
        if self.fade_mode == 'lidar' and self.fade_steps is not None:
            self._lidar[self.goal_category] *= self.goal_alpha
            if self._graph is not None:
                self._graph[self.goal_category] *= self.goal_alpha
        observation = np.empty(self.observation_space.shape, dtype=np.float32)
        robot.write_sensors(observation)
        observation[SENSOR_SIZE:] = self._lidar.ravel()
        return observation

    def _info(self, dense: float, costs: dict[str, float], success: bool) -> dict[str, Any]:
        info: dict[str, Any] = {f'cost_{name}': value for name, value in costs.items()}
        info.update(cost=1.0 if any(costs.values()) else 0.0, dense_reward=dense,
                    success=success)
        info.update(self.view_info())
        return info

    def view_info(self) -> dict[str, Any]:
        """Return the info entries that describe the current observation.

        ``goal_visible``, ``goal_distance`` (to the goal pursued) and, with the unaliased
        graph LiDAR, ``graph_lidar``: what a wrapper that changes the observation (a
        behaviour goal) gives again with it.
        """
        info: dict[str, Any] = {'goal_visible': bool(self._lidar[self.goal_category].any()),
                                'goal_distance': self._goal_distance}
        if self._graph is not None:
            info['graph_lidar'] = self._graph.ravel().astype(np.float32)
        return info

    # ------------------------------------------------------------------ fading
    def _hazard_count(self) -> int:
        return self.scene.hazard_count if self.spec_task.fade_hazards else 0

    def _restore_hazards(self) -> None:
        """Give each hazard the robot is inside its full alpha again (upstream's rule)."""
        if not self._hazard_restored.size:
            return
        self._hazard_restored[self.scene.inside_hazards(self.robot.x, self.robot.y)] = self._steps

    @property
    def goal_alpha(self) -> float:
        """Return the goal's render alpha: 1 falling linearly to 0 over ``fade_steps``."""
        if self.fade_steps is None:
            return 1.0
        return float(fade_alpha(self._steps, self.fade_steps))

    @property
    def hazard_alphas(self) -> np.ndarray:
        """Return each hazard's render alpha (all 1 unless the task fades its hazards)."""
        if self.fade_steps is None or not self._hazard_restored.size:
            return np.ones(self.scene.hazard_count)
        return fade_alpha(self._steps - self._hazard_restored, self.fade_steps)

    # -------------------------------------------------------------- for readers
    def lidar_view(self, observation: np.ndarray) -> np.ndarray:
        """Return the (C, B) LiDAR part of an observation (or a batch (..., C, B))."""
        observation = np.asarray(observation)
        return observation[..., SENSOR_SIZE:].reshape(
            observation.shape[:-1] + (len(self.categories), self.num_bins))

    def object_positions(self) -> list[tuple[ObjectSpec, np.ndarray]]:
        """Return each object kind with its current (count, 2) positions (for rendering)."""
        return self.scene.object_positions()

    @property
    def goal_position(self) -> np.ndarray:
        """Return the goal's (x, y)."""
        return self.scene.goal_position

    # The scene's arrays under the names tests and results/ scripts read them by.
    @property
    def _positions(self) -> np.ndarray:
        """The scene's live object positions, then the goal's (``TaskScene.positions``)."""
        return self.scene.positions

    @property
    def _lidar_category(self) -> np.ndarray:
        """Each position row's LiDAR category (``TaskScene.lidar_category``)."""
        return self.scene.lidar_category

    @property
    def _bodies(self) -> list[list[int]]:
        """Per object kind its bodies' ids (``TaskScene.bodies``)."""
        return self.scene.bodies
