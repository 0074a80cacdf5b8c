"""
Env wrappers for the baselines that work over achieved goals (AIM, MEGA, GCPO).

``PositionInfo`` adds the robot's (x, y) and the pursued goal's (x, y) to every
``info``; ``BehaviourGoalWrapper`` asks a goal source at each reset whether this
episode starts with a behaviour goal and sets it on the env.
"""

from typing import Any

import gymnasium
import numpy as np


class PositionInfo(gymnasium.Wrapper):
    """Add ``info['position']`` (robot) and ``info['goal_position']`` (goal pursued)."""

    def _add(self, info: dict[str, Any]) -> dict[str, Any]:
        env = self.env.unwrapped
        behaviour = env.behaviour_goal
        info['position'] = np.array([env.robot.x, env.robot.y])
        info['goal_position'] = env.goal_position if behaviour is None else behaviour
        return info

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset and add the positions."""
        observation, info = self.env.reset(**kwargs)
        return observation, self._add(info)

    def step(self, action: np.ndarray) -> tuple:
        """Step and add the positions."""
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, self._add(info)


class BehaviourGoalWrapper(gymnasium.Wrapper):
    """At each reset, set the behaviour goal that ``source.choose(robot_xy)`` returns."""

    def __init__(self, env: gymnasium.Env, source: object) -> None:
        """Wrap ``env``; ``source.choose(robot_xy)`` gives a BehaviourGoal or None."""
        super().__init__(env)
        self.source = source

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset, then maybe replace the task goal for a while (the observation shows it)."""
        observation, info = self.env.reset(**kwargs)
        robot = self.env.unwrapped.robot
        goal = self.source.choose(np.array([robot.x, robot.y]))
        info['behaviour_goal'] = goal is not None
        if goal is not None:
            observation = self.env.unwrapped.set_behaviour_goal(
                goal.position, goal.reach_radius, goal.max_steps, goal.terminate)
            # The info describes the observation returned: the behaviour goal's.
            info.update(self.env.unwrapped.view_info())
        return observation, info
