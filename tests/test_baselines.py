"""
The six baselines: reward and goal logic on small hand-made inputs, then the trainer.

Each method also runs through the real trainer for two short updates.
"""

import csv
import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal

from reff_policy.actor_critic import ActorCritic
from reff_policy.baselines import make_baseline
from reff_policy.baselines.aim import (
    aim_critic_loss, AIMBonus, lipschitz_penalty, normalised_potential)
from reff_policy.baselines.baseline_config import (
    AIMConfig, GCPOConfig, MEGAConfig, NGUConfig, SurpriseConfig)
from reff_policy.baselines.gcpo import behaviour_cloning
from reff_policy.baselines.mega import (
    AchievedGoalBuffer, DensityGoalSource, kernel_density, least_dense)
from reff_policy.baselines.ngu import (
    episodic_novelty, lifelong_modulation, nearest_squared_distances, NGUBonus)
from reff_policy.baselines.surprise import (
    gaussian_log_likelihood, LearningProgressBonus, ReplayPool, SurprisalBonus, weighted_bonus)
from reff_policy.baselines.transitions import RunningMeanStd, Transitions
from reff_policy.config import BASELINES, config_from_arguments, parser_for, TrainConfig
from reff_policy.train import Trainer
from reff_sim.point_env import PointTaskEnv
from reff_sim.scripted_planner import collect_demonstrations


def transitions(observations, actions, next_observations, ends=None, extrinsic=None, **rest):
    steps, envs = observations.shape[:2]
    return Transitions(
        torch.as_tensor(observations, dtype=torch.float32),
        torch.as_tensor(actions, dtype=torch.float32),
        torch.as_tensor(next_observations, dtype=torch.float32),
        torch.zeros((steps, envs), dtype=torch.bool) if ends is None else torch.as_tensor(ends),
        torch.zeros((steps, envs)) if extrinsic is None else torch.as_tensor(extrinsic),
        **rest)


# ------------------------------------------------------------------ shared parts
def test_running_statistics_match_the_whole_batch():
    data = torch.randn(1000, 3) * torch.tensor([1.0, 2.0, 5.0]) + 4.0
    statistics = RunningMeanStd((3,))
    for chunk in data.split(137):
        statistics.update(chunk)
    np.testing.assert_allclose(statistics.mean, data.mean(0), atol=1e-4)
    np.testing.assert_allclose(statistics.var, data.var(0, unbiased=False), rtol=1e-3)


def test_transitions_refuse_mismatched_shapes():
    with pytest.raises(ValueError, match='actions must start with'):
        transitions(np.zeros((4, 2, 3)), np.zeros((5, 2, 1)), np.zeros((4, 2, 3)))


# ------------------------------------------------------------------ SRL
def test_gaussian_log_likelihood_is_the_normal_density():
    target, mean, log_std = torch.randn(5, 3), torch.randn(5, 3), torch.randn(5, 3) * 0.3
    expected = Normal(mean, log_std.exp()).log_prob(target).sum(-1)
    np.testing.assert_allclose(gaussian_log_likelihood(target, mean, log_std), expected,
                               rtol=1e-5)


def test_the_bonus_is_weighted_by_its_own_mean_as_the_authors_code_does():
    # Mean 0.5: weight eta_0, no shift.
    np.testing.assert_allclose(weighted_bonus(torch.tensor([0.0, 1.0]), 0.1), [0.0, 0.1])
    # Mean 4: divided by 4 (it no longer depends on r_ext at all).
    np.testing.assert_allclose(weighted_bonus(torch.tensor([2.0, 6.0]), 0.1), [0.05, 0.15])
    # Mean -8: divided by 8, then shifted up by 0.1 * 8 / 8, so the mean is 0.
    shifted = weighted_bonus(torch.tensor([-4.0, -12.0]), 0.1)
    np.testing.assert_allclose(shifted, [0.05, -0.05])
    # Mean -0.5: not divided, shifted by 0.1 * 0.5.
    np.testing.assert_allclose(weighted_bonus(torch.tensor([-1.0, 0.0]), 0.1), [-0.05, 0.05])
    with pytest.raises(ValueError, match='eta0'):
        weighted_bonus(torch.tensor([0.0]), -1.0)


def test_the_replay_pool_keeps_the_last_transitions_and_samples_them():
    pool = ReplayPool(5, 1, 1)
    for start in (0, 3, 6):
        values = torch.arange(start, start + 3, dtype=torch.float32)[:, None]
        pool.add(values, -values, values + 0.5)
    assert pool.count == 5
    assert sorted(pool.observations[:, 0].tolist()) == [4.0, 5.0, 6.0, 7.0, 8.0]
    np.testing.assert_array_equal(pool.actions, -pool.observations)
    np.testing.assert_array_equal(pool.next_observations, pool.observations + 0.5)
    everything = pool.sample(10, torch.Generator().manual_seed(0))
    assert sorted(everything[0][:, 0].tolist()) == [4.0, 5.0, 6.0, 7.0, 8.0]
    observations, actions, following = pool.sample(3, torch.Generator().manual_seed(0))
    assert observations.shape == (3, 1) and set(observations[:, 0].tolist()) <= {
        4.0, 5.0, 6.0, 7.0, 8.0}
    np.testing.assert_array_equal(following, observations + 0.5)
    big = ReplayPool(4, 1, 1)
    big.add(torch.arange(10.0)[:, None], torch.zeros(10, 1), torch.zeros(10, 1))
    assert sorted(big.observations[:, 0].tolist()) == [6.0, 7.0, 8.0, 9.0]


def _linear_world(count, rng, shift=0.0):
    """Return transitions of s' = s + 0.5 a (+ shift), a deterministic 2-D world."""
    observations = rng.uniform(-1, 1, (count, 1, 2))
    actions = rng.uniform(-1, 1, (count, 1, 2))
    return observations, actions, observations + 0.5 * actions + shift


def test_surprisal_falls_where_the_model_learnt_and_stays_high_elsewhere():
    rng = np.random.default_rng(0)
    config = SurpriseConfig(eta0=1.0, bonus_clip=1e9, epochs=40, minibatch_size=256)
    bonus = SurprisalBonus(2, 2, config, seed=0)
    batch = transitions(*_linear_world(2000, rng))

    def surprisal(transitions_):
        # The raw -log P before the weighting (which rescales each rollout by its own mean).
        return -bonus._log_likelihood(bonus.model, transitions_).mean().item()

    before = surprisal(batch)
    for _ in range(3):
        bonus.update(batch)
    after = surprisal(batch)
    novel = surprisal(transitions(*_linear_world(2000, rng, shift=1.5)))
    assert after < before - 2.0
    assert novel > after + 5.0
    # What the trainer gets is that surprisal weighted: eta_0 / max(1, |mean|), shifted.
    raw = -bonus._log_likelihood(bonus.model, batch)
    np.testing.assert_allclose(bonus.compute(batch).ravel(),
                               weighted_bonus(raw, 1.0).numpy(), rtol=1e-6, atol=1e-7)


def test_surprisal_is_clipped_and_finite():
    config = SurpriseConfig(eta0=1.0, bonus_clip=0.5)
    bonus = SurprisalBonus(2, 2, config, seed=0)
    batch = transitions(*_linear_world(100, np.random.default_rng(1), shift=100.0))
    reward = bonus.compute(batch)
    assert reward.shape == (100, 1)
    assert np.isfinite(reward).all() and np.abs(reward).max() <= 0.5


def test_learning_progress_is_positive_after_learning_and_uses_the_model_z_back():
    rng = np.random.default_rng(2)
    config = SurpriseConfig(eta0=1.0, bonus_clip=1e9, epochs=30, minibatch_size=256, z=2)
    bonus = LearningProgressBonus(2, 2, config, seed=0)
    batch = transitions(*_linear_world(2000, rng))
    # No bonus until a fitted model z iterations old exists: never against the untrained one.
    for fitted in range(3):
        assert len(bonus.stream) == fitted
        np.testing.assert_array_equal(bonus.compute(batch), 0.0)
        bonus.update(batch)
    assert len(bonus.stream) == 3  # z + 1 fitted models: the oldest is z updates back
    assert bonus.compute(batch).mean() > 0.0
    bonus.update(batch)
    assert len(bonus.stream) == 3


# ------------------------------------------------------------------ NGU
def test_episodic_novelty_by_hand():
    config = NGUConfig(k=2, kernel_epsilon=1e-3, pseudo_count=1e-3, cluster_distance=0.0,
                       max_similarity=8.0)
    # Two neighbours at distance 0: K = 1 each, r = 1 / (sqrt(2) + c).
    r = episodic_novelty(torch.tensor([[0.0, 0.0]]), 1.0, config)
    assert r.item() == pytest.approx(1 / (math.sqrt(2) + 1e-3))
    # Neighbours at d^2 = d_m^2: K = eps / (1 + eps).
    kernel = 1e-3 / (1 + 1e-3)
    r = episodic_novelty(torch.tensor([[2.0, 2.0]]), 2.0, config)
    assert r.item() == pytest.approx(1 / (math.sqrt(2 * kernel) + 1e-3))
    # Missing neighbours (inf) count nothing.
    r = episodic_novelty(torch.tensor([[0.0, float('inf')]]), 1.0, config)
    assert r.item() == pytest.approx(1 / (1 + 1e-3))
    # Above s_max the reward is 0.
    crowded = NGUConfig(k=2, max_similarity=1.0, cluster_distance=0.0)
    assert episodic_novelty(torch.tensor([[0.0, 0.0]]), 1.0, crowded).item() == 0.0
    # The cluster distance makes near neighbours count as identical.
    clustered = NGUConfig(k=1, cluster_distance=0.5, pseudo_count=1e-3)
    assert episodic_novelty(torch.tensor([[0.4]]), 1.0, clustered).item() == pytest.approx(
        1 / (1 + 1e-3))
    with pytest.raises(ValueError, match='positive'):
        episodic_novelty(torch.tensor([[0.0]]), 0.0, config)


def test_nearest_neighbours_stay_within_the_episode_and_the_past():
    memory = torch.tensor([[0.0], [1.0], [2.0], [10.0]])
    memory_episodes = torch.tensor([0, 0, 1, 1])
    queries = torch.tensor([[0.1], [2.1], [9.0]])
    # Query 0 (episode 0) may see rows 0-1; query 1 (episode 1) only row 2 (limit 2);
    # query 2 (episode 1) rows 2-3.
    nearest = nearest_squared_distances(queries, torch.tensor([0, 1, 1]),
                                        torch.tensor([1, 2, 3]), memory, memory_episodes, k=2)
    np.testing.assert_allclose(nearest[0], [0.01, 0.81], rtol=1e-5)
    assert nearest[1, 0].item() == pytest.approx(0.01, rel=1e-4)
    assert math.isinf(nearest[1, 1].item())
    np.testing.assert_allclose(nearest[2], [1.0, 49.0], rtol=1e-5)


def test_lifelong_modulation_is_clamped_between_one_and_l():
    errors = torch.tensor([0.0, 1.0, 2.0, 100.0])
    np.testing.assert_allclose(lifelong_modulation(errors, 1.0, 1.0, 5.0), [1, 1, 2, 5])


def test_ngu_rewards_a_new_state_above_a_revisited_one_and_carries_the_episode():
    observations = np.zeros((6, 1, 2))
    next_observations = np.zeros((6, 1, 2))
    next_observations[5, 0] = [3.0, 3.0]  # the last step reaches somewhere new
    observations[1:, 0] = next_observations[:-1, 0]
    bonus = NGUBonus(2, 2, NGUConfig(k=2), seed=0)
    batch = transitions(observations, np.zeros((6, 1, 2)), next_observations)
    reward = bonus.compute(batch)[:, 0]
    assert np.isfinite(reward).all() and np.abs(reward).max() <= 1.0
    assert reward[5] > reward[4]
    # The unfinished episode's 6 observations are carried into the next rollout.
    assert len(bonus.carry[0]) == 6
    losses = bonus.update(batch)
    assert all(np.isfinite(v) for v in losses.values())


# ------------------------------------------------------------------ AIM
def test_lipschitz_penalty_and_critic_loss_by_hand():
    now, following = torch.tensor([0.0, 0.0, 0.0]), torch.tensor([0.5, 2.0, -3.0])
    assert lipschitz_penalty(now, following, 1.0).item() == pytest.approx((0 + 1 + 4) / 3)
    # The authors' bound of 0.1 per transition.
    assert lipschitz_penalty(now, following).item() == pytest.approx(
        (0.4 ** 2 + 1.9 ** 2 + 2.9 ** 2) / 3)
    loss = aim_critic_loss(torch.tensor([1.0, 3.0]), torch.tensor([5.0]), now, following, 2.0,
                           1.0)
    assert loss.item() == pytest.approx(2.0 - 5.0 + 2.0 * 5 / 3)


def test_the_reward_is_the_authors_normalised_potential():
    f_next = torch.tensor([0.0, 1.0, 2.0])
    # top = max f + 0.1 = 2.1, spread = std f + 0.1 = 1.1: (f - 2.1) / 2.2.
    np.testing.assert_allclose(normalised_potential(f_next, 2.1, 1.1),
                               [-2.1 / 2.2, -1.1 / 2.2, -0.1 / 2.2], rtol=1e-6)


def test_aim_learns_a_potential_that_rises_toward_the_goal():
    # A corridor along x toward a goal at x = 1: visited states are on [-1, 1].
    rng = np.random.default_rng(0)
    x = rng.uniform(-1.0, 0.95, (1024, 1))
    positions = np.stack([x, np.zeros_like(x)], -1)
    next_positions = positions + np.array([0.05, 0.0])
    goals = np.broadcast_to(np.array([1.0, 0.0]), positions.shape).copy()
    batch = transitions(np.zeros((1024, 1, 1)), np.zeros((1024, 1, 2)), np.zeros((1024, 1, 1)),
                        positions=positions, next_positions=next_positions, goals=goals)
    bonus = AIMBonus(AIMConfig(steps_per_1000=300.0, learning_rate=3e-3), seed=0)
    for _ in range(3):
        bonus.update(batch)
    reward = bonus.compute(batch).ravel()
    # Never positive, and higher nearer the goal.
    assert reward.max() <= 0.0
    near, far = reward[x.ravel() > 0.5], reward[x.ravel() < -0.5]
    assert near.mean() > far.mean()
    # The goal itself scores about the top of the potential: near 0, never above.
    with torch.no_grad():
        f_goal = bonus.critic(torch.tensor([[1.0, 0.0]]), torch.tensor([[1.0, 0.0]]))
    at_goal = normalised_potential(f_goal, bonus.top, bonus.spread).item()
    assert -0.5 < at_goal <= 0.0 and at_goal >= reward.max() - 1e-6


# ------------------------------------------------------------------ MEGA
def test_kernel_density_by_hand_and_the_least_dense_candidate():
    reference = np.array([[0.0, 0.0], [1.0, 1.0]])
    # Standardised: mean (0.5, 0.5), std 0.5, so the points sit at (-1, -1) and (1, 1).
    density = kernel_density(reference, np.array([[0.0, 0.0]]), bandwidth=1.0)
    expected = (math.exp(0.0) + math.exp(-0.5 * 8.0)) / 2
    assert density[0] == pytest.approx(expected, rel=1e-6)
    crowd = np.random.default_rng(0).normal(0.0, 0.1, (200, 2))
    reference = np.vstack([crowd, [[2.0, 2.0]]])
    candidates = np.array([[0.0, 0.0], [0.05, 0.0], [2.0, 2.0]])
    assert least_dense(candidates, reference, 0.1) == 2
    with pytest.raises(ValueError, match='bandwidth'):
        kernel_density(reference, candidates, 0.0)
    with pytest.raises(ValueError, match='empty'):
        kernel_density(np.zeros((0, 2)), candidates, 0.1)


def test_achieved_goal_buffer_keeps_the_most_recent():
    buffer = AchievedGoalBuffer(3)
    buffer.add(np.array([[0, 0], [1, 1], [2, 2], [3, 3]]))
    assert len(buffer) == 3
    assert sorted(buffer.points[:, 0].tolist()) == [1, 2, 3]
    assert set(buffer.sample(50, np.random.default_rng(0))[:, 0].tolist()) <= {1, 2, 3}


def test_density_source_waits_for_its_warmup_then_picks_the_frontier():
    source = DensityGoalSource(MEGAConfig(warmup=100, keep_every=1, candidates=300), 0,
                               max_steps=250, terminate=False, probability=1.0)
    assert source.choose(np.zeros(2)) is None
    crowd = np.random.default_rng(1).normal(0.0, 0.005, (200, 1, 2))
    crowd[-3:, 0] = [1.0, 1.0]  # a few visits far out
    source.observe(transitions(np.zeros((200, 1, 1)), np.zeros((200, 1, 2)),
                               np.zeros((200, 1, 1)), positions=crowd, next_positions=crowd,
                               goals=crowd))
    goal = source.choose(np.zeros(2))
    np.testing.assert_allclose(goal.position, [1.0, 1.0])
    assert goal.max_steps == 250 and not goal.terminate
    # From (-1.2, -1.2) the frontier point is 3.1 m away, the crowd 1.7 m: only it is near.
    far = source.choose(np.array([-1.2, -1.2]))
    assert far is not None and np.linalg.norm(far.position) < 0.1
    assert source.choose(np.array([10.0, 10.0])) is None
    never = DensityGoalSource(MEGAConfig(warmup=0), 0, 10, False, probability=0.0)
    never.observe(transitions(np.zeros((200, 1, 1)), np.zeros((200, 1, 2)),
                              np.zeros((200, 1, 1)), positions=crowd, next_positions=crowd,
                              goals=crowd))
    assert never.choose(np.zeros(2)) is None


def test_behaviour_goal_in_the_env():
    env = PointTaskEnv('navigation', 1)
    try:
        env.reset(seed=3)
        plain = env._observe().copy()
        goal_bins = slice(12 + env.goal_category * env.num_bins,
                          12 + (env.goal_category + 1) * env.num_bins)
        target = np.array([env.robot.x + 0.6, env.robot.y])
        shown = env.set_behaviour_goal(target, reach_radius=0.3, max_steps=500)
        assert not np.array_equal(shown[goal_bins], plain[goal_bins])
        np.testing.assert_allclose(env.behaviour_goal, target)
        reached_at = None
        for step in range(300):
            _, reward, terminated, _, info = env.step(_drive_to(env, target))
            if info['behaviour_goal_reached']:
                reached_at = step
                break
        assert reached_at is not None and not terminated and not info['success']
        assert reward >= env.sparse_scale * env.goal_bonus - 1.0
        assert env.behaviour_goal is None  # back to the task goal
        # terminate=True ends the episode when it is reached.
        env.reset(seed=3)
        env.set_behaviour_goal(np.array([env.robot.x, env.robot.y]), 0.3, 500, terminate=True)
        _, _, terminated, _, info = env.step(np.zeros(2))
        assert terminated and info['behaviour_goal_reached'] and not info['success']
        # It times out after max_steps, and reset clears it.
        env.reset(seed=3)
        env.set_behaviour_goal(np.array([5.0, 5.0]), 0.3, max_steps=2)
        env.step(np.zeros(2))
        assert env.behaviour_goal is not None
        env.step(np.zeros(2))
        assert env.behaviour_goal is None
        env.set_behaviour_goal(np.array([5.0, 5.0]))
        env.reset(seed=4)
        assert env.behaviour_goal is None
        with pytest.raises(ValueError, match='finite'):
            env.set_behaviour_goal(np.array([np.nan, 0.0]))
        with pytest.raises(ValueError, match='reach_radius'):
            env.set_behaviour_goal(np.array([0.0, 0.0]), reach_radius=0.0)
    finally:
        env.close()


def _drive_to(env, target):
    error = math.atan2(target[1] - env.robot.y, target[0] - env.robot.x) - env.robot.yaw
    error = (error + math.pi) % (2 * math.pi) - math.pi
    return np.array([max(0.0, math.cos(error)), max(-1.0, min(1.0, 2 * error))])


# ------------------------------------------------------------------ GCPO
def test_scripted_planner_reaches_the_goal_and_cloning_fits_it():
    env = PointTaskEnv('navigation', 1)
    try:
        demos = collect_demonstrations(env, 10, seed=100)
    finally:
        env.close()
    assert demos['succeeded'] >= 9
    assert demos['observations'].shape[0] == demos['actions'].shape[0] > 100
    model = ActorCritic(demos['observations'].shape[1])
    result = behaviour_cloning(model, demos['observations'], demos['actions'],
                               GCPOConfig(bc_epochs=15), seed=0)
    assert result['bc_last_loss'] < 0.5 * result['bc_first_loss']
    with pytest.raises(ValueError, match='do not match'):
        behaviour_cloning(model, demos['observations'], demos['actions'][:5], GCPOConfig(), 0)


# ------------------------------------------------------------------ the trainer
def test_baseline_options_on_the_command_line():
    parser = parser_for(TrainConfig, 'test')
    arguments = vars(parser.parse_args(['--method', 'ngu', '--ngu-k', '5', '--srl-z', '3',
                                        '--mega-probability', '0.5']))
    config = config_from_arguments(TrainConfig, arguments)
    assert (config.method, config.ngu.k, config.srl.z, config.mega.probability) == (
        'ngu', 5, 3, 0.5)
    with pytest.raises(ValueError, match='probability'):
        config_from_arguments(TrainConfig, {**arguments, 'mega.probability': 2.0})
    with pytest.raises(ValueError, match='gym_env runs plain PPO'):
        TrainConfig(gym_env='Pendulum-v1', method='ngu')
    assert make_baseline(TrainConfig(method='ppo'), 10, 2) is None


@pytest.mark.parametrize('method', BASELINES)
def test_each_baseline_trains_through_the_real_trainer(method, tmp_path):
    # Three updates: SRL-Diff (z = 1) has its first fitted model one iteration old at the third.
    # GCPO's 3 demonstrations (at most 3000 steps) count in its budget, so it gets 3000 more.
    budget = 384 + (3000 if method == 'gcpo' else 0)
    config = TrainConfig(task='navigation', level=1, method=method, seed=3, total_steps=budget,
                         num_envs=2, rollout_steps=64, minibatch_size=64, epochs=1,
                         output=str(tmp_path), tensorboard=False, max_episode_steps=40,
                         srl=SurpriseConfig(z=1, fit_batch=256),
                         mega=MEGAConfig(warmup=10, keep_every=1),
                         gcpo=GCPOConfig(demo_episodes=3, bc_epochs=2))
    trainer = Trainer(config, quiet=True)
    metrics = trainer.run()
    with open(tmp_path / config.run_name / 'metrics.csv') as stream:
        rows = list(csv.DictReader(stream))
    assert metrics['global_step'] >= budget and len(rows) >= 3
    if method != 'gcpo':
        assert metrics['global_step'] == budget and len(rows) == 3
    for row in rows:
        for key in ('policy_loss', 'value_loss', 'intrinsic_per_step', 'bonus_seconds'):
            assert math.isfinite(float(row[key])), (key, row)
    if method in ('srl_std', 'srl_diff', 'ngu', 'aim'):
        assert any(float(row['intrinsic_per_step']) != 0.0 for row in rows)
    if method in ('mega', 'gcpo'):
        assert trainer.baseline.goals.chosen > 0
    if method == 'gcpo':
        # Its demonstrations' steps count in its budget: fewer PPO updates fit in it.
        demonstrations = int(trainer.pretraining['demonstration_steps'])
        assert demonstrations > 0
        assert int(rows[0]['global_step']) == demonstrations + 128


def gcpo_trainer(tmp_path, **gcpo):
    """Return a small GCPO trainer whose anchor holds its (untrained) policy as cloned."""
    from reff_policy.baselines.baseline_config import GCPOConfig

    config = TrainConfig(task='navigation', level=0, method='gcpo', num_envs=2,
                         rollout_steps=8, minibatch_size=8, total_steps=1000,
                         output=str(tmp_path), tensorboard=False, gcpo=GCPOConfig(**gcpo))
    trainer = Trainer(config, quiet=True)
    trainer.baseline.anchor.capture(trainer.model, trainer.global_step)
    return trainer


def a_rollout(trainer, count=16):
    generator = torch.Generator().manual_seed(0)
    observations = torch.randn(count, trainer.layout.size, generator=generator)
    actions = torch.randn(count, 2, generator=generator)
    with torch.no_grad():
        distribution, _ = trainer.model(observations)
        old = distribution.log_prob(actions).sum(-1)
    return (observations, actions, old, torch.randn(count, generator=generator),
            torch.randn(count, generator=generator))


def test_gcpo_warms_its_value_head_up_with_the_cloned_policy_frozen(tmp_path):
    trainer = gcpo_trainer(tmp_path, value_warmup_fraction=0.5)
    anchor = trainer.baseline.anchor
    assert anchor.warmup_end == 500 and anchor.warming_up(trainer.global_step)
    before = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    trainer._update(*a_rollout(trainer))
    after = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    for key in before:
        moved = not torch.equal(before[key], after[key])
        assert moved == key.startswith(('critic', 'log_std')), key
    assert all(p.requires_grad for p in trainer.model.parameters())
    trainer.global_step = anchor.warmup_end
    trainer._update(*a_rollout(trainer))
    assert not torch.equal(after['trunk.0.weight'], trainer.model.state_dict()['trunk.0.weight'])


def test_gcpo_penalises_the_kl_from_its_cloned_policy(tmp_path):
    trainer = gcpo_trainer(tmp_path, value_warmup_fraction=0.0)
    anchor = trainer.baseline.anchor
    observations = a_rollout(trainer)[0]
    distribution, _ = trainer.model(observations)
    assert anchor.penalty(distribution, observations).item() == 0.0
    with torch.no_grad():
        trainer.model.log_std += 0.5
        trainer.model.actor.bias += 0.3
    distribution, _ = trainer.model(observations)
    cloned, _ = anchor.reference(observations)
    expected = 0.1 * torch.distributions.kl_divergence(cloned, distribution).sum(-1).mean()
    penalty = anchor.penalty(distribution, observations)
    assert penalty.item() == pytest.approx(expected.item()) and penalty.item() > 0.0
    penalty.backward()
    assert trainer.model.actor.bias.grad.abs().sum() > 0
    assert all(p.grad is None for p in anchor.reference.parameters())
    metrics = trainer._update(*a_rollout(trainer))
    assert metrics['penalty'] > 0.0
    # The anchor resumes with its run: the same cloned policy and warm-up end.
    trainer.save()
    resumed = Trainer(trainer.config, quiet=True)
    assert resumed.resume()
    for a, b in zip(resumed.baseline.anchor.reference.state_dict().values(),
                    anchor.reference.state_dict().values()):
        assert torch.equal(a, b)
    assert resumed.baseline.anchor.warmup_end == anchor.warmup_end
