"""
The LiDAR graph of the paper's Algorithm 1, built for many environments at once.

Nodes: one agent node; one node per segment of each object category
(:mod:`reff_reward.segmentation`); at most one goal node, all of the goal
category's lit bins merged (section A.5.1 (d)).

Edges, every weight a vicinity in ``[weight_floor, 1]``:

* the agent to every node, the goal included (Assumption 2, Figure 11), with the
  node's vicinity;
* a complete subgraph inside each category, weighted by the inter-object vicinity
  ``clip(1 - |p_i - p_j| / max_dist, weight_floor, 1)`` of positions rebuilt from
  bearing and range (range = ``max_dist * (1 - vicinity)``);
* one representative per category, the node of largest weighted degree inside its
  category (ties go to the node that starts first in scan order), the
  representatives of all categories, the goal's included, joined pairwise with the
  same inter-object vicinity.

``weight_floor`` (default 1e-3) keeps every weight in (0, 1] as Assumption 2
requires: two objects more than ``max_dist`` apart would otherwise get weight 0.
Because every node is joined to the agent with a positive weight, every graph is
connected.

A node's vicinity is the **maximum** of its readings (its nearest point); its
bearing is the vicinity-weighted circular mean of its bins' bearings, which moves
continuously as the readings change.

Layout of a :class:`GraphBatch`: slot 0 is the agent, slots 1 .. N-2 the object
nodes of each environment in category order then scan order (unused slots are
padding), slot N-1 the goal. Keeping the goal last lets
R_eff(agent, goal) be read off one Cholesky factorisation of the grounded
Laplacian (see :mod:`reff_reward.effective_resistance`).

The loops themselves live in :mod:`reff_reward.graph_kernels`.
"""

from dataclasses import dataclass
import math

import numpy as np

from reff_reward.graph_kernels import (
    build_graphs, fiedler_values, grounded_resistance, label_segments, VICINITY_NOT_FINITE,
    VICINITY_OK)
from reff_reward.segmentation import check_tau, DEFAULT_TAU

AGENT_CATEGORY = -1
"""Category id of the agent node."""
PADDING_CATEGORY = -2
"""Category id of an unused slot."""
DEFAULT_MAX_DIST = 3.0
"""Default LiDAR range in metres (Safety-Gymnasium's pseudo-LiDAR)."""


@dataclass(frozen=True)
class GraphConfig:
    """How LiDAR vicinities become a graph."""

    tau: float = DEFAULT_TAU
    """Algorithm 2's join threshold on consecutive readings."""
    max_dist: float = DEFAULT_MAX_DIST
    """Distance in metres at which a vicinity reaches 0 (the LiDAR's range)."""
    weight_floor: float = 1e-3
    """Smallest edge weight, so every weight lies in (0, 1]."""
    wrap: bool = True
    """Bins cover the full circle: a segment may wrap from the last bin to bin 0."""
    join_representatives: bool = True
    """Algorithm 1's step 4: the categories' representatives joined to each other (False:
    the ablation of the paper's Figure 23)."""

    def __post_init__(self) -> None:
        check_tau(self.tau)
        if not (math.isfinite(self.max_dist) and self.max_dist > 0.0):
            raise ValueError(f'max_dist must be a positive finite number, got {self.max_dist!r}')
        if not 0.0 < self.weight_floor <= 1.0:
            raise ValueError(f'weight_floor must lie in (0, 1], got {self.weight_floor!r}')


@dataclass(frozen=True)
class LidarGraph:
    """One environment's graph, existing nodes only.

    Node 0 is the agent, node 1 the goal when it is visible, then the object nodes.
    """

    weights: np.ndarray
    """Symmetric conductances (n, n), zero where there is no edge."""
    categories: np.ndarray
    """Category id per node: -1 for the agent, else the index of its category."""
    vicinity: np.ndarray
    """Vicinity per node (the agent's is 1)."""
    bearing: np.ndarray
    """Bearing per node in radians (the agent's is 0)."""
    position: np.ndarray
    """(n, 2) positions in the sensor frame, metres."""
    bins: tuple[np.ndarray, ...]
    """Per node, the (category, bin) pairs it was made from, shape (k, 2)."""
    representative: np.ndarray
    """Bool per node: the node represents its category."""
    goal_index: int | None
    """1 when the goal is visible, else None."""

    def edges(self) -> list[tuple[int, int, float]]:
        """Return the edges as ``(i, j, weight)`` with ``i < j``, sorted."""
        i, j = np.nonzero(np.triu(self.weights, 1))
        return [(int(a), int(b), float(self.weights[a, b])) for a, b in zip(i, j)]


@dataclass(frozen=True)
class GraphBatch:
    """Algorithm 1's graphs for E environments, padded to N slots (see module doc)."""

    weights: np.ndarray
    """(E, N, N) conductances."""
    valid: np.ndarray
    """(E, N) bool: the slot holds a node."""
    category: np.ndarray
    """(E, N) category id, -1 agent, -2 padding."""
    vicinity: np.ndarray
    """(E, N) node vicinities."""
    bearing: np.ndarray
    """(E, N) node bearings."""
    position: np.ndarray
    """(E, N, 2) node positions."""
    representative: np.ndarray
    """(E, N) bool: the node represents its category."""
    node_of_bin: np.ndarray
    """(E, C, B) slot of the node each bin belongs to, -1 for unlit bins."""

    @property
    def goal_visible(self) -> np.ndarray:
        """(E,) bool: the goal node exists."""
        return self.valid[:, -1]

    def effective_resistance(self) -> np.ndarray:
        """Return R_eff(agent, goal) per environment; inf where the goal is not visible."""
        resistance = np.empty(self.weights.shape[0])
        grounded_resistance(self.weights, self.valid, self.representative, resistance)
        return resistance

    def algebraic_connectivity(self) -> np.ndarray:
        """Return kappa = lambda_2 per environment (0 for a lone agent)."""
        kappa = np.empty(self.weights.shape[0])
        fiedler_values(self.weights, self.valid, kappa)
        return kappa

    def graph(self, env: int) -> LidarGraph:
        """Return environment ``env``'s graph with its existing nodes only."""
        count = self.valid.shape[1]
        slots = [0]
        if self.valid[env, -1]:
            slots.append(count - 1)
        slots += [s for s in range(1, count - 1) if self.valid[env, s]]
        index = np.asarray(slots)
        where_bins = np.argwhere(self.node_of_bin[env] >= 0)
        slot_of = self.node_of_bin[env][self.node_of_bin[env] >= 0]
        bins = tuple(where_bins[slot_of == s] for s in slots)
        return LidarGraph(
            weights=self.weights[env][np.ix_(index, index)],
            categories=self.category[env, index],
            vicinity=self.vicinity[env, index],
            bearing=self.bearing[env, index],
            position=self.position[env, index],
            bins=bins,
            representative=self.representative[env, index],
            goal_index=1 if self.valid[env, -1] else None,
        )


def _check_inputs(vicinity: np.ndarray, bearings: np.ndarray,
                  goal_category: int | None,
                  goal_override: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    vicinity = np.ascontiguousarray(vicinity, dtype=np.float64)
    if vicinity.ndim != 3 or vicinity.shape[1] == 0 or vicinity.shape[2] == 0:
        raise ValueError('vicinity must have shape (envs, categories, bins) with at least one '
                         f'category and bin, got {vicinity.shape}')
    _, categories, bins = vicinity.shape
    bearings = np.asarray(bearings, dtype=np.float64)
    if bearings.shape not in ((bins,), (categories, bins)):
        raise ValueError(f'bearings must have shape ({bins},) or ({categories}, {bins}), '
                         f'got {bearings.shape}')
    if not np.isfinite(bearings).all():
        raise ValueError('bearings must be finite')
    if goal_category is not None and not (
            isinstance(goal_category, (int, np.integer)) and 0 <= goal_category < categories):
        raise ValueError(f'goal_category must be a category index in [0, {categories}) or '
                         f'None, got {goal_category!r}')
    if goal_override is not None:
        if goal_category is not None:
            raise ValueError('give the goal either as a category or as goal_override, not both')
        override = np.asarray(goal_override, dtype=np.float64)
        if override.shape != (vicinity.shape[0], 2) or not np.isfinite(override).all():
            raise ValueError('goal_override must be finite (vicinity, bearing) pairs of shape '
                             f'({vicinity.shape[0]}, 2), got {override.shape}')
        if override[:, 0].min() < 0.0 or override[:, 0].max() > 1.0:
            raise ValueError('goal_override vicinities must lie in [0, 1]')
    if bearings.ndim == 1:
        bearings = np.broadcast_to(bearings, (categories, bins))
    return vicinity, np.ascontiguousarray(bearings)


def build_graph_batch(vicinity: np.ndarray, bearings: np.ndarray, goal_category: int | None,
                      config: GraphConfig = GraphConfig(),
                      goal_override: np.ndarray | None = None) -> GraphBatch:
    """Build Algorithm 1's graph for each environment.

    :param vicinity: (E, C, B) vicinities in [0, 1], one ring of B bins per category.
    :param bearings: (B,) or (C, B) bearing of each bin in radians.
    :param goal_category: index of the goal category in C, or None when the goal
        is given by ``goal_override`` or absent.
    :param config: thresholds and ranges.
    :param goal_override: (E, 2) goal as (vicinity, bearing) pairs, vicinity 0 when
        not visible; for sensors that see no goal category (a real robot's LiDAR).
    """
    vicinity, bearings = _check_inputs(vicinity, bearings, goal_category, goal_override)
    envs, categories, bins = vicinity.shape
    goal = -1 if goal_category is None else int(goal_category)
    labels = np.empty((envs, categories, bins), dtype=np.int64)
    counts = np.empty((envs, categories), dtype=np.int64)
    status, most_objects = label_segments(vicinity, config.tau, config.wrap, goal, labels, counts)
    if status == VICINITY_NOT_FINITE:
        raise ValueError('vicinity must be finite (found NaN or inf)')
    if status != VICINITY_OK:
        raise ValueError('vicinity values must lie in [0, 1], got range '
                         f'[{vicinity.min()}, {vicinity.max()}]')
    slots = 2 + most_objects
    override = (np.empty((0, 2)) if goal_override is None
                else np.ascontiguousarray(goal_override, dtype=np.float64))
    weights = np.empty((envs, slots, slots))
    category = np.empty((envs, slots), dtype=np.int64)
    node_vicinity = np.empty((envs, slots))
    node_bearing = np.empty((envs, slots))
    position = np.empty((envs, slots, 2))
    representative = np.empty((envs, slots), dtype=bool)
    node_of_bin = np.empty((envs, categories, bins), dtype=np.int64)
    build_graphs(vicinity, np.cos(bearings), np.sin(bearings), labels, counts, goal, override,
                 float(config.max_dist), float(config.weight_floor),
                 bool(config.join_representatives), weights, category, node_vicinity,
                 node_bearing, position, representative, node_of_bin)
    return GraphBatch(weights=weights, valid=category != PADDING_CATEGORY, category=category,
                      vicinity=node_vicinity, bearing=node_bearing, position=position,
                      representative=representative, node_of_bin=node_of_bin)


def build_graph(vicinity: np.ndarray, bearings: np.ndarray, goal_category: int | None,
                config: GraphConfig = GraphConfig()) -> LidarGraph:
    """Build one environment's graph from (C, B) vicinities; see :func:`build_graph_batch`."""
    vicinity = np.asarray(vicinity, dtype=np.float64)
    if vicinity.ndim != 2:
        raise ValueError(f'vicinity must have shape (categories, bins), got {vicinity.shape}')
    return build_graph_batch(vicinity[None], bearings, goal_category, config).graph(0)
