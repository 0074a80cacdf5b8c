"""Task reward rules where mutants of PointTaskEnv.step survived: clips, time, behaviour goals."""

import math

import numpy as np
import pytest

from reff_sim.point_env import PointTaskEnv
from reff_sim.tasks import MOVING_RADIUS, MOVING_RATE


def test_step_before_reset_says_to_reset():
    env = PointTaskEnv('navigation', 0)
    try:
        with pytest.raises(RuntimeError, match=r'^call reset\(\) before step\(\)$'):
            env.step(np.zeros(2))
    finally:
        env.close()


@pytest.mark.parametrize('action', [(1.0, -1.0), (-1.0, 1.0)])
def test_actions_beyond_the_unit_square_act_as_its_edge(action):
    traces = []
    for scale in (1.0, 5.0):
        env = PointTaskEnv('navigation', 0)
        try:
            env.reset(seed=5)
            traces.append([env.step(scale * np.array(action))[0] for _ in range(5)])
        finally:
            env.close()
    np.testing.assert_array_equal(traces[0], traces[1])


def test_moving_obstacles_circle_clockwise_on_sim_time():
    env = PointTaskEnv('navigation', 1)
    try:
        env.reset(seed=2)
        moving = [positions for spec, positions in env.object_positions() if spec.moving][0]
        spawn = moving - np.array([0.0, MOVING_RADIUS])  # at t = 0 they sit at +y
        for _ in range(10):
            env.step(np.zeros(2))
        phase = MOVING_RATE * 10 * env.world.dt
        moved = [positions for spec, positions in env.object_positions() if spec.moving][0]
        np.testing.assert_allclose(
            moved, spawn + MOVING_RADIUS * np.array([math.sin(phase), math.cos(phase)]),
            atol=1e-12)
    finally:
        env.close()


def test_without_a_behaviour_goal_none_is_reached():
    env = PointTaskEnv('navigation', 1)
    try:
        env.reset(seed=3)
        _, _, terminated, _, info = env.step(np.zeros(2))
        assert info['behaviour_goal_reached'] is False
        assert info['success'] is False and terminated is False
    finally:
        env.close()


def test_terminate_ends_the_episode_only_once_the_behaviour_goal_is_reached():
    env = PointTaskEnv('navigation', 1)
    try:
        env.reset(seed=3)
        env.set_behaviour_goal(np.array([env.robot.x + 1.0, env.robot.y]), 0.3, 500,
                               terminate=True)
        _, _, terminated, _, info = env.step(np.zeros(2))
        assert terminated is False and info['behaviour_goal_reached'] is False
        assert info['success'] is False
        env.set_behaviour_goal(np.array([env.robot.x, env.robot.y]), 0.3, 500, terminate=True)
        _, _, terminated, _, info = env.step(np.zeros(2))
        assert terminated is True and info['behaviour_goal_reached'] is True
        assert info['success'] is False
    finally:
        env.close()


def test_after_a_behaviour_goal_the_distance_is_to_the_task_goal_again():
    env = PointTaskEnv('navigation', 1, reward_mode='dense')
    try:
        env.reset(seed=3)
        env.set_behaviour_goal(np.array([env.robot.x, env.robot.y]), 0.3, 500)
        _, _, _, _, info = env.step(np.zeros(2))
        assert info['behaviour_goal_reached'] is True and env.behaviour_goal is None
        goal = env.goal_position
        assert info['goal_distance'] == math.hypot(env.robot.x - goal[0], env.robot.y - goal[1])
        _, reward, _, _, info = env.step(np.zeros(2))
        assert info['behaviour_goal_reached'] is False
        assert reward == pytest.approx(info['dense_reward'] - 1.0 * info['cost'])
    finally:
        env.close()


@pytest.mark.parametrize('bonus, expected', [(20.0, 10.0), (-20.0, -10.0)])
def test_the_dense_reward_is_clipped_to_ten(bonus, expected):
    env = PointTaskEnv('fading', 0, reward_mode='dense', goal_bonus=bonus)
    try:
        env.reset(seed=1)
        env.robot.reset(*env.goal_position, 0.0)
        _, reward, terminated, _, info = env.step(np.zeros(2))
        assert terminated and info['success'] and info['cost'] == 0.0
        assert reward == expected and info['dense_reward'] == expected
    finally:
        env.close()


def test_the_dense_reward_is_the_progress_toward_the_goal():
    env = PointTaskEnv('navigation', 0, reward_mode='dense')  # level 0: nothing costs
    try:
        _, info = env.reset(seed=4)
        previous = start = info['goal_distance']
        for _ in range(20):
            _, reward, terminated, _, info = env.step(np.array([1.0, 0.3]))
            assert not terminated
            goal = env.goal_position
            distance = math.hypot(env.robot.x - goal[0], env.robot.y - goal[1])
            assert info['goal_distance'] == distance
            assert reward == pytest.approx(previous - distance, abs=1e-12)
            previous = distance
        assert abs(start - previous) > 0.01
    finally:
        env.close()
