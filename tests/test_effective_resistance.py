"""Effective resistance (eq. 2) and kappa: properties, closed forms, references."""

import math
import warnings

from hypothesis import assume, given, settings, strategies as st
import networkx as nx
import numpy as np
import pytest

from reff_reward.effective_resistance import (
    algebraic_connectivity, effective_resistance,
    effective_resistance_batch, is_connected, laplacian)

PROPERTY = settings(max_examples=150, derandomize=True, deadline=None)


@st.composite
def connected_graphs(draw, min_nodes=2, max_nodes=12):
    """Draw a random spanning tree plus random extra edges, weights in [1e-3, 1]."""
    n = draw(st.integers(min_nodes, max_nodes))
    weight = st.floats(1e-3, 1.0)
    w = np.zeros((n, n))
    for node in range(1, n):
        parent = draw(st.integers(0, node - 1))
        w[node, parent] = w[parent, node] = draw(weight)
    for i in range(n):
        for j in range(i + 1, n):
            if w[i, j] == 0.0 and draw(st.booleans()):
                w[i, j] = w[j, i] = draw(weight)
    return w


@st.composite
def any_graphs(draw, max_nodes=10):
    n = draw(st.integers(1, max_nodes))
    w = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            if draw(st.integers(0, 3)) == 0:
                w[i, j] = w[j, i] = draw(st.floats(1e-3, 1.0))
    return w


def pinv_resistance(w, u, v):
    lap = laplacian(w)
    pseudo = np.linalg.pinv(lap, rtol=1e-10, hermitian=True)
    x = np.zeros(len(w))
    x[u], x[v] = 1.0, -1.0
    return float(x @ pseudo @ x)


@PROPERTY
@given(connected_graphs(), st.data())
def test_symmetric_in_its_two_nodes(w, data):
    u = data.draw(st.integers(0, len(w) - 1))
    v = data.draw(st.integers(0, len(w) - 1))
    assert effective_resistance(w, u, v) == pytest.approx(effective_resistance(w, v, u),
                                                          rel=1e-12)


@PROPERTY
@given(connected_graphs(), st.data())
def test_agrees_with_moore_penrose_and_networkx(w, data):
    n = len(w)
    u = data.draw(st.integers(0, n - 1))
    v = data.draw(st.integers(0, n - 1))
    assume(u != v)
    ours = effective_resistance(w, u, v)
    assert ours == pytest.approx(pinv_resistance(w, u, v), rel=1e-9, abs=1e-9)
    graph = nx.from_numpy_array(w)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        reference = nx.resistance_distance(graph, u, v, weight='weight', invert_weight=False)
    assert ours == pytest.approx(reference, rel=1e-9, abs=1e-9)


@PROPERTY
@given(connected_graphs(min_nodes=3), st.data(), st.floats(1.01, 10.0))
def test_rayleigh_monotonicity(w, data, factor):
    n = len(w)
    i, j = data.draw(st.sampled_from([(a, b) for a in range(n) for b in range(a + 1, n)]))
    stronger = w.copy()
    stronger[i, j] = stronger[j, i] = min(1.0, max(w[i, j], 1e-3) * factor)
    for u, v in [(0, n - 1), (i, j)]:
        before = effective_resistance(w, u, v)
        assert effective_resistance(stronger, u, v) <= before * (1.0 + 1e-12)


@PROPERTY
@given(connected_graphs())
def test_foster_theorem(w):
    n = len(w)
    total = sum(w[i, j] * effective_resistance(w, i, j)
                for i in range(n) for j in range(i + 1, n) if w[i, j] > 0)
    assert total == pytest.approx(n - 1, rel=1e-9)


@given(st.lists(st.floats(1e-3, 1.0), min_size=1, max_size=15))
@settings(derandomize=True, deadline=None)
def test_series_closed_form(conductances):
    n = len(conductances) + 1
    w = np.zeros((n, n))
    for k, g in enumerate(conductances):
        w[k, k + 1] = w[k + 1, k] = g
    expected = sum(1.0 / g for g in conductances)
    assert effective_resistance(w, 0, n - 1) == pytest.approx(expected, rel=1e-10)


@given(st.floats(1e-3, 1.0), st.floats(1e-3, 1.0), st.floats(1e-3, 1.0))
@settings(derandomize=True, deadline=None)
def test_parallel_closed_form(direct, first, second):
    # 0-1 directly, and 0-2-1 in series; the two branches in parallel.
    w = np.zeros((3, 3))
    w[0, 1] = w[1, 0] = direct
    w[0, 2] = w[2, 0] = first
    w[2, 1] = w[1, 2] = second
    branch = 1.0 / (1.0 / first + 1.0 / second)
    assert effective_resistance(w, 0, 1) == pytest.approx(1.0 / (direct + branch), rel=1e-12)


def test_known_values():
    triangle = np.ones((3, 3)) - np.eye(3)
    assert effective_resistance(triangle, 0, 1) == pytest.approx(2.0 / 3.0)
    assert effective_resistance(triangle, 2, 2) == 0.0
    assert algebraic_connectivity(triangle) == pytest.approx(3.0)
    path = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], float)
    assert algebraic_connectivity(path) == pytest.approx(1.0)


@PROPERTY
@given(any_graphs())
def test_kappa_is_positive_exactly_when_connected(w):
    kappa = algebraic_connectivity(w)
    graph = nx.from_numpy_array(w)
    connected = len(w) >= 2 and nx.is_connected(graph)
    assert is_connected(w) == nx.is_connected(graph)
    assert (kappa > 0.0) == connected
    assert math.isfinite(kappa)


@PROPERTY
@given(any_graphs(), st.data())
def test_disconnected_nodes_give_inf_and_never_nan(w, data):
    n = len(w)
    u = data.draw(st.integers(0, n - 1))
    v = data.draw(st.integers(0, n - 1))
    resistance = effective_resistance(w, u, v)
    assert not math.isnan(resistance)
    if u == v:
        assert resistance == 0.0
    elif nx.has_path(nx.from_numpy_array(w), u, v):
        assert resistance == pytest.approx(_component_resistance(w, u, v), rel=1e-9)
    else:
        assert resistance == math.inf


def _component_resistance(w, u, v):
    nodes = sorted(nx.node_connected_component(nx.from_numpy_array(w), u))
    sub = w[np.ix_(nodes, nodes)]
    return pinv_resistance(sub, nodes.index(u), nodes.index(v))


def test_batch_equals_single_graphs_with_padding():
    rng = np.random.default_rng(7)
    stack = np.zeros((6, 9, 9))
    for e, n in enumerate([2, 3, 5, 7, 8, 9]):
        w = np.triu(rng.uniform(0.01, 1.0, (n, n)), 1)
        stack[e, :n, :n] = w + w.T
    batch = effective_resistance_batch(stack, 0, 1)
    for e in range(6):
        assert batch[e] == pytest.approx(effective_resistance(stack[e], 0, 1), rel=1e-12)


def test_batch_survives_a_disconnected_graph():
    good = np.ones((3, 3)) - np.eye(3)
    cut = np.zeros((3, 3))
    cut[0, 2] = cut[2, 0] = 1.0
    result = effective_resistance_batch(np.stack([good, cut]), 0, 1)
    assert result[0] == pytest.approx(2.0 / 3.0)
    assert result[1] == math.inf


@pytest.mark.parametrize('weights, message', [
    (np.zeros((2, 3)), 'square'),
    (np.zeros((0, 0)), 'square'),
    (np.array([[0, np.nan], [np.nan, 0]]), 'finite'),
    (np.array([[0, -1.0], [-1.0, 0]]), 'non-negative'),
    (np.array([[0, 1.0], [0.5, 0]]), 'symmetric'),
])
def test_bad_weights(weights, message):
    with pytest.raises(ValueError, match=message):
        effective_resistance(weights, 0, 1)


@pytest.mark.parametrize('u, v', [(-1, 0), (0, 2), (0.5, 1)])
def test_bad_nodes(u, v):
    with pytest.raises(ValueError, match='node index'):
        effective_resistance(np.ones((2, 2)), u, v)
