"""Fault-tolerant formation controller (S1)-(S14) on Example A's plant, in pure numpy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftf_mj.config import GraphConfig
from ftf_mj.controllers.base import Observation
from ftf_mj.controllers.estimator import STATE_KEYS
from ftf_mj.controllers.formation import FormationController
from ftf_mj.domains.agents import FormationGains
from ftf_mj.errors import Divergence
from ftf_mj.graph import build_graph
from ftf_mj.plant import regressor_agents
from ftf_mj.scenarios import AGENTS_ESTIMATOR  # the old defaults: kappa (15, 5), 8, 6, 4; 0.7

GRAPH = build_graph(GraphConfig(), 6, seed=0)
INDEX = np.arange(1, 7)
# theta_{i,2} = 0.5 i (the paper prints theta_{i,1} twice)
THETA = np.stack([0.3 * INDEX, 0.5 * INDEX], axis=-1)
P = (-1.0) ** INDEX * 0.1 * INDEX  # odd followers have negative control coefficients
S3 = np.sqrt(3.0) / 2
OFFSETS = np.array([[-1, 0], [-0.5, S3], [0.5, S3], [1, 0], [0.5, -S3], [-0.5, -S3]])
POSITIONS0 = np.array([[-0.3, -0.5], [-2, -1.6], [1, -3], [0.2, 0.8], [2, -1.5], [2.5, 1.8]])
# The converged default deviation from Section V-A: paper values except k_kappa = 0.01
# (paper 1: kappa overflows within 10 ms), Gamma_eps = 10 (paper 1: follower 1, |g_1| <= 0.22,
# stays at RMS 0.06), delta(t) = 0.05 exp(-0.1 t) and the local reference's acceleration fed
# forward (both optional refinements). Over 30 s at dt = 1e-4 this gives RMS errors < 0.025.
GAINS = FormationGains(k_kappa=0.01, gamma_eps=10.0, delta_decay=0.1, feedforward=True)
# Explicit Euler needs k2 |g N(kappa)| dt < 2; |g N| reaches ~20-100 here, so 1e-3 diverges
# (t = 0.03 s) while 5e-4 is stable over these 8 s (the 30-s runs use 1e-4).
DT = 5e-4


def leader_acceleration(t, x0):
    p, v = x0[..., 0, :], x0[..., 1, :]
    return np.stack([0.1 * np.cos(0.1 * p[..., 0] + v[..., 1]) + 0.8 * np.sin(t),
                     0.2 * np.sin(p[..., 1] + 0.2 * v[..., 0]) + 0.8 * np.cos(t)], axis=-1)


def leader_step(t, x0, dt):
    def rhs(t, x):
        return np.stack([x[..., 1, :], leader_acceleration(t, x)], axis=-2)

    k1 = rhs(t, x0)
    k2 = rhs(t + dt / 2, x0 + dt / 2 * k1)
    k3 = rhs(t + dt / 2, x0 + dt / 2 * k2)
    k4 = rhs(t + dt, x0 + dt * k3)
    return x0 + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def actuator(t, faulty):
    """(phi, psi) of Example A; healthy for t < 3 (not given by the paper) or when ``faulty``
    is False."""
    if not faulty or t < 3:
        return 1.0, np.zeros(2)
    if t < 6:
        return 0.2 * np.sin(t) + 0.4, np.array([2.0, 2.0 * np.cos(t)])
    return 0.3 * np.cos(t) + 0.6, np.array([np.sin(0.1 * t), 3.0])


def plant_acceleration(t, pos, vel, u, p, faulty):
    """x_{i,2}' = f^T theta + g (phi u + psi) + d, g = p_i (cos(|x1|^2 + |x2|^2) + 1.2).

    The default deviation: the printed g_i = p_i cos(.) crosses zero (docs/deviations.md). ``p`` and
    ``faulty`` carry one entry per simulation of the batch (axis 0).
    """
    drift = np.einsum("...rn,...r->...n", regressor_agents(pos, vel), THETA)
    g = p * (np.cos(np.sum(pos ** 2, -1) + np.sum(vel ** 2, -1)) + 1.2)
    phi, psi = zip(*(actuator(t, f) for f in faulty))
    phi, psi = np.array(phi)[:, None, None], np.array(psi)[:, None, :]
    d = np.stack([0.1 * np.sin(pos[..., 0] + pos[..., 1]) - 0.3 * np.cos(0.3 * t),
                  0.2 * np.cos(vel[..., 0] * vel[..., 1]) + 0.5 * np.sin(0.5 * t)], axis=-1)
    return drift + g[..., None] * (phi * u + psi) + d


def observe(t, pos, vel, x0):
    leader = np.where((GRAPH.pinning > 0)[:, None, None], x0[..., None, :, :], 0.0)
    return Observation(t, pos, vel, leader, GRAPH.pinning)


def simulate(p, faulty, duration, gains=GAINS, dt=DT):
    """Batch of B closed loops (B = len(p)); explicit Euler as the loop does. Returns history."""
    batch = len(p)
    ctrl = FormationController(GRAPH, AGENTS_ESTIMATOR, gains, OFFSETS, regressor_agents)
    pos = np.broadcast_to(POSITIONS0, (batch, 6, 2)).copy()
    vel = np.zeros((batch, 6, 2))
    x0 = np.broadcast_to(np.array([[0.0, -2.0], [1.0, 0.0]]), (batch, 2, 2)).copy()
    state = ctrl.initial_state(observe(0.0, pos, vel, x0))
    history = {"t": [], "error": [], "kappa": [], "u": []}
    for k in range(int(round(duration / dt))):
        t = k * dt
        u, dstate, signals = ctrl(observe(t, pos, vel, x0), state)
        if k % 20 == 0:
            history["t"].append(t)
            history["error"].append(np.linalg.norm(pos - x0[:, None, 0] - OFFSETS, axis=-1))
            history["kappa"].append(state["kappa"])
            history["u"].append(np.abs(u).max(-1))
        acc = plant_acceleration(t, pos, vel, u, p, faulty)
        pos, vel = pos + dt * vel, vel + dt * acc
        state = {key: state[key] + dt * dstate[key] for key in state}
        x0 = leader_step(t, x0, dt)
    return {key: np.array(v) for key, v in history.items()}


def test_converges_with_faults_and_unknown_signs():
    # B = 3 in one batched run: faulty actuators (the example), healthy actuators, and faulty
    # with every coefficient's sign flipped (so each follower meets both signs).
    p = np.stack([P, P, -P])
    h = simulate(p, faulty=[True, False, True], duration=8.0)
    start = h["error"][0]
    late = h["error"][h["t"] >= 7.0]
    # After 8 s every follower must be within 0.15 of its slot (measured: <= 0.063), from
    # initial errors of 1.6-5.5; the 30-s runs settle below 0.05.
    assert start.min() > 1.0
    assert late.max() < 0.15, late.max(axis=0)
    assert np.all(np.isfinite(h["u"]))
    assert np.abs(h["kappa"]).max() < 3.0  # kappa stayed in the first two lobes of N


def test_outputs_finite_and_shapes():
    ctrl = FormationController(GRAPH, AGENTS_ESTIMATOR, GAINS, OFFSETS, regressor_agents,
                               kappa0=0.1, theta_hat0=np.ones((6, 2)))
    rng = np.random.default_rng(0)
    pos, vel = rng.normal(size=(6, 2)), rng.normal(size=(6, 2))
    x0 = np.array([[0.0, -2.0], [1.0, 0.0]])
    obs = observe(0.5, pos, vel, x0)
    state = ctrl.initial_state(obs)
    assert state["kappa"].shape == (6,) and state["theta_hat"].shape == (6, 2)
    assert state["eps_hat"].shape == (6, 2) and state["xhat"].shape == (6, 2, 2)
    u, dstate, signals = ctrl(obs, state)
    assert u.shape == (6, 2) and set(dstate) == set(state)
    assert all(dstate[k].shape == state[k].shape for k in state)
    for value in (u, *dstate.values(), *signals.values()):
        assert np.all(np.isfinite(value))
    assert signals["nussbaum"].shape == (6,)
    np.testing.assert_allclose(u, signals["nussbaum"][:, None] * signals["u_bar"])


def random_inputs(rng, batch=()):
    pos, vel = rng.normal(size=batch + (6, 2)), rng.normal(size=batch + (6, 2))
    x0 = rng.normal(size=batch + (2, 2))
    obs = observe(1.0, pos, vel, x0)
    state = {"xhat": rng.normal(size=batch + (6, 2, 2)),
             **{k: rng.normal(size=batch + (6, 2)) for k in ("eta", "xi", "rho", "eps_hat",
                                                             "theta_hat")},
             "kappa": rng.uniform(-1.5, 1.5, size=batch + (6,))}
    return obs, state


def test_feedforward_subtracts_local_reference_acceleration():
    obs, state = random_inputs(np.random.default_rng(5))
    plain = FormationController(GRAPH, AGENTS_ESTIMATOR, dataclasses.replace(
        GAINS, feedforward=False), OFFSETS, regressor_agents)
    ff = FormationController(GRAPH, AGENTS_ESTIMATOR, GAINS, OFFSETS, regressor_agents)
    _, dstate, s_plain = plain(obs, state)
    _, _, s_ff = ff(obs, state)
    np.testing.assert_allclose(s_ff["u_bar"], s_plain["u_bar"] - dstate["xhat"][:, 1])


def test_locality():
    # agent i's input and state derivative ignore followers it does not hear and leader rows
    # of unpinned followers, exactly; an in-neighbour does change them.
    rng = np.random.default_rng(1)
    ctrl = FormationController(GRAPH, AGENTS_ESTIMATOR, GAINS, OFFSETS, regressor_agents)
    obs, state = random_inputs(rng)
    u, dstate, _ = ctrl(obs, state)
    for j in range(6):
        other = {k: v.copy() for k, v in state.items()}
        for key in STATE_KEYS:
            other[key][j] += 0.7
        u2, d2, _ = ctrl(obs, other)
        for i in range(6):
            same = np.array_equal(u2[i], u[i]) and all(
                np.array_equal(d2[k][i], dstate[k][i]) for k in state)
            if i != j and GRAPH.adjacency[i, j] == 0:
                assert same, (i + 1, j + 1)
            elif GRAPH.adjacency[i, j] > 0:
                assert not same, (i + 1, j + 1)
    leader = obs.leader.copy()
    leader[GRAPH.pinning == 0] = np.nan
    u3, d3, _ = ctrl(dataclasses.replace(obs, leader=leader), state)
    np.testing.assert_array_equal(u3, u)
    for key in state:
        np.testing.assert_array_equal(d3[key], dstate[key])


def test_batch_axes_match_separate_calls_exactly():
    rng = np.random.default_rng(2)
    ctrl = FormationController(GRAPH, AGENTS_ESTIMATOR, GAINS, OFFSETS, regressor_agents)
    obs, state = random_inputs(rng, (3,))
    u, dstate, signals = ctrl(obs, state)
    for b in range(3):
        single_obs = dataclasses.replace(obs, position=obs.position[b], velocity=obs.velocity[b],
                                         leader=obs.leader[b])
        u1, d1, s1 = ctrl(single_obs, {k: v[b] for k, v in state.items()})
        np.testing.assert_array_equal(u[b], u1)
        for key in d1:
            np.testing.assert_array_equal(dstate[key][b], d1[key])
        for key in s1:
            np.testing.assert_array_equal(signals[key][b], s1[key])
    assert ctrl.initial_state(obs)["kappa"].shape == (3, 6)


def test_nussbaum_overflow_raises_divergence_with_time():
    ctrl = FormationController(GRAPH, AGENTS_ESTIMATOR, GAINS, OFFSETS, regressor_agents)
    obs, state = random_inputs(np.random.default_rng(3))
    state["kappa"][4] = 30.0
    with pytest.raises(Divergence) as info:
        ctrl(obs, state)
    assert info.value.agent == 5 and info.value.t == 1.0 and info.value.quantity == "kappa"
