"""Every committed run is whole: its policy, its finished log and the evaluation of that policy."""

import csv
import gzip
import hashlib
import json

import pytest

from conftest import REPO
from reff_policy.checkpoint import load_checkpoint

RUNS = sorted(p.parent for p in (REPO / 'results').glob('**/runs/*/final.pt'))


def test_the_results_hold_committed_runs():
    assert len(RUNS) >= 4


@pytest.mark.parametrize('folder', RUNS, ids=lambda p: str(p.relative_to(REPO / 'results')))
def test_a_committed_run_is_its_policy_its_log_and_that_policys_evaluation(folder):
    _, layout, extra = load_checkpoint(folder / 'final.pt')  # weights only, no pickled code
    config = json.loads(extra['config'])
    assert 'optimizer' not in extra  # the final policy, not a resume checkpoint
    # A run on a Gymnasium id (Safety-Gymnasium's own task) is named after the id.
    task = config.get('gym_env', '').replace('/', '_') or f'{config["task"]}{config["level"]}'
    assert folder.name == f'{task}__{config["method"]}__{config["seed"]}'
    with open(folder / 'metrics.csv') as stream:
        rows = list(csv.DictReader(stream))
    assert int(rows[-1]['global_step']) == extra['global_step'] >= config['total_steps']
    digest = hashlib.sha256((folder / 'final.pt').read_bytes()).hexdigest()
    # 200 episodes (section 5's protocol) for the grids; the tuning grid's runs keep 100.
    evaluations = sorted(folder.glob('evaluation_*.json.gz'))
    assert evaluations, folder
    for path in evaluations:
        with gzip.open(path, 'rt') as stream:
            evaluation = json.load(stream)
        episodes = int(path.name.split('_')[1].split('.')[0])
        assert evaluation['checkpoint_sha256'] == digest and evaluation['episodes'] == episodes
        assert len(evaluation['records']['success']) == episodes
    assert 'tuning' in folder.parts[-4] or (folder / 'evaluation_200.json.gz').is_file()
