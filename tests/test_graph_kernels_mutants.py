"""The compiled kernels on their own, where a caller's fallback or luck hid their mutants."""

import numpy as np
import pytest

from reff_reward.graph_kernels import (
    _sturm_count, build_graphs, fiedler_values, grounded_resistance, label_segments,
    pair_resistance)

PATH = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.5], [0.0, 0.5, 0.0]])
"""A path 0 - 1 - 2 of conductances 1 and 0.5: R_eff(0, 2) = 3."""


def pair(weights, u, v):
    out = np.full(weights.shape[0], -1.0)
    pair_resistance(np.ascontiguousarray(weights, dtype=np.float64), u, v, 1e-12, out)
    return out


def test_the_cholesky_path_answers_without_the_fallback():
    # Finite answers here: NaN would send the caller to its component solve.
    np.testing.assert_allclose(pair(PATH[None], 0, 2), [3.0], rtol=1e-12)
    np.testing.assert_allclose(pair(PATH[None], 2, 1), [2.0], rtol=1e-12)
    padded = np.zeros((1, 4, 4))
    padded[0, :3, :3] = PATH
    np.testing.assert_allclose(pair(padded, 0, 2), [3.0], rtol=1e-12)
    # The pivot floor is relative to the largest degree: tiny conductances still factor.
    np.testing.assert_allclose(pair(1e-13 * PATH[None], 0, 2), [3e13], rtol=1e-9)


def test_a_cut_off_pair_is_nan_for_the_caller():
    cut = PATH.copy()
    cut[1, 2] = cut[2, 1] = 0.0
    assert np.isnan(pair(cut[None], 0, 2)[0])


@pytest.mark.parametrize('diagonal, off, x, below', [
    ([1.0, 5.0], [1.0], 1.0, 1),   # q = 0 at the first row, off-diagonal 1
    ([1.0, 0.0], [0.0], 1.0, 1),   # q = 0 at the first row, off-diagonal 0
    ([2.0, 2.0], [1.0], 1.0, 0),   # q = 0 at the second row: not below
    ([2.0, 2.0], [1.0], 1.5, 1),
    ([2.0, 2.0], [1.0], 3.5, 2),
])
def test_sturm_counts_eigenvalues_strictly_below(diagonal, off, x, below):
    diagonal, off = np.array(diagonal), np.array(off)
    matrix = np.diag(diagonal) + np.diag(off, 1) + np.diag(off, -1)
    assert np.count_nonzero(np.linalg.eigvalsh(matrix) < x - 1e-12) == below
    assert _sturm_count(diagonal, off, len(diagonal), x) == below


def test_fiedler_values_go_on_past_a_lone_node_and_forget_the_last_graph():
    star = np.zeros((5, 5))
    star[0, 1:] = star[1:, 0] = 1.0
    complete = 1.0 - np.eye(5)
    weights = np.stack([np.zeros((5, 5)), complete, star, complete, star])
    valid = np.ones((5, 5), dtype=bool)
    valid[0, 1:] = False
    out = np.full(5, -1.0)
    fiedler_values(weights, valid, out)
    # lambda_2: 0 for a lone node, 5 for K5, 1 for the star K(1, 4).
    np.testing.assert_allclose(out, [0.0, 5.0, 1.0, 5.0, 1.0], rtol=1e-9, atol=1e-12)


def graphs(vicinity, bearings, goal, max_dist=3.0, floor=1e-3, override=None):
    """Run Algorithms 2 and 1 on outputs prefilled with junk, so every unwritten slot shows."""
    envs, categories, bins = vicinity.shape
    labels = np.empty((envs, categories, bins), dtype=np.int64)
    counts = np.empty((envs, categories), dtype=np.int64)
    status, most = label_segments(vicinity, 0.1, True, goal, labels, counts)
    assert status == 0
    slots = 2 + most
    out = {'weights': np.full((envs, slots, slots), np.nan),
           'category': np.full((envs, slots), 99, dtype=np.int64),
           'vicinity': np.full((envs, slots), np.nan), 'bearing': np.full((envs, slots), np.nan),
           'position': np.full((envs, slots, 2), np.nan),
           'representative': np.ones((envs, slots), dtype=bool),
           'node_of_bin': np.full((envs, categories, bins), 99, dtype=np.int64)}
    bearings = np.broadcast_to(bearings, (categories, bins))
    build_graphs(vicinity, np.cos(bearings), np.sin(bearings), labels, counts, goal,
                 np.empty((0, 2)) if override is None else override, max_dist, floor, True,
                 out['weights'], out['category'], out['vicinity'], out['bearing'],
                 out['position'], out['representative'], out['node_of_bin'])
    return out


RING = np.arange(16) * (2 * np.pi / 16)


def test_build_graphs_writes_every_slot_agent_and_padding_included():
    vicinity = np.zeros((2, 3, 16))
    vicinity[0, 0, [2, 9]] = 0.5          # two buttons; no goal in env 0
    vicinity[0, 2, 5] = 0.4               # a hazard
    vicinity[1, 1, 3] = 0.6               # env 1: the goal only
    out = graphs(vicinity, RING, 1)
    for env in range(2):
        assert out['bearing'][env, 0] == 0.0 and out['position'][env, 0].tolist() == [0, 0]
        assert out['category'][env, 0] == -1 and out['vicinity'][env, 0] == 1.0
        assert not np.isnan(out['weights'][env]).any()
        np.testing.assert_array_equal(np.diagonal(out['weights'][env]), 0.0)
        padding = out['category'][env] == -2
        np.testing.assert_array_equal(out['bearing'][env, padding], 0.0)
        np.testing.assert_array_equal(out['position'][env, padding], 0.0)
        np.testing.assert_array_equal(out['weights'][env, padding], 0.0)
        assert not out['representative'][env, padding].any()
        unlit = vicinity[env] == 0.0
        np.testing.assert_array_equal(out['node_of_bin'][env][unlit], -1)
    assert out['category'][0].tolist() == [-1, 0, 0, 2, -2]
    assert out['category'][1].tolist() == [-1, -2, -2, -2, 1]


def test_build_graphs_joins_each_category_completely_at_inter_object_vicinity():
    vicinity = np.zeros((1, 3, 16))
    vicinity[0, 1, 0] = 0.5               # the goal, category 1
    vicinity[0, 2, [4, 8]] = [0.5, 0.7]   # two hazards in the last category, after the goal
    out = graphs(vicinity, RING, 1, max_dist=3.0)
    position, weights = out['position'][0], out['weights'][0]
    hazards = np.flatnonzero(out['category'][0] == 2)
    assert len(hazards) == 2
    a, b = hazards
    expected = max(1.0 - np.hypot(*(position[a] - position[b])) / 3.0, 1e-3)
    assert weights[a, b] == weights[b, a] == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(position[a], 1.5 * np.array([np.cos(RING[4]), np.sin(RING[4])]))


def test_the_representative_may_be_the_last_node_in_scan_order():
    vicinity = np.zeros((1, 1, 16))
    vicinity[0, 0, [2, 12, 15]] = 0.5     # bin 15 sits between bins 12 and 2 (round the ring)
    out = graphs(vicinity, RING, -1)
    assert out['representative'][0].tolist() == [False, False, False, True, False]
    assert out['node_of_bin'][0, 0, 15] == 3


def test_fiedler_values_are_the_second_laplacian_eigenvalue():
    rng = np.random.default_rng(3)
    for n in (3, 4, 6, 9):
        for scale in (1.0, 1e-3):
            upper = np.triu(rng.random((n, n)) * scale, 1)
            upper[np.triu(rng.random((n, n)) < 0.3, 1)] = 0.0
            weights = upper + upper.T
            padded = np.zeros((n + 2, n + 2))
            padded[1:n + 1, 1:n + 1] = weights
            valid = np.zeros(n + 2, dtype=bool)
            valid[1:n + 1] = True
            laplacian = np.diag(weights.sum(axis=1)) - weights
            expected = np.linalg.eigvalsh(laplacian)[1]
            out = np.full(1, -1.0)
            fiedler_values(padded[None], valid[None], out)
            assert out[0] == pytest.approx(expected, rel=1e-9, abs=1e-12 * scale), (n, scale)


def test_grounded_resistance_goes_on_past_an_environment_without_a_goal():
    # Env 0 has no goal (its last slot empty); env 1 is the path 0 - 1 - 2, R_eff 3.
    weights = np.stack([np.zeros((3, 3)), PATH])
    valid = np.array([[True, True, False], [True, True, True]])
    representative = np.array([[False, True, False], [False, True, False]])
    out = np.full(2, -1.0)
    grounded_resistance(weights, valid, representative, out)
    assert out[0] == np.inf
    assert out[1] == pytest.approx(3.0, rel=1e-12)


def test_a_segment_wrapping_round_the_ring_is_one_object_and_leaves_the_goal_slot_alone():
    vicinity = np.zeros((1, 2, 16))
    vicinity[0, 0, [0, 1, 15]] = 0.5      # one object across bins 15 - 0 - 1
    vicinity[0, 0, 7] = 0.3               # and another
    vicinity[0, 1, 4] = 0.6               # the goal, category 1
    labels = np.empty((1, 2, 16), dtype=np.int64)
    counts = np.empty((1, 2), dtype=np.int64)
    status, most = label_segments(vicinity, 0.1, True, 1, labels, counts)
    assert (status, most, counts.tolist()) == (0, 2, [[2, 1]])
    assert labels[0, 0, [15, 0, 1]].tolist() == [1, 1, 1] and labels[0, 0, 7] == 0
    out = graphs(vicinity, RING, 1)
    # Slots: the agent, the two objects, the goal last.
    assert out['category'][0].tolist() == [-1, 0, 0, 1]


def test_fiedler_values_reduce_every_column_after_one_already_reduced():
    # A random connected graph first, then one of two parts, nodes {0, 1} and {2..5}: after
    # the first reflection, column 1 is already reduced (nothing links node 1 onwards), and
    # lambda_2 is 0 whatever the first graph left behind. (No node is isolated: a zero degree
    # would bound the bisection to 0 by itself.)
    rng = np.random.default_rng(5)
    upper = np.triu(rng.random((6, 6)) + 0.1, 1)
    dense = upper + upper.T
    parts = dense.copy()
    parts[:2, 2:] = parts[2:, :2] = 0.0
    weights = np.stack([dense, parts, dense])
    valid = np.ones((3, 6), dtype=bool)
    out = np.full(3, -1.0)
    fiedler_values(weights, valid, out)
    first = np.linalg.eigvalsh(np.diag(dense.sum(axis=1)) - dense)[1]
    np.testing.assert_allclose(out, [first, 0.0, first], rtol=1e-9, atol=1e-9)
