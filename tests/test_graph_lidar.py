"""The un-aliased graph option: R_eff from un-aliased readings, the policy's LiDAR unchanged."""

import gymnasium
import numpy as np
import pytest

from reff_policy.config import TrainConfig
from reff_policy.train import make_envs
from reff_reward.intrinsic_reward import RewardWeights
from reff_sim.intrinsic_reward_wrapper import (
    EffectiveResistanceRewardVectorWrapper, EffectiveResistanceRewardWrapper, reward_for)
from reff_sim.lidar import pseudo_lidar
from reff_sim.point_env import PointTaskEnv, SENSOR_SIZE


def drive(env: gymnasium.Env, steps: int, seed: int) -> list[tuple[np.ndarray, dict]]:
    rng = np.random.default_rng(seed)
    observation, info = env.reset(seed=seed)
    seen = [(observation, info)]
    for _ in range(steps):
        observation, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2))
        seen.append((observation, info))
        if terminated or truncated:
            break
    return seen


def test_the_graph_lidar_is_the_pseudo_lidar_without_aliasing_and_the_policy_sees_upstreams():
    plain, unaliased = PointTaskEnv('navigation', 1), PointTaskEnv(
        'navigation', 1, graph_lidar='unaliased')
    shape = (len(unaliased.categories), 32)
    rng = np.random.default_rng(3)
    obs_a, info_a = plain.reset(seed=3)
    obs_b, info_b = unaliased.reset(seed=3)
    second_bins = 0
    for _ in range(60):
        # The policy's observation is exactly the default env's.
        np.testing.assert_array_equal(obs_a, obs_b)
        assert 'graph_lidar' not in info_a
        graph = info_b['graph_lidar']
        assert graph.shape == (shape[0] * 32,) and graph.dtype == np.float32
        # It is upstream's formula with aliasing off, at the robot's pose now.
        robot = unaliased.robot
        expected = np.zeros(shape)
        pseudo_lidar(robot.x, robot.y, robot.yaw, unaliased._positions,
                     unaliased._lidar_category, 32, 3.0, False, expected)
        np.testing.assert_array_equal(graph, expected.ravel().astype(np.float32))
        # Each object lights one bin, its primary one, which the aliased LiDAR lights as
        # much or more (a neighbour's alias may be stronger there).
        seen = obs_b[SENSOR_SIZE:]
        lit = graph > 0
        assert (seen[lit] >= graph[lit]).all()
        second_bins += int(((seen > 0) & ~lit).sum())
        action = rng.uniform(-1, 1, 2)
        obs_a, _, _, _, info_a = plain.step(action)
        obs_b, _, _, _, info_b = unaliased.step(action)
    assert second_bins > 0, 'aliasing never lit a neighbouring bin'


def test_the_graph_lidar_fades_with_the_lidar_fade():
    env = PointTaskEnv('fading', 1, fade_mode='lidar', graph_lidar='unaliased')
    seen = drive(env, 160, 5)
    goal = env.goal_category
    late = [i['graph_lidar'].reshape(len(env.categories), 32)[goal] for _, i in seen[151:]]
    assert late and all((g == 0).all() for g in late)


def test_bad_graph_lidar_values_are_refused():
    with pytest.raises(ValueError, match='unknown graph_lidar'):
        PointTaskEnv('navigation', 1, graph_lidar='clean')
    with pytest.raises(ValueError, match="needs lidar_type 'pseudo'"):
        PointTaskEnv('navigation', 1, lidar_type='natural', graph_lidar='unaliased')
    with pytest.raises(ValueError, match="graph_lidar must be 'observed' or 'unaliased'"):
        TrainConfig(graph_lidar='clean')
    assert TrainConfig().graph_lidar == 'observed'


def test_the_wrappers_build_their_graph_from_the_graph_lidar_across_episode_ends():
    # Two envs, 7-step episodes, same-step autoreset as training uses: every r_int, also the
    # last step's (from final_info), is the reward core's on the un-aliased readings.
    def make() -> gymnasium.Env:
        return gymnasium.make('reff/Navigation1-v0', max_episode_steps=7,
                              graph_lidar='unaliased')

    mode = gymnasium.vector.AutoresetMode.SAME_STEP
    wrapped = EffectiveResistanceRewardVectorWrapper(
        gymnasium.vector.SyncVectorEnv([make, make], autoreset_mode=mode))
    bare = gymnasium.vector.SyncVectorEnv([make, make], autoreset_mode=mode)
    env = bare.envs[0].unwrapped
    core = reward_for(env.categories, env.bearings, env.max_dist, 2, RewardWeights(), 0.1,
                      False)
    shape = (2, len(env.categories), 32)
    _, info = wrapped.reset(seed=11)
    _, bare_info = bare.reset(seed=11)
    first = core.reset(bare_info['graph_lidar'].astype(np.float64).reshape(shape))
    np.testing.assert_array_equal(info['r_eff'], first.resistance)
    rng = np.random.default_rng(0)
    aliased_differs, ends = False, 0
    for _ in range(20):
        actions = rng.uniform(-1, 1, (2, 2))
        observations, rewards, terminated, truncated, info = wrapped.step(actions)
        _, r_ext, _, _, bare_info = bare.step(actions)
        graph = bare_info['graph_lidar'].astype(np.float64).reshape(shape)
        ended = terminated | truncated
        ends += int(ended.sum())
        last = graph.copy()
        for k in np.flatnonzero(ended):
            last[k] = bare_info['final_info']['graph_lidar'][k].reshape(shape[1:])
        expected = core.step(last, r_ext)
        core.reset(graph, mask=ended)
        np.testing.assert_array_equal(info['r_int'], expected.intrinsic)
        np.testing.assert_array_equal(rewards, expected.total)
        observed = observations[:, SENSOR_SIZE:].astype(np.float64).reshape(shape)
        aliased_differs |= not np.array_equal(observed, graph)
    assert aliased_differs
    assert ends >= 4  # two episode ends per env were crossed


def test_the_single_env_wrapper_and_the_trainer_use_it_too():
    env = EffectiveResistanceRewardWrapper(PointTaskEnv('navigation', 1, graph_lidar='unaliased'))
    core = reward_for(env.unwrapped.categories, env.unwrapped.bearings, 3.0, 1, RewardWeights(),
                      0.1, False)
    _, info = env.reset(seed=2)
    shape = (1, len(env.unwrapped.categories), 32)
    assert info['r_eff'] == core.reset(info['graph_lidar'].astype(np.float64).reshape(
        shape)).resistance[0]
    _, _, _, _, info = env.step(np.array([0.5, 0.5]))
    assert info['r_int'] == core.step(info['graph_lidar'].astype(np.float64).reshape(
        shape), np.array([info['r_ext']])).intrinsic[0]
    envs = make_envs(TrainConfig(method='reff', num_envs=2, graph_lidar='unaliased'))
    assert envs.env.get_attr('graph_lidar') == ('unaliased', 'unaliased')
    envs.close()
