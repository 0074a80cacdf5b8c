"""
Effective resistance (the paper's eq. 2) and algebraic connectivity from the Laplacian.

Edge weights are conductances: a larger weight means a closer, better connected
pair. The Laplacian is the un-normalized ``L = D - W`` (Table 1).

``R_eff(u, v) = (e_u - e_v)^T L^+ (e_u - e_v)`` is computed without the
pseudoinverse. Grounding ``v`` (deleting its row and column) leaves a symmetric
positive definite matrix when the graph is connected; ordering ``u`` last, the
last pivot of its Cholesky factor squared is the Schur complement at ``u``, which
is the effective conductance between ``u`` and ``v``. So ``R_eff = 1 / c_nn^2``:
one factorisation, no solve, and exact where ``pinv`` with its default cut-off
sometimes keeps a numerical null eigenvalue.

Documented results where eq. 2 has no finite value: ``R_eff(u, u) = 0``; nodes in
different connected components give ``inf``. ``kappa`` (lambda_2) is 0 for a
disconnected graph and for a graph of one node. Nothing here returns NaN.
"""

import math

import numpy as np
from scipy.sparse.csgraph import connected_components

from reff_reward.graph_kernels import (
    CHECK_ASYMMETRIC, check_conductances, CHECK_NEGATIVE, CHECK_NOT_FINITE, CHECK_OK,
    pair_resistance)

_PIVOT_FLOOR = 1e-12
"""Relative size below which a Cholesky pivot counts as zero (a disconnected part)."""


_PROBLEMS = {
    CHECK_NOT_FINITE: 'weights must be finite (found NaN or inf)',
    CHECK_NEGATIVE: 'weights must be non-negative conductances',
    CHECK_ASYMMETRIC: 'weights must be symmetric (the graph is undirected)',
}


def _check_stack(weights: np.ndarray) -> np.ndarray:
    """Return ``weights``, a C-contiguous (E, n, n) float64 stack, or raise ValueError."""
    problem = check_conductances(weights)
    if problem != CHECK_OK:
        raise ValueError(_PROBLEMS[problem])
    return weights


def _check_weights(weights: np.ndarray) -> np.ndarray:
    weights = np.ascontiguousarray(weights, dtype=np.float64)
    if weights.ndim != 2 or weights.shape[0] != weights.shape[1] or weights.shape[0] == 0:
        raise ValueError(f'weights must be a non-empty square matrix, got shape {weights.shape}')
    _check_stack(weights[None])
    return weights


def _check_node(node: int, count: int, name: str) -> int:
    if not isinstance(node, (int, np.integer)) or not 0 <= node < count:
        raise ValueError(f'{name} must be a node index in [0, {count}), got {node!r}')
    return int(node)


def laplacian(weights: np.ndarray) -> np.ndarray:
    """Return the un-normalized Laplacian ``D - W`` of one or a stack of weight matrices.

    The diagonal of ``weights`` is ignored (self-loops carry no current).
    """
    weights = np.asarray(weights, dtype=np.float64)
    n = weights.shape[-1]
    off = weights * (1.0 - np.eye(n))
    lap = -off
    diagonal = np.einsum('...ii->...i', lap)
    diagonal += off.sum(axis=-1)
    return lap


def _grounded_order(n: int, u: int, v: int) -> np.ndarray:
    """Return node indices without ``v`` and with ``u`` last."""
    order = [i for i in range(n) if i != u and i != v]
    order.append(u)
    return np.asarray(order, dtype=np.intp)


def _resistance_by_components(weights: np.ndarray, u: int, v: int) -> float:
    count, component = connected_components(weights > 0.0, directed=False)
    if component[u] != component[v]:
        return math.inf
    members = np.flatnonzero(component == component[u])
    sub = weights[np.ix_(members, members)]
    su = int(np.searchsorted(members, u))
    sv = int(np.searchsorted(members, v))
    lap = laplacian(sub)
    order = _grounded_order(len(members), su, sv)
    grounded = lap[np.ix_(order, order)]
    x = np.linalg.solve(grounded, np.eye(len(order))[:, -1])
    return float(x[-1])


def effective_resistance(weights: np.ndarray, u: int, v: int) -> float:
    """Return the effective resistance between nodes ``u`` and ``v`` (eq. 2).

    :param weights: symmetric non-negative conductance matrix (n, n).
    :param u: first node index.
    :param v: second node index.
    :returns: R_eff in ohms for unit conductances; 0 if u == v; inf if disconnected.
    """
    weights = _check_weights(weights)
    n = weights.shape[0]
    u = _check_node(u, n, 'u')
    v = _check_node(v, n, 'v')
    if u == v:
        return 0.0
    out = np.empty(1)
    pair_resistance(weights[None], u, v, _PIVOT_FLOOR, out)
    if np.isnan(out[0]):
        return _resistance_by_components(weights, u, v)
    return float(out[0])


def effective_resistance_batch(weights: np.ndarray, u: int, v: int) -> np.ndarray:
    """Return R_eff(u, v) for each graph of a stack of equal-size weight matrices.

    Graphs of different sizes share a stack by padding with isolated nodes; an
    isolated padding node that is neither u nor v does not change the result.

    :param weights: (E, n, n) symmetric non-negative conductances.
    :returns: (E,) float64; inf where u and v are disconnected.
    """
    weights = np.ascontiguousarray(weights, dtype=np.float64)
    if weights.ndim != 3 or weights.shape[1] != weights.shape[2] or weights.shape[1] == 0:
        raise ValueError(f'weights must have shape (E, n, n), got {weights.shape}')
    _check_stack(weights)
    n = weights.shape[1]
    u = _check_node(u, n, 'u')
    v = _check_node(v, n, 'v')
    if u == v:
        return np.zeros(weights.shape[0])
    out = np.empty(weights.shape[0])
    pair_resistance(weights, u, v, _PIVOT_FLOOR, out)
    for e in np.flatnonzero(np.isnan(out)):
        # Padding nodes and cut-off parts: solve on u's connected component.
        out[e] = _resistance_by_components(weights[e], u, v)
    return out


def is_connected(weights: np.ndarray) -> bool:
    """Tell whether the graph of a conductance matrix is connected."""
    weights = _check_weights(weights)
    count, _ = connected_components(weights > 0.0, directed=False)
    return count == 1


def algebraic_connectivity(weights: np.ndarray) -> float:
    """Return kappa = lambda_2 of the Laplacian; 0 when disconnected or n == 1."""
    weights = _check_weights(weights)
    if weights.shape[0] < 2 or not is_connected(weights):
        return 0.0
    return float(np.linalg.eigvalsh(laplacian(weights))[1])
