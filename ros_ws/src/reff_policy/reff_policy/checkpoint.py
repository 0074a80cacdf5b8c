"""
Policy checkpoints: the network's weights plus the observation layout they expect.

A checkpoint is a plain dict of tensors and primitive values saved with
``torch.save`` and read back with ``torch.load(..., weights_only=True)``, so
loading never runs pickled code. It records the task and level, the LiDAR categories and
bins, and the observation size, so a node can refuse a checkpoint that does not
match its topics. Writes are atomic (a temporary file renamed into place).
"""

from dataclasses import asdict, dataclass
import json
import os
from pathlib import Path
import platform
import tempfile

import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.config import LEGACY_VALUES
from reff_reward.effective_resistance_reward import RewardConfig
from reff_reward.graph import GraphConfig
from reff_reward.intrinsic_reward import DEFAULT_BETA, RewardWeights
from reff_reward.segmentation import DEFAULT_TAU
from reff_sim.contract import SENSOR_SIZE
from reff_sim.tasks import split_task_name

FORMAT = 'reff-policy-1'


@dataclass(frozen=True)
class ObservationLayout:
    """What a policy's input is made of."""

    task: str
    """The task ('navigation', 'building', 'fading'), or the Gymnasium id of a gym_env run."""
    categories: tuple[str, ...]
    num_bins: int
    sensor_size: int = SENSOR_SIZE
    level: int | None = None
    """The task's level (0-2); None for a Gymnasium id."""

    @classmethod
    def of_task(cls, name: str, categories: tuple[str, ...], num_bins: int
                ) -> 'ObservationLayout':
        """Return the layout of a task named with its level, e.g. 'navigation1'."""
        task, level = split_task_name(name)
        return cls(task, tuple(categories), num_bins, level=level)

    @property
    def name(self) -> str:
        """Return the task with its level ('navigation1'), or the Gymnasium id."""
        return self.task if self.level is None else f'{self.task}{self.level}'

    @property
    def size(self) -> int:
        """Return the observation length."""
        return self.sensor_size + len(self.categories) * self.num_bins


def save_checkpoint(path: Path, model: ActorCritic, layout: ObservationLayout,
                    extra: dict | None = None) -> None:
    """Write ``model`` and ``layout`` to ``path`` atomically."""
    path = Path(path)
    payload = {
        'format': FORMAT,
        'layout': {**asdict(layout), 'categories': list(layout.categories)},
        'hidden': model.trunk[0].out_features,
        'action_size': model.actor.out_features,
        'state_dict': model.state_dict(),
        'extra': extra or {},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix='.tmp')
    os.close(handle)
    try:
        torch.save(payload, temporary)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def load_checkpoint(path: Path) -> tuple[ActorCritic, ObservationLayout, dict]:
    """Read a checkpoint written by :func:`save_checkpoint` (no pickled code is run)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f'no checkpoint at {path}')
    payload = torch.load(path, map_location='cpu', weights_only=True)
    if not isinstance(payload, dict) or payload.get('format') != FORMAT:
        raise ValueError(f'{path} is not a {FORMAT} checkpoint')
    raw = payload['layout']
    task, level = raw['task'], raw.get('level')
    if 'level' not in raw:
        # Written before the level was a field: the task was named with it, 'navigation1'.
        try:
            task, level = split_task_name(task)
        except ValueError:
            pass  # a Gymnasium id
    layout = ObservationLayout(task=task, categories=tuple(raw['categories']),
                               num_bins=int(raw['num_bins']),
                               sensor_size=int(raw['sensor_size']),
                               level=None if level is None else int(level))
    model = ActorCritic(layout.size, int(payload.get('action_size', 2)),
                        hidden=int(payload['hidden']))
    model.load_state_dict(payload['state_dict'])
    model.eval()
    return model, layout, payload.get('extra', {})


def this_machine() -> str:
    """Return an identity of the machine this process runs on, for comparing runtimes.

    The kernel's boot id: machines here share host names and CPU names, and each session
    boots afresh, so two runs with one boot id trained on the same machine.
    """
    try:
        return Path('/proc/sys/kernel/random/boot_id').read_text().strip()
    except OSError:
        return platform.node()


def trained_machines(extra: dict) -> list[str]:
    """Return the machines a run trained on, in order (empty: from before they were kept)."""
    return [str(m) for m in extra.get('machines') or []]


def trained_fade_mode(extra: dict) -> str:
    """Return the ``fade_mode`` a checkpoint was trained with (from its stored config).

    Checkpoints written before the option existed faded the goal's LiDAR: 'lidar'.
    """
    config = json.loads(extra.get('config') or '{}')
    return config.get('fade_mode', LEGACY_VALUES['fade_mode'])


def trained_layout_mode(extra: dict) -> str:
    """Return the ``layout_mode`` a checkpoint was trained with (from its stored config).

    Checkpoints written before the option existed were trained on 'unshrunk' layouts.
    """
    config = json.loads(extra.get('config') or '{}')
    return config.get('layout_mode', LEGACY_VALUES['layout_mode'])


def trained_robot_model(extra: dict) -> str:
    """Return the ``robot_model`` a checkpoint was trained with (from its stored config).

    Checkpoints written before the option existed drove the first-order robot.
    """
    config = json.loads(extra.get('config') or '{}')
    return config.get('robot_model', LEGACY_VALUES['robot_model'])


def trained_cost_coefficient(extra: dict) -> float:
    """Return the cost coefficient a checkpoint was trained with (from its stored config).

    Checkpoints written before the option existed were charged 0.1 a step with a cost.
    """
    config = json.loads(extra.get('config') or '{}')
    return float(config.get('cost_coefficient', LEGACY_VALUES['cost_coefficient']))


def trained_simulator(extra: dict) -> dict[str, str | float]:
    """Return the sim_node parameters of the world a checkpoint was trained in."""
    return {'robot_model': trained_robot_model(extra), 'fade_mode': trained_fade_mode(extra),
            'layout_mode': trained_layout_mode(extra),
            'cost_coefficient': trained_cost_coefficient(extra)}


def trained_reward(extra: dict, categories: tuple[str, ...], max_dist: float) -> RewardConfig:
    """Return the R_eff reward a checkpoint's run used (its tau, beta and joins).

    A checkpoint without them (any method but reff, or an older run) gets the defaults.
    Only the graph and r_int are asked of it: kappa is not computed.
    """
    config = json.loads(extra.get('config') or '{}')
    # Runs before RewardSettings kept tau and beta at the config's top level.
    reward = config.get('reward') or config
    graph = GraphConfig(tau=reward.get('tau', DEFAULT_TAU), max_dist=max_dist,
                        join_representatives=config.get(
                            'join_representatives', LEGACY_VALUES['join_representatives']))
    return RewardConfig(categories, graph=graph, compute_kappa=False,
                        weights=RewardWeights(beta=reward.get('beta', DEFAULT_BETA)))
