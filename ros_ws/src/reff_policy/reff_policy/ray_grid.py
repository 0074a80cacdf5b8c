"""
The benchmark grid on Ray Tune: each (task, method, seed) run is one trial.

``reff_benchmark --backend ray [--address ADDR]`` hands the runs that have not finished to
:func:`train_on_ray`. Each trial is a function trainable that trains in its worker
process exactly as ``reff_train`` would (the same arguments, so the same runs: one seed
repeats a run whichever backend trained it), reports every update's metrics to Tune and,
at each checkpoint of the run, the checkpoint too. A trial that fails is retried
(``--max-failures``) from its last checkpoint; a grid whose driver was killed continues
with ``Tuner.restore`` from ``--storage`` when the same command runs again. The run folders
(``--runs``) are what the report reads, as with the local backend, so on a cluster they
and ``--storage`` must be on storage every node sees.
"""

import argparse
import hashlib
from pathlib import Path
import shutil
import tempfile

from reff_policy.config import config_from_arguments, parser_for, TrainConfig
from reff_policy.train import Trainer

EXPERIMENT = 'reff_benchmark'
"""The Tune experiments' name, followed by a digest of the grid's runs (its folder under
``--storage``): the same command finds its experiment again, another grid starts its own."""
KEPT = ('checkpoint.pt', 'metrics.csv')
"""What a Tune checkpoint of a run holds: enough to resume it."""


def train_trial(config: dict) -> None:
    """Train one run as ``reff_train <config['arguments']>``, reporting through Tune."""
    from ray import tune

    parser = parser_for(TrainConfig, 'reff_train')
    train_config = config_from_arguments(TrainConfig, vars(parser.parse_args(
        config['arguments'])))
    trainer = Trainer(train_config, quiet=True)
    checkpoint = tune.get_checkpoint()
    if checkpoint is not None:
        # A retried or restored trial: the run folder may be gone or ahead of Tune's copy.
        with checkpoint.as_directory() as kept:
            trainer.folder.mkdir(parents=True, exist_ok=True)
            for name in KEPT:
                if (Path(kept) / name).is_file():
                    shutil.copy2(Path(kept) / name, trainer.folder / name)
    trainer.resume()

    def report(metrics: dict[str, float], saved: Path | None) -> None:
        if saved is None:
            tune.report(metrics)
            return
        with tempfile.TemporaryDirectory() as folder:
            for name in KEPT:
                shutil.copy2(trainer.folder / name, Path(folder) / name)
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(folder))

    trainer.run(on_update=report)


def train_on_ray(runs: list[list[str]], args: argparse.Namespace) -> None:
    """Train each run (its ``reff_train`` arguments) as a Tune trial; raise if one failed."""
    import ray
    from ray import tune

    storage = Path(args.storage or args.runs / 'ray').resolve()
    if args.address:
        ray.init(address=args.address, log_to_driver=False)
    else:
        ray.init(num_cpus=args.jobs * args.cpus_per_trial, include_dashboard=False,
                 log_to_driver=False)
    try:
        trainable = tune.with_resources(train_trial, {'cpu': args.cpus_per_trial})
        name = f'{EXPERIMENT}_{hashlib.sha256(repr(runs).encode()).hexdigest()[:12]}'
        if tune.Tuner.can_restore(str(storage / name)):
            tuner = tune.Tuner.restore(str(storage / name), trainable, resume_errored=True)
        else:
            tuner = tune.Tuner(
                trainable, param_space={'arguments': tune.grid_search(runs)},
                run_config=tune.RunConfig(
                    name=name, storage_path=str(storage), verbose=0,
                    failure_config=tune.FailureConfig(max_failures=args.max_failures),
                    checkpoint_config=tune.CheckpointConfig(num_to_keep=1)))
        results = tuner.fit()
        failed = [result.path for result in results if result.error is not None]
        if failed:
            raise RuntimeError(f'{len(failed)} training trials failed: {failed}')
    finally:
        ray.shutdown()
