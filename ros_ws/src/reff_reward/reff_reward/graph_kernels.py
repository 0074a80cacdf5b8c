"""
Compiled loops behind :mod:`reff_reward.graph`: Algorithms 1 and 2, R_eff and kappa.

The reward runs inside every environment step, for every environment. Written as
array operations, Algorithm 1 costs tens of NumPy calls per step whose overhead
dwarfs the arithmetic on graphs of 10-40 nodes; these loops, compiled once by
Numba (and cached on disk), do the same work graph by graph with no such
overhead. Each kernel loops over environments; arrays are preallocated by the
caller (:func:`reff_reward.graph.build_graph_batch`), which documents the layout.
"""

import math

import numba
import numpy as np

PADDING = -2
AGENT = -1


VICINITY_OK = 0
VICINITY_NOT_FINITE = 1
VICINITY_OUT_OF_RANGE = 2


@numba.njit(cache=True)
def label_segments(vicinity, tau, wrap, goal_category, labels, counts):  # noqa: ANN001
    """Label each lit bin with its segment (Algorithm 2, with the wrap join), per ring.

    labels[e, c, b] gets the segment index (by start bin) or -1; counts[e, c] the
    number of segments. The goal category's bins all get segment 0.

    Returns (status, most object nodes in one environment); status is
    VICINITY_OK, or VICINITY_NOT_FINITE / VICINITY_OUT_OF_RANGE for the first
    reading outside [0, 1], in which case the outputs are incomplete.
    """
    envs, categories, bins = vicinity.shape
    most = 0
    for e in range(envs):
        objects = 0
        for c in range(categories):
            count = 0
            last = 0.0
            lit = False
            for i in range(bins):
                d = vicinity[e, c, i]
                if not (0.0 <= d <= 1.0):
                    return (VICINITY_OUT_OF_RANGE if math.isfinite(d) else VICINITY_NOT_FINITE,
                            0)
                if d > 0.0:
                    if not lit or abs(d - last) >= tau:
                        count += 1
                    labels[e, c, i] = count - 1
                    lit = True
                    last = d
                else:
                    labels[e, c, i] = -1
                    lit = False
            if (wrap and count >= 2 and vicinity[e, c, 0] > 0.0
                    and vicinity[e, c, bins - 1] > 0.0
                    and abs(vicinity[e, c, 0] - vicinity[e, c, bins - 1]) < tau):
                # The head segment joins the tail one, which keeps the tail's start.
                for i in range(bins):
                    label = labels[e, c, i]
                    if label == 0:
                        labels[e, c, i] = count - 2
                    elif label > 0:
                        labels[e, c, i] = label - 1
                count -= 1
            if c == goal_category:
                for i in range(bins):
                    if labels[e, c, i] >= 0:
                        labels[e, c, i] = 0
                count = min(count, 1)
            else:
                objects += count
            counts[e, c] = count
        most = max(most, objects)
    return VICINITY_OK, most


@numba.njit(cache=True)
def build_graphs(vicinity, cos_bearing, sin_bearing, labels, counts, goal_category,  # noqa
                 override, max_dist, floor, join_representatives, weights, category,
                 node_vicinity, bearing, position, representative, node_of_bin):
    """Fill the padded graph arrays of every environment (Algorithm 1).

    Slot 0 is the agent, object nodes follow in category then scan order, the goal
    takes the last slot. ``override`` has one (vicinity, bearing) row per
    environment, or no rows when the goal comes from ``goal_category``. Without
    ``join_representatives`` step 4 is left out (the ablation of Figure 23): the
    categories' representatives, the goal's included, are not joined to each other.
    """
    envs, categories, bins = vicinity.shape
    slots = weights.shape[1]
    goal_slot = slots - 1
    first = np.empty(categories + 1, dtype=np.int64)
    size = np.empty(categories + 1, dtype=np.int64)
    sum_x = np.empty(slots)
    sum_y = np.empty(slots)
    degree = np.empty(slots)
    reps = np.empty(categories + 1, dtype=np.int64)
    for e in range(envs):
        next_slot = 1
        for c in range(categories):
            if c == goal_category:
                first[c] = goal_slot
            else:
                first[c] = next_slot
                next_slot += counts[e, c]
            size[c] = counts[e, c]
        first[categories] = goal_slot
        size[categories] = 0
        for s in range(slots):
            sum_x[s] = 0.0
            sum_y[s] = 0.0
            degree[s] = 0.0
            node_vicinity[e, s] = 0.0
            category[e, s] = PADDING
        for c in range(categories):
            for i in range(bins):
                label = labels[e, c, i]
                if label < 0:
                    node_of_bin[e, c, i] = -1
                    continue
                s = first[c] + label
                node_of_bin[e, c, i] = s
                d = vicinity[e, c, i]
                if d > node_vicinity[e, s]:
                    node_vicinity[e, s] = d
                sum_x[s] += d * cos_bearing[c, i]
                sum_y[s] += d * sin_bearing[c, i]
                category[e, s] = c
        if override.shape[0] > 0 and override[e, 0] > 0.0:
            node_vicinity[e, goal_slot] = override[e, 0]
            sum_x[goal_slot] = math.cos(override[e, 1])
            sum_y[goal_slot] = math.sin(override[e, 1])
            category[e, goal_slot] = categories
            size[categories] = 1
        category[e, 0] = AGENT
        node_vicinity[e, 0] = 1.0
        bearing[e, 0] = 0.0
        position[e, 0, 0] = 0.0
        position[e, 0, 1] = 0.0
        for s in range(1, slots):
            if category[e, s] == PADDING:
                bearing[e, s] = 0.0
                position[e, s, 0] = 0.0
                position[e, s, 1] = 0.0
                continue
            bearing[e, s] = math.atan2(sum_y[s], sum_x[s])
            reach = max_dist * (1.0 - node_vicinity[e, s])
            length = math.sqrt(sum_x[s] * sum_x[s] + sum_y[s] * sum_y[s])
            if length > 0.0:
                position[e, s, 0] = reach * sum_x[s] / length
                position[e, s, 1] = reach * sum_y[s] / length
            else:
                # Readings that cancel out all round: the bearing is arbitrary, take 0.
                position[e, s, 0] = reach
                position[e, s, 1] = 0.0
        for a in range(slots):
            representative[e, a] = False
            for b in range(slots):
                weights[e, a, b] = 0.0
        # A complete subgraph inside each category, weighted by inter-object vicinity.
        for c in range(categories + 1):
            if c == goal_category:
                continue
            for a in range(first[c], first[c] + size[c]):
                for b in range(a + 1, first[c] + size[c]):
                    dx = position[e, a, 0] - position[e, b, 0]
                    dy = position[e, a, 1] - position[e, b, 1]
                    w = max(1.0 - math.sqrt(dx * dx + dy * dy) / max_dist, floor)
                    weights[e, a, b] = w
                    weights[e, b, a] = w
                    degree[a] += w
                    degree[b] += w
        # One representative per category: largest weighted degree, first on ties.
        count = 0
        for c in range(categories + 1):
            if c == goal_category:
                if size[c] > 0:
                    reps[count] = goal_slot
                    count += 1
                continue
            best = -1
            for a in range(first[c], first[c] + size[c]):
                if best < 0 or degree[a] > degree[best]:
                    best = a
            if best >= 0:
                reps[count] = best
                count += 1
        for i in range(count):
            a = reps[i]
            representative[e, a] = True
            if not join_representatives:
                continue
            for j in range(i + 1, count):
                b = reps[j]
                dx = position[e, a, 0] - position[e, b, 0]
                dy = position[e, a, 1] - position[e, b, 1]
                w = max(1.0 - math.sqrt(dx * dx + dy * dy) / max_dist, floor)
                weights[e, a, b] = w
                weights[e, b, a] = w
        # The agent joined to every node with the node's vicinity.
        for s in range(1, slots):
            if category[e, s] != PADDING:
                w = max(node_vicinity[e, s], floor)
                weights[e, 0, s] = w
                weights[e, s, 0] = w


@numba.njit(cache=True)
def _compact_nodes(valid_row, order):
    """Write the indices of valid slots into ``order``; return how many there are."""
    count = 0
    for s in range(valid_row.shape[0]):
        if valid_row[s]:
            order[count] = s
            count += 1
    return count


@numba.njit(cache=True)
def sparse_last_pivot(matrix, count, nonzero, floor):  # noqa: ANN001
    """Factor ``matrix[:count, :count]`` (SPD) by Cholesky in place; return the last pivot.

    Updates touch only the non-zero rows of each column, so a matrix made of
    blocks joined through its last rows costs about the sum of the blocks'
    cubes. Returns 0.0 if a squared pivot is not above ``floor`` (not clearly SPD).
    """
    for k in range(count):
        pivot = matrix[k, k]
        if not pivot > floor:
            return 0.0
        pivot = math.sqrt(pivot)
        matrix[k, k] = pivot
        found = 0
        for i in range(k + 1, count):
            if matrix[i, k] != 0.0:
                matrix[i, k] /= pivot
                nonzero[found] = i
                found += 1
        for a in range(found):
            j = nonzero[a]
            factor = matrix[j, k]
            for b in range(a, found):
                i = nonzero[b]
                matrix[i, j] -= matrix[i, k] * factor
    return matrix[count - 1, count - 1]


@numba.njit(cache=True)
def grounded_resistance(weights, valid, representative, out):  # noqa: ANN001
    """R_eff(slot 0, last slot) per environment; inf where the last slot is empty.

    Grounds the agent (slot 0) and factors the grounded Laplacian of the other
    valid nodes by Cholesky, ordered non-representatives first, then the
    representatives, then the goal: eliminating a non-representative only fills
    in its own category, so the work stays near the sum over categories.
    R_eff is read off the last pivot, ``1 / c_nn^2``.
    """
    envs, slots, _ = weights.shape
    order = np.empty(slots, dtype=np.int64)
    nonzero = np.empty(slots, dtype=np.int64)
    matrix = np.empty((slots, slots))
    for e in range(envs):
        if not valid[e, slots - 1]:
            out[e] = np.inf
            continue
        count = 0
        for s in range(1, slots - 1):
            if valid[e, s] and not representative[e, s]:
                order[count] = s
                count += 1
        for s in range(1, slots - 1):
            if valid[e, s] and representative[e, s]:
                order[count] = s
                count += 1
        order[count] = slots - 1
        count += 1
        for i in range(count):
            a = order[i]
            total = 0.0
            for k in range(slots):
                total += weights[e, a, k]
            for j in range(count):
                matrix[i, j] = -weights[e, a, order[j]]
            matrix[i, i] = total
        last = sparse_last_pivot(matrix, count, nonzero, 0.0)
        out[e] = 1.0 / (last * last) if last > 0.0 else np.inf


@numba.njit(cache=True)
def _sturm_count(diagonal, off, count, x):
    """Return how many eigenvalues of the tridiagonal matrix lie below ``x``."""
    below = 0
    q = diagonal[0] - x
    if q < 0.0:
        below += 1
    for i in range(1, count):
        if q == 0.0:
            q = 1e-300
        q = diagonal[i] - x - off[i - 1] * off[i - 1] / q
        if q < 0.0:
            below += 1
    return below


@numba.njit(cache=True, fastmath=True)
def fiedler_values(weights, valid, out):  # noqa: ANN001
    """Lambda_2 of each valid-node Laplacian (Householder tridiagonalisation + bisection)."""
    envs, slots, _ = weights.shape
    order = np.empty(slots, dtype=np.int64)
    matrix = np.empty((slots, slots))
    diagonal = np.empty(slots)
    off = np.empty(slots)
    v = np.empty(slots)
    p = np.empty(slots)
    for e in range(envs):
        n = _compact_nodes(valid[e], order)
        if n < 2:
            out[e] = 0.0
            continue
        bound = 0.0
        smallest = np.inf
        for i in range(n):
            total = 0.0
            for j in range(n):
                w = weights[e, order[i], order[j]] if i != j else 0.0
                matrix[i, j] = -w
                total += w
            matrix[i, i] = total
            bound = max(bound, 2.0 * total)
            smallest = min(smallest, total)
        # Householder reduction of the symmetric matrix to tridiagonal form.
        for k in range(n - 2):
            norm = 0.0
            for i in range(k + 1, n):
                norm += matrix[i, k] * matrix[i, k]
            norm = math.sqrt(norm)
            if norm == 0.0:
                off[k] = 0.0
                continue
            alpha = -norm if matrix[k + 1, k] > 0.0 else norm
            scale = 0.0
            for i in range(k + 1, n):
                v[i] = matrix[i, k]
            v[k + 1] -= alpha
            for i in range(k + 1, n):
                scale += v[i] * v[i]
            scale = math.sqrt(scale)
            if scale == 0.0:
                off[k] = matrix[k + 1, k]
                continue
            for i in range(k + 1, n):
                v[i] /= scale
            # p = A v and the rank-2 update on the lower triangle only (A is symmetric).
            for i in range(k + 1, n):
                p[i] = 0.0
            for i in range(k + 1, n):
                total = matrix[i, i] * v[i]
                vi = v[i]
                for j in range(k + 1, i):
                    a = matrix[i, j]
                    total += a * v[j]
                    p[j] += a * vi
                p[i] += total
            dot = 0.0
            for i in range(k + 1, n):
                dot += v[i] * p[i]
            for i in range(k + 1, n):
                p[i] -= dot * v[i]
            for i in range(k + 1, n):
                vi = 2.0 * v[i]
                pi = 2.0 * p[i]
                for j in range(k + 1, i + 1):
                    matrix[i, j] -= vi * p[j] + pi * v[j]
            off[k] = alpha
        if n >= 2:
            off[n - 2] = matrix[n - 1, n - 2]
        for i in range(n):
            diagonal[i] = matrix[i, i]
        # Bisection on the Sturm count for the second smallest eigenvalue, which lies
        # in [0, n / (n - 1) * smallest degree] (Fiedler 1973).
        low = 0.0
        high = min(bound, n / (n - 1.0) * smallest) * (1.0 + 1e-12) + 1e-300
        for _ in range(200):
            middle = 0.5 * (low + high)
            if high - low <= 1e-11 * high:
                break
            if _sturm_count(diagonal, off, n, middle) >= 2:
                high = middle
            else:
                low = middle
        out[e] = high


CHECK_OK = 0
CHECK_NOT_FINITE = 1
CHECK_NEGATIVE = 2
CHECK_ASYMMETRIC = 3
PART_CUT_OFF = 4


@numba.njit(cache=True)
def check_conductances(weights):  # noqa: ANN001
    """Return CHECK_OK, or the first problem found in a stack of (n, n) conductances."""
    envs, n, _ = weights.shape
    for e in range(envs):
        for i in range(n):
            for j in range(n):
                w = weights[e, i, j]
                if not math.isfinite(w):
                    return CHECK_NOT_FINITE
                if w < 0.0:
                    return CHECK_NEGATIVE
                if w != weights[e, j, i]:
                    return CHECK_ASYMMETRIC
    return CHECK_OK


@numba.njit(cache=True)
def pair_resistance(weights, u, v, pivot_floor, out):  # noqa: ANN001
    """R_eff(u, v) of each graph of a stack, u != v, by one Cholesky per graph.

    Grounds v, orders u last and returns 1 / c_nn^2. Where a pivot is not clearly
    positive (a part of the graph is cut off from v) out[e] is set to NaN, and the
    caller solves on the connected component instead. Returns nothing.
    """
    envs, n, _ = weights.shape
    order = np.empty(n - 1, dtype=np.int64)
    count = 0
    for i in range(n):
        if i != u and i != v:
            order[count] = i
            count += 1
    order[count] = u
    count += 1
    matrix = np.empty((count, count))
    nonzero = np.empty(count, dtype=np.int64)
    for e in range(envs):
        scale = 1e-300
        for i in range(count):
            a = order[i]
            total = 0.0
            for k in range(n):
                if k != a:
                    total += weights[e, a, k]
            for j in range(count):
                matrix[i, j] = -weights[e, a, order[j]]
            # An isolated node other than u (padding) carries no current: a unit
            # pivot keeps it out of the way.
            matrix[i, i] = total if total > 0.0 or i == count - 1 else 1.0
            scale = max(scale, total)
        last = sparse_last_pivot(matrix, count, nonzero, pivot_floor * scale)
        out[e] = 1.0 / (last * last) if last > 0.0 else np.nan


@numba.njit(cache=True)
def graph_metrics(vicinity, cos_bearing, sin_bearing, goal_category, override, tau,  # noqa
                  wrap, max_dist, floor, join_representatives, compute_kappa, resistance,
                  visible, kappa):
    """Algorithms 2 and 1, R_eff and (optionally) kappa in one call, keeping no graphs.

    The per-step path of the reward: the same kernels as the GraphBatch path, with
    the graph arrays living only inside this call. Returns the status of
    :func:`label_segments` (VICINITY_OK when the outputs are filled).
    """
    envs, categories, bins = vicinity.shape
    labels = np.empty((envs, categories, bins), dtype=np.int64)
    counts = np.empty((envs, categories), dtype=np.int64)
    status, most = label_segments(vicinity, tau, wrap, goal_category, labels, counts)
    if status != VICINITY_OK:
        return status
    slots = 2 + most
    weights = np.empty((envs, slots, slots))
    category = np.empty((envs, slots), dtype=np.int64)
    node_vicinity = np.empty((envs, slots))
    bearing = np.empty((envs, slots))
    position = np.empty((envs, slots, 2))
    representative = np.empty((envs, slots), dtype=np.bool_)
    node_of_bin = np.empty((envs, categories, bins), dtype=np.int64)
    build_graphs(vicinity, cos_bearing, sin_bearing, labels, counts, goal_category, override,
                 max_dist, floor, join_representatives, weights, category, node_vicinity,
                 bearing, position, representative, node_of_bin)
    valid = category != PADDING
    grounded_resistance(weights, valid, representative, resistance)
    for e in range(envs):
        visible[e] = valid[e, slots - 1]
    if compute_kappa:
        fiedler_values(weights, valid, kappa)
    else:
        kappa[:] = 0.0
    return VICINITY_OK
