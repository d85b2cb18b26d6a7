"""Task-space fault-tolerant controller (CController)/(KDAdaptiveLaw) with estimator (EEstimator).

Oracles: a reference implementation of one control step written with the matrix functions of
``ftf_mj.dynamics`` (the controller itself is written in components for speed); exact equality
for batch axes and for the information pattern (non-neighbours cannot change agent i's output);
short closed-loop rollouts on a numpy two-link plant (RK4, inputs held per step) with the
paper's unknown, sign-indefinite control coefficients, faults off and on.
"""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import pytest

from ftf_mj import dynamics as dyn
from ftf_mj.controllers import taskspace
from ftf_mj.controllers.base import Observation
from ftf_mj.controllers.taskspace import TaskSpaceController, check_gains
from ftf_mj.domains.manipulators import TaskSpaceGains
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.graph import CommGraph
from ftf_mj.scenarios import AGENTS_ESTIMATOR  # the old defaults: kappa (15, 5), 8, 6, 4; 0.7

EDGES = [(0, 1), (1, 2), (2, 3), (1, 4), (4, 5), (5, 6)]  # the default graph, 6 arms
GAINS = TaskSpaceGains(alpha_x=2.0, alpha_r=1.0, k_s=20.0, gamma_theta=5.0, lambda_a=1.0,
                       gamma_eps=1.0, k_kappa=1.0, delta0=0.05, delta_decay=0.1,
                       nussbaum="kappa2_cos", nussbaum_scale=1.0, singular_tol=1e-3)
KAPPA0 = 2.0
V = np.array([1.0, 1.0])


def _arms(n):
    arms = dyn.TABLE_I[:n]
    return dyn.theta_physical(arms), dyn.link_lengths(arms)


def _controller(n=6, gains=GAINS, **kw):
    graph = CommGraph.from_edges(EDGES[:n], n) if n < 6 else CommGraph.from_edges(EDGES, 6)
    theta, lengths = _arms(n)
    kw.setdefault("kappa0", KAPPA0)
    return TaskSpaceController(graph, AGENTS_ESTIMATOR, gains, theta_hat0=0.8 * theta,
                               a_hat0=0.9 * dyn.kinematic_params(lengths, V), **kw)


def _random_case(rng, n=6, batch=()):
    """A random (observation, state) pair away from singular Ĵ."""
    _, lengths = _arms(n)
    q = np.empty(batch + (n, 2))
    q[..., 0] = rng.uniform(1.4, 2.2, batch + (n,))
    q[..., 1] = rng.uniform(-2.4, -1.8, batch + (n,))
    qd = rng.normal(0.0, 0.5, batch + (n, 2))
    x = dyn.forward_kinematics(q, lengths, V)
    xdot = np.einsum("...ij,...j->...i", dyn.jacobian(q, lengths, V), qd)
    leader = np.zeros(batch + (n, 2, 2))
    leader[..., 0, 0, :] = (1.2, 1.5)
    leader[..., 0, 1, :] = (0.3, 0.0)
    obs = Observation(t=0.7, position=x, velocity=xdot, leader=leader,
                      pinning=np.array([1.0] + [0.0] * (n - 1)), q=q, qdot=qd)
    ctrl = _controller(n)
    st = ctrl.initial_state(obs)
    st["xhat"] = st["xhat"] + rng.normal(0.0, 0.05, st["xhat"].shape)
    st["eta"] = rng.normal(0.0, 0.1, st["eta"].shape)
    st["int_sx"] = rng.normal(0.0, 0.02, st["int_sx"].shape)
    st["kappa"] = rng.uniform(1.8, 2.6, st["kappa"].shape)
    st["eps_hat"] = rng.uniform(0.0, 0.5, st["eps_hat"].shape)
    st["theta_hat"] = st["theta_hat"] * rng.uniform(0.8, 1.2, st["theta_hat"].shape)
    st["a_hat"] = st["a_hat"] * rng.uniform(0.9, 1.1, st["a_hat"].shape)
    return ctrl, obs, st


@pytest.fixture
def rng():
    return np.random.default_rng(7)


# --------------------------------------------------------------------------------------------
# one step against a reference written with the matrix API of ftf_mj.dynamics


def test_step_matches_matrix_reference(rng):
    ctrl, obs, st = _random_case(rng)
    tau, dst, sig = ctrl(obs, st)
    g = GAINS
    dest = ctrl.estimator.derivative({k: st[k] for k in ("xhat", "eta", "xi", "rho")},
                                     obs.leader)
    chi, vt = st["xhat"][:, 0], st["xhat"][:, 1]
    e_x = obs.position - chi
    s_x = obs.velocity - vt + g.alpha_x * e_x
    jh = dyn.jacobian_from_params(obs.q, st["a_hat"])
    jinv = np.linalg.inv(jh)
    qd_r = np.einsum("nij,nj->ni", jinv, vt - g.alpha_x * e_x - g.alpha_r * st["int_sx"])
    s = obs.qdot - qd_r
    z = dyn.kinematic_regressor(obs.q, obs.qdot)
    a_dot = g.lambda_a * np.einsum("nji,nj->ni", z, s_x + g.alpha_r * st["int_sx"]
                                   - np.einsum("nij,nj->ni", jh, s))
    jdot = dyn.jacobian_dot_from_params(obs.q, obs.qdot, st["a_hat"], a_dot)
    jpinv_dot = -jinv @ jdot @ jinv  # d/dt Ĵ^+ for a square Ĵ
    qdd_r = (np.einsum("nij,nj->ni", jinv, dest["xhat"][:, 1]
                       - g.alpha_x * (obs.velocity - dest["xhat"][:, 0]) - g.alpha_r * s_x)
             + np.einsum("nij,njk,nk->ni", jpinv_dot, jh, qd_r))  # (SS3) as printed
    y = dyn.regressor(obs.q, obs.qdot, qd_r, qdd_r)
    delta = g.delta0 * np.exp(-g.delta_decay * obs.t)
    s_delta = s / np.sqrt(s ** 2 + delta ** 2)
    u = (np.einsum("nij,nj->ni", y, st["theta_hat"])
         - g.k_s * np.einsum("nji,njk,nk->ni", jh, jh, s) - s_delta * st["eps_hat"])
    nu = st["kappa"] ** 2 * np.cos(st["kappa"])
    np.testing.assert_allclose(tau, nu[:, None] * u, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(dst["kappa"], -g.k_kappa * np.einsum("ni,ni->n", s, u),
                               rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(dst["theta_hat"], -g.gamma_theta * np.einsum("nji,nj->ni", y, s),
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dst["a_hat"], a_dot, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dst["eps_hat"], g.gamma_eps * s_delta * s, rtol=1e-12)
    np.testing.assert_array_equal(dst["int_sx"], s_x)
    for k in ("xhat", "eta", "xi", "rho"):
        np.testing.assert_array_equal(dst[k], dest[k])
    np.testing.assert_allclose(sig["s"], s, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sig["det_J_hat"], np.linalg.det(jh), rtol=1e-12)
    np.testing.assert_allclose(sig["nussbaum"], nu, rtol=1e-12)
    np.testing.assert_array_equal(sig["e_x"], e_x)


def test_initial_state_starts_estimate_at_own_tip(rng):
    ctrl, obs, _ = _random_case(rng)
    st = ctrl.initial_state(obs)
    np.testing.assert_array_equal(st["xhat"][:, 0], obs.position)
    np.testing.assert_array_equal(st["xhat"][:, 1], obs.velocity)
    assert st["kappa"].shape == (6,) and np.all(st["kappa"] == KAPPA0)
    assert st["theta_hat"].shape == (6, 5) and st["a_hat"].shape == (6, 4)
    for k in ("int_sx", "eps_hat", "eta", "xi", "rho"):
        assert not st[k].any()
    st0 = _controller(estimate_from_tip=False).initial_state(obs)
    assert not st0["xhat"].any()


# --------------------------------------------------------------------------------------------
# structure: batch axes, information pattern, no true parameters


def test_batch_axes_equal_separate_calls(rng):
    cases = [_random_case(rng) for _ in range(3)]
    ctrl = cases[0][0]
    obs_b = Observation(t=cases[0][1].t,
                        **{f: np.stack([getattr(c[1], f) for c in cases])
                           for f in ("position", "velocity", "leader", "q", "qdot")},
                        pinning=cases[0][1].pinning)
    st_b = {k: np.stack([c[2][k] for c in cases]) for k in cases[0][2]}
    tau_b, dst_b, sig_b = ctrl(obs_b, st_b)
    assert tau_b.shape == (3, 6, 2)
    for b, (_, obs, st) in enumerate(cases):
        tau, dst, sig = ctrl(obs, st)
        np.testing.assert_array_equal(tau_b[b], tau)
        for k in dst:
            np.testing.assert_array_equal(dst_b[k][b], dst[k], err_msg=k)
        for k in sig:
            np.testing.assert_array_equal(sig_b[k][b], sig[k], err_msg=k)
    # and a batch initial state
    st0 = ctrl.initial_state(obs_b)
    assert st0["kappa"].shape == (3, 6) and st0["xhat"].shape == (3, 6, 2, 2)


def test_non_neighbour_perturbation_leaves_agent_unchanged(rng):
    """Arm 3 hears only arm 2 (graph 2 -> 3): changing everything of arms 1, 4, 5, 6 (their
    states, measurements and adaptive estimates) leaves arm 3's torque and derivatives
    exactly unchanged; changing arm 2's broadcast estimate does change them."""
    ctrl, obs, st = _random_case(rng)
    tau, dst, _ = ctrl(obs, st)
    others = [0, 3, 4, 5]
    st2 = {k: v.copy() for k, v in st.items()}
    for v in st2.values():
        v[others] += rng.normal(0.0, 0.1, v[others].shape)
    q2 = obs.q.copy()
    q2[others] += 0.1
    qd2 = obs.qdot.copy()
    qd2[others] *= 2.0
    x2, xd2 = obs.position.copy(), obs.velocity.copy()
    x2[others] += 0.3
    xd2[others] -= 0.2
    obs2 = Observation(t=obs.t, position=x2, velocity=xd2, leader=obs.leader,
                       pinning=obs.pinning, q=q2, qdot=qd2)
    tau2, dst2, _ = ctrl(obs2, st2)
    np.testing.assert_array_equal(tau2[2], tau[2])
    for k in dst:
        np.testing.assert_array_equal(dst2[k][2], dst[k][2], err_msg=k)
    st3 = {k: v.copy() for k, v in st.items()}
    st3["xhat"][1] += 0.05
    tau3, _, _ = ctrl(obs, st3)
    assert not np.array_equal(tau3[2], tau[2])


def test_controller_has_no_access_to_true_parameters():
    params = set(inspect.signature(TaskSpaceController).parameters)
    assert params == {"graph", "estimator_gains", "gains", "theta_hat0", "a_hat0", "kappa0", "g",
                      "eps_hat0", "estimate_from_tip", "check", "nussbaum"}
    src = inspect.getsource(taskspace)
    for name in ("TABLE_I", "theta_physical", "theta_printed", "kinematic_params",
                 "ArmParams", "link_lengths"):
        assert name not in src, name
    assert set(Observation.__dataclass_fields__) == {"t", "position", "velocity", "leader",
                                                     "pinning", "q", "qdot"}


# --------------------------------------------------------------------------------------------
# guards and gain conditions


def test_singular_approximate_jacobian_raises(rng):
    ctrl, obs, st = _random_case(rng)
    st["a_hat"][3] = 0.0  # Ĵ = 0 for arm 4
    with pytest.raises(Divergence) as err:
        ctrl(obs, st)
    assert err.value.quantity == "J_hat" and err.value.agent == 4
    assert "singular" in err.value.cause


def test_check_gains_conditions():
    assert check_gains(GAINS) == []
    for bad in ({"alpha_x": 0.75}, {"alpha_x": 0.5}, {"k_s": 1.0}, {"k_s": 0.5}):
        gains = TaskSpaceGains(**{**GAINS.__dict__, **bad})
        with pytest.raises(ConfigError, match="alpha_x|K_s"):
            check_gains(gains)
        with pytest.raises(ConfigError):
            _controller(gains=gains)
        with pytest.warns(UserWarning, match="violates"):
            assert len(check_gains(gains, strict=False)) == 1
        with pytest.warns(UserWarning):
            _controller(gains=gains, check="warn")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            _controller(gains=gains, check=False)


def test_bad_initial_estimate_shape():
    with pytest.raises(ConfigError, match="theta_hat0"):
        TaskSpaceController(CommGraph.from_edges(EDGES, 6), AGENTS_ESTIMATOR, GAINS,
                            theta_hat0=np.ones((6, 4)), a_hat0=np.ones(4))


def test_nussbaum_divergence_propagates(rng):
    ctrl, obs, st = _random_case(rng)
    st["kappa"][1] = 1e5  # beyond kappa2_cos's kappa_max
    with pytest.raises(Divergence) as err:
        ctrl(obs, st)
    assert err.value.quantity == "kappa" and err.value.agent == 2


# --------------------------------------------------------------------------------------------
# closed loop on a numpy plant: M q'' + C q' + G + F = g_i(t) tau_a + d_i (Section V-B)


def _rollout(faults: np.ndarray, duration=2.0, dt=2e-4):
    """Arms 1 and 2 of Table I (p = -0.1 and +0.2: opposite, unknown control signs), graph
    0 -> 1 -> 2, a batch of two runs with faults off / on. The fault schedule is the paper's
    compressed in time (phase 1 from t = 0.8 s, phase 2 from t = 1.4 s) to keep the test short.
    Plant: RK4 with the input held over the step; controller: explicit Euler. Returns the
    tracking error norm (B, steps, 2) and the largest |kappa|, |tau| seen."""
    n = 2
    theta, lengths = _arms(n)
    a_true = dyn.kinematic_params(lengths, V)
    gains = TaskSpaceGains(alpha_x=2.0, alpha_r=1.0, k_s=20.0, gamma_theta=100.0,
                           lambda_a=1.0, gamma_eps=1.0, k_kappa=1.0, delta0=0.05,
                           delta_decay=0.1, nussbaum="kappa2_cos", nussbaum_scale=1.0,
                           singular_tol=1e-3)
    ctrl = TaskSpaceController(CommGraph.from_edges(EDGES[:1] + [(1, 2)], n), AGENTS_ESTIMATOR,
                               gains, theta_hat0=0.8 * theta, a_hat0=0.9 * a_true)
    p = np.array([-0.1, 0.2])
    pin = np.array([1.0, 0.0])
    batch = len(faults)

    def circle(t):
        return (np.array([1.2 + 0.5 * np.sin(0.6 * t), 1.0 + 0.5 * np.cos(0.6 * t)]),
                np.array([0.3 * np.cos(0.6 * t), -0.3 * np.sin(0.6 * t)]))

    q = np.broadcast_to(dyn.inverse_kinematics(np.broadcast_to(circle(0.0)[0] + (0.05, -0.05),
                                                               (n, 2)), lengths, V, elbow=-1.0),
                        (batch, n, 2)).copy()
    qd = np.zeros_like(q)

    def observe(t):
        xd, vd = circle(t)
        leader = np.zeros((batch, n, 2, 2))
        leader[:, 0, 0], leader[:, 0, 1] = xd, vd
        x = dyn.forward_kinematics(q, lengths, V)
        xdot = np.einsum("...ij,...j->...i", dyn.jacobian(q, lengths, V), qd)
        return Observation(t=t, position=x, velocity=xdot, leader=leader, pinning=pin, q=q,
                           qdot=qd), xd

    th = [theta[:, k] for k in range(5)]

    def qdd(q, v, torque):
        """dyn.joint_acceleration written out (4 calls per step dominate the test's time)."""
        c2, s2 = np.cos(q[..., 1]), np.sin(q[..., 1])
        g1, g2 = 9.81 * np.cos(q[..., 0]), 9.81 * np.cos(q[..., 0] + q[..., 1])
        m11, m12 = th[0] + th[1] + 2 * th[2] * c2, th[1] + th[2] * c2
        h = th[2] * s2
        w1, w2 = v[..., 0], v[..., 1]
        b1 = torque[..., 0] + h * (2 * w1 + w2) * w2 - th[3] * g1 - th[4] * g2
        b2 = torque[..., 1] - h * w1 * w1 - th[4] * g2
        det = m11 * th[1] - m12 * m12
        return np.stack([th[1] * b1 - m12 * b2, m11 * b2 - m12 * b1], -1) / det[..., None]

    probe = np.random.default_rng(0).normal(size=(3, batch, n, 2))
    np.testing.assert_allclose(qdd(*probe), dyn.joint_acceleration(*probe, theta), rtol=1e-12,
                               atol=1e-12)
    st = ctrl.initial_state(observe(0.0)[0])
    steps = round(duration / dt)
    err = np.empty((batch, steps, n))
    kmax = tmax = 0.0
    i = np.arange(1, n + 1)
    for k in range(steps):
        t = k * dt
        obs, xd = observe(t)
        tau, dst, _ = ctrl(obs, st)
        err[:, k] = np.linalg.norm(obs.position - xd, axis=-1)
        if t < 0.8:
            phi, psi = 1.0, np.zeros(2)
        elif t < 1.4:
            phi, psi = 0.2 * np.sin(t) + 0.4, np.array([2.0, 2.0 * np.cos(t)])
        else:
            phi, psi = 0.3 * np.cos(t) + 0.6, np.array([np.sin(0.1 * t), 3.0])
        phi = np.where(faults, phi, 1.0)[:, None, None]
        psi = faults[:, None, None] * psi
        coef = (p * (np.cos(t) + 1.2))[:, None]
        dist = np.stack([0.2 * np.sin(np.pi * t / (10 * i)) + 0.4 * np.sin(np.pi * t / (20 * i)),
                         0.4 * np.cos(np.pi * t / (10 * i)) + 0.8 * np.cos(np.pi * t / (20 * i))],
                        -1)
        ext = coef * (phi * tau + psi) + dist - dyn.friction(qd)
        q0, v0 = q, qd
        k1v = qdd(q0, v0, ext)
        k2v = qdd(q0 + 0.5 * dt * v0, v0 + 0.5 * dt * k1v, ext)
        k3v = qdd(q0 + 0.5 * dt * (v0 + 0.5 * dt * k1v), v0 + 0.5 * dt * k2v, ext)
        k4v = qdd(q0 + dt * (v0 + 0.5 * dt * k2v), v0 + dt * k3v, ext)
        q = q0 + dt * v0 + dt * dt / 6 * (k1v + k2v + k3v)  # RK4, position stages folded in
        qd = v0 + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        for key in st:
            st[key] = st[key] + dt * dst[key]
        kmax = max(kmax, float(np.abs(st["kappa"]).max()))
        tmax = max(tmax, float(np.abs(tau).max()))
    assert np.isfinite(q).all() and all(np.isfinite(v).all() for v in st.values())
    return err, kmax, tmax, st


def test_closed_loop_tracks_with_unknown_signs_faults_off_and_on():
    dt = 2e-4
    err, kmax, tmax, st = _rollout(np.array([False, True]), duration=2.0, dt=dt)
    start = err[:, 0]  # ~0.07 m: the tips start 5 cm off the circle in x and y
    last = np.sqrt((err[:, -int(0.5 / dt):] ** 2).mean(axis=1))  # RMS over the last 0.5 s
    assert np.all(start > 0.06)
    # the error shrinks by at least a factor 3 in 2 s, faults off and on (measured: 4-8x)
    assert np.all(last < start / 3), (start, last)
    # the Nussbaum gains found opposite signs: N(kappa) < 0 for arm 1 (p < 0), > 0 for arm 2
    nu = st["kappa"] ** 2 * np.cos(st["kappa"])
    assert np.all(nu[:, 0] < 0) and np.all(nu[:, 1] > 0), st["kappa"]
    assert kmax < 30.0 and tmax < 1e5  # bounded adaptation and finite torques over the run
