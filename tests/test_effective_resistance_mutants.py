"""R_eff's input checks, shapes and the Laplacian's diagonal, where mutants survived."""

import numpy as np
import pytest

from reff_reward.effective_resistance import (
    effective_resistance, effective_resistance_batch, laplacian)

PATH = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.5], [0.0, 0.5, 0.0]])
"""A path 0 - 1 - 2 of conductances 1 and 0.5: R_eff(0, 2) = 1 + 2 = 3."""


def test_the_laplacian_ignores_self_loops():
    expected = [[1.0, -1.0], [-1.0, 1.0]]
    np.testing.assert_array_equal(laplacian([[5.0, 1.0], [1.0, 7.0]]), expected)


@pytest.mark.parametrize('shape', [(2, 3), (2, 2, 2), (0, 0), (3,)])
def test_effective_resistance_wants_one_non_empty_square_matrix(shape):
    with pytest.raises(ValueError, match='weights must be a non-empty square matrix'):
        effective_resistance(np.zeros(shape), 0, 1)


@pytest.mark.parametrize('shape', [(1, 2, 3), (2, 2), (1, 0, 0)])
def test_the_batch_wants_a_stack_of_square_matrices(shape):
    with pytest.raises(ValueError, match=r'weights must have shape \(E, n, n\)'):
        effective_resistance_batch(np.zeros(shape), 0, 1)


@pytest.mark.parametrize('u, v, name', [(3, 0, 'u'), (0, -1, 'v'), (0.5, 1, 'u'),
                                        (0, 3, 'v')])
def test_a_bad_node_is_named(u, v, name):
    with pytest.raises(ValueError, match=rf'^{name} must be a node index in \[0, 3\)'):
        effective_resistance(PATH, u, v)
    with pytest.raises(ValueError, match=rf'^{name} must be a node index in \[0, 3\)'):
        effective_resistance_batch(PATH[None], u, v)


def test_a_batch_has_one_resistance_per_graph_whatever_the_graph_size():
    stack = np.stack([PATH, 2.0 * PATH])
    np.testing.assert_allclose(effective_resistance_batch(stack, 0, 2), [3.0, 1.5])
    np.testing.assert_array_equal(effective_resistance_batch(stack, 1, 1), [0.0, 0.0])
    five = np.stack([PATH] * 5)
    np.testing.assert_allclose(effective_resistance_batch(five, 2, 0), np.full(5, 3.0))
    assert effective_resistance_batch(five, 0, 0).shape == (5,)


def test_a_batch_of_one_node_graphs_is_all_zero():
    np.testing.assert_array_equal(effective_resistance_batch(np.zeros((2, 1, 1)), 0, 0),
                                  [0.0, 0.0])


def test_a_single_pair_on_a_path():
    assert effective_resistance(PATH, 0, 2) == pytest.approx(3.0)
    assert effective_resistance(PATH, 2, 1) == pytest.approx(2.0)
