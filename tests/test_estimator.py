"""Distributed finite-time leader estimator (E0)-(Fb): convergence, locality, batch axes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftf_mj.config import GraphConfig
from ftf_mj.controllers.estimator import STATE_KEYS, LeaderEstimator, sgn, sig
from ftf_mj.errors import ConfigError
from ftf_mj.graph import build_graph
from ftf_mj.scenarios import AGENTS_ESTIMATOR  # the old defaults: kappa (15, 5), 8, 6, 4; 0.7

GRAPH = build_graph(GraphConfig(), 6, seed=0)
DT = 1e-3
DURATION = 6.0


def leader_a_acceleration(t, p, v):
    """Example A's o_0 (Section V-A)."""
    return np.array([0.1 * np.cos(0.1 * p[0] + v[1]) + 0.8 * np.sin(t),
                     0.2 * np.sin(p[1] + 0.2 * v[0]) + 0.8 * np.cos(t)])


def leader_a(dt, duration):
    """Example A's leader, RK4: (steps + 1, m = 2, n = 2), x01(0) = (0, -2), x02(0) = (1, 0)."""
    steps = int(round(duration / dt))
    out = np.zeros((steps + 1, 2, 2))
    out[0] = [[0.0, -2.0], [1.0, 0.0]]

    def rhs(t, x):
        return np.array([x[1], leader_a_acceleration(t, x[0], x[1])])

    for k in range(steps):
        t, x = k * dt, out[k]
        k1 = rhs(t, x)
        k2 = rhs(t + dt / 2, x + dt / 2 * k1)
        k3 = rhs(t + dt / 2, x + dt / 2 * k2)
        k4 = rhs(t + dt, x + dt * k3)
        out[k + 1] = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return out


def leader_b(dt, duration):
    """Example B's circle x_d = (1.2 + 0.5 sin 0.6t, 1.0 + 0.5 cos 0.6t) and its velocity."""
    t = np.arange(int(round(duration / dt)) + 1) * dt
    position = np.stack([1.2 + 0.5 * np.sin(0.6 * t), 1.0 + 0.5 * np.cos(0.6 * t)], axis=-1)
    velocity = np.stack([0.3 * np.cos(0.6 * t), -0.3 * np.sin(0.6 * t)], axis=-1)
    return np.stack([position, velocity], axis=1)


def estimate_errors(leader, dt, gains=AGENTS_ESTIMATOR):
    """Max over followers/components of |xhat_{i,k} - x_{0,k}|, per step: (steps + 1, m)."""
    estimator = LeaderEstimator(GRAPH, gains, order=2, dim=2)
    state = estimator.initial_state()
    pinned = GRAPH.pinning > 0
    errors = np.zeros((len(leader), 2))
    for k, x0 in enumerate(leader):
        errors[k] = np.abs(state["xhat"] - x0).max(axis=(0, 2))
        seen = np.where(pinned[:, None, None], x0, 0.0)  # Observation.leader: zero unpinned rows
        dstate = estimator.derivative(state, seen)
        state = {key: state[key] + dt * dstate[key] for key in state}  # explicit Euler
    return errors


@pytest.mark.parametrize("leader", [leader_a, leader_b], ids=["example_a", "example_b_circle"])
def test_finite_time_convergence(leader):
    # The paper's gains (kappa = 15, 5; kappa_eta = 8, kappa_xi = 6, kappa_rho = 4) with
    # alpha = beta = gamma = 0.7 and Euler at dt = 1e-3. Measured settling times to 1e-3:
    # 0.98 s (Example A leader) and 0.60 s (circle), both limited by the velocity estimate.
    # Tolerance 1e-3: the sgn terms of (Eb)/(Fb) chatter at amplitude ~ kappa_eta * dt
    # (|eta error| ~ 1.4e-2 at dt = 1e-3), which leaves a floor of ~3e-4 on xhat_2 at this dt
    # (8.5e-5 at 5e-4, 3e-5 at 2.5e-4), so 1e-3 is the tightest round bound with margin.
    errors = estimate_errors(leader(DT, DURATION), DT)
    t = np.arange(len(errors)) * DT
    late = t >= 2.0
    assert errors[late].max() < 1e-3, errors[late].max(axis=0)
    assert errors[0].max() > 0.1  # it did start far away


def random_state(rng, batch=(), order=2, dim=2, n=6):
    return {"xhat": rng.normal(size=batch + (n, order, dim)),
            **{k: rng.normal(size=batch + (n, dim)) for k in ("eta", "xi", "rho")}}


def leader_rows(rng, batch=(), order=2, dim=2):
    rows = rng.normal(size=batch + (GRAPH.n_followers, order, dim))
    return np.where((GRAPH.pinning > 0)[:, None, None], rows, 0.0)


def test_locality_non_neighbours_do_not_matter():
    rng = np.random.default_rng(1)
    estimator = LeaderEstimator(GRAPH, AGENTS_ESTIMATOR, order=2, dim=2)
    state, leader = random_state(rng), leader_rows(rng)
    base = estimator.derivative(state, leader)
    n = GRAPH.n_followers
    for j in range(n):  # perturb every estimate of follower j + 1
        perturbed = {k: v.copy() for k, v in state.items()}
        for key in STATE_KEYS:
            perturbed[key][j] += 1.234
        out = estimator.derivative(perturbed, leader)
        for i in range(n):
            same = all(np.array_equal(out[k][i], base[k][i]) for k in STATE_KEYS)
            if i != j and GRAPH.adjacency[i, j] == 0:
                assert same, (i + 1, j + 1)  # a_ij = 0: agent i cannot hear agent j
            elif GRAPH.adjacency[i, j] > 0:
                assert not same, (i + 1, j + 1)  # an in-neighbour does matter


def test_locality_unpinned_leader_rows_are_ignored():
    rng = np.random.default_rng(2)
    estimator = LeaderEstimator(GRAPH, AGENTS_ESTIMATOR, order=2, dim=2)
    state, leader = random_state(rng), leader_rows(rng)
    base = estimator.derivative(state, leader)
    garbage = leader.copy()
    unpinned = GRAPH.pinning == 0
    garbage[unpinned] = rng.normal(size=garbage[unpinned].shape) * 1e3
    garbage[np.flatnonzero(unpinned)[0]] = np.nan  # even NaN must not leak
    out = estimator.derivative(state, garbage)
    for key in STATE_KEYS:
        np.testing.assert_array_equal(out[key], base[key])
    pinned_changed = leader.copy()
    pinned_changed[GRAPH.pinning > 0] += 0.5
    out = estimator.derivative(state, pinned_changed)
    assert not np.array_equal(out["xhat"][0], base["xhat"][0])


@pytest.mark.parametrize("order, dim", [(2, 2), (3, 1)])
def test_batch_axes_match_separate_calls_exactly(order, dim):
    rng = np.random.default_rng(3)
    gains = dataclasses.replace(AGENTS_ESTIMATOR, kappa=(15.0, 5.0, 3.0)[:order])
    estimator = LeaderEstimator(GRAPH, gains, order=order, dim=dim)
    state = random_state(rng, (4, 3), order, dim)
    leader = leader_rows(rng, (4, 3), order, dim)
    batched = estimator.derivative(state, leader)
    for b in np.ndindex(4, 3):
        single = estimator.derivative({k: v[b] for k, v in state.items()}, leader[b])
        for key in STATE_KEYS:
            np.testing.assert_array_equal(batched[key][b], single[key])


def test_equations_by_hand_for_one_agent():
    # follower 2 hears follower 1 only: check (E0), (Ea), (Eb), (Fa), (Fb) entry by entry
    rng = np.random.default_rng(4)
    g = dataclasses.replace(AGENTS_ESTIMATOR, alpha=0.6, beta=0.8, gamma=0.7)
    estimator = LeaderEstimator(GRAPH, g, order=2, dim=2)
    s, leader = random_state(rng), leader_rows(rng)
    d = estimator.derivative(s, leader)
    e1 = s["xhat"][0, 0] - s["xhat"][1, 0]
    e2 = s["xhat"][0, 1] - s["xhat"][1, 1]
    np.testing.assert_allclose(d["xhat"][1, 0], s["xhat"][1, 1] + 15 * sig(e1, 0.7))
    np.testing.assert_allclose(d["xhat"][1, 1], s["eta"][1] + 5 * sig(e2, 0.8))
    e_eta = s["eta"][0] - s["eta"][1]
    np.testing.assert_allclose(d["eta"][1], 8 * (sig(e_eta, 0.6) + sgn(e_eta)))
    np.testing.assert_array_equal(d["rho"][1], 0.0)  # unpinned: (Fb) is switched off
    np.testing.assert_array_equal(d["xi"][1], s["rho"][1])
    # follower 1 is pinned (a_10 = 1): leader terms with the right sign
    err = leader[0, 1] - s["xi"][0]
    np.testing.assert_allclose(d["rho"][0], 4 * np.sign(err))
    np.testing.assert_allclose(d["xi"][0], s["rho"][0] + 6 * np.sign(err) * np.abs(err) ** 0.5)
    e1 = leader[0, 0] - s["xhat"][0, 0]
    np.testing.assert_allclose(d["xhat"][0, 0], s["xhat"][0, 1] + 15 * sig(e1, 0.7))
    e_eta = s["rho"][0] - s["eta"][0]
    np.testing.assert_allclose(d["eta"][0], 8 * (sig(e_eta, 0.6) + sgn(e_eta)))


def test_initial_state():
    estimator = LeaderEstimator(GRAPH, AGENTS_ESTIMATOR, order=2, dim=2)
    s = estimator.initial_state()
    assert s["xhat"].shape == (6, 2, 2) and all(s[k].shape == (6, 2) for k in ("eta", "xi",
                                                                               "rho"))
    assert all(not np.any(v) for v in s.values())
    tip = np.arange(12.0).reshape(6, 2)
    s = estimator.initial_state(tip)
    np.testing.assert_array_equal(s["xhat"][:, 0], tip)
    np.testing.assert_array_equal(s["xhat"][:, 1], 0.0)
    s = estimator.initial_state(np.ones((5, 6, 2, 2)))
    assert s["xhat"].shape == (5, 6, 2, 2) and s["rho"].shape == (5, 6, 2)


def test_sig_and_sgn():
    x = np.array([-4.0, -0.0, 0.0, 9.0])
    np.testing.assert_array_equal(sig(x, 0.5), [-2.0, 0.0, 0.0, 3.0])
    np.testing.assert_array_equal(sgn(x), [-1.0, 0.0, 0.0, 1.0])


def test_bad_configuration():
    with pytest.raises(ConfigError, match="order"):
        LeaderEstimator(GRAPH, dataclasses.replace(AGENTS_ESTIMATOR, kappa=(1.0,)), order=1, dim=2)
    with pytest.raises(ConfigError, match="kappa has 2 entries"):
        LeaderEstimator(GRAPH, AGENTS_ESTIMATOR, order=3, dim=2)
    with pytest.raises(ConfigError, match="xhat0"):
        LeaderEstimator(GRAPH, AGENTS_ESTIMATOR, order=2, dim=2).initial_state(np.ones(3))


def test_a_stack_of_graphs_is_each_graph():
    """(G, N, N) adjacency and (G, N) pinning (a batch of G graphs): member g of the batched
    derivative equals the derivative with graph g alone, bit for bit."""
    graphs = [build_graph(GraphConfig(preset="random", extra_edges=e), 6, seed=s)
              for s, e in ((1, 0), (2, 2), (3, 1))]

    class Stack:
        n_followers = 6
        adjacency = np.stack([g.adjacency for g in graphs])
        pinning = np.stack([g.pinning for g in graphs])

    rng = np.random.default_rng(6)
    stacked = LeaderEstimator(Stack(), AGENTS_ESTIMATOR, order=2, dim=2)
    state = random_state(rng, (3,))
    leader = rng.normal(size=(3, 6, 2, 2))
    batched = stacked.derivative(state, leader)
    for b, graph in enumerate(graphs):
        single = LeaderEstimator(graph, AGENTS_ESTIMATOR, order=2, dim=2).derivative(
            {k: v[b] for k, v in state.items()}, leader[b])
        for key in STATE_KEYS:
            np.testing.assert_array_equal(batched[key][b], single[key], err_msg=key)
