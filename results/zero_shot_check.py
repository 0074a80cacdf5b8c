"""
Policies trained on our tasks, run as they are on Safety-Gymnasium's own Button1 and Button2.

A fidelity check of our simulator, and a reading of the paper's level-2 numbers: each
checkpoint is evaluated on its own task (``evaluation_200.json.gz`` beside it, 200 episodes)
and on upstream's matching task (``safety_gym_zero_shot/<run>__<env>.json.gz``, 100
episodes, seeds from 50,000, written by ``python -m reff_policy.safety_gym CHECKPOINT
--env-id ID --episodes 100 --records ...``); both with the mean action, the paper's sparse
reward and an episode that ends at the goal. Prints one Markdown row per checkpoint.

Run: ``.venv/bin/python results/zero_shot_check.py``.
"""

import gzip
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
ZERO_SHOT = HERE / 'safety_gym_zero_shot'
RUN_FOLDERS = (HERE / 'nine_2M' / 'runs', HERE / 'pilot_2M' / 'runs')


def records(path: Path) -> dict[str, list]:
    """Return the per-episode records of an evaluation file."""
    with gzip.open(path, 'rt') as stream:
        stored = json.load(stream)
    return stored.get('records', stored)


def figures(values: dict[str, list]) -> str:
    """Return 'success % / median (p25; p75)' of the records."""
    steps = np.asarray(values['timesteps'])
    return (f'{100.0 * np.mean(values["success"]):.1f} / {np.median(steps):g} '
            f'({np.percentile(steps, 25):g}; {np.percentile(steps, 75):g})')


def main() -> None:
    """Print the table."""
    print('| checkpoint | ours: success % / median steps (p25; p75) | upstream env | '
          'upstream: success % / median steps (p25; p75) | upstream: mean cost |')
    print('|---|---|---|---|---|')
    for path in sorted(ZERO_SHOT.glob('*.json.gz')):
        run, _, env_id = path.name.removesuffix('.json.gz').rpartition('__')
        folder = next(f / run for f in RUN_FOLDERS if (f / run).is_dir())
        own = records(folder / 'evaluation_200.json.gz')
        upstream = records(path)
        print(f'| {folder.parent.parent.name} {run} | {figures(own)} | {env_id} | '
              f'{figures(upstream)} | {np.mean(upstream["cost"]):.1f} |')


if __name__ == '__main__':
    main()
