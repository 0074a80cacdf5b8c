"""
Policy checkpoints: the network's weights plus the observation layout they expect.

A checkpoint is a plain dict of tensors and primitive values saved with
``torch.save`` and read back with ``torch.load(..., weights_only=True)``, so
loading never runs pickled code. It records the task, the LiDAR categories and
bins, and the observation size, so a node can refuse a checkpoint that does not
match its topics. Writes are atomic (a temporary file renamed into place).
"""

from dataclasses import asdict, dataclass
import json
import os
from pathlib import Path
import tempfile

import torch

from reff_policy.actor_critic import ActorCritic

FORMAT = 'reff-policy-1'


@dataclass(frozen=True)
class ObservationLayout:
    """What a policy's input is made of."""

    task: str
    categories: tuple[str, ...]
    num_bins: int
    sensor_size: int = 12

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
    layout = ObservationLayout(task=raw['task'], categories=tuple(raw['categories']),
                               num_bins=int(raw['num_bins']),
                               sensor_size=int(raw['sensor_size']))
    model = ActorCritic(layout.size, int(payload.get('action_size', 2)),
                        hidden=int(payload['hidden']))
    model.load_state_dict(payload['state_dict'])
    model.eval()
    return model, layout, payload.get('extra', {})


def trained_fade_mode(extra: dict) -> str:
    """Return the ``fade_mode`` a checkpoint was trained with (from its stored config).

    Checkpoints written before the option existed faded the goal's LiDAR: 'lidar'.
    """
    config = json.loads(extra.get('config') or '{}')
    return config.get('fade_mode', 'lidar')


def trained_layout_mode(extra: dict) -> str:
    """Return the ``layout_mode`` a checkpoint was trained with (from its stored config).

    Checkpoints written before the option existed were trained on 'unshrunk' layouts.
    """
    config = json.loads(extra.get('config') or '{}')
    return config.get('layout_mode', 'unshrunk')


def trained_robot_model(extra: dict) -> str:
    """Return the ``robot_model`` a checkpoint was trained with (from its stored config).

    Checkpoints written before the option existed drove the first-order robot.
    """
    config = json.loads(extra.get('config') or '{}')
    return config.get('robot_model', 'first_order')
