"""
Wrappers that add the effective-resistance intrinsic reward to the Point tasks.

The reward is r_total = r_ext + alpha * r_int (eq. 1), with r_int computed by the
reward core (:mod:`reff_reward.effective_resistance_reward`) from the
observation's LiDAR part only, as the paper does, or from ``info['graph_lidar']``
where the env puts one there (``graph_lidar='unaliased'``: the same LiDAR without
aliasing, ours). ``info`` gains ``r_ext``, ``r_int``, ``r_eff`` and ``kappa`` (0 unless
``compute_kappa``).

* :class:`EffectiveResistanceRewardWrapper` wraps one env.
* :class:`EffectiveResistanceRewardVectorWrapper` wraps a Gymnasium vector env and
  computes all environments' graphs in one batched call. It understands both
  autoreset modes: with next-step autoreset (Gymnasium's default) the step that
  returns a new episode's first observation primes that environment's reward
  state and gets r_int = 0; with same-step autoreset r_int of the last step comes
  from ``info['final_obs']`` and the returned first observation primes the state.
"""

from typing import Any

import gymnasium
import numpy as np

from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.graph import GraphConfig
from reff_reward.intrinsic_reward import RewardWeights
from reff_reward.reward_settings import DEFAULTS
from reff_sim.contract import SENSOR_SIZE


def reward_for(categories: tuple[str, ...], bearings: np.ndarray, max_dist: float,
               num_envs: int, weights: RewardWeights, tau: float,
               compute_kappa: bool, join_representatives: bool = True
               ) -> EffectiveResistanceReward:
    """Return the reward core set up for a Point task's LiDAR layout."""
    graph = GraphConfig(tau=tau, max_dist=max_dist, wrap=True,
                        join_representatives=join_representatives)
    config = RewardConfig(categories=categories, goal_category='goal', graph=graph,
                          weights=weights, compute_kappa=compute_kappa)
    return EffectiveResistanceReward(config, num_envs, bearings=bearings)


class EffectiveResistanceRewardWrapper(gymnasium.Wrapper):
    """Add alpha * r_int to one Point task's reward."""

    def __init__(self, env: gymnasium.Env, weights: RewardWeights = RewardWeights(),
                 tau: float = DEFAULTS.tau, compute_kappa: bool = False) -> None:
        """Wrap ``env`` (a PointTaskEnv, possibly inside other wrappers)."""
        super().__init__(env)
        base = env.unwrapped
        self._shape = (1, len(base.categories), base.num_bins)
        self.reward_core = reward_for(base.categories, base.bearings, base.max_dist, 1,
                                      weights, tau, compute_kappa)

    def _lidar(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        source = info['graph_lidar'] if 'graph_lidar' in info else observation[SENSOR_SIZE:]
        return np.asarray(source, dtype=np.float64).reshape(self._shape)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env and prime the reward with the first observation."""
        observation, info = self.env.reset(**kwargs)
        metrics = self.reward_core.reset(self._lidar(observation, info))
        info.update(r_eff=float(metrics.resistance[0]), kappa=float(metrics.kappa[0]))
        return observation, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step the env and return r_ext + alpha * r_int as the reward."""
        observation, reward, terminated, truncated, info = self.env.step(action)
        # From the observation itself (float32), as the vector wrapper and the nodes see it.
        intrinsic, total, resistance, kappa, _ = self.reward_core.step_one(
            self._lidar(observation, info)[0], reward)
        info.update(r_ext=reward, r_int=intrinsic, r_eff=resistance, kappa=kappa)
        return observation, total, terminated, truncated, info


class EffectiveResistanceRewardVectorWrapper(gymnasium.vector.VectorWrapper):
    """Add alpha * r_int to every sub-environment of a vector env, in one batch."""

    def __init__(self, env: gymnasium.vector.VectorEnv,
                 weights: RewardWeights = RewardWeights(), tau: float = DEFAULTS.tau,
                 compute_kappa: bool = False, join_representatives: bool = True) -> None:
        """Wrap a vector env of PointTaskEnvs (same task in every sub-env)."""
        super().__init__(env)
        categories = env.get_attr('categories')[0]
        num_bins = env.get_attr('num_bins')[0]
        self._shape = (env.num_envs, len(categories), num_bins)
        self.reward_core = reward_for(categories, env.get_attr('bearings')[0],
                                      env.get_attr('max_dist')[0], env.num_envs, weights, tau,
                                      compute_kappa, join_representatives)
        self._restarting = np.zeros(env.num_envs, dtype=bool)
        mode = env.metadata.get('autoreset_mode', gymnasium.vector.AutoresetMode.NEXT_STEP)
        self._same_step = mode == gymnasium.vector.AutoresetMode.SAME_STEP

    def _lidar(self, observations: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        observations = np.asarray(observations)
        source = (info['graph_lidar'] if 'graph_lidar' in info
                  else observations[:, SENSOR_SIZE:])
        return np.asarray(source, dtype=np.float64).reshape(
            (observations.shape[0],) + self._shape[1:])

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env and prime the reward."""
        observations, info = self.env.reset(**kwargs)
        metrics = self.reward_core.reset(self._lidar(observations, info))
        self._restarting[:] = False
        info = dict(info, r_eff=metrics.resistance, kappa=metrics.kappa)
        return observations, info

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, Any]]:
        """Step all sub-envs; rewards become r_ext + alpha * r_int."""
        observations, rewards, terminated, truncated, info = self.env.step(actions)
        lidar = self._lidar(observations, info)
        ended = np.logical_or(terminated, truncated)
        if self._same_step and ended.any():
            last = lidar.copy()
            for k in np.flatnonzero(info.get('_final_obs', ended)):
                final_info = {key: value[k][None] for key, value in
                              info['final_info'].items() if key == 'graph_lidar'}
                last[k] = self._lidar(np.asarray(info['final_obs'][k])[None], final_info)[0]
            result = self.reward_core.step(last, np.asarray(rewards, dtype=np.float64))
            self.reward_core.reset(lidar, mask=ended)
        else:
            result = self.reward_core.step(lidar, np.asarray(rewards, dtype=np.float64))
        intrinsic = result.intrinsic if self._same_step else np.where(
            self._restarting, 0.0, result.intrinsic)
        total = np.asarray(rewards, dtype=np.float64) + (
            self.reward_core.config.weights.alpha * intrinsic)
        self._restarting = ended
        info = dict(info, r_ext=np.asarray(rewards), r_int=intrinsic,
                    r_eff=result.metrics.resistance, kappa=result.metrics.kappa)
        return observations, total, terminated, truncated, info
