"""
The whole per-step reward: LiDAR vicinities -> nodes -> graph -> R_eff -> r_int.

:class:`EffectiveResistanceReward` is the reward function that environments,
wrappers and the ROS reward node call. It is vectorized over environments and
keeps each environment's previous graph (see
:class:`reff_reward.intrinsic_reward.IntrinsicRewardTracker`).
"""

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from reff_reward.graph import build_graph_batch, GraphBatch, GraphConfig
from reff_reward.intrinsic_reward import IntrinsicRewardTracker, RewardWeights, total_reward
from reff_reward.scan_model import pseudo_lidar_bearings


@dataclass(frozen=True)
class RewardConfig:
    """Everything that defines the effective-resistance reward."""

    categories: tuple[str, ...]
    """Names of the LiDAR categories, in the order of the vicinity array."""
    goal_category: str | None = 'goal'
    """The category holding the goal, or None when the goal is given as a point."""
    graph: GraphConfig = field(default_factory=GraphConfig)
    """Graph construction (tau, range, weight floor, wrap)."""
    weights: RewardWeights = field(default_factory=RewardWeights)
    """alpha and beta."""
    compute_kappa: bool = True
    """Also compute the algebraic connectivity (kappa) of every graph."""

    def __post_init__(self) -> None:
        categories = tuple(self.categories)
        object.__setattr__(self, 'categories', categories)
        if not categories:
            raise ValueError('categories must name at least one LiDAR category')
        if len(set(categories)) != len(categories):
            raise ValueError(f'categories must be distinct, got {categories}')
        if self.goal_category is not None and self.goal_category not in categories:
            raise ValueError(f'unknown goal category {self.goal_category!r}; the categories '
                             f'are {", ".join(categories)}')

    @property
    def goal_index(self) -> int | None:
        """Return the index of the goal category, or None."""
        if self.goal_category is None:
            return None
        return self.categories.index(self.goal_category)

    def category_index(self, name: str) -> int:
        """Return the index of category ``name``, or raise ValueError naming the valid ones."""
        if name not in self.categories:
            raise ValueError(f'unknown category {name!r}; the categories are '
                             f'{", ".join(self.categories)}')
        return self.categories.index(name)


class GraphMetrics(NamedTuple):
    """What one batch of graphs says, per environment."""

    resistance: np.ndarray
    """R_eff(agent, goal); inf where the goal is not visible."""
    kappa: np.ndarray
    """Algebraic connectivity; NaN-free, 0 when not computed."""
    goal_visible: np.ndarray
    """The goal node exists."""
    graphs: GraphBatch
    """The graphs themselves."""


class RewardStep(NamedTuple):
    """The reward of one environment step, per environment."""

    intrinsic: np.ndarray
    """r_int of section 3.2."""
    total: np.ndarray
    """r_ext + alpha * r_int (eq. 1); equals alpha * r_int when no r_ext was given."""
    metrics: GraphMetrics
    """R_eff, kappa, visibility and the graphs after the step."""


class EffectiveResistanceReward:
    """The paper's intrinsic reward for ``num_envs`` environments."""

    def __init__(self, config: RewardConfig, num_envs: int = 1,
                 bearings: np.ndarray | None = None, num_bins: int = 32) -> None:
        """Create the reward.

        :param config: categories, graph and reward weights.
        :param num_envs: number of environments stepped together.
        :param bearings: bearing of each bin (B,) or (C, B); the pseudo-LiDAR's
            bin centres for ``num_bins`` bins if None.
        :param num_bins: bins per category when ``bearings`` is None.
        """
        self.config = config
        bearings = pseudo_lidar_bearings(num_bins) if bearings is None else np.asarray(
            bearings, dtype=np.float64)
        if bearings.ndim == 1:
            bearings = np.broadcast_to(bearings, (len(config.categories), bearings.shape[0]))
        if bearings.ndim != 2 or bearings.shape[0] != len(config.categories):
            raise ValueError(f'bearings must have shape (bins,) or ({len(config.categories)}, '
                             f'bins), got {bearings.shape}')
        self.bearings = np.ascontiguousarray(bearings)
        self._tracker = IntrinsicRewardTracker(num_envs, config.weights.beta)

    @property
    def num_envs(self) -> int:
        """Return the number of environments."""
        return self._tracker.num_envs

    def _check_shape(self, vicinity: np.ndarray) -> np.ndarray:
        vicinity = np.asarray(vicinity, dtype=np.float64)
        expected = (self.num_envs, len(self.config.categories), self.bearings.shape[-1])
        if vicinity.shape != expected:
            raise ValueError(f'vicinity must have shape {expected} (envs, categories '
                             f'{self.config.categories}, bins), got {vicinity.shape}')
        return vicinity

    def evaluate(self, vicinity: np.ndarray,
                 goal_override: np.ndarray | None = None) -> GraphMetrics:
        """Build the graphs and compute R_eff and kappa, without touching the reward state.

        :param vicinity: (E, C, B) vicinities in [0, 1].
        :param goal_override: (E, 2) goal (vicinity, bearing) when the config has no
            goal category.
        """
        vicinity = self._check_shape(vicinity)
        graphs = build_graph_batch(vicinity, self.bearings, self.config.goal_index,
                                   self.config.graph, goal_override)
        resistance = graphs.effective_resistance()
        if self.config.compute_kappa:
            kappa = graphs.algebraic_connectivity()
        else:
            kappa = np.zeros(self.num_envs)
        return GraphMetrics(resistance, kappa, graphs.goal_visible.copy(), graphs)

    def reset(self, vicinity: np.ndarray, mask: np.ndarray | None = None,
              goal_override: np.ndarray | None = None) -> GraphMetrics:
        """Start new episodes (where ``mask`` is True) from their first observations."""
        metrics = self.evaluate(vicinity, goal_override)
        self._tracker.reset(metrics.resistance, metrics.goal_visible, mask)
        return metrics

    def step(self, vicinity: np.ndarray, extrinsic: np.ndarray | None = None,
             goal_override: np.ndarray | None = None) -> RewardStep:
        """Return r_int and r_total for the observations after one step."""
        metrics = self.evaluate(vicinity, goal_override)
        intrinsic = self._tracker.step(metrics.resistance, metrics.goal_visible)
        if extrinsic is None:
            extrinsic = np.zeros(self.num_envs)
        extrinsic = np.asarray(extrinsic, dtype=np.float64)
        if extrinsic.shape != (self.num_envs,) or not np.isfinite(extrinsic).all():
            raise ValueError(f'extrinsic must be {self.num_envs} finite rewards, got '
                             f'{extrinsic!r}')
        total = total_reward(extrinsic, intrinsic, self.config.weights.alpha)
        return RewardStep(intrinsic, total, metrics)
