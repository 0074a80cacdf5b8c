"""The analysis scripts under results/ that results/README.md quotes run on committed runs."""

import json
import os
from pathlib import Path
import re
import subprocess
import sys

import pytest

from conftest import REPO

RUN = REPO / 'results/nine_cost1_2M/runs/navigation0__reff__3'
"""A committed run with short episodes (navigation0, 99-100% success)."""

pytestmark = pytest.mark.skipif(not (RUN / 'final.pt').is_file(), reason='run not committed')


def _script(name: str, *args: str) -> str:
    result = subprocess.run([sys.executable, str(REPO / 'results' / name), *args],
                            capture_output=True, text=True, timeout=300, cwd=REPO,
                            env=dict(os.environ, OMP_NUM_THREADS='1'))
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout


def test_mean_action_probe_reports_each_episode_and_the_gaussian():
    out = _script('mean_action_probe.py', str(RUN / 'final.pt'), '--episodes', '2')
    episodes = re.findall(r'episode (\d): success (True|False), (\d+) steps', out)
    assert [e[0] for e in episodes] == ['0', '1']
    assert all(1 <= int(steps) <= 1000 for _, _, steps in episodes)
    # The goal distance ends where the episode ended: at the goal (0.3 m zone) on success.
    ends = [float(d) for d in re.findall(r'end (\d+\.\d+);', out)]
    for (_, success, _), end in zip(episodes, ends):
        assert (end <= 0.35) == (success == 'True')
    assert re.search(r'the Gaussian over \d+ states: mean before clipping', out)


def test_sampled_actions_writes_and_resumes_its_table(tmp_path):
    output = tmp_path / 'sampled.json'
    out = _script('sampled_actions.py', '--episodes', '3', '--output', str(output), str(RUN))
    row = json.loads(output.read_text())[RUN.name]
    # The mean-action figure is the committed 200-episode evaluation's.
    assert row['mean'] == pytest.approx(100.0)
    assert row['sampled'] in (0.0, 100 / 3, 200 / 3, 100.0)
    assert '| navigation0 reff | 1 | 100.0 (100) |' in out
    # A second call reads the table instead of evaluating again.
    output.write_text(json.dumps({RUN.name: dict(row, sampled=-1.0)}))
    assert 'sampled  -1.0%' in _script('sampled_actions.py', '--episodes', '3', '--output',
                                       str(output), str(RUN))


def test_the_scripts_are_quoted_with_runs_that_exist():
    readme = (REPO / 'results/README.md').read_text()
    for name in ('sampled_actions.py', 'mean_action_probe.py', 'seed_tests.py',
                 'paired_seeds.py'):
        assert f'results/{name}' in readme
    for path in re.findall(r'results/nine_cost1_2M/runs/(\w+__\w+__\d)/final\.pt', readme):
        assert (REPO / 'results/nine_cost1_2M/runs' / path / 'final.pt').is_file(), path
    assert Path(REPO / 'results/nine_cost1_2M/sampled_actions/level2.json').is_file()


def test_seed_tests_prints_a_p_value_per_task_and_rival(tmp_path):
    def cell(values):
        return {'per_seed': {str(s): {'success_rate': v} for s, v in enumerate(values, 1)}}
    summary = {'navigation2': {'reff': cell([90, 95, 99]), 'ppo': cell([10, 20, 30])}}
    path = tmp_path / 'results.json'
    path.write_text(json.dumps(summary))
    out = _script('seed_tests.py', str(path), '--method', 'reff', '--against', 'ppo')
    # Three seeds each, every reff seed above every ppo seed: p = 1 / C(6, 3) = 0.05.
    assert '| navigation2 | reff | ppo | 3 / 3 | 94.7 | 20.0 | 0.050 |' in out


def test_paired_seeds_pairs_each_seed_of_both_and_tests_the_rise(tmp_path):
    def cell(values):
        return {'per_seed': {str(s): {'success_rate': v} for s, v in values.items()}}
    reference = {'building2': {'reff': cell({1: 10.0, 2: 60.0, 3: 15.0, 4: 8.0, 5: 99.0})},
                 'fading2': {'reff': cell({1: 90.0})}}
    variation = {'building2': {'reff': cell({1: 80.0, 2: 70.0, 3: 90.0, 4: 50.0, 5: 98.0,
                                             6: 100.0})},
                 'navigation2': {'reff': cell({1: 50.0})}}
    (tmp_path / 'a.json').write_text(json.dumps(reference))
    (tmp_path / 'b.json').write_text(json.dumps(variation))
    out = _script('paired_seeds.py', str(tmp_path / 'a.json'), str(tmp_path / 'b.json'))
    # Seeds 1-5 only (6 has no reference); four rose, one fell by less than any rise:
    # signed ranks give W+ = 14 of 15, p = 2 / 32.
    assert ('| building2 | 5 | 1: 10.0 -> 80.0, 2: 60.0 -> 70.0, 3: 15.0 -> 90.0, '
            '4: 8.0 -> 50.0, 5: 99.0 -> 98.0 | 38.4 | 77.6 | 4 / 1 | 0.062 |') in out
    # A task missing from either side has no row.
    assert 'fading2' not in out and 'navigation2' not in out
    # Several methods: a row per task and method, each naming its method; a method on one
    # side only has none.
    reference['building2']['aim'] = cell({1: 50.0, 2: 40.0})
    variation['building2']['aim'] = cell({1: 30.0, 2: 40.0})
    variation['building2']['ngu'] = cell({1: 30.0})
    (tmp_path / 'a.json').write_text(json.dumps(reference))
    (tmp_path / 'b.json').write_text(json.dumps(variation))
    out = _script('paired_seeds.py', str(tmp_path / 'a.json'), str(tmp_path / 'b.json'),
                  '--method', 'reff', 'aim', 'ngu')
    assert '| building2 | reff | 5 | 1: 10.0 -> 80.0' in out
    assert ('| building2 | aim | 2 | 1: 50.0 -> 30.0, 2: 40.0 -> 40.0 | 45.0 | 35.0 | 0 / 1 |'
            in out)
    assert '| ngu |' not in out and out.splitlines()[0].startswith('| task | method | seeds |')
