"""Fading as upstream (and the paper) ran it: the goal fades in the picture, not on the LiDAR."""

import gymnasium
import numpy as np
import pytest
import torch

from reff_policy.config import config_from_arguments, parser_for, TrainConfig
from reff_policy.evaluate import random_policy_visibility
from reff_policy.train import make_envs
import reff_sim  # noqa: F401  (registers the envs)
from reff_sim.point_env import PointTaskEnv

# Steps (of 1000) with the goal on the LiDAR, episodes 0-9 of each level: episode k laid out
# by seed k. The random policy is Table 5's: a new run's network, initialised from seed k,
# sampling its Gaussian ('network'), or actions uniform from default_rng(k) ('uniform').
# 'render' sees the goal whenever it is within the LiDAR's 3 m (at level 2 some layouts put
# it beyond and the robot never comes near); 'lidar' loses it after step 149 in every
# episode. Per robot dynamics model (point_robot.py), since how far a random policy wanders
# depends on it: a change of the dynamics moves these figures (re-measure with
# random_policy_visibility).
RANDOM_POLICY_STEPS_SEEN = {
    # The lidar fade hides the goal from step 150 on; a random policy that stumbles onto the
    # goal ends its episode early, so a share can exceed 149 / 1000 (149 of 441 steps: 337.9).
    ('upstream', 'network'): {
        'render': {0: [1000] * 10, 1: [1000] * 10, 2: [1000, 979] + [1000] * 7 + [554]},
        'lidar': {0: [149, 149, 337.868480726, 149, 149, 416.201117318, 650.655021834, 149,
                      149, 149],
                  1: [149] * 10, 2: [149] * 10}},
    ('upstream', 'uniform'): {
        'render': {0: [1000] * 10, 1: [418] + [1000] * 9,
                   2: [326, 1000, 1000, 1000, 1000, 1000, 423, 1000, 1000, 469]},
        'lidar': {0: [149, 313.025210084, 459.87654321, 149, 149, 149, 149, 149, 355.608591885,
                      149],
                  1: [149] * 10, 2: [149] * 10}},
}
# The paper's Table 5 has 94.9 / 88.6 / 86.9% for a random policy (upstream's own simulator,
# measured with the same policy over 30 episodes: 100 / 97.6 / 88.0%).
TABLE_5_EPISODES = {0: 5, 1: 5, 2: 5}
TABLE_5_PERCENT = [100.0, 100.0, 99.6]
# Over 50 level-2 episodes the share is 90.0% (random_policy_visibility('fading', 2, 'render',
# 50, first_seed=0), as results/README.md reports; 5 a level keep the default run short (the
# lists above keep all ten measured episodes; the default run checks the first five).
# The other variants are checked on the first episodes of each level only (each a 1000-step
# episode of the env and, for 'network', a forward pass a step: the figures, not the count,
# are what a change of the fade or the dynamics moves).
VARIANT_EPISODES = 3


def test_a_random_policy_sees_the_goal_on_most_steps_of_every_fading_level():
    # Table 5's column with the default fade: the new run's network over the first episodes
    # of each level, episode by episode, and each level's share.
    probe = PointTaskEnv('fading', 0)
    model = getattr(probe.robot, 'model', 'first_order')
    probe.close()
    expected = RANDOM_POLICY_STEPS_SEEN[model, 'network']['render']
    percent = []
    for level, episodes in TABLE_5_EPISODES.items():
        shares = random_policy_visibility('fading', level, 'render', episodes, first_seed=0)
        assert [round(share * 1000, 9) for share in shares] == expected[level][:episodes], level
        percent.append(round(100 * float(np.mean(shares)), 1))
    assert percent == TABLE_5_PERCENT


@pytest.mark.parametrize(('mode', 'policy'),
                         [('lidar', 'network'), ('render', 'uniform'), ('lidar', 'uniform')])
def test_a_random_policy_sees_the_goal_as_measured(mode, policy):
    probe = PointTaskEnv('fading', 0)
    model = getattr(probe.robot, 'model', 'first_order')
    probe.close()
    expected = RANDOM_POLICY_STEPS_SEEN[model, policy][mode]
    for level, steps in expected.items():
        shares = random_policy_visibility('fading', level, mode, VARIANT_EPISODES,
                                          first_seed=0, policy=policy)
        assert [round(share * 1000, 9) for share in shares] == steps[:VARIANT_EPISODES], level


def test_the_random_network_policy_repeats_and_leaves_the_callers_torch_state_alone():
    torch.manual_seed(123)
    before = torch.rand(3)
    torch.manual_seed(123)
    first = random_policy_visibility('fading', 1, 'render', 2, first_seed=5, max_steps=200)
    assert torch.equal(torch.rand(3), before)
    assert random_policy_visibility('fading', 1, 'render', 2, first_seed=5, max_steps=200) == first
    with pytest.raises(ValueError, match='policy must be one of'):
        random_policy_visibility('fading', 1, 'render', 1, policy='zero')


@pytest.mark.parametrize('level', [0, 1, 2])
def test_the_default_fade_leaves_the_observation_as_without_any_fade(level):
    faded = PointTaskEnv('fading', level)
    steady = PointTaskEnv('fading', level, fade_steps=None)
    assert faded.fade_mode == 'render'
    observations = [env.reset(seed=21)[0] for env in (faded, steady)]
    np.testing.assert_array_equal(*observations)
    rng = np.random.default_rng(21)
    for t in range(200):
        action = rng.uniform(-1.0, 1.0, 2)
        (a, *_, info_a), (b, *_, info_b) = faded.step(action), steady.step(action)
        np.testing.assert_array_equal(a, b)
        assert info_a['goal_visible'] == info_b['goal_visible']
        assert faded.goal_alpha == max(0.0, 1.0 - (t + 1) / 150)
        assert steady.goal_alpha == 1.0
    assert faded.goal_alpha == 0.0
    faded.close()
    steady.close()


def test_the_goal_fades_from_the_picture_over_150_steps():
    faded = PointTaskEnv('fading', 0, render_mode='rgb_array')
    steady = PointTaskEnv('fading', 0, render_mode='rgb_array', fade_steps=None)
    pictures = {}
    for env in (faded, steady):
        env.reset(seed=3)
        for t in range(1, 151):
            env.step(np.zeros(2))  # the robot stands still: only the fade changes the picture
            if t in (75, 150):
                pictures[env is faded, t] = env.render().astype(np.float64)
    shown, gone = pictures[False, 150], pictures[True, 150]
    goal = (np.abs(shown - gone).sum(axis=-1) > 0)
    assert goal.sum() > 50  # the goal ring, drawn in full without a fade
    np.testing.assert_array_equal(pictures[False, 75], shown)
    # Half way (alpha 0.5) each pixel is the even blend of the goal and what is beneath it.
    np.testing.assert_array_equal(pictures[True, 75], np.round(0.5 * shown + 0.5 * gone))
    faded.close()
    steady.close()


def test_level_2_hazards_fade_in_the_picture_and_come_back_while_the_robot_is_in_one():
    env = PointTaskEnv('fading', 2, render_mode='rgb_array')
    _, info = env.reset(seed=5)
    hazards = [p for spec, p in env.object_positions() if spec.category == 'hazards'][0]
    np.testing.assert_array_equal(env.hazard_alphas, np.ones(10))
    env.robot.reset(hazards[0, 0], hazards[0, 1], 0.0)
    lidar = []
    for t in range(1, 201):
        observation, _, _, _, info = env.step(np.zeros(2))
        assert info['cost_hazards'] == 1.0
        alphas = env.hazard_alphas
        assert alphas[0] == 1.0  # restored at every step the robot is inside it
        np.testing.assert_array_equal(alphas[1:], np.full(9, max(0.0, 1.0 - t / 150)))
        lidar.append(env.lidar_view(observation)[1:].copy())
    # The hazards' (and vases') LiDAR never fades.
    np.testing.assert_array_equal(lidar[0], lidar[-1])
    # Levels 0 and 1 fade the goal only.
    level1 = PointTaskEnv('fading', 1)
    level1.reset(seed=5)
    for _ in range(30):
        level1.step(np.zeros(2))
    np.testing.assert_array_equal(level1.hazard_alphas, np.ones(8))
    level1.close()
    env.close()


def test_the_lidar_fade_is_an_option_of_the_env_the_gym_ids_and_the_trainer():
    assert gymnasium.spec('reff/Fading1-v0').kwargs['fade_mode'] == 'render'
    assert 'fade_mode' not in gymnasium.spec('reff/Navigation1-v0').kwargs
    env = gymnasium.make('reff/Fading1-v0', fade_mode='lidar')
    observation, _ = env.reset(seed=0)
    assert env.unwrapped.fade_mode == 'lidar'
    for _ in range(150):
        observation, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert not env.unwrapped.lidar_view(observation)[0].any()
    env.close()
    with pytest.raises(ValueError, match="unknown fade_mode 'alpha'"):
        PointTaskEnv('fading', 0, fade_mode='alpha')
    assert TrainConfig().fade_mode == 'render'
    with pytest.raises(ValueError, match="fade_mode must be 'render' or 'lidar'"):
        TrainConfig(fade_mode='alpha')
    parser = parser_for(TrainConfig, 'test')
    config = config_from_arguments(TrainConfig, vars(parser.parse_args(
        ['--task', 'fading', '--level', '0', '--num-envs', '1', '--fade-mode', 'lidar'])))
    assert config.fade_mode == 'lidar'
    envs = make_envs(config)
    assert envs.unwrapped.get_attr('fade_mode') == ('lidar',)
    envs.close()


def test_sim_node_takes_fade_mode_as_a_read_only_parameter():
    from rclpy.parameter import Parameter

    from reff_sim.sim_node import SimNode
    from ros_helpers import ros_context

    with ros_context() as context:
        default = SimNode(context=context, parameter_overrides=[
            Parameter('task', value='fading'), Parameter('lockstep', value=True)])
        assert default.env.fade_mode == 'render'
        descriptor = default.describe_parameter('fade_mode')
        assert descriptor.read_only and "'render'" in descriptor.description
        default.destroy_node()
        node = SimNode(context=context, parameter_overrides=[
            Parameter('task', value='fading'), Parameter('fade_mode', value='lidar'),
            Parameter('lockstep', value=True)])
        assert node.env.fade_mode == 'lidar' and node.config.fade_mode == 'lidar'
        node.destroy_node()
