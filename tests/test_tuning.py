"""reff_tune: the same grid for every method, the best value carried forward."""

import argparse
import json
import math
from pathlib import Path
import shutil

import pytest
import torch

from reff_policy import benchmark
from reff_policy.config import METHODS, parser_for, TrainConfig
from reff_policy.tuning import (best_point, grid_values, Knob, KNOBS, main, method_args, past_edge,
                                point_name)


def test_every_method_but_plain_ppo_has_a_knob_that_reff_train_takes():
    assert set(KNOBS) == set(METHODS) - {'ppo'}
    parser = parser_for(TrainConfig, 'reff_train')
    options = {a for action in parser._actions for a in action.option_strings}
    assert {k.option for k in KNOBS.values()} <= options


def test_the_grid_is_the_same_factors_of_each_default_a_ceiling_shifting_it_down():
    assert grid_values(Knob('--alpha', 10.0, '')) == [2.5, 10.0, 40.0]
    assert grid_values(Knob('--p', 1.0, '', ceiling=1.0)) == [0.0625, 0.25, 1.0]
    assert grid_values(Knob('--p', 0.1, '', ceiling=1.0)) == [0.025, 0.1, 0.4]
    assert all(len(grid_values(k)) == 3 for k in KNOBS.values())
    assert point_name('reff', 2.5) == 'reff__alpha_2.5'
    assert point_name('mega', 0.0625) == 'mega__mega_probability_0.0625'


def test_the_best_point_is_the_most_successful_then_the_quickest_then_the_default():
    points = {1.0: {'success_rate': 90.0, 'timesteps_median': 80.0},
              4.0: {'success_rate': 95.0, 'timesteps_median': 120.0},
              0.25: {'success_rate': 95.0, 'timesteps_median': 100.0}}
    assert best_point(points, 1.0) == 0.25
    # Every point failing alike moves nothing: the default stays.
    failing = {v: {'success_rate': 0.0, 'timesteps_median': 1000.0} for v in (0.25, 1.0, 4.0)}
    assert best_point(failing, 1.0) == 1.0
    del failing[1.0]
    assert best_point({0.0625: failing[0.25], 0.25: failing[4.0]}, 1.0) == 0.25


def test_a_best_on_the_grids_edge_extends_it_by_the_grids_own_step():
    alpha = Knob('--alpha', 10.0, '')
    grid = grid_values(alpha)
    assert past_edge(alpha, grid, 40.0) == 160.0
    assert past_edge(alpha, grid, 2.5) == 0.625
    assert past_edge(alpha, grid, 10.0) is None
    assert past_edge(alpha, [5.0, 20.0], 20.0, (0.5, 2.0)) == 80.0
    assert past_edge(alpha, [10.0], 10.0, (1.0,)) is None
    # A factor given twice is one grid point, and no step of x1.
    assert past_edge(alpha, [2.5, 10.0, 10.0], 2.5, (0.25, 1.0, 1.0)) == 0.625
    with pytest.raises(SystemExit):
        main(['--factors', '1', '1', '4', '--no-train', '--output', 'unused'])
    with pytest.raises(SystemExit):
        main(['--factors', '0', '1', '--no-train', '--output', 'unused'])
    # A probability stops at its ceiling: from 1 nowhere, from 0.4 to 1 and no further.
    mega = Knob('--p', 0.1, '', ceiling=1.0)
    assert past_edge(mega, [0.0625, 0.25, 1.0], 1.0) is None
    assert past_edge(mega, [0.025, 0.1, 0.4], 0.4) == 1.0
    assert past_edge(mega, [0.0625, 0.25, 1.0], 0.0625) == 0.015625


def test_the_knobs_start_from_reff_trains_own_defaults():
    config = TrainConfig()
    assert KNOBS['reff'].default == config.reward.alpha
    assert KNOBS['ppo_ent'].default == TrainConfig(method='ppo_ent').entropy > 0.0
    assert (KNOBS['srl_std'].default, KNOBS['ngu'].default, KNOBS['aim'].default,
            KNOBS['mega'].default, KNOBS['gcpo'].default) == (
        config.srl.eta0, config.ngu.weight, config.aim.weight, config.mega.probability,
        config.gcpo.kl_coefficient)


def test_method_args_reach_only_their_method_after_the_common_options(tmp_path):
    items = method_args({'reff': 2.5, 'aim': 4.0})
    assert items == ['aim=--aim-weight 4', 'reff=--alpha 2.5']
    args = argparse.Namespace(total_steps=10, runs=Path('runs'), train_args='--num-envs 2',
                              method_args=items)
    reff = benchmark.train_arguments('navigation1', 'reff', 1, args)
    assert reff[-4:] == ['--num-envs', '2', '--alpha', '2.5']
    assert '--aim-weight' not in benchmark.train_arguments('navigation1', 'ppo', 1, args)
    where = ['--runs', str(tmp_path / 'runs'), '--output', str(tmp_path / 'out'), '--no-train']
    with pytest.raises(SystemExit):
        benchmark.main(['--method-args', 'nonsense=--alpha 1', *where])
    with pytest.raises(SystemExit):
        benchmark.main(['--method-args', '--alpha 1', *where])
    assert not (tmp_path / 'runs').exists()


def test_a_tiny_grid_trains_each_value_and_carries_the_best_forward(tmp_path):
    small = '--num-envs 2 --rollout-steps 64 --minibatch-size 64 --max-episode-steps 60'
    grid = ['--task', 'navigation0', '--methods', 'reff', '--seeds', '1', '--factors', '0.5',
            '2', '--edge-steps', '1', '--total-steps', '128', '--episodes', '2']
    assert main([*grid, '--train-args', small, '--output', str(tmp_path)]) == 0
    trained = sorted(float(p.name.rpartition('_')[2]) for p in tmp_path.glob('reff__alpha_*'))
    # Two points have a best on an edge whichever wins: one more past it, the grid's step out.
    assert len(trained) == 3 and {5.0, 20.0} < set(trained)
    assert trained[0] == 1.25 or trained[2] == 80.0
    for alpha in trained:
        run = tmp_path / point_name('reff', alpha) / 'runs' / 'navigation0__reff__1'
        config = json.loads(torch.load(run / 'final.pt', weights_only=True)['extra']['config'])
        assert (config['reward']['alpha'], config['num_envs']) == (alpha, 2)
    best = json.loads((tmp_path / 'best.json').read_text())
    assert set(best['best']) == {'reff'} and best['best']['reff'] in trained
    assert best['method_args'] == [f"reff=--alpha {best['best']['reff']:g}"]
    assert best['edge_steps'] == 1 and best['incomplete'] == []
    # A best still on an edge once the one extension is spent is named as such.
    edge = past_edge(KNOBS['reff'], trained, best['best']['reff'], (0.5, 2.0)) is not None
    assert best['at_edge'] == (['reff'] if edge else [])
    assert ('Chosen at the edge of the grid' in (tmp_path / 'report.md').read_text()) == edge
    report = (tmp_path / 'report.md').read_text()
    assert report.count('| reff | --alpha |') == 3
    assert report.count('| yes |') == 1
    # Asked for other settings than its runs', the tuning stops and chooses nothing.
    chosen = (tmp_path / 'best.json').read_text()
    assert main([*grid, '--train-args', small + ' --cost-coefficient 0.1', '--no-train',
                 '--output', str(tmp_path)]) == 2
    assert (tmp_path / 'best.json').read_text() == chosen
    # Reported again without training: the same choice; a value never trained is named.
    again = tmp_path / 'again'
    assert main([*grid, '--no-train', '--output', str(again)]) == 0
    assert json.loads((again / 'best.json').read_text())['incomplete'] == [
        'reff__alpha_5', 'reff__alpha_20']
    assert 'no value chosen' in (again / 'report.md').read_text()
    # Without its edge's extension trained, no value is chosen either.
    (tmp_path / 'best.json').unlink()
    edge = max(trained, key=lambda v: abs(math.log(v / 10.0)))
    shutil.rmtree(tmp_path / point_name('reff', edge))
    assert main([*grid, '--train-args', small, '--no-train', '--output', str(tmp_path)]) == 0
    outcome = json.loads((tmp_path / 'best.json').read_text())
    assert outcome['best'] == {} and outcome['incomplete'] == [point_name('reff', edge)]
