"""The grid on Ray Tune trains the same runs as the local backend."""

import argparse
import csv
from pathlib import Path

import pytest
import torch

from reff_policy.benchmark import finished, run_folder, train_arguments, train_grid
from reff_policy.checkpoint import load_checkpoint
from reff_policy.config import config_from_arguments, parser_for, TrainConfig
from reff_policy.train import Trainer

pytest.importorskip('ray.tune')

GRID = [('navigation0', 'ppo', 1), ('navigation0', 'reff', 2)]
TIMING = {'steps_per_second', 'seconds_per_update', 'bonus_seconds'}


def grid_args(runs: Path, backend: str) -> argparse.Namespace:
    """Return reff_benchmark's arguments for a tiny grid: 2 runs x 2 updates."""
    return argparse.Namespace(
        runs=runs, total_steps=160, jobs=2, backend=backend, address='', storage=None,
        cpus_per_trial=1, max_failures=1,
        train_args='--num-envs 2 --rollout-steps 40 --minibatch-size 40 --checkpoint-every 1 '
                   '--no-tensorboard')


def rows(folder: Path) -> list[dict[str, str]]:
    """Return a run's metrics without its timing columns."""
    with open(folder / 'metrics.csv') as stream:
        return [{k: v for k, v in row.items() if k not in TIMING}
                for row in csv.DictReader(stream)]


def test_ray_trains_the_runs_the_local_backend_trains(tmp_path):
    local, ray = tmp_path / 'local', tmp_path / 'ray'
    for runs, backend in ((local, 'local'), (ray, 'ray')):
        runs.mkdir()
        train_grid(GRID, grid_args(runs, backend))
    for item in GRID:
        ours, theirs = run_folder(ray, *item), run_folder(local, *item)
        assert finished(ours, 160) and rows(ours) == rows(theirs)
        assert [int(r['update']) for r in rows(ours)] == [1, 2]
        mine, _, _ = load_checkpoint(ours / 'final.pt')
        peer, _, _ = load_checkpoint(theirs / 'final.pt')
        for a, b in zip(mine.state_dict().values(), peer.state_dict().values()):
            assert torch.equal(a, b)
    # Tune kept the experiment and each trial's last checkpoint under <runs>/ray.
    experiments = list((ray / 'ray').glob('reff_benchmark_*'))
    assert len(experiments) == 1
    assert len(list(experiments[0].glob('*/checkpoint_*/checkpoint.pt'))) == len(GRID)


def test_a_grid_whose_runs_have_finished_starts_no_ray(tmp_path, monkeypatch):
    runs = tmp_path / 'runs'
    runs.mkdir()
    args = grid_args(runs, 'ray')
    # The finished run, trained in this process as reff_train would train it.
    parser = parser_for(TrainConfig, 'reff_train')
    Trainer(config_from_arguments(TrainConfig, vars(parser.parse_args(
        train_arguments(*GRID[0], args)))), quiet=True).run()
    assert finished(run_folder(runs, *GRID[0]), 160)

    def refuse(*_: object) -> None:
        raise AssertionError('ray was started for a finished grid')

    import reff_policy.ray_grid
    monkeypatch.setattr(reff_policy.ray_grid, 'train_on_ray', refuse)
    train_grid(GRID[:1], args)
