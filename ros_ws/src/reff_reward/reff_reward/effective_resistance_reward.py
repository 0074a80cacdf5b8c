"""
The whole per-step reward: LiDAR vicinities -> nodes -> graph -> R_eff -> r_int.

:class:`EffectiveResistanceReward` is the reward function that environments,
wrappers and the ROS reward node call. It is vectorized over environments and
keeps each environment's previous graph (see
:class:`reff_reward.intrinsic_reward.IntrinsicRewardTracker`).
"""

from dataclasses import dataclass, field
import math
from typing import NamedTuple

import numba
import numpy as np

from reff_reward.graph import build_graph_batch, GraphBatch, GraphConfig
from reff_reward.graph_kernels import graph_metrics, VICINITY_OK
from reff_reward.intrinsic_reward import (
    advance_intrinsic_reward, IntrinsicRewardTracker, RewardWeights, total_reward)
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


_NO_OVERRIDE = np.empty((0, 2))
_EXTRINSIC_NOT_FINITE = -1


# Slots of the packed parameter vector handed to the compiled step (few arguments
# keep Numba's per-call dispatch cheap).
_TAU, _MAX_DIST, _FLOOR, _BETA, _ALPHA, _WRAP, _GOAL, _KAPPA, _JOIN = range(9)


@numba.njit(cache=True)
def _reward_step(vicinity, cos_bearing, sin_bearing, params, extrinsic, state,  # noqa
                 out):
    """One step of the whole reward in one compiled call: graphs, R_eff, r_int, r_total.

    ``state`` rows: previous R_eff, previous visibility, primed (updated in place).
    ``out`` rows: r_int, r_total, R_eff, visibility, kappa.
    """
    envs = extrinsic.shape[0]
    for e in range(envs):
        if not math.isfinite(extrinsic[e]):
            return _EXTRINSIC_NOT_FINITE
    visible = np.empty(envs, dtype=np.bool_)
    resistance = out[2]
    kappa = out[4]
    status = graph_metrics(vicinity, cos_bearing, sin_bearing, int(params[_GOAL]),
                           _NO_OVERRIDE, params[_TAU], params[_WRAP] > 0.0, params[_MAX_DIST],
                           params[_FLOOR], params[_JOIN] > 0.0, params[_KAPPA] > 0.0,
                           resistance, visible, kappa)
    if status != VICINITY_OK:
        return status
    intrinsic = out[0]
    advance_intrinsic_reward(state, resistance, visible, params[_BETA], intrinsic)
    for e in range(envs):
        out[1, e] = extrinsic[e] + params[_ALPHA] * intrinsic[e]
        out[3, e] = 1.0 if visible[e] else 0.0
    return VICINITY_OK


class GraphMetrics(NamedTuple):
    """What one batch of graphs says, per environment."""

    resistance: np.ndarray
    """R_eff(agent, goal); inf where the goal is not visible."""
    kappa: np.ndarray
    """Algebraic connectivity; NaN-free, 0 when not computed."""
    goal_visible: np.ndarray
    """The goal node exists."""
    graphs: GraphBatch | None
    """The graphs themselves, when asked for (``keep_graphs=True``)."""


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
        self._cos = np.cos(self.bearings)
        self._sin = np.sin(self.bearings)
        self._tracker = IntrinsicRewardTracker(num_envs, config.weights.beta)
        self._envs = num_envs
        self._shape = (num_envs, len(config.categories), self.bearings.shape[-1])
        self._extrinsic = np.zeros(1)
        self._out = np.empty((5, 1))
        graph = config.graph
        self._params = np.array([
            graph.tau, graph.max_dist, graph.weight_floor, config.weights.beta,
            config.weights.alpha, float(graph.wrap),
            -1.0 if config.goal_index is None else float(config.goal_index),
            float(config.compute_kappa), float(graph.join_representatives)])

    @property
    def num_envs(self) -> int:
        """Return the number of environments."""
        return self._envs

    def _check_shape(self, vicinity: np.ndarray) -> np.ndarray:
        vicinity = np.ascontiguousarray(vicinity, dtype=np.float64)
        if vicinity.shape != self._shape:
            raise ValueError(f'vicinity must have shape {self._shape} (envs, categories '
                             f'{self.config.categories}, bins), got {vicinity.shape}')
        return vicinity

    def evaluate(self, vicinity: np.ndarray, goal_override: np.ndarray | None = None,
                 keep_graphs: bool = False) -> GraphMetrics:
        """Build the graphs and compute R_eff and kappa, without touching the reward state.

        :param vicinity: (E, C, B) vicinities in [0, 1].
        :param goal_override: (E, 2) goal (vicinity, bearing) when the config has no
            goal category.
        :param keep_graphs: also return the graphs (nodes, weights) for inspection or
            drawing; the per-step path without them is faster.
        """
        vicinity = self._check_shape(vicinity)
        config = self.config
        if keep_graphs or goal_override is not None:
            graphs = build_graph_batch(vicinity, self.bearings, config.goal_index, config.graph,
                                       goal_override)
            kappa = (graphs.algebraic_connectivity() if config.compute_kappa
                     else np.zeros(self.num_envs))
            return GraphMetrics(graphs.effective_resistance(), kappa, graphs.goal_visible.copy(),
                                graphs if keep_graphs else None)
        resistance = np.empty(self.num_envs)
        visible = np.empty(self.num_envs, dtype=bool)
        kappa = np.empty(self.num_envs)
        goal = -1 if config.goal_index is None else config.goal_index
        graph = config.graph
        status = graph_metrics(vicinity, self._cos, self._sin, goal, _NO_OVERRIDE, graph.tau,
                               graph.wrap, graph.max_dist, graph.weight_floor,
                               graph.join_representatives, config.compute_kappa, resistance,
                               visible, kappa)
        if status != VICINITY_OK:
            # Let the checked path say exactly what is wrong.
            build_graph_batch(vicinity, self.bearings, config.goal_index, config.graph)
        return GraphMetrics(resistance, kappa, visible, None)

    def reset(self, vicinity: np.ndarray, mask: np.ndarray | None = None,
              goal_override: np.ndarray | None = None,
              keep_graphs: bool = False) -> GraphMetrics:
        """Start new episodes (where ``mask`` is True) from their first observations."""
        metrics = self.evaluate(vicinity, goal_override, keep_graphs)
        self._tracker.reset(metrics.resistance, metrics.goal_visible, mask)
        return metrics

    def step(self, vicinity: np.ndarray, extrinsic: np.ndarray | None = None,
             goal_override: np.ndarray | None = None, keep_graphs: bool = False) -> RewardStep:
        """Return r_int and r_total for the observations after one step."""
        envs = self._envs
        extrinsic = np.zeros(envs) if extrinsic is None else np.ascontiguousarray(
            extrinsic, dtype=np.float64)
        if extrinsic.shape != (envs,):
            raise ValueError(f'extrinsic must be {envs} finite rewards, got {extrinsic!r}')
        if keep_graphs or goal_override is not None:
            if not np.isfinite(extrinsic).all():
                raise ValueError(f'extrinsic must be {envs} finite rewards, got {extrinsic!r}')
            metrics = self.evaluate(vicinity, goal_override, keep_graphs)
            intrinsic = self._tracker.step(metrics.resistance, metrics.goal_visible)
            total = total_reward(extrinsic, intrinsic, self.config.weights.alpha)
            return RewardStep(intrinsic, total, metrics)
        vicinity = self._check_shape(vicinity)
        out = np.empty((5, envs))
        status = _reward_step(vicinity, self._cos, self._sin, self._params, extrinsic,
                              self._tracker.state, out)
        if status == _EXTRINSIC_NOT_FINITE:
            raise ValueError(f'extrinsic must be {envs} finite rewards, got {extrinsic!r}')
        if status != VICINITY_OK:
            # Let the checked path say exactly what is wrong.
            build_graph_batch(vicinity, self.bearings, self.config.goal_index, self.config.graph)
        return RewardStep(out[0], out[1], GraphMetrics(out[2], out[4], out[3] > 0.0, None))

    def step_one(self, vicinity: np.ndarray, extrinsic: float = 0.0
                 ) -> tuple[float, float, float, float, bool]:
        """Step a single environment: (r_int, r_total, R_eff, kappa, goal visible).

        The lean path of :meth:`step` for ``num_envs == 1`` (a per-step wrapper): no
        arrays are allocated. ``vicinity`` is (C, B), C-contiguous float64.
        """
        if self._envs != 1:
            raise ValueError(f'step_one is for one environment; this reward has {self._envs}')
        if vicinity.shape != self._shape[1:] or vicinity.dtype != np.float64 or not (
                vicinity.flags.c_contiguous):
            vicinity = self._check_shape(np.asarray(vicinity)[None])[0]
        self._extrinsic[0] = extrinsic
        status = _reward_step(vicinity[None], self._cos, self._sin, self._params,
                              self._extrinsic, self._tracker.state, self._out)
        if status == _EXTRINSIC_NOT_FINITE:
            raise ValueError(f'extrinsic must be a finite reward, got {extrinsic!r}')
        if status != VICINITY_OK:
            build_graph_batch(vicinity[None], self.bearings, self.config.goal_index,
                              self.config.graph)
        out = self._out[:, 0]
        return float(out[0]), float(out[1]), float(out[2]), float(out[4]), bool(out[3] > 0.0)
