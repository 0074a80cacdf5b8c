"""PPO: analytic checks of its maths, checkpoints, and a short run that repeats exactly."""

import csv
import dataclasses
import gzip
import hashlib
import json
import math
import os
import shutil

import numpy as np
import pytest
import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import (
    load_checkpoint, ObservationLayout, save_checkpoint, this_machine)
from reff_policy.config import run_differences, TrainConfig
from reff_policy.ppo import (
    bootstrap_truncated, bound_penalty, clipped_policy_loss, explained_variance,
    generalized_advantages, normalize, value_loss)
from reff_policy.ppo_update import ppo_update
from reff_policy.train import make_envs, Trainer
from reff_reward.reward_settings import RewardSettings


def test_gae_with_lambda_one_is_the_discounted_return_minus_value():
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [0.25], [0.125]])
    ends = torch.zeros((3, 1), dtype=torch.bool)
    advantages, returns = generalized_advantages(rewards, values, torch.tensor([4.0]), ends,
                                                 gamma=0.5, lam=1.0)
    expected_returns = [1 + 0.5 * 2 + 0.25 * 3 + 0.125 * 4, 2 + 0.5 * 3 + 0.25 * 4, 3 + 0.5 * 4]
    np.testing.assert_allclose(returns[:, 0], expected_returns)
    np.testing.assert_allclose(advantages[:, 0], np.array(expected_returns) - [0.5, 0.25, 0.125])


def test_gae_with_lambda_zero_is_the_td_error_and_stops_at_episode_ends():
    rewards = torch.tensor([[1.0], [1.0], [1.0]])
    values = torch.tensor([[2.0], [3.0], [4.0]])
    ends = torch.tensor([[False], [True], [False]])
    advantages, _ = generalized_advantages(rewards, values, torch.tensor([5.0]), ends,
                                           gamma=0.9, lam=0.0)
    np.testing.assert_allclose(advantages[:, 0], [1 + 0.9 * 3 - 2, 1 - 3, 1 + 0.9 * 5 - 4],
                               rtol=1e-6)
    full, _ = generalized_advantages(rewards, values, torch.tensor([5.0]), ends, 0.9, 1.0)
    # Nothing flows back across the episode end at t = 1.
    assert full[1, 0] == pytest.approx(1 - 3)
    assert full[0, 0].item() == pytest.approx((1 + 0.9 * 3 - 2) + 0.9 * (1 - 3), abs=1e-6)


def test_truncation_bootstraps_termination_does_not():
    rewards = torch.tensor([1.0, 1.0])
    out = bootstrap_truncated(rewards, torch.tensor([True, False]), torch.tensor([10.0, 10.0]),
                              gamma=0.99)
    np.testing.assert_allclose(out, [1.0 + 9.9, 1.0])


def test_clipped_loss_and_the_rest():
    advantages = torch.tensor([1.0, -1.0])
    old = torch.log(torch.tensor([0.5, 0.5]))
    new = torch.log(torch.tensor([0.75, 0.75]))  # ratio 1.5 for both
    # Positive advantage: clipped at 1.2; negative: min picks the unclipped -1.5.
    assert clipped_policy_loss(new, old, advantages, 0.2).item() == pytest.approx(
        -(1.2 * 1.0 + 1.5 * -1.0) / 2)
    assert value_loss(torch.tensor([1.0, 3.0]), torch.tensor([0.0, 0.0])).item() == 2.5
    normalised = normalize(torch.tensor([1.0, 2.0, 3.0]))
    assert normalised.mean().item() == pytest.approx(0.0, abs=1e-7)
    assert normalised.std(unbiased=False).item() == pytest.approx(1.0, rel=1e-6)
    assert explained_variance(torch.tensor([1.0, 2.0]), torch.tensor([1.0, 2.0])) == 1.0
    assert math.isnan(explained_variance(torch.zeros(2), torch.ones(2)))


def test_the_bound_penalty_is_the_squared_excess_beyond_the_bound_and_pulls_inward():
    assert bound_penalty(torch.tensor([[0.9, -1.0], [0.0, 0.5]])).item() == 0.0
    mean = torch.tensor([[1.5, -3.0], [0.0, 1.0]], requires_grad=True)
    # (0.5^2 + 2^2 + 0 + 0) / 2 rows.
    assert bound_penalty(mean).item() == pytest.approx((0.25 + 4.0) / 2)
    bound_penalty(mean).backward()
    np.testing.assert_allclose(mean.grad, [[0.5, -2.0], [0.0, 0.0]])


@pytest.mark.parametrize('coefficient', [0.0, 1.0])
def test_the_update_pulls_an_out_of_bound_mean_back_only_with_the_bound_coefficient(
        coefficient):
    torch.manual_seed(0)
    model = ActorCritic(4, hidden=8)
    with torch.no_grad():
        model.actor.bias.fill_(3.0)  # the mean sits near +3 on every state
    observations = torch.randn(64, 4)
    with torch.no_grad():
        distribution, values = model(observations)
        actions = distribution.sample()
        log_probs = distribution.log_prob(actions).sum(-1)
    config = TrainConfig(epochs=4, minibatch_size=16, learning_rate=1e-2,
                         bound_coefficient=coefficient)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    # No advantage and exact returns: PPO's own terms have no gradient at all.
    ppo_update(model, optimizer, config, seed=1, observations=observations, actions=actions,
               old_log_probs=log_probs, advantages=torch.zeros(64), returns=values)
    with torch.no_grad():
        after = model(observations)[0].mean
    before = distribution.mean
    if coefficient:
        assert after.mean().item() < before.mean().item() - 0.3
    else:
        assert torch.equal(after, before)


def test_network_shapes_follow_table_2():
    model = ActorCritic(140)
    assert [layer.out_features for layer in model.trunk if hasattr(layer, 'out_features')] == [
        256, 256]
    distribution, value = model(torch.zeros(5, 140))
    assert distribution.mean.shape == (5, 2) and value.shape == (5,)
    assert model.log_std.shape == (2,)


def test_checkpoint_round_trip_and_refusals(tmp_path):
    layout = ObservationLayout.of_task('fading1', ('goal', 'hazards', 'vases'), 32)
    model = ActorCritic(layout.size)
    save_checkpoint(tmp_path / 'p.pt', model, layout, {'note': 'x'})
    loaded, loaded_layout, extra = load_checkpoint(tmp_path / 'p.pt')
    assert loaded_layout == layout and extra == {'note': 'x'}
    sample = torch.randn(3, layout.size)
    torch.testing.assert_close(loaded.act_deterministic(sample), model.act_deterministic(sample))
    torch.save({'something': 'else'}, tmp_path / 'other.pt')
    with pytest.raises(ValueError, match='not a reff-policy'):
        load_checkpoint(tmp_path / 'other.pt')
    with pytest.raises(ValueError, match='no checkpoint'):
        load_checkpoint(tmp_path / 'missing.pt')


def test_the_layout_carries_task_and_level_and_old_checkpoints_still_load(tmp_path):
    layout = ObservationLayout.of_task('building2', ('goal',), 32)
    assert (layout.task, layout.level, layout.name) == ('building', 2, 'building2')
    with pytest.raises(ValueError, match='not a task name'):
        ObservationLayout.of_task('building3', ('goal',), 32)
    # A checkpoint written before the level was a field named the task with it.
    save_checkpoint(tmp_path / 'old.pt', ActorCritic(layout.size), layout)
    payload = torch.load(tmp_path / 'old.pt', weights_only=True)
    payload['layout'] = {'task': 'building2', 'categories': ['goal'], 'num_bins': 32,
                         'sensor_size': 12}
    torch.save(payload, tmp_path / 'old.pt')
    assert load_checkpoint(tmp_path / 'old.pt')[1] == layout
    gym = ObservationLayout('Pendulum-v1', (), 0, sensor_size=3)
    save_checkpoint(tmp_path / 'gym.pt', ActorCritic(gym.size, 1), gym)
    assert load_checkpoint(tmp_path / 'gym.pt')[1] == gym and gym.name == 'Pendulum-v1'


def tiny(tmp_path, method, seed=3, **changes):
    settings = {'task': 'fading', 'level': 1, 'method': method, 'seed': seed,
                'total_steps': 384, 'num_envs': 2, 'rollout_steps': 64, 'minibatch_size': 64,
                'epochs': 2, 'max_episode_steps': 100, 'output': str(tmp_path),
                'checkpoint_every': 1}
    settings.update(changes)
    return TrainConfig(**settings)


@pytest.mark.parametrize('method', ['ppo', 'reff'])
def test_one_seed_makes_a_short_run_repeat_exactly(tmp_path, method):
    first = Trainer(tiny(tmp_path / 'a', method), quiet=True)
    first.run()
    second = Trainer(tiny(tmp_path / 'b', method), quiet=True)
    second.run()
    for a, b in zip(first.model.state_dict().values(), second.model.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    rows = [list(csv.DictReader(open(t.folder / 'metrics.csv'))) for t in (first, second)]
    drop = ('steps_per_second', 'seconds_per_update')
    assert [{k: v for k, v in r.items() if k not in drop} for r in rows[0]] == [
        {k: v for k, v in r.items() if k not in drop} for r in rows[1]]
    assert len(rows[0]) == 3
    other = Trainer(tiny(tmp_path / 'c', method, seed=4), quiet=True)
    other.run()
    assert not torch.equal(other.model.log_std, first.model.log_std) or not torch.equal(
        other.model.actor.weight, first.model.actor.weight)


def test_reff_trains_on_r_int_and_a_run_resumes(tmp_path, monkeypatch):
    trainer = Trainer(tiny(tmp_path, 'reff', total_steps=256), quiet=True)
    metrics = trainer.run()
    here = this_machine()
    assert here and load_checkpoint(trainer.folder / 'final.pt')[2]['machines'] == [here]
    assert metrics['intrinsic_per_step'] != 0.0
    # Resumed with settings other than its own, the run is refused and left as it was.
    with pytest.raises(ValueError,
                       match=r'reward\.alpha: 10\.0 -> 2\.5; cost_coefficient: 1\.0 -> 0\.1'):
        Trainer(tiny(tmp_path, 'reff', total_steps=512, cost_coefficient=0.1,
                     reward=RewardSettings(alpha=2.5)), quiet=True).resume()
    # A finished run alone (no checkpoint) is refused alike, not trained over.
    lone = tmp_path / 'lone' / trainer.folder.name
    lone.mkdir(parents=True)
    shutil.copy(trainer.folder / 'final.pt', lone / 'final.pt')
    with pytest.raises(ValueError, match=r'final\.pt was trained with other settings'):
        Trainer(tiny(lone.parent, 'reff', total_steps=512, cost_coefficient=0.1),
                quiet=True).resume()
    # Resumed on another machine, the run records both (its runtimes compare with neither).
    monkeypatch.setattr('reff_policy.train.this_machine', lambda: 'elsewhere')
    resumed = Trainer(tiny(tmp_path, 'reff', total_steps=512, threads=1), quiet=True)
    assert resumed.resume() and resumed.update == 2 and resumed.global_step == 256
    resumed.run()
    assert resumed.update == 4
    model, layout, extra = load_checkpoint(resumed.folder / 'final.pt')
    assert layout.categories == ('goal', 'hazards', 'vases') and extra['global_step'] == 512
    assert extra['machines'] == [here, 'elsewhere']
    # TensorBoard holds every update of both legs, at its global step, equal to the CSV.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    board = EventAccumulator(str(resumed.folder / 'tensorboard'))
    board.Reload()
    logged = {e.step: e.value for e in board.Scalars('charts/intrinsic_per_step')}
    rows = list(csv.DictReader(open(resumed.folder / 'metrics.csv')))
    assert sorted(logged) == [128, 256, 384, 512] == [int(r['global_step']) for r in rows]
    for row in rows:
        assert logged[int(row['global_step'])] == pytest.approx(float(row['intrinsic_per_step']))


def test_run_differences_name_what_shapes_learning_and_only_that():
    asked = TrainConfig(method='reff', cost_coefficient=0.1)
    stored = json.loads(json.dumps(dataclasses.asdict(TrainConfig(
        method='reff', output='elsewhere', threads=4, total_steps=10, tensorboard=False,
        vector_env='sync', reward=RewardSettings(alpha=2.5)))))
    # Keeping and computing (output, threads, budget, TensorBoard, the vector env) are no
    # difference; the cost and alpha are.
    assert run_differences(stored, asked) == ['reward.alpha: 2.5 -> 10.0',
                                              'cost_coefficient: 1.0 -> 0.1']
    # A run from before an option existed counts at the value it then had, or not at all.
    del stored['cost_coefficient'], stored['fade_mode']
    assert run_differences(stored, TrainConfig(method='reff')) == [
        'reward.alpha: 2.5 -> 10.0', 'cost_coefficient: 0.1 -> 1.0',
        "fade_mode: 'lidar' -> 'render'"]
    old = {key: value for key, value in stored.items() if key != 'reward'}
    old.update(tau=0.1, alpha=10.0)
    assert run_differences(old, TrainConfig(method='reff', fade_mode='lidar',
                                            cost_coefficient=0.1)) == []
    # A group counts for the methods that read it; ppo_ent's entropy is the same given or not.
    ppo = dataclasses.asdict(TrainConfig(method='ppo_ent', reward=RewardSettings(alpha=1.0)))
    assert run_differences(ppo, TrainConfig(method='ppo_ent', entropy_coefficient=0.01)) == []
    assert run_differences(ppo, TrainConfig(method='ppo_ent', entropy_coefficient=0.02)) == [
        'entropy_coefficient: 0.01 -> 0.02']
    assert run_differences(ppo, TrainConfig(method='ppo')) == [
        "method: 'ppo_ent' -> 'ppo'", 'entropy_coefficient: 0.01 -> 0.0']
    # The LiDAR's range counts for every method; a run from before K was a setting had 25.
    assert run_differences(ppo, TrainConfig(
        method='ppo_ent', reward=RewardSettings(max_dist=5.0))) == ['reward.max_dist: 3.0 -> 5.0']
    del ppo['sparse_every']
    assert run_differences(ppo, TrainConfig(method='ppo_ent', sparse_every=1)) == [
        'sparse_every: 25 -> 1']
    # Runs from before the bound penalty trained without one.
    del ppo['bound_coefficient']
    assert run_differences(ppo, TrainConfig(method='ppo_ent')) == []
    assert run_differences(ppo, TrainConfig(method='ppo_ent', bound_coefficient=0.01)) == [
        'bound_coefficient: 0.0 -> 0.01']


def test_bad_configs():
    with pytest.raises(ValueError, match='ppo, ppo_ent, reff'):
        TrainConfig(method='sac')
    with pytest.raises(ValueError, match='num_envs'):
        TrainConfig(num_envs=0)
    with pytest.raises(ValueError, match='bound_coefficient'):
        TrainConfig(bound_coefficient=-0.1)
    assert TrainConfig(method='ppo_ent').entropy == 0.01
    assert TrainConfig(method='reff').entropy == 0.0


def test_evaluation_protocol_on_a_short_run(tmp_path):
    from reff_policy.evaluate import evaluate_checkpoint, loss_plateau, main, summarise

    trainer = Trainer(tiny(tmp_path, 'reff', total_steps=256), quiet=True)
    trainer.run()
    checkpoint = trainer.folder / 'final.pt'
    records = evaluate_checkpoint(checkpoint, episodes=3, parallel=2, max_steps=60)
    # Two updates from scratch do not reach a fading1 goal in 60 steps: every episode fails
    # and counts as the step limit. The goal stays on the LiDAR (the fade is of the picture,
    # and would take 150 steps even on the LiDAR) at every one of the 60 steps of each
    # episode: 180 (V, R_eff) pairs.
    assert records['success'] == [False, False, False]
    assert records['timesteps'] == [60, 60, 60]
    assert records['visibility'] == [1.0, 1.0, 1.0]
    assert len(records['value']) == len(records['resistance']) == 180
    assert all(math.isfinite(r) for r in records['resistance'])
    figures = summarise(records)
    assert figures['episodes'] == 3 and figures['success_rate'] == 0.0
    assert figures['timesteps_median'] == figures['timesteps_p25'] == 60.0
    assert figures['goal_visibility'] == 100.0
    assert figures['normalised_reward_median'] == float(np.median(records['normalised_reward']))
    # The value loss of the two updates differs by far more than 10% of the last one, so it
    # settles only from update 2 on.
    rows = list(csv.DictReader(open(trainer.folder / 'metrics.csv')))
    losses = [float(r['value_loss']) for r in rows]
    assert len(losses) == 2 and abs(losses[0] - losses[1]) > 0.1 * abs(losses[1])
    assert loss_plateau(trainer.folder / 'metrics.csv') == 2
    output = tmp_path / 'report'
    assert main(['--run', f'reff={checkpoint}', '--episodes', '2', '--output', str(output)]) == 0
    written = json.loads((output / 'evaluation.json').read_text())
    assert list(written) == ['reff']
    assert written['reff']['checkpoints'] == 1 and written['reff']['episodes'] == 2
    assert written['reff']['success_rate'] == 0.0 and written['reff']['loss_plateau'] == [2]
    assert written['reff']['timesteps_median'] == 1000.0  # main's 1000-step limit
    assert (output / 'success.png').stat().st_size > 1000
    assert '| reff | 1 | 2 | 0.0 | 1000 (1000; 1000) |' in (output / 'evaluation.md').read_text()
    assert written['reff']['actions'] == 'mean'
    # Sampled actions: noise seeded per episode, so how many envs run side by side does not
    # change an episode (up to the last bits a batch of 1 or 3 rounds differently in the
    # network); and they are not the mean's episodes.
    sampled = [evaluate_checkpoint(checkpoint, episodes=3, parallel=parallel, max_steps=60,
                                   actions='sampled') for parallel in (1, 3)]
    assert sampled[0]['normalised_reward'] == pytest.approx(sampled[1]['normalised_reward'],
                                                            rel=1e-3)
    assert sampled[0]['normalised_reward'] != pytest.approx(records['normalised_reward'],
                                                            rel=0.05)
    with pytest.raises(ValueError, match='mean'):
        evaluate_checkpoint(checkpoint, episodes=1, actions='greedy')


def test_summarise_gives_the_protocols_figures_exactly():
    from reff_policy.evaluate import summarise

    records = {'success': [True, False, True, False], 'timesteps': [100, 1000, 300, 1000],
               'normalised_reward': [0.1, -0.2, 0.3, 0.0],
               'visibility': [1.0, 0.5, 0.75, 0.25],
               'value': [1.0, 2.0, 3.0, 4.0], 'resistance': [4.0, 3.0, 2.0, 1.0]}
    figures = summarise(records)
    assert figures['episodes'] == 4 and figures['success_rate'] == 50.0
    # numpy's linear percentiles of 100, 300, 1000, 1000.
    assert (figures['timesteps_p25'], figures['timesteps_median'],
            figures['timesteps_p75']) == (250.0, 650.0, 1000.0)
    assert figures['normalised_reward_median'] == pytest.approx(0.05)
    assert figures['normalised_reward_p25'] == pytest.approx(-0.05)
    assert figures['normalised_reward_p75'] == pytest.approx(0.15)
    assert figures['goal_visibility'] == 62.5
    # V rises exactly as R_eff falls: Spearman +1 with -R_eff.
    assert figures['spearman_value_vs_minus_reff'] == pytest.approx(1.0)
    few = dict(records, value=[1.0, 2.0], resistance=[2.0, 1.0])
    assert math.isnan(summarise(few)['spearman_value_vs_minus_reff'])


def test_loss_plateau_is_the_update_after_the_last_one_off_the_final_level(tmp_path):
    from reff_policy.evaluate import loss_plateau

    def plateau(losses):
        path = tmp_path / 'metrics.csv'
        with open(path, 'w', newline='') as stream:
            writer = csv.writer(stream)
            writer.writerow(['update', 'value_loss'])
            writer.writerows((k + 1, loss) for k, loss in enumerate(losses))
        return loss_plateau(path)

    # Final level: the median of the last 10% (here the last update, 1.0). Updates 1-3 are
    # more than 10% away; from update 4 on every loss stays within 10%.
    assert plateau([10.0, 5.0, 2.0, 1.05, 0.98, 1.0, 1.02, 0.99, 1.01, 1.0]) == 4
    assert plateau([1.0, 1.05, 0.95, 1.0]) == 1  # within 10% from the start
    assert plateau([1.0, 1.0, 3.0, 1.0]) == 4  # a late excursion moves it
    assert plateau([1.0]) is None  # one update is no curve
    assert loss_plateau(tmp_path / 'missing.csv') is None


def test_benchmark_grid_trains_evaluates_and_reports(tmp_path, capsys):
    from reff_policy.benchmark import main

    small = '--num-envs 2 --rollout-steps 64 --minibatch-size 64 --max-episode-steps 100'
    code = main(['--tasks', 'fading0', '--methods', 'ppo', 'reff', '--seeds', '1',
                 '--total-steps', '256', '--episodes', '2', '--jobs', '2',
                 '--train-args', small,
                 '--runs', str(tmp_path / 'runs'), '--output', str(tmp_path / 'results')])
    assert code == 0
    # Each run was evaluated in its slot as soon as it was trained.
    assert (tmp_path / 'runs' / 'fading0__reff__1' / 'evaluation_2.json.gz').stat().st_mtime < (
        tmp_path / 'results' / 'report.md').stat().st_mtime
    assert 'evaluating fading0 reff seed 1' in capsys.readouterr().out
    report = (tmp_path / 'results' / 'report.md').read_text()
    assert '## fading0' in report and '| ppo | 1 | 2 |' in report and '| reff | 1 | 2 |' in report
    assert (tmp_path / 'results' / 'fading0_learning_curves.png').is_file()
    # A finished grid is reused, not retrained.
    before = (tmp_path / 'runs' / 'fading0__ppo__1' / 'final.pt').stat().st_mtime
    assert main(['--tasks', 'fading0', '--methods', 'ppo', '--seeds', '1', '--total-steps',
                 '256', '--episodes', '1', '--train-args', small,
                 '--runs', str(tmp_path / 'runs'), '--output', str(tmp_path / 'again')]) == 0
    assert (tmp_path / 'runs' / 'fading0__ppo__1' / 'final.pt').stat().st_mtime == before
    assert 'Runtime per training iteration' in report and '| ppo | ' in report
    # A grid asking for other settings is refused before it trains or reports anything.
    capsys.readouterr()
    assert main(['--tasks', 'fading0', '--methods', 'ppo', '--seeds', '1', '2',
                 '--total-steps', '256', '--episodes', '1',
                 '--train-args', small + ' --cost-coefficient 0.1',
                 '--runs', str(tmp_path / 'runs'), '--output', str(tmp_path / 'other')]) == 2
    refusal = capsys.readouterr().err
    assert 'fading0__ppo__1 (final.pt): cost_coefficient: 1.0 -> 0.1' in refusal
    assert 'fading0__ppo__1 (checkpoint.pt): cost_coefficient: 1.0 -> 0.1' in refusal
    assert (tmp_path / 'runs' / 'fading0__ppo__1' / 'final.pt').stat().st_mtime == before
    assert not (tmp_path / 'runs' / 'fading0__ppo__2').exists()
    assert not (tmp_path / 'other' / 'report.md').exists()
    # --no-train reports what has finished and names what is missing, training nothing.
    assert main(['--tasks', 'fading0', '--methods', 'ppo', 'reff', '--seeds', '1', '2',
                 '--total-steps', '256', '--episodes', '1', '--no-train', '--train-args', small,
                 '--runs', str(tmp_path / 'runs'), '--output', str(tmp_path / 'partial')]) == 0
    partial = (tmp_path / 'partial' / 'report.md').read_text()
    assert 'fading0 ppo seed 2, fading0 reff seed 2' in partial
    assert not (tmp_path / 'runs' / 'fading0__ppo__2').exists()
    # The final policy is weights and counters only (checkpoint.pt keeps Adam for resuming).
    final = torch.load(tmp_path / 'runs' / 'fading0__ppo__1' / 'final.pt', weights_only=True)
    assert 'optimizer' not in final['extra'] and final['extra']['global_step'] >= 256
    assert 'optimizer' in torch.load(tmp_path / 'runs' / 'fading0__ppo__1' / 'checkpoint.pt',
                                     weights_only=True)['extra']


def test_a_run_evaluation_is_cached_by_the_checkpoints_digest(tmp_path, monkeypatch):
    from reff_policy import benchmark

    folder = tmp_path / 'run'
    folder.mkdir()
    (folder / 'final.pt').write_bytes(b'weights one')
    calls = []
    monkeypatch.setattr(benchmark, 'evaluate_checkpoint',
                        lambda path, episodes: calls.append(path.read_bytes()) or {
                            'success': [len(calls)]})
    assert benchmark.evaluation_of(folder, 3) == {'success': [1]}
    # The per-step values are kept to 6 significant digits, the same returned as cached.
    assert benchmark.kept_records({'success': [True], 'value': [-2.4631564617156982],
                                   'resistance': [0.582293775540157, math.inf]}) == {
        'success': [True], 'value': [-2.46316], 'resistance': [0.582294, math.inf]}
    with gzip.open(folder / 'evaluation_3.json.gz', 'rt') as stream:
        assert json.load(stream)['checkpoint_sha256'] == hashlib.sha256(
            b'weights one').hexdigest()
    # A clone's file times say nothing: an older-looking cache of the same weights holds.
    os.utime(folder / 'evaluation_3.json.gz', (0, 0))
    assert benchmark.evaluation_of(folder, 3) == {'success': [1]} and len(calls) == 1
    # Other weights (a retrained run), however old they look, are evaluated afresh.
    (folder / 'final.pt').write_bytes(b'weights two')
    os.utime(folder / 'final.pt', (0, 0))
    assert benchmark.evaluation_of(folder, 3) == {'success': [2]}
    assert calls == [b'weights one', b'weights two']
    # A plain cache from before the digest counts while it is newer than the checkpoint.
    (folder / 'evaluation_3.json.gz').unlink()
    (folder / 'evaluation_3.json').write_text('{"success": [7]}')
    assert benchmark.evaluation_of(folder, 3) == {'success': [7]} and len(calls) == 2


def test_any_gymnasium_box_env_trains_for_the_peer_check(tmp_path):
    with pytest.raises(ValueError, match='plain PPO'):
        TrainConfig(gym_env='Pendulum-v1', method='reff')
    config = TrainConfig(gym_env='Pendulum-v1', method='ppo', total_steps=256, num_envs=2,
                         rollout_steps=64, minibatch_size=64, epochs=1, output=str(tmp_path),
                         tensorboard=False)
    trainer = Trainer(config, quiet=True)
    metrics = trainer.run()
    assert trainer.action_size == 1 and metrics['global_step'] == 256
    model, layout, _ = load_checkpoint(trainer.folder / 'final.pt')
    assert layout.size == 3 and model.actor.out_features == 1
    assert trainer.folder.name == 'Pendulum-v1__ppo__1'


def test_reff_train_builds_its_reward_without_step_4_when_told():
    for join in (True, False):
        config = TrainConfig(task='navigation', level=1, method='reff', num_envs=2,
                             join_representatives=join)
        envs = make_envs(config)
        try:
            assert envs.reward_core.config.graph.join_representatives is join
        finally:
            envs.close()


@pytest.mark.parametrize('vector_env', ['batched', 'sync'])
def test_the_sparse_rewards_k_reaches_the_training_envs(vector_env):
    # A.14's dense reward is the sparse rule with K = 1: progress paid at every step, x10.
    config = TrainConfig(task='navigation', level=1, method='ppo', num_envs=2, sparse_every=1,
                         vector_env=vector_env)
    envs = make_envs(config)
    try:
        envs.reset(seed=4)
        rewards = [envs.step(np.full((2, 2), 0.8, dtype=np.float32))[1] for _ in range(5)]
    finally:
        envs.close()
    # Driving ahead from the start changes the goal distance at every step: no step pays 0.
    assert np.count_nonzero(np.asarray(rewards)) == 10
    with pytest.raises(ValueError, match='sparse_every must be at least 1'):
        TrainConfig(sparse_every=0)


@pytest.mark.parametrize('vector_env', ['batched', 'sync'])
def test_the_masked_goal_bonus_and_the_cost_reach_the_training_envs(vector_env):
    config = TrainConfig(task='navigation', level=1, method='ppo', num_envs=2,
                         sparse_bonus='masked', cost_coefficient=1.5, vector_env=vector_env)
    envs = make_envs(config)
    try:
        rules = ([envs.reward_rule] if vector_env == 'batched'
                 else [env.unwrapped.reward_rule for env in envs.envs])
    finally:
        envs.close()
    assert [(rule.sparse_bonus, rule.cost_coefficient) for rule in rules] == [
        ('masked', 1.5)] * len(rules)
    assert TrainConfig().cost_coefficient == 1.0
    with pytest.raises(ValueError, match='cost_coefficient'):
        TrainConfig(cost_coefficient=-1.0)
