"""Evaluation fixes: plateau not reached, resumed metrics, a random-policy column, the bonus."""

import csv
import json
import math
from pathlib import Path
import shutil

import numpy as np
import pytest
import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import ObservationLayout, save_checkpoint
from reff_policy.config import TrainConfig
from reff_policy.evaluate import (
    evaluate_checkpoint, loss_plateau, main, markdown_table, NOT_REACHED,
    random_policy_visibility, summarise, trained_fade_mode)
from reff_policy.train import keep_rows_up_to, METRICS, Trainer
from reff_sim.point_env import PointTaskEnv
from reff_sim.vector_env import PointTaskVectorEnv


# ------------------------------------------------------------------ loss plateau
def write_losses(path, losses):
    with open(path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['update', 'value_loss'])
        writer.writerows((k + 1, loss) for k, loss in enumerate(losses))
    return path


def test_a_loss_that_never_settles_is_reported_as_not_reached(tmp_path):
    # 20 updates: the final level is the median of the last two (2.0), and the last update
    # (3.0) is itself more than 10% off it; this used to come back as update 21 of 20.
    settles_never = [1.0] * 18 + [1.0, 3.0]
    assert loss_plateau(write_losses(tmp_path / 'a.csv', settles_never)) == NOT_REACHED
    # Settled only at the last update: that update, not 'not reached'.
    assert loss_plateau(write_losses(tmp_path / 'b.csv', [5.0, 3.0, 2.0, 1.0])) == 4
    assert loss_plateau(write_losses(tmp_path / 'c.csv', [1.0, 1.0])) == 1
    row = dict(summarise({'success': [False], 'timesteps': [1000], 'normalised_reward': [0.0],
                          'visibility': [0.5], 'value': [], 'resistance': []}, [0.25]),
               checkpoints=3, loss_plateau=[12, NOT_REACHED, None])
    table = markdown_table({'ppo': row})
    assert table.splitlines()[2].endswith('| 50.0 | 25.0 | nan | 12, not reached, - | - |')
    row.update(cost_mean=2.25)
    assert markdown_table({'ppo': row}).splitlines()[2].endswith('| 12, not reached, - | 2.2 |')


# ------------------------------------------------------------------ resumed metrics
def tiny(folder, total_steps):
    return TrainConfig(task='fading', level=0, method='ppo', seed=2, total_steps=total_steps,
                       num_envs=1, rollout_steps=32, minibatch_size=32, epochs=1, hidden=16,
                       max_episode_steps=50, output=str(folder), checkpoint_every=2,
                       tensorboard=False)


def test_a_resumed_run_replaces_the_rows_logged_after_its_checkpoint(tmp_path):
    first = Trainer(tiny(tmp_path, 64), quiet=True)
    first.run()  # updates 1 and 2, checkpoint at 2
    saved = tmp_path / 'at_update_2.pt'
    shutil.copy(first.folder / 'checkpoint.pt', saved)
    onward = Trainer(tiny(tmp_path, 128), quiet=True)
    assert onward.resume() and onward.update == 2
    onward.run()  # updates 3 and 4: the run that is "killed" after logging them
    metrics = first.folder / 'metrics.csv'
    logged = list(csv.DictReader(open(metrics)))
    assert [r['update'] for r in logged] == ['1', '2', '3', '4']
    # Killed after update 4 with its last checkpoint at update 2: it resumes from there.
    shutil.copy(saved, first.folder / 'checkpoint.pt')
    again = Trainer(tiny(tmp_path, 128), quiet=True)
    assert again.resume() and again.update == 2
    again.run()
    rows = list(csv.DictReader(open(metrics)))
    assert [r['update'] for r in rows] == ['1', '2', '3', '4']  # not 1 2 3 4 3 4
    assert [r['global_step'] for r in rows] == ['32', '64', '96', '128']
    # The rows of updates 3-4 are the resumed run's, which repeat the first ones exactly.
    timing = ('steps_per_second', 'seconds_per_update', 'bonus_seconds')
    same = [{k: v for k, v in r.items() if k not in timing} for r in rows]
    assert same == [{k: v for k, v in r.items() if k not in timing} for r in logged]
    assert list(rows[0]) == list(METRICS)


def test_keep_rows_up_to_leaves_a_file_without_later_rows_alone(tmp_path):
    path = write_losses(tmp_path / 'metrics.csv', [3.0, 2.0, 1.0])
    before = path.read_bytes()
    assert keep_rows_up_to(path, 3) == 0 and path.read_bytes() == before
    assert keep_rows_up_to(path, 1) == 2
    assert [r['update'] for r in csv.DictReader(open(path))] == ['1']


# ------------------------------------------------------------------ random-policy column
def checkpoint(path, config):
    layout = ObservationLayout.of_task('fading0', ('goal',), 32)
    torch.manual_seed(0)
    save_checkpoint(path, ActorCritic(layout.size, 2, hidden=16), layout,
                    {'config': json.dumps(config)} if config is not None else {})
    return path


def test_the_report_has_a_random_policy_column_for_goal_visibility(tmp_path):
    path = checkpoint(tmp_path / 'render.pt', {'fade_mode': 'render'})
    output = tmp_path / 'report'
    assert main(['--run', f'ppo={path}', '--episodes', '1', '--output', str(output)]) == 0
    written = json.loads((output / 'evaluation.json').read_text())['ppo']
    # The evaluation's episode seed, acting uniformly at random.
    random_share = random_policy_visibility('fading', 0, 'render', 1)
    assert written['goal_visibility_random'] == 100.0 * float(np.mean(random_share))
    table = (output / 'evaluation.md').read_text()
    assert '| goal visibility % | goal visibility %, random policy |' in table
    assert f'| {written["goal_visibility_random"]:.1f} |' in table


def test_a_checkpoint_is_evaluated_with_the_fade_it_was_trained_with(tmp_path):
    # Checkpoints from before fade_mode existed trained on the LiDAR fade.
    assert trained_fade_mode({}) == 'lidar'
    assert trained_fade_mode({'config': json.dumps({'fade_mode': 'render'})}) == 'render'
    old = evaluate_checkpoint(checkpoint(tmp_path / 'old.pt', None), 1, max_steps=200)
    new = evaluate_checkpoint(checkpoint(tmp_path / 'new.pt', {'fade_mode': 'render'}), 1,
                              max_steps=200)
    # fading0's goal is always within the LiDAR's range: the LiDAR fade shows it for the
    # first 149 of 200 steps, the picture-only fade for all of them.
    assert old['visibility'] == [149 / 200] and new['visibility'] == [1.0]


def test_table4s_count_and_each_episodes_cost_are_recounted_step_by_step(tmp_path):
    from reff_policy.checkpoint import (
        load_checkpoint, trained_layout_mode, trained_reward, trained_robot_model)
    from reff_policy.evaluate import EVALUATION_SEED, make_task_env, summarise
    from reff_reward.effective_resistance_reward import (
        EffectiveResistanceReward, RewardConfig)
    from reff_reward.graph import GraphConfig
    from reff_reward.intrinsic_reward import intrinsic_reward

    # A trained reff policy (an untrained one hardly closes on the goal), its tau changed
    # so that the count must follow the checkpoint's own graph settings.
    trained = Path(__file__).parents[1] / 'results/pilot_2M/runs/navigation1__reff__1/final.pt'
    payload = torch.load(trained, weights_only=True)
    config = json.loads(payload['extra']['config'])
    assert config['tau'] == 0.1  # a run from before the settings moved to config['reward']
    config['tau'] = 0.12
    payload['extra']['config'] = json.dumps(config)
    path = tmp_path / 'tau_0.12.pt'
    torch.save(payload, path)
    model, _, extra = load_checkpoint(path)
    env = make_task_env('navigation', 1, 1000, 'render', trained_robot_model(extra),
                        trained_layout_mode(extra))
    base = env.unwrapped
    assert trained_reward(extra, base.categories, base.max_dist).graph.tau == 0.12
    core = EffectiveResistanceReward(RewardConfig(base.categories, graph=GraphConfig(
        tau=0.12, max_dist=base.max_dist), compute_kappa=False), bearings=base.bearings)

    def graph(obs):
        metrics = core.evaluate(base.lidar_view(obs)[None].astype(np.float64))
        return metrics.resistance, metrics.goal_visible

    def recount(episodes, side_by_side):
        """Replay the evaluation's episodes: r_int from each pair of graphs (section 3.2).

        The policy sees its observations batched as the evaluation batches them (one
        env after another, or all side by side), so that its actions are the same floats.
        """
        envs = [make_task_env('navigation', 1, 1000, 'render', trained_robot_model(extra),
                              trained_layout_mode(extra)) for _ in range(side_by_side)]
        result = []
        for first in range(0, episodes, side_by_side):
            live = []
            for k, env in enumerate(envs):
                observation, info = env.reset(seed=EVALUATION_SEED + first + k)
                live.append({'env': env, 'obs': observation, 'graph': graph(observation),
                             'distance': info['goal_distance'], 'count': 0, 'steps': 0,
                             'cost': 0.0})
            while live:
                with torch.no_grad():
                    actions = model.act_deterministic(
                        torch.as_tensor(np.stack([e['obs'] for e in live]))).numpy()
                for entry, action in zip(list(live), actions):
                    entry['obs'], _, terminated, truncated, info = entry['env'].step(action)
                    after = graph(entry['obs'])
                    before = entry['graph']
                    r_int = intrinsic_reward(before[0], after[0], before[1], after[1])[0]
                    closer = info['goal_distance'] < entry['distance']
                    entry['count'] += int(r_int < 0.0 and closer)
                    entry['graph'], entry['distance'] = after, info['goal_distance']
                    entry['steps'] += 1
                    entry['cost'] += info['cost']
                    if terminated or truncated:
                        result.append((entry['steps'], entry['count'], entry['cost']))
                        live.remove(entry)
        for env in envs:
            env.close()
        return result

    # One env running three episodes (its tracker restarts), and three envs side by side
    # (each its own tracker). Episodes are recorded as they end: compare them as sets.
    for parallel in (1, 3):
        records = evaluate_checkpoint(path, 3, parallel=parallel)
        expected = recount(3, parallel)
        assert sorted(zip(records['steps'], records['rint_negative_closer'],
                          records['cost'])) == sorted(expected)
        assert all(0 < count < steps for steps, count, _ in expected)
        ratio = sum(c for _, c, _ in expected) / sum(s for s, _, _ in expected)
        assert summarise(records)['rint_negative_closer_ratio'] == pytest.approx(ratio)
        mean_cost = sum(c for _, _, c in expected) / len(expected)
        assert any(cost for _, _, cost in expected)  # a cost to count (16 steps, here)
        assert summarise(records)['cost_mean'] == pytest.approx(mean_cost)
    env.close()
    # Evaluations kept from before the count have no ratio, not a made-up one.
    older = {k: v for k, v in records.items() if k not in ('steps', 'rint_negative_closer')}
    assert math.isnan(summarise(older)['rint_negative_closer_ratio'])
    assert math.isnan(summarise({k: v for k, v in records.items() if k != 'cost'})['cost_mean'])


# ------------------------------------------------------------------ the sparse goal bonus
def drive_to_the_goal(env, wait, masked=False):
    """Stand ``wait`` steps 0.6 m from the goal, then drive at it; check every reward.

    ``masked``: the env's bonus is under the K mask too (``sparse_bonus='masked'``).
    """
    goal = env.goal_position
    env.robot.reset(goal[0] - 0.6, goal[1], 0.0)
    env.set_behaviour_goal(None)  # the progress term starts from the new place
    before = math.hypot(env.robot.x - goal[0], env.robot.y - goal[1])
    for t in range(400):
        action = np.zeros(2) if t < wait else np.array([0.6, 0.0])
        _, reward, terminated, truncated, info = env.step(action)
        progress = before - info['goal_distance']
        before = info['goal_distance']
        # The rule: 10 x (progress at t % 25 == 0, else 0, + the 1.0 bonus on reaching the
        # goal whatever t is), less 1 per step with a cost.
        timed = progress if t % 25 == 0 else 0.0
        bonus = 1.0 if info['success'] and not (masked and t % 25) else 0.0
        assert reward == 10.0 * (timed + bonus) - 1.0 * info['cost'], t
        assert info['cost'] == 0.0
        if terminated:
            assert info['success'] and not truncated
            return t, reward, progress
    raise AssertionError('the goal was not reached')


@pytest.mark.parametrize('task', ['fading', 'navigation'])
def test_the_sparse_goal_bonus_is_paid_on_any_step_and_scaled_with_the_progress(task):
    env = PointTaskEnv(task, 0, reward_mode='sparse')
    env.reset(seed=3)
    reached, *_ = drive_to_the_goal(env, 0)
    off, on = (0, (-reached) % 25) if reached % 25 else (1, 0)
    env.reset(seed=3)
    step, reward, _ = drive_to_the_goal(env, off)
    assert step % 25 != 0 and reward == 10.0  # the bonus alone, not masked away
    env.reset(seed=3)
    step, reward, progress = drive_to_the_goal(env, on)
    assert step % 25 == 0 and reward == 10.0 * (progress + 1.0)
    # On a progress step the reward is off A.6's "< 10" by the step's progress (x 10): at
    # most 10 x top speed x 0.02 s (touching the button can push the robot back a little).
    assert abs(reward - 10.0) <= 10.0 * env.robot.config.max_speed * 0.02
    env.close()


def test_the_masked_goal_bonus_is_paid_only_on_a_multiple_of_k():
    env = PointTaskEnv('navigation', 0, reward_mode='sparse', sparse_bonus='masked')
    env.reset(seed=3)
    reached, *_ = drive_to_the_goal(env, 0, masked=True)
    off, on = (0, (-reached) % 25) if reached % 25 else (1, 0)
    env.reset(seed=3)
    step, reward, _ = drive_to_the_goal(env, off, masked=True)
    assert step % 25 != 0 and reward == 0.0  # reached, and nothing paid
    env.reset(seed=3)
    step, reward, progress = drive_to_the_goal(env, on, masked=True)
    assert step % 25 == 0 and reward == 10.0 * (progress + 1.0)
    env.close()
    with pytest.raises(ValueError, match='sparse_bonus'):
        PointTaskEnv('navigation', 0, sparse_bonus='never')
    # The batched env and the trainer's config take it too.
    vector = PointTaskVectorEnv(2, 'navigation', 0, sparse_bonus='masked')
    assert vector.reward_rule.sparse_bonus == 'masked'
    vector.close()
    with pytest.raises(ValueError, match='sparse_bonus'):
        TrainConfig(sparse_bonus='never')


def test_a_checkpoint_is_evaluated_with_the_robot_it_was_trained_with():
    from reff_policy.evaluate import make_task_env, trained_robot_model

    # Checkpoints from before the option drove the first-order robot.
    assert trained_robot_model({}) == 'first_order'
    assert trained_robot_model({'config': json.dumps({'robot_model': 'upstream'})}) == 'upstream'
    for model in ('first_order', 'upstream'):
        env = make_task_env('navigation', 1, 10, 'render', model)
        assert env.unwrapped.robot.model == model
        env.close()


def test_a_checkpoint_is_evaluated_on_the_layouts_it_was_trained_on():
    from reff_policy.checkpoint import trained_layout_mode
    from reff_policy.evaluate import make_task_env

    # Checkpoints from before the option were trained on whole-extent layouts.
    assert trained_layout_mode({}) == 'unshrunk'
    assert trained_layout_mode({'config': json.dumps({'layout_mode': 'upstream'})}) == 'upstream'
    for mode in ('unshrunk', 'upstream'):
        env = make_task_env('navigation', 1, 10, 'render', 'upstream', mode)
        assert env.unwrapped.layout_mode == mode
        env.close()


def test_a_random_policys_visibility_is_computed_once_per_process_and_handed_out_as_a_copy():
    from reff_policy.evaluate import _random_policy_shares
    first = random_policy_visibility('fading', 0, 'render', 1, max_steps=30)
    hits = _random_policy_shares.cache_info().hits
    first.append(-1.0)  # the caller's list is its own
    again = random_policy_visibility('fading', 0, 'render', 1, max_steps=30)
    assert _random_policy_shares.cache_info().hits == hits + 1
    assert again == first[:-1] and len(again) == 1


def test_a_checkpoints_reward_settings_are_read_wherever_its_config_kept_them():
    from reff_policy.checkpoint import trained_reward

    def settings(config):
        reward = trained_reward({'config': json.dumps(config)}, ('goal',), 3.0)
        return reward.graph.tau, reward.weights.beta, reward.graph.join_representatives

    assert settings({'reward': {'tau': 0.08, 'beta': 0.0}, 'join_representatives': False}) == (
        0.08, 0.0, False)
    assert settings({'tau': 0.12, 'beta': 2.0}) == (0.12, 2.0, True)
    assert settings({}) == (0.1, 5.0, True)
