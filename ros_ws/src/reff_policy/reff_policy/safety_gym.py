"""
Safety-Gymnasium's own tasks under our trainer and reward core: the paper's simulator.

The cross-check of our PyBullet tasks against the simulator the paper trained on.
Safety-Gymnasium needs Python 3.10 and its own venv, so each env here is a proxy:
a :mod:`reff_policy.safety_gym_worker` process in that venv steps upstream's env and
answers over a pipe. ``REFF_SAFETY_GYM_PYTHON`` names that venv's Python. The
observation is upstream's (the 12 sensors, then one 32-bin pseudo-LiDAR per
category, the layout of ours), the reward the paper's sparse one, and an episode
ends on reaching the goal, as in our tasks; see docs/training.md.

Train with ``reff_train --gym-env reff/SafetyPointButton1-v0 --method reff`` (the R_eff
reward reads the categories, bins and range of the env as it does ours), and evaluate
with ``python -m reff_policy.safety_gym CHECKPOINT``.
"""

import argparse
import gzip
import hashlib
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
from typing import Any

import gymnasium
import numpy as np
import torch

from reff_policy.checkpoint import load_checkpoint
from reff_reward.scan_model import pseudo_lidar_bearings
from reff_sim.contract import SENSOR_SIZE
from reff_sim.task_rules import COST_COEFFICIENT

PYTHON_VARIABLE = 'REFF_SAFETY_GYM_PYTHON'
WORKER = Path(__file__).with_name('safety_gym_worker.py')
CATEGORIES = {'SafetyPointButton1-v0': ('buttons', 'goal', 'hazards', 'gremlins'),
              'SafetyPointButton2-v0': ('buttons', 'goal', 'hazards', 'gremlins')}
"""Upstream's LiDAR categories, in the order of its observation (checked at reset)."""
MAX_DIST = 3.0
"""Upstream's pseudo-LiDAR range (m)."""


class SafetyGymEnv(gymnasium.Env):
    """One Safety-Gymnasium env in a worker process of the 3.10 venv."""

    metadata = {'render_modes': []}

    def __init__(self, env_id: str = 'SafetyPointButton1-v0', num_bins: int = 32,
                 python: str | None = None,
                 cost_coefficient: float = COST_COEFFICIENT) -> None:
        """Start the worker (ValueError when no Safety-Gymnasium Python is named)."""
        if env_id not in CATEGORIES:
            raise ValueError(f'env_id must be one of {", ".join(CATEGORIES)}, got {env_id!r}')
        python = python or os.environ.get(PYTHON_VARIABLE)
        if not python:
            raise ValueError(f'set {PYTHON_VARIABLE} to the Python of a Safety-Gymnasium venv '
                             '(docs/training.md says how to make one)')
        self.categories = CATEGORIES[env_id]
        self.num_bins = num_bins
        self.bearings = pseudo_lidar_bearings(num_bins)
        self.max_dist = MAX_DIST
        size = SENSOR_SIZE + len(self.categories) * num_bins
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        # Upstream warns on its stderr; a file, not a pipe nobody reads, keeps it.
        self._errors = tempfile.TemporaryFile(mode='w+')
        self._process = subprocess.Popen(
            [python, str(WORKER), env_id, str(num_bins), repr(float(cost_coefficient))],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self._errors, text=True)

    def _ask(self, request: dict) -> dict:
        self._process.stdin.write(json.dumps(request) + '\n')
        self._process.stdin.flush()
        line = self._process.stdout.readline()
        if not line:
            self._errors.seek(0)
            tail = self._errors.read()[-2000:]
            raise RuntimeError(f'the Safety-Gymnasium worker ended: {tail}')
        return json.loads(line)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (a seed makes upstream's layout repeat)."""
        super().reset(seed=seed)
        reply = self._ask({'op': 'reset', 'seed': seed})
        observation = np.asarray(reply['obs'], dtype=np.float32)
        if tuple(reply['categories']) != self.categories:
            raise RuntimeError(f'upstream LiDAR categories {reply["categories"]}, expected '
                               f'{list(self.categories)}')
        if observation.shape != self.observation_space.shape:
            raise RuntimeError(f'upstream observation of shape {observation.shape}, expected '
                               f'{self.observation_space.shape}')
        return observation, reply['info']

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step upstream's env once (10 MuJoCo substeps, 0.02 s)."""
        reply = self._ask({'op': 'step', 'action': np.asarray(action, float).tolist()})
        return (np.asarray(reply['obs'], dtype=np.float32), float(reply['reward']),
                reply['terminated'], reply['truncated'], reply['info'])

    def close(self) -> None:
        """Stop the worker."""
        process = getattr(self, '_process', None)
        if process is not None and process.poll() is None:
            try:
                process.stdin.write(json.dumps({'op': 'close'}) + '\n')
                process.stdin.flush()
                process.wait(timeout=30)
            except (OSError, subprocess.TimeoutExpired):
                process.kill()
                process.wait(timeout=10)
        super().close()


for _name in CATEGORIES:
    _env_id = f'reff/{_name}'
    if _env_id not in gymnasium.registry:
        gymnasium.register(_env_id, entry_point='reff_policy.safety_gym:SafetyGymEnv',
                           kwargs={'env_id': _name})


def evaluate(checkpoint: Path, episodes: int, env_id: str = 'SafetyPointButton1-v0',
             first_seed: int = 50_000) -> dict[str, list]:
    """Run ``episodes`` episodes of the mean action; return each one's success, steps, cost."""
    torch.set_num_threads(1)
    model, layout, _ = load_checkpoint(checkpoint)
    env = SafetyGymEnv(env_id)
    records: dict[str, list] = {'success': [], 'timesteps': [], 'cost': []}
    try:
        for k in range(episodes):
            observation, _ = env.reset(seed=first_seed + k)
            cost = 0.0
            for t in range(1, 1001):
                with torch.no_grad():
                    action = model.act_deterministic(torch.from_numpy(observation)[None])[0]
                observation, _, terminated, truncated, info = env.step(action.numpy())
                cost += info['cost']
                if terminated or truncated:
                    break
            records['success'].append(bool(info.get('success')))
            records['timesteps'].append(t)
            records['cost'].append(cost)
    finally:
        env.close()
    return records


def summary(records: dict[str, list]) -> dict[str, float]:
    """Return success %, the median timesteps (p25; p75) and the mean cost of the records."""
    steps = np.asarray(records['timesteps'])
    return {'episodes': len(steps), 'success_rate': 100.0 * float(np.mean(records['success'])),
            'timesteps_median': float(np.median(steps)),
            'timesteps_p25': float(np.percentile(steps, 25)),
            'timesteps_p75': float(np.percentile(steps, 75)),
            'cost_mean': float(np.mean(records['cost']))}


def write_evaluation(checkpoint: Path, episodes: int, records: dict[str, list],
                     path: Path | None = None) -> Path:
    """Write the records as ``reff_benchmark`` caches its evaluations.

    Beside the checkpoint (``evaluation_<episodes>.json.gz``) unless ``path`` is given.
    """
    path = Path(path or Path(checkpoint).with_name(f'evaluation_{episodes}.json.gz'))
    path.parent.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(Path(checkpoint).read_bytes()).hexdigest()
    # mtime=0: the same records give the same bytes.
    with gzip.GzipFile(path, 'wb', mtime=0) as stream:
        stream.write(json.dumps({'checkpoint_sha256': digest, 'episodes': episodes,
                                 'records': records}).encode())
    return path


def main(argv: list[str] | None = None) -> int:
    """Evaluate a checkpoint on a Safety-Gymnasium id; print its figures as JSON.

    The per-episode records go beside the checkpoint (``evaluation_<episodes>.json.gz``,
    the file ``reff_benchmark`` keeps for each run) or to ``--records``: give it for a
    policy trained on our tasks, evaluated on upstream's as it is (same observation
    layout), lest its own task's evaluation be replaced.
    """
    parser = argparse.ArgumentParser(prog='python -m reff_policy.safety_gym',
                                     description=main.__doc__)
    parser.add_argument('checkpoint', type=Path)
    parser.add_argument('--episodes', type=int, default=200)
    parser.add_argument('--env-id', default='SafetyPointButton1-v0', choices=list(CATEGORIES))
    parser.add_argument('--records', type=Path, default=None,
                        help='where the per-episode records go (default: beside the checkpoint)')
    args = parser.parse_args(argv)
    records = evaluate(args.checkpoint, args.episodes, args.env_id)
    write_evaluation(args.checkpoint, args.episodes, records, args.records)
    print(json.dumps(summary(records)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
