"""CommGraph: matrices of Section II-B, Lemma 2, Assumption 4 checks, presets."""

from __future__ import annotations

import numpy as np
import pytest

from ftf_mj.config import GraphConfig
from ftf_mj.errors import ConfigError
from ftf_mj.graph import CommGraph, build_graph

PRESETS = ("default", "chain", "star", "random")


def test_default_preset_for_six_followers():
    graph = build_graph(GraphConfig(), 6, seed=0)
    assert [(j, i) for j, i, _ in graph.edges] == sorted(
        [(0, 1), (1, 2), (2, 3), (1, 4), (4, 5), (5, 6)])
    np.testing.assert_array_equal(graph.pinning, [1, 0, 0, 0, 0, 0])
    # a_ij = 1 for edge j -> i, stored at [i-1, j-1]
    assert graph.adjacency[1, 0] == 1 and graph.adjacency[0, 1] == 0
    assert graph.adjacency.sum() == 5
    assert graph.in_neighbours(1) == [0]
    assert graph.in_neighbours(6) == [5]


def test_matrices_and_lemma2():
    graph = CommGraph.from_edges([(0, 1), (0, 3), (1, 2), (3, 2, 2.5), (2, 3)], 3)
    A = np.array([[0, 0, 0], [1, 0, 2.5], [0, 1, 0]])
    np.testing.assert_array_equal(graph.adjacency, A)
    np.testing.assert_array_equal(graph.pinning, [1, 0, 1])
    np.testing.assert_array_equal(graph.laplacian, np.diag(A.sum(1)) - A)
    np.testing.assert_array_equal(graph.H, graph.laplacian + np.diag([1, 0, 1]))
    np.testing.assert_allclose(graph.H.T @ graph.pi, np.ones(3), rtol=1e-12)


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("n", [1, 2, 3, 6, 10])
def test_presets_satisfy_assumption4_and_lemma2(preset, n):
    graph = build_graph(GraphConfig(preset=preset, extra_edges=min(3, n * (n - 1) - n + 1)),
                        n, seed=7)
    assert graph.n_followers == n
    # Lemma 2: pi > 0 and Xi = (Pi H + H^T Pi) / 2 positive definite
    assert np.all(graph.pi > 0)
    Pi = np.diag(graph.pi)
    assert np.linalg.eigvalsh((Pi @ graph.H + graph.H.T @ Pi) / 2).min() > 0
    assert graph.pinning.sum() >= 1


def test_chain_and_star():
    chain = build_graph(GraphConfig(preset="chain"), 4, seed=0)
    assert [(j, i) for j, i, _ in chain.edges] == [(0, 1), (1, 2), (2, 3), (3, 4)]
    star = build_graph(GraphConfig(preset="star", weight=2.0), 4, seed=0)
    np.testing.assert_array_equal(star.pinning, [2, 2, 2, 2])
    assert star.adjacency.sum() == 0


def test_random_is_deterministic_in_seed():
    config = GraphConfig(preset="random", extra_edges=4)
    a, b = build_graph(config, 6, seed=3), build_graph(config, 6, seed=3)
    assert a.to_dict() == b.to_dict()
    assert len(a.edges) == 6 + 4  # spanning tree (N edges) + extra edges
    others = {str(build_graph(config, 6, seed=s).to_dict()) for s in range(5)}
    assert len(others) > 1  # the seed matters


def test_custom_and_round_trip():
    config = GraphConfig(preset="custom", edges=((0, 2), (2, 1)))
    graph = build_graph(config, 2, seed=0)
    assert graph.in_neighbours(1) == [2]
    data = graph.to_dict()
    again = CommGraph.from_edges(data["edges"], data["n_followers"])
    np.testing.assert_array_equal(again.H, graph.H)


def test_unreachable_followers_named():
    with pytest.raises(ConfigError, match=r"^followers 4, 5 are not reachable from the leader "
                       r"\(node 0\): Assumption 4 needs a spanning tree rooted at the leader$"):
        CommGraph.from_edges([(0, 1), (1, 2), (2, 3), (4, 5), (5, 4)], 5)
    with pytest.raises(ConfigError, match="follower 2 is not reachable"):
        CommGraph.from_edges([(0, 1)], 2)


@pytest.mark.parametrize("edges, message", [
    ([(0, 1), (1, 1)], "self loop"),
    ([(0, 1), (1, 0)], "into the leader"),
    ([(0, 1), (1, 3)], "outside 0..2"),
    ([(0, 1), (0, 1), (1, 2)], "given twice"),
    ([(0, 1), (1, 2, -1.0)], "positive weight"),
])
def test_bad_edges_rejected(edges, message):
    with pytest.raises(ConfigError, match=message):
        CommGraph.from_edges(edges, 2)


def test_matrices_are_read_only():
    graph = build_graph(GraphConfig(), 6, seed=0)
    with pytest.raises(ValueError):
        graph.adjacency[0, 0] = 1.0


def test_a_graph_without_spanning_tree_when_allowed():
    """A communication-fault interval may break Assumption 4: built on request, its cut-off
    followers named, pi undefined (H singular)."""
    with pytest.raises(ConfigError, match="Assumption 4"):
        CommGraph.from_edges([(0, 1), (2, 3)], 3)
    graph = CommGraph.from_edges([(0, 1), (2, 3)], 3, require_spanning_tree=False)
    assert graph.cut_off() == [2, 3]
    assert np.isnan(graph.pi).all()
    assert build_graph(GraphConfig(), 6, seed=0).cut_off() == []


def test_faults_attach_a_schedule_and_keep_the_nominal_matrices():
    from ftf_mj.config import LinkFault

    nominal = build_graph(GraphConfig(), 6, seed=0)
    graph = build_graph(GraphConfig(faults=(LinkFault(edge=(0, 1), start=1.0, end=2.0),)), 6, 0)
    np.testing.assert_array_equal(graph.adjacency, nominal.adjacency)
    np.testing.assert_array_equal(graph.pinning, nominal.pinning)
    np.testing.assert_array_equal(graph.schedule.pinning[:, 0], [1.0, 0.0, 1.0])
    assert graph.to_dict()["schedule"]["intervals"][1]["cut_off"] == [1, 2, 3, 4, 5, 6]
