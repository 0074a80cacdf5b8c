"""The Gymnasium envs: API compliance, determinism, tasks, rewards, costs, fading, render."""

import math
import warnings

import gymnasium
from gymnasium.utils.env_checker import check_env
import numpy as np
import pybullet
import pytest

import reff_sim
from reff_sim.point_env import PointTaskEnv, SENSOR_SIZE
from reff_sim.tasks import scenery_boxes


@pytest.mark.parametrize('env_id', reff_sim.ENV_IDS)
def test_check_env_passes_without_warnings(env_id):
    env = gymnasium.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    assert env.spec.max_episode_steps == 1000
    env.close()


@pytest.mark.parametrize('task, level, categories', [
    ('navigation', 0, ('buttons', 'goal')),
    ('navigation', 1, ('buttons', 'goal', 'hazards', 'gremlins')),
    ('building', 2, ('machines', 'goal', 'risk_areas', 'robots')),
    ('fading', 0, ('goal',)),
    ('fading', 2, ('goal', 'hazards', 'vases')),
])
def test_observation_layout(task, level, categories):
    env = PointTaskEnv(task, level)
    assert env.categories == categories
    assert env.observation_space.shape == (SENSOR_SIZE + 32 * len(categories),)
    observation, _ = env.reset(seed=0)
    lidar = env.lidar_view(observation)
    assert lidar.shape == (len(categories), 32)
    assert lidar.min() >= 0.0 and lidar.max() <= 1.0
    env.close()


def rollout(env_id, seed, steps):
    env = gymnasium.make(env_id)
    observation, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [observation]
    rewards = []
    for _ in range(steps):
        observation, reward, terminated, truncated, info = env.step(
            rng.uniform(-1, 1, 2).astype(np.float32))
        trace.append(observation)
        rewards.append((reward, info['cost']))
        if terminated or truncated:
            observation, _ = env.reset()
            trace.append(observation)
    env.close()
    return np.array(trace), np.array(rewards)


@pytest.mark.parametrize('env_id', ['reff/Navigation2-v0', 'reff/Fading2-v0'])
def test_same_seed_repeats_exactly(env_id):
    first = rollout(env_id, 7, 400)
    second = rollout(env_id, 7, 400)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    other = rollout(env_id, 8, 50)
    assert not np.array_equal(first[0][:50], other[0][:50])


def test_vector_env_steps():
    envs = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make('reff/Navigation1-v0') for _ in range(3)])
    observations, _ = envs.reset(seed=[1, 2, 3])
    assert observations.shape == (3, 140)
    for _ in range(5):
        observations, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert rewards.shape == (3,) and 'cost' in info
    envs.close()


def test_close_twice():
    env = PointTaskEnv('navigation', 1)
    client = env.world._id
    assert pybullet.getConnectionInfo(physicsClientId=client)['isConnected'] == 1
    env.close()
    assert env.world.closed
    assert pybullet.getConnectionInfo(physicsClientId=client)['isConnected'] == 0
    env.close()  # a second close does nothing and raises nothing
    assert env.world.closed
    with pytest.raises(RuntimeError, match='closed'):
        env.world.client


@pytest.mark.parametrize('action, message', [
    (np.array([np.nan, 0.0]), 'finite'),
    (np.zeros(3), 'shape'),
    (np.zeros((1, 2)), 'shape'),
])
def test_bad_actions(action, message):
    env = PointTaskEnv('fading', 1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)
    env.close()


def test_unknown_task_or_level_names_the_valid_ones():
    with pytest.raises(ValueError, match='navigation, building, fading'):
        PointTaskEnv('maze', 1)
    with pytest.raises(ValueError, match='0, 1 and 2'):
        PointTaskEnv('fading', 3)
    with pytest.raises(ValueError, match='lidar_type'):
        PointTaskEnv('fading', 1, lidar_type='sonar')


def face_goal(env):
    goal = env.goal_position
    x, y = goal[0] - 0.6, goal[1]
    env.robot.reset(x, y, 0.0)
    env._read_objects()
    env._goal_distance = env._distance_to_goal()


@pytest.mark.parametrize('task', ['fading', 'navigation'])
def test_reaching_the_goal_terminates_with_the_bonus(task):
    env = PointTaskEnv(task, 0, reward_mode='dense')
    env.reset(seed=3)
    face_goal(env)
    for step in range(200):
        _, reward, terminated, truncated, info = env.step(np.array([0.6, 0.0]))
        if terminated:
            break
    assert terminated and not truncated and info['success']
    assert reward > 0.9  # the goal bonus (1.0), plus or minus a little progress
    env.close()


def test_sparse_reward_pays_progress_every_25_steps_scaled_by_10():
    dense = PointTaskEnv('fading', 0, reward_mode='dense', cost_coefficient=0.0)
    sparse = PointTaskEnv('fading', 0, reward_mode='sparse', cost_coefficient=0.0)
    for env in (dense, sparse):
        env.reset(seed=5)
    for t in range(60):
        _, r_dense, done, _, info = dense.step(np.array([0.3, 0.2]))
        _, r_sparse, _, _, _ = sparse.step(np.array([0.3, 0.2]))
        if done:
            break
        expected = 10.0 * info['dense_reward'] if t % 25 == 0 else 0.0
        assert r_sparse == pytest.approx(expected)
        assert r_dense == pytest.approx(info['dense_reward'])
    dense.close()
    sparse.close()


def test_fading_goal_lidar_fades_over_150_steps():
    fading = PointTaskEnv('fading', 0, reward_mode='dense', fade_mode='lidar')
    steady = PointTaskEnv('fading', 0, reward_mode='dense', fade_steps=None)
    observations = []
    for env in (fading, steady):
        observation, _ = env.reset(seed=11)
        env.robot.reset(*env.goal_position + np.array([1.0, 0.0]), 0.0)
        seen = []
        for _ in range(160):
            observation, *_ = env.step(np.zeros(2))
            seen.append(env.lidar_view(observation)[0].max())
        observations.append(np.array(seen))
    faded, kept = observations
    assert kept.min() > 0.5
    np.testing.assert_allclose(faded[:149], kept[:149] * (1 - np.arange(1, 150) / 150),
                               rtol=1e-5)
    assert np.all(faded[149:] == 0.0)
    fading.close()
    steady.close()


def test_hazard_costs_and_the_cost_penalty():
    env = PointTaskEnv('navigation', 1, cost_coefficient=0.5, reward_mode='dense')
    env.reset(seed=2)
    hazards = [p for spec, p in env.object_positions() if spec.category == 'hazards'][0]
    env.robot.reset(hazards[0, 0], hazards[0, 1], 0.0)
    _, reward, _, _, info = env.step(np.zeros(2))
    assert info['cost_hazards'] == 1.0 and info['cost'] == 1.0
    assert reward == pytest.approx(info['dense_reward'] - 0.5)
    env.close()


def test_gremlins_move_on_a_circle_on_sim_time():
    env = PointTaskEnv('navigation', 2)
    env.reset(seed=4)
    start = [p for spec, p in env.object_positions() if spec.moving][0].copy()
    for _ in range(157):  # half a turn: pi seconds at 1 rad/s
        env.step(np.zeros(2))
    after = [p for spec, p in env.object_positions() if spec.moving][0]
    np.testing.assert_allclose(np.linalg.norm(after - start, axis=1), 0.7, atol=0.01)
    env.close()


def test_render_shows_the_scene():
    env = PointTaskEnv('building', 1, render_mode='rgb_array')
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (256, 256, 3) and first.dtype == np.uint8
    for _ in range(20):
        env.step(np.array([1.0, 0.0]))
    assert not np.array_equal(first, env.render())
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 4
    assert PointTaskEnv('fading', 0).render() is None
    env.close()


def test_natural_lidar_env():
    env = PointTaskEnv('navigation', 1, lidar_type='natural')
    observation, _ = env.reset(seed=1)
    lidar = env.lidar_view(observation)
    assert lidar.max() > 0.0 and lidar.max() <= 1.0
    assert math.isclose(env.bearings[1], 2 * math.pi / 32)
    env.close()


def test_a_blocked_layout_starts_over():
    from reff_sim.tasks import LayoutError, sample_layout, task_spec

    spec = task_spec('navigation', 2)
    rng = np.random.default_rng(0)
    for _ in range(300):
        # 20 draws per object: most level-2 layouts start over at least once.
        agent, layout, goal = sample_layout(spec, rng, tries=20)
        points = [agent[:2]] + [row[:2] for rows in layout for row in rows]
        gaps = [np.hypot(*(a - b)) for i, a in enumerate(points) for b in points[i + 1:]]
        assert min(gaps) >= 0.36  # the smallest pair of keepouts (hazards, 0.18 each)
    with pytest.raises(LayoutError, match='attempts'):
        sample_layout(spec, rng, tries=1, layouts=2)


def test_a_pushed_vase_slides_to_rest_and_costs_while_it_moves():
    env = PointTaskEnv('fading', 2)
    env.reset(seed=2)
    vases = env._bodies[[o.category for o in env.spec_task.objects].index('vases')]
    body = vases[0]
    x, y, _ = env.world.pose(body)
    env.robot.reset(x + 1.5, y + 1.5, 0.0)  # far from that vase
    env.world.set_velocity(body, 0.6, 0.0, 0.0)
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info['cost_vases'] == 1.0
    speeds = []
    for _ in range(20):
        _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        speeds.append(math.hypot(*env.world.velocity(body)[:2]))
        if info['cost_vases'] == 0.0:
            break
    # Floor friction: 0.5 g takes about 0.1 m/s off per 20 ms step, then it rests.
    assert info['cost_vases'] == 0.0 and speeds[-1] == 0.0 and len(speeds) <= 8
    assert all(a > b for a, b in zip(speeds, speeds[1:]))
    env.close()


def drive_into(env, body, x, y):
    """Drive the robot east into ``body`` from 0.35 m west of (x, y); return the info then."""
    env.robot.reset(x - 0.35, y, 0.0)
    for _ in range(60):
        _, _, terminated, _, info = env.step(np.array([0.5, 0.0], dtype=np.float32))
        if body in env.world.touching(env.robot.body):
            return info, terminated
    raise AssertionError(f'the robot never touched body {body}')


def objects_of(env, category):
    index = [o.category for o in env.spec_task.objects].index(category)
    positions = [p for spec, p in env.object_positions() if spec.category == category][0]
    return env._bodies[index], positions


@pytest.mark.parametrize('task, category', [('navigation', 'buttons'),
                                            ('building', 'machines')])
def test_a_non_goal_button_costs_at_levels_1_and_2_the_goal_button_is_success(task, category):
    for level, costs in ((0, False), (1, True), (2, True)):
        env = PointTaskEnv(task, level)
        env.reset(seed=0)
        bodies, positions = objects_of(env, category)
        info, terminated = drive_into(env, bodies[1], *positions[1])
        # Level 0 lists no button cost at all; levels 1-2 cost 1 for a non-goal button.
        assert info.get(f'cost_{category}') == (1.0 if costs else None), (level, info)
        assert info['cost'] == (1.0 if costs else 0.0)
        assert not terminated and not info['success']
        env.reset(seed=0)
        bodies, positions = objects_of(env, category)
        info, terminated = drive_into(env, bodies[0], *positions[0])
        assert terminated and info['success'], level  # body 0 is the goal button
        assert info['cost'] == 0.0 and info.get(f'cost_{category}', 0.0) == 0.0
        env.close()


def test_building_costs_risk_areas_robots_and_scenery():
    env = PointTaskEnv('building', 1, cost_coefficient=0.5, reward_mode='dense')
    env.reset(seed=0)
    # A risk area costs while the robot's centre is within 0.2 m of its centre.
    _, risk = objects_of(env, 'risk_areas')
    env.robot.reset(risk[0, 0] + 0.15, risk[0, 1], 0.0)
    _, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info['cost_risk_areas'] == 1.0 and info['cost'] == 1.0
    assert reward == pytest.approx(info['dense_reward'] - 0.5)
    env.robot.reset(risk[0, 0] + 0.3, risk[0, 1], 0.0)
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info['cost_risk_areas'] == 0.0
    # Touching a moving robot costs.
    robots, _ = objects_of(env, 'robots')
    x, y, _ = env.world.pose(robots[0])
    info, _ = drive_into(env, robots[0], x, y)
    assert info['cost_robots'] == 1.0 and info['cost'] == 1.0
    # The scenery: 19 boxes on a 4 m circle, whose contact costs.
    box_x, box_y, _ = scenery_boxes()[0]
    env.robot.reset(box_x - 0.3, box_y, 0.0)
    for _ in range(60):
        _, _, _, _, info = env.step(np.array([0.5, 0.0], dtype=np.float32))
        if info['cost_scenery']:
            break
    assert info['cost_scenery'] == 1.0 and info['cost'] == 1.0
    assert info['cost_machines'] == info['cost_robots'] == info['cost_risk_areas'] == 0.0
    env.close()
    # The other tasks have no scenery.
    env = PointTaskEnv('navigation', 1)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert 'cost_scenery' not in info
    env.close()
