"""The trainer's bootstrap when one environment is cut by its time limit and another runs on."""

import math

import gymnasium
from gymnasium import spaces
import numpy as np
import torch

from reff_policy.config import TrainConfig
from reff_policy.train import Trainer

GAMMA, LAMBDA = 0.9, 0.5
ENV_ID = 'reff_test/Desynchronised-v0'


class DesynchronisedEnv(gymnasium.Env):
    """One feature: -2 after a reset, 0.5 * t after step t; reward t at step t.

    Seeded with an even seed, the first episode terminates after one step; every
    other episode runs until the 3-step time limit cuts it. So in a vector env
    seeded 2 (envs seeded 2 and 3), env 1 is truncated at step 2 while env 0 is in
    the middle of its second episode, and env 0 is truncated at step 3.
    """

    observation_space = spaces.Box(-10.0, 10.0, (1,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

    def __init__(self) -> None:
        self.first_length = None
        self.episode = -1
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self.first_length = 1 if seed % 2 == 0 else None
            self.episode = -1
        self.episode += 1
        self.t = 0
        return np.array([-2.0], dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        ends_at = self.first_length if self.episode == 0 else None
        return (np.array([0.5 * self.t], dtype=np.float32), float(self.t), self.t == ends_at,
                False, {})


if ENV_ID not in gymnasium.registry:
    gymnasium.register(ENV_ID, entry_point=DesynchronisedEnv, max_episode_steps=3)


def value(feature: float) -> float:
    """Return V(s) of the critic the test installs: 10 tanh(tanh(s[0]))."""
    return 10.0 * math.tanh(math.tanh(feature))


def test_one_env_truncated_while_the_other_runs_on_bootstraps_only_the_truncated(tmp_path):
    config = TrainConfig(gym_env=ENV_ID, method='ppo', seed=2, total_steps=8, num_envs=2,
                         rollout_steps=4, minibatch_size=8, epochs=1, hidden=4, gamma=GAMMA,
                         gae_lambda=LAMBDA, output=str(tmp_path), tensorboard=False)
    trainer = Trainer(config, quiet=True)
    with torch.no_grad():
        for parameter in trainer.model.parameters():
            parameter.zero_()
        trainer.model.trunk[0].weight[0, 0] = 1.0
        trainer.model.trunk[2].weight[0, 0] = 1.0
        trainer.model.critic.weight[0, 0] = 10.0
    seen = {}
    update = trainer._update

    def record(observations, actions, log_probs, advantages, returns):
        seen.update(observations=observations.clone(), advantages=advantages.clone())
        return update(observations, actions, log_probs, advantages, returns)

    trainer._update = record
    trainer.run()
    # Rows are (step, env) flattened: env 0 terminates at step 0 and is truncated at step 3,
    # env 1 is truncated at step 2; each truncated episode was cut at feature 1.5.
    np.testing.assert_array_equal(seen['observations'][:, 0],
                                  [-2.0, -2.0, -2.0, 0.5, 0.5, 1.0, 1.0, -2.0])
    g, gl = GAMMA, GAMMA * LAMBDA
    v_reset, v_1, v_2, v_cut = value(-2.0), value(0.5), value(1.0), value(1.5)
    e0_3 = 3.0 + g * v_cut - v_2
    e0_2 = 2.0 + g * v_2 - v_1 + gl * e0_3
    e0_1 = 1.0 + g * v_1 - v_reset + gl * e0_2
    e0_0 = 1.0 - v_reset
    e1_3 = 1.0 + g * v_1 - v_reset
    e1_2 = 3.0 + g * v_cut - v_2
    e1_1 = 2.0 + g * v_2 - v_1 + gl * e1_2
    e1_0 = 1.0 + g * v_1 - v_reset + gl * e1_1
    np.testing.assert_allclose(seen['advantages'].numpy(),
                               [e0_0, e1_0, e0_1, e1_1, e0_2, e1_2, e0_3, e1_3],
                               rtol=1e-5, atol=1e-5)
