"""Algorithm 2 (SegmentToNodes): hand cases, the wrap addition, and the array form."""

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from reff_reward.segmentation import segment_labels, segment_to_nodes


def bins_of(readings, tau=0.1, wrap=False):
    return [list(s.bins) for s in segment_to_nodes(np.asarray(readings, float), tau, wrap)]


def test_consecutive_close_readings_form_one_node():
    assert bins_of([0.0, 0.5, 0.55, 0.58, 0.0]) == [[1, 2, 3]]


def test_tau_boundary_is_strict():
    # |0.75 - 0.5| = 0.25 exactly: equal to tau splits, just under joins.
    assert bins_of([0.5, 0.75], tau=0.25) == [[0], [1]]
    assert bins_of([0.5, 0.7499], tau=0.25) == [[0, 1]]


def test_comparison_is_with_the_last_reading_not_the_first():
    # Each step is 0.09 < tau, so a slow ramp stays one node though it spans 0.27.
    assert bins_of([0.3, 0.39, 0.48, 0.57]) == [[0, 1, 2, 3]]


def test_a_zero_reading_closes_the_segment():
    assert bins_of([0.5, 0.0, 0.5]) == [[0], [2]]


def test_a_jump_starts_a_new_node():
    assert bins_of([0.2, 0.6, 0.61]) == [[0], [1, 2]]


def test_empty_and_all_zero():
    assert bins_of([]) == []
    assert bins_of([0.0, 0.0]) == []


def test_readings_are_kept():
    (segment,) = segment_to_nodes(np.array([0.0, 0.4, 0.45]))
    assert segment.readings == (0.4, 0.45)


def test_wrap_joins_the_seam_on_full_circle_scans():
    readings = [0.5, 0.52, 0.0, 0.0, 0.3, 0.0, 0.49]
    assert bins_of(readings) == [[0, 1], [4], [6]]
    assert bins_of(readings, wrap=True) == [[4], [6, 0, 1]]


def test_wrap_does_not_join_across_a_jump_or_a_gap():
    assert bins_of([0.5, 0.0, 0.8], wrap=True) == [[0], [2]]
    assert bins_of([0.5, 0.3, 0.0], wrap=True) == [[0], [1]]


def test_wrap_of_a_ring_lit_all_round():
    assert bins_of([0.5, 0.5, 0.5], wrap=True) == [[0, 1, 2]]
    assert bins_of([0.5, 0.9, 0.9], wrap=True) == [[0], [1, 2]]
    assert bins_of([0.5, 0.9, 0.55], wrap=True) == [[1], [2, 0]]


@pytest.mark.parametrize('tau', [0.0, -0.1, float('nan'), float('inf')])
def test_bad_tau(tau):
    with pytest.raises(ValueError, match='tau'):
        segment_to_nodes(np.array([0.5]), tau)
    with pytest.raises(ValueError, match='tau'):
        segment_labels(np.array([0.5]), tau)


def test_bad_shape():
    with pytest.raises(ValueError, match='1-D'):
        segment_to_nodes(np.zeros((2, 2)))


def labels_from_reference(readings, tau, wrap):
    labels = np.full(len(readings), -1)
    for index, segment in enumerate(segment_to_nodes(readings, tau, wrap)):
        labels[list(segment.bins)] = index
    return labels


ring = st.lists(st.sampled_from([0.0, 0.0, 0.05, 0.1, 0.15, 0.2, 0.5, 0.55, 0.6, 1.0])
                | st.floats(0.0, 1.0), min_size=1, max_size=24)


@settings(max_examples=400, derandomize=True, deadline=None)
@given(ring, st.sampled_from([0.05, 0.1, 0.12]), st.booleans())
def test_array_form_equals_algorithm_2(readings, tau, wrap):
    readings = np.array(readings)
    expected = labels_from_reference(readings, tau, wrap)
    np.testing.assert_array_equal(segment_labels(readings, tau, wrap), expected)


def test_array_form_labels_many_rings_at_once():
    rng = np.random.default_rng(3)
    rings = np.where(rng.random((5, 3, 16)) < 0.4, 0.0, rng.random((5, 3, 16)))
    labels = segment_labels(rings, 0.1, True)
    for e in range(5):
        for c in range(3):
            np.testing.assert_array_equal(labels[e, c],
                                          labels_from_reference(rings[e, c], 0.1, True))
