"""The effective-resistance reward wrappers, single and vectorized, on the real envs."""

import gymnasium
import numpy as np
import pytest

from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.graph import GraphConfig
import reff_sim  # noqa: F401
from reff_sim.intrinsic_reward_wrapper import (
    EffectiveResistanceRewardVectorWrapper, EffectiveResistanceRewardWrapper)


def actions(seed, count):
    return np.random.default_rng(seed).uniform(-1, 1, (count, 2)).astype(np.float32)


def test_wrapper_adds_alpha_times_r_int_from_the_lidar():
    env = EffectiveResistanceRewardWrapper(gymnasium.make('reff/Navigation1-v0'))
    base = env.unwrapped
    reference = EffectiveResistanceReward(
        RewardConfig(base.categories, graph=GraphConfig(max_dist=base.max_dist)),
        bearings=base.bearings)
    observation, info = env.reset(seed=3)
    reference.reset(base.lidar_view(observation)[None].astype(np.float64))
    for action in actions(3, 300):
        observation, reward, terminated, truncated, info = env.step(action)
        expected = reference.step(base.lidar_view(observation)[None].astype(np.float64))
        assert info['r_int'] == pytest.approx(expected.intrinsic[0], abs=1e-12)
        assert reward == pytest.approx(info['r_ext'] + 10.0 * info['r_int'])
        assert np.isfinite(reward)
        if terminated or truncated:
            break
    env.close()


def test_vector_wrapper_matches_single_env_wrappers_across_autoresets():
    seeds = [1, 2]
    make = [lambda: gymnasium.make('reff/Fading0-v0', max_episode_steps=40) for _ in seeds]
    vector = EffectiveResistanceRewardVectorWrapper(gymnasium.vector.SyncVectorEnv(make))
    singles = [EffectiveResistanceRewardWrapper(gymnasium.make('reff/Fading0-v0',
                                                               max_episode_steps=40))
               for _ in seeds]
    vector.reset(seed=seeds)
    for single, seed in zip(singles, seeds):
        single.reset(seed=seed)
    plan = actions(9, 100)
    restarting = [False, False]
    for action in plan:
        _, rewards, terminated, truncated, info = vector.step(np.stack([action, action]))
        for k, single in enumerate(singles):
            if restarting[k]:
                # Next-step autoreset: this step only starts a new episode.
                single.reset()
                assert info['r_int'][k] == 0.0 and rewards[k] == 0.0
                restarting[k] = False
                continue
            _, reward, done, cut, single_info = single.step(action)
            assert rewards[k] == pytest.approx(reward)
            assert info['r_int'][k] == pytest.approx(single_info['r_int'])
            restarting[k] = done or cut
            assert restarting[k] == bool(terminated[k] or truncated[k])
    vector.close()


def test_vector_wrapper_same_step_autoreset_uses_the_final_observation():
    seeds = [4, 5]
    make = [lambda: gymnasium.make('reff/Fading0-v0', max_episode_steps=30) for _ in seeds]
    vector = EffectiveResistanceRewardVectorWrapper(gymnasium.vector.SyncVectorEnv(
        make, autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP))
    singles = [EffectiveResistanceRewardWrapper(gymnasium.make('reff/Fading0-v0',
                                                               max_episode_steps=30))
               for _ in seeds]
    vector.reset(seed=seeds)
    for single, seed in zip(singles, seeds):
        single.reset(seed=seed)
    for action in actions(2, 75):
        _, rewards, terminated, truncated, info = vector.step(np.stack([action, action]))
        for k, single in enumerate(singles):
            _, reward, done, cut, single_info = single.step(action)
            assert rewards[k] == pytest.approx(reward)
            assert info['r_int'][k] == pytest.approx(single_info['r_int'])
            if done or cut:
                single.reset()
    vector.close()
