"""The Nussbaum-gain consensus baseline: it finds an unknown control direction by itself."""

from __future__ import annotations

import numpy as np
import pytest

from ftf_mj.config import apply_overrides
from ftf_mj.controllers import make_controller
from ftf_mj.controllers.base import Observation
from ftf_mj.controllers.nussbaum_consensus import NussbaumConsensus, NussbaumConsensusGains
from ftf_mj.errors import Divergence
from ftf_mj.graph import CommGraph, build_graph
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.loop import rollout

GRAPH = CommGraph.from_edges([(0, 1), (1, 2)], 2)  # leader -> 1 -> 2: follower 2 never sees it
GAINS = NussbaumConsensusGains(lam=2.0, k=5.0, gamma=0.05)
TARGET = np.array([1.0, -1.0])


def _settle(b: float, seconds: float = 30.0, dt: float = 1e-3):
    """Two double integrators y'' = b u (b unknown to the law) track a fixed leader at TARGET;
    explicit Euler at dt. Returns the final error and kappa."""
    law = NussbaumConsensus(GRAPH, GAINS, offsets=np.zeros((2, 2)))
    y, v = np.array([[0.0, 0.5], [-1.0, 0.3]]), np.zeros((2, 2))
    leader = np.zeros((2, 2, 2))
    leader[0, 0] = TARGET  # row 0 is pinned: it sees the leader's position (velocity 0)
    pinning = np.asarray(GRAPH.pinning)
    state = law.initial_state(Observation(0.0, y, v, leader, pinning))
    for k in range(int(seconds / dt)):
        u, d, _ = law(Observation(k * dt, y, v, leader, pinning), state)
        y, v = y + dt * v, v + dt * b * u
        state = {"kappa": state["kappa"] + dt * d["kappa"]}
    return np.abs(y - TARGET).max(), state["kappa"]


@pytest.mark.parametrize("b", [1.0, -1.0, -3.0, 0.5])
def test_finds_the_direction_of_either_sign(b):
    """Both followers reach the leader for a positive or a negative, large or small input gain:
    1e-2 is 1 % of the initial error, reached in 30 s by every case (about 1e-4 measured)."""
    error, kappa = _settle(b)
    assert error < 1e-2, (b, error)
    assert np.all(np.isfinite(kappa)) and np.all(kappa >= 0)  # kappa' = gamma k |s|^2 >= 0


def test_overflow_is_a_divergence_not_a_nan():
    law = NussbaumConsensus(GRAPH, GAINS, offsets=np.zeros((2, 2)))
    obs = Observation(0.0, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2, 2)),
                      np.asarray(GRAPH.pinning))
    with pytest.raises(Divergence) as err:
        law(obs, {"kappa": np.array([0.0, GAINS.kappa_max + 1.0])})
    assert err.value.quantity == "kappa" and err.value.agent == 2


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_registered_and_runs_on_both_examples(name):
    """One name, both domains; a short run of the preset completes with finite errors."""
    sc = apply_overrides(get_scenario(name), ["sim.duration=0.4"])
    graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
    law = make_controller(sc, graph, "nussbaum-consensus")
    assert isinstance(law, NussbaumConsensus)
    result = rollout(sc, law)
    assert result.status == "completed", result.cause
    assert np.all(np.isfinite(result.trajectory["position"]))
