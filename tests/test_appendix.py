"""reff_appendix: each appendix arm trained in its own folder, set beside the grid and paper."""

import json
import shutil

import pytest
import torch

from reff_policy import appendix, benchmark
from reff_policy.appendix import Arm, cells, reference_arms, relative_change

SMALL = '--num-envs 2 --rollout-steps 64 --minibatch-size 64 --max-episode-steps 60'


def test_every_arm_has_a_reference_on_its_own_seeds_and_tasks():
    references = {r.seeds: r for r in reference_arms()}
    assert set(references) == {(1, 2), (1, 2, 3)}
    for arm in appendix.ARMS:
        assert set(arm.tasks) <= set(references[arm.seeds].tasks)
    assert references[(1, 2)].tasks == appendix.LEVEL1
    assert references[(1, 2, 3)].tasks == ('navigation0', 'building0', 'fading0',
                                           'navigation2', 'building2', 'fading2')
    assert [a.name for a in appendix.ARMS] == ['tau_0.08', 'tau_0.09', 'tau_0.11', 'tau_0.12',
                                               'no_joins', 'dense']


def test_cells_and_changes_read_as_the_report_prints_them():
    summary = {'success_rate': 97.25, 'timesteps_median': 135.0, 'timesteps_p25': 92.0,
               'timesteps_p75': 192.5, 'normalised_reward_median': 0.017851,
               'normalised_reward_p25': 0.01211, 'normalised_reward_p75': 0.02249,
               'per_seed': {'2': {'success_rate': 96.5}, '1': {'success_rate': 98.0}}}
    assert cells(summary) == ['97.2', '135 (92; 192)', '0.01785 (0.01211; 0.02249)',
                              '98.0 / 96.5']
    assert relative_change(110.0, 100.0) == '+10.0%'
    assert relative_change(0.0092, 0.01) == '-8.0%'
    assert relative_change(1.0, 0.0) == '-'
    assert relative_change(-0.02, -0.01) == '-100.0%'  # a negative reward falling further


def test_a_tiny_appendix_trains_each_arm_with_its_option_and_reports_it(tmp_path, monkeypatch):
    monkeypatch.setattr(appendix, 'ARMS', (
        Arm('tau_0.08', '--tau 0.08', ('navigation1',), (1,), 'tau 0.08'),
        Arm('no_joins', '--no-join-representatives', ('navigation1',), (1,), 'no joins'),
        Arm('dense', '--sparse-every 1', ('navigation0',), (1,), 'dense')))
    monkeypatch.setattr(appendix, 'LEVEL1', ('navigation1',))
    tuned = tmp_path / 'best.json'
    tuned.write_text(json.dumps({'best': {'reff': 40.0}, 'method_args': ['reff=--alpha 40'],
                                 'incomplete': []}))
    budget = ['--total-steps', '128', '--episodes', '2']
    grid = tmp_path / 'grid'
    # The grid's own reff runs, the reference: trained as the nine-task grid trains them.
    assert benchmark.main(['--tasks', 'navigation1', 'navigation0', '--methods', 'reff',
                           '--seeds', '1', *budget, '--tuned', str(tuned),
                           f'--train-args={SMALL}', '--runs', str(grid),
                           '--output', str(tmp_path / 'grid_report')]) == 0
    out = tmp_path / 'appendix'
    command = ['--tuned', str(tuned), '--grid', str(grid), '--output', str(out), *budget,
               f'--train-args={SMALL}']
    assert appendix.main(command) == 0

    def config(arm: str, task: str) -> dict:
        final = out / arm / 'runs' / f'{task}__reff__1' / 'final.pt'
        return json.loads(torch.load(final, weights_only=True)['extra']['config'])
    assert config('tau_0.08', 'navigation1')['reward']['tau'] == 0.08
    assert config('no_joins', 'navigation1')['join_representatives'] is False
    assert config('dense', 'navigation0')['sparse_every'] == 1
    assert config('dense', 'navigation0')['reward']['alpha'] == 40.0
    report = (out / 'report.md').read_text()
    assert report.count('| tau 0.1, sparse, Algorithm 1 (the grid) | 1 | ') == 2
    assert "| tau 0.1, the grid's sparse reward | 1 | " in report
    assert '| tau 0.08 | 1 | ' in report and '| no joins | 1 | ' in report
    assert '| dense | 1 | ' in report and 'Without the joins: median steps ' in report
    assert '+10% steps, -8.4% reward (A.12 text; the levels not named)' in report
    assert '| dense (K = 1) | 100 [Table 6, dense row] | 51.5 (43; 67.75) [Table 6' in report
    # Resumed, nothing is trained again and the report is the same.
    stamps = {p: p.stat().st_mtime_ns for p in out.glob('*/runs/*/final.pt')}
    assert appendix.main(command) == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob('*/runs/*/final.pt')} == stamps
    assert (out / 'report.md').read_text() == report
    # A grid trained with other settings than asked is no reference: the appendix stops
    # before any arm (a fresh output has none to refuse it first).
    other = ['--tuned', str(tuned), '--grid', str(grid), *budget,
             f'--train-args={SMALL} --gamma 0.9']
    assert appendix.main([*other, '--output', str(tmp_path / 'other')]) == 2
    assert not list((tmp_path / 'other').glob('*/runs/*/final.pt'))
    # The grid's runs are never trained here: one missing stays missing, and is said so.
    shutil.rmtree(grid / 'navigation0__reff__1')
    assert appendix.main([*command, '--arms', 'dense']) == 0
    assert not (grid / 'navigation0__reff__1').exists()
    assert "| tau 0.1, the grid's sparse reward | the grid's runs not all finished |" in (
        out / 'report.md').read_text()
    with pytest.raises(SystemExit):
        appendix.main([*command[:2], '--grid', str(tmp_path / 'no_such_grid'), '--no-train'])
