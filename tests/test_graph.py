"""Algorithm 1: the graph's nodes, edges and weights, by hand and by property."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from reff_reward.effective_resistance import (
    algebraic_connectivity, effective_resistance, is_connected)
from reff_reward.effective_resistance_reward import EffectiveResistanceReward, RewardConfig
from reff_reward.graph import build_graph, build_graph_batch, GraphConfig
from reff_reward.scan_model import pseudo_lidar_bearings

BEARINGS = pseudo_lidar_bearings(8)
CONFIG = GraphConfig(tau=0.1, max_dist=2.0)


def polar(vicinity, bearing, max_dist=2.0):
    r = max_dist * (1.0 - vicinity)
    return np.array([r * math.cos(bearing), r * math.sin(bearing)])


def inter(p, q, max_dist=2.0, floor=1e-3):
    return min(1.0, max(floor, 1.0 - float(np.linalg.norm(p - q)) / max_dist))


def test_hand_built_graph_has_the_expected_edges_and_weights():
    # Categories: hazards, goal, vases; 8 bins at (i + 0.5) * 45 degrees.
    vicinity = np.zeros((3, 8))
    vicinity[0, 0:2] = 0.5      # hazard h1, bins 0-1, one node (equal readings)
    vicinity[0, 4] = 0.25       # hazard h2, bin 4
    vicinity[1, 2] = 0.75       # the goal, bin 2
    vicinity[2, 6] = 0.5        # vase v1, bin 6
    graph = build_graph(vicinity, BEARINGS, goal_category=1, config=CONFIG)
    # Node order: agent, goal, then objects in category order.
    np.testing.assert_array_equal(graph.categories, [-1, 1, 0, 0, 2])
    assert graph.goal_index == 1
    np.testing.assert_allclose(graph.vicinity, [1.0, 0.75, 0.5, 0.25, 0.5])
    np.testing.assert_allclose(graph.bearing[1:], [5 * math.pi / 8, math.pi / 4,
                                                   9 * math.pi / 8 - 2 * math.pi,
                                                   13 * math.pi / 8 - 2 * math.pi])
    goal, h1, h2, v1 = (polar(0.75, 5 * math.pi / 8), polar(0.5, math.pi / 4),
                        polar(0.25, 9 * math.pi / 8), polar(0.5, 13 * math.pi / 8))
    # h1 and h2 tie on degree inside their category: h1 starts first, so it represents.
    np.testing.assert_array_equal(graph.representative, [False, True, True, False, True])
    expected = [
        (0, 1, 0.75), (0, 2, 0.5), (0, 3, 0.25), (0, 4, 0.5),   # agent star
        (1, 2, inter(goal, h1)), (1, 4, inter(goal, v1)),       # representatives
        (2, 3, inter(h1, h2)),                                  # inside hazards
        (2, 4, inter(h1, v1)),                                  # representatives
    ]
    edges = graph.edges()
    assert [(i, j) for i, j, _ in edges] == [(i, j) for i, j, _ in expected]
    np.testing.assert_allclose([w for *_, w in edges], [w for *_, w in expected], rtol=1e-12)
    np.testing.assert_allclose(graph.position[1], goal, atol=1e-12)
    assert [b.tolist() for b in graph.bins] == [
        [], [[1, 2]], [[0, 0], [0, 1]], [[0, 4]], [[2, 6]]]


def test_representative_is_the_node_of_largest_weighted_degree():
    # Three hazards; the middle one is nearest the other two.
    vicinity = np.zeros((2, 8))
    vicinity[0, [0, 2, 4]] = [0.4, 0.9, 0.4]
    vicinity[1, 6] = 0.5
    graph = build_graph(vicinity, BEARINGS, goal_category=1, config=CONFIG)
    hazards = np.flatnonzero(graph.categories == 0)
    middle = hazards[np.argmax(graph.vicinity[hazards])]
    assert graph.representative[hazards].tolist() == [i == middle for i in hazards]
    # Only the representative of hazards joins the goal.
    goal_neighbours = set(np.flatnonzero(graph.weights[1] > 0))
    assert goal_neighbours == {0, middle}


def test_all_goal_segments_merge_into_one_node():
    vicinity = np.zeros((1, 8))
    vicinity[0, [1, 5]] = [0.3, 0.8]
    graph = build_graph(vicinity, BEARINGS, goal_category=0, config=CONFIG)
    assert graph.categories.tolist() == [-1, 0]
    assert graph.vicinity[1] == 0.8
    assert graph.weights[0, 1] == 0.8


def test_far_apart_objects_get_the_weight_floor():
    vicinity = np.zeros((2, 8))
    vicinity[0, [0, 4]] = 0.05          # two hazards 1.9 m away on opposite sides
    vicinity[1, 2] = 0.5
    graph = build_graph(vicinity, BEARINGS, goal_category=1, config=CONFIG)
    hazards = np.flatnonzero(graph.categories == 0)
    assert graph.weights[hazards[0], hazards[1]] == CONFIG.weight_floor


def test_no_goal_means_no_goal_node_and_infinite_resistance():
    vicinity = np.zeros((2, 2, 8))
    vicinity[:, 0, 3] = 0.5
    vicinity[1, 1, 3] = 0.5
    batch = build_graph_batch(vicinity, BEARINGS, goal_category=1, config=CONFIG)
    assert batch.goal_visible.tolist() == [False, True]
    resistance = batch.effective_resistance()
    assert resistance[0] == math.inf and math.isfinite(resistance[1])
    assert batch.graph(0).goal_index is None


def test_goal_given_as_a_point():
    vicinity = np.zeros((2, 1, 8))
    vicinity[:, 0, 1] = 0.5
    override = np.array([[0.75, 0.3], [0.0, 0.0]])
    batch = build_graph_batch(vicinity, BEARINGS, None, CONFIG, goal_override=override)
    assert batch.goal_visible.tolist() == [True, False]
    graph = batch.graph(0)
    assert graph.vicinity[1] == 0.75 and graph.bearing[1] == 0.3
    assert graph.weights[0, 1] == 0.75


def test_empty_scan_gives_a_lone_agent():
    batch = build_graph_batch(np.zeros((1, 2, 8)), BEARINGS, 1, CONFIG)
    assert batch.valid[0].tolist() == [True, False]
    assert batch.algebraic_connectivity()[0] == 0.0
    assert batch.effective_resistance()[0] == math.inf


rings = st.lists(st.lists(st.sampled_from([0.0, 0.0, 0.0, 0.1, 0.3, 0.35, 0.7, 1.0]),
                          min_size=8, max_size=8), min_size=3, max_size=3)


@settings(max_examples=200, derandomize=True, deadline=None)
@given(st.lists(rings, min_size=1, max_size=4))
def test_every_graph_is_connected_with_weights_in_0_1(batch_rings):
    vicinity = np.array(batch_rings, dtype=float)
    batch = build_graph_batch(vicinity, BEARINGS, 1, CONFIG)
    resistance = batch.effective_resistance()
    kappa = batch.algebraic_connectivity()
    for e in range(len(vicinity)):
        graph = batch.graph(e)
        w = graph.weights
        np.testing.assert_array_equal(w, w.T)
        off = w[~np.eye(len(w), dtype=bool)]
        assert np.all((off == 0) | ((off >= CONFIG.weight_floor) & (off <= 1.0)))
        assert is_connected(w)
        if graph.goal_index is not None:
            assert resistance[e] == pytest.approx(effective_resistance(w, 0, 1), rel=1e-10)
        assert kappa[e] == pytest.approx(algebraic_connectivity(w), rel=1e-9, abs=1e-12)
        assert (kappa[e] > 0) == (len(w) > 1)


def test_batch_equals_graph_by_graph():
    rng = np.random.default_rng(11)
    vicinity = np.where(rng.random((6, 4, 32)) < 0.7, 0.0, rng.random((6, 4, 32)))
    bearings = pseudo_lidar_bearings(32)
    batch = build_graph_batch(vicinity, bearings, 1)
    for e in range(6):
        alone = build_graph(vicinity[e], bearings, 1)
        together = batch.graph(e)
        np.testing.assert_allclose(alone.weights, together.weights, rtol=0, atol=0)
    kappa = batch.algebraic_connectivity()
    resistance = batch.effective_resistance()
    for e in range(6):
        w = batch.graph(e).weights
        assert kappa[e] == pytest.approx(algebraic_connectivity(w), rel=1e-9)
        if batch.goal_visible[e]:
            assert resistance[e] == pytest.approx(effective_resistance(w, 0, 1), rel=1e-10)


@pytest.mark.parametrize('vicinity, message', [
    (np.zeros((2, 8)), 'shape'),
    (np.full((1, 2, 8), np.nan), 'finite'),
    (np.full((1, 2, 8), 1.5), r'\[0, 1\]'),
    (np.full((1, 2, 8), -0.1), r'\[0, 1\]'),
])
def test_bad_vicinity(vicinity, message):
    with pytest.raises(ValueError, match=message):
        build_graph_batch(vicinity, BEARINGS, 1)


def test_bad_goal_category_and_bearings():
    with pytest.raises(ValueError, match='goal_category'):
        build_graph_batch(np.zeros((1, 2, 8)), BEARINGS, 2)
    with pytest.raises(ValueError, match='bearings'):
        build_graph_batch(np.zeros((1, 2, 8)), BEARINGS[:4], 1)
    with pytest.raises(ValueError, match='not both'):
        build_graph_batch(np.zeros((1, 2, 8)), BEARINGS, 1, goal_override=np.zeros((1, 2)))


@pytest.mark.parametrize('kwargs', [{'tau': 0.0}, {'max_dist': -1.0}, {'weight_floor': 0.0}])
def test_bad_config(kwargs):
    with pytest.raises(ValueError):
        GraphConfig(**kwargs)


def test_without_step_4_no_representatives_are_joined_and_the_goal_hangs_off_the_agent():
    # Figure 23's ablation. Categories: hazards, goal, vases; one object each.
    vicinity = np.zeros((3, 8))
    vicinity[0, 0] = 0.5
    vicinity[1, 2] = 0.7
    vicinity[2, 4] = 0.6
    unjoined = GraphConfig(tau=0.1, max_dist=2.0, join_representatives=False)
    for config, goal_neighbours in ((CONFIG, 3), (unjoined, 1)):
        graph = build_graph(vicinity, BEARINGS, goal_category=1, config=config)
        goal = int(np.flatnonzero(graph.categories == 1)[0])
        assert np.count_nonzero(graph.weights[goal]) == goal_neighbours
        assert graph.representative.tolist() == [False, True, True, True]
    # The goal's only edge is the agent's (weight 0.7): R_eff = 1 / 0.7, by either path.
    batch = build_graph_batch(vicinity[None], BEARINGS, 1, unjoined)
    assert batch.effective_resistance()[0] == pytest.approx(1 / 0.7, rel=1e-12)
    core = EffectiveResistanceReward(RewardConfig(('hazards', 'goal', 'vases'), 'goal',
                                                  graph=unjoined), 1, bearings=BEARINGS)
    assert core.evaluate(vicinity[None]).resistance[0] == pytest.approx(1 / 0.7, rel=1e-12)
    joined = EffectiveResistanceReward(RewardConfig(('hazards', 'goal', 'vases'), 'goal',
                                                    graph=CONFIG), 1, bearings=BEARINGS)
    assert joined.evaluate(vicinity[None]).resistance[0] < 1 / 0.7 - 0.05
