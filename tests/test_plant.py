"""Plant terms (qfrc_applied) and references against the paper's printed formulas."""

import math

import numpy as np

from ftf_mj.plant import AgentsPlant, ArmsPlant, regressor_agents
from ftf_mj.reference import Circle, CircleConfig, Leader, LeaderConfig


def test_agents_drift_is_f_transpose_theta_plus_d():
    rng = np.random.default_rng(0)
    x, v, t = rng.normal(size=(6, 2)), rng.normal(size=(6, 2)), 1.7
    plant = AgentsPlant()
    # theta_{i,2} = 0.5 i (the paper prints theta_{i,1} twice)
    theta = np.array([(0.3 * i, 0.5 * i) for i in range(1, 7)])
    drift = np.einsum("nrk,nr->nk", regressor_agents(x, v), theta)
    d = np.stack([0.1 * np.sin(x[:, 0] + x[:, 1]) - 0.3 * math.cos(0.3 * t),
                  0.2 * np.cos(v[:, 0] * v[:, 1]) + 0.5 * math.sin(0.5 * t)], -1)
    np.testing.assert_allclose(plant.force(t, x, v), drift + d, rtol=0, atol=1e-14)
    # component 1 of f^T theta = -sin(x^1_{i,1}) theta_1 + x^1_{i,2} theta_2
    np.testing.assert_allclose(drift[:, 0], -np.sin(x[:, 0]) * theta[:, 0] + v[:, 0] * theta[:, 1],
                               atol=1e-14)


def test_arms_friction_and_disturbance():
    q = np.zeros((6, 2))
    qd = np.array([[0.5, -2.0]] * 6)
    t = 3.0
    out = ArmsPlant().force(t, q, qd)
    fc = np.array([[1, 1], [1, 1]]) @ np.sign(qd[0])  # F_c couples both joints as printed
    fric = np.tanh(qd[0]) + fc
    for i in range(1, 7):
        d = [0.2 * math.sin(math.pi * t / (10 * i)) + 0.4 * math.sin(math.pi * t / (20 * i)),
             0.4 * math.cos(math.pi * t / (10 * i)) + 0.8 * math.cos(math.pi * t / (20 * i))]
        np.testing.assert_allclose(out[i - 1], -fric + d, atol=1e-14)


def test_circle_derivatives_are_exact():
    c = Circle(CircleConfig())
    t, h = 2.3, 1e-5
    full = c.full(t)
    np.testing.assert_allclose(full[0], [1.2 + 0.5 * math.sin(0.6 * t),
                                         1.0 + 0.5 * math.cos(0.6 * t)])
    np.testing.assert_allclose(full[1], (c.full(t + h)[0] - c.full(t - h)[0]) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(full[2], (c.full(t + h)[1] - c.full(t - h)[1]) / (2 * h), atol=1e-9)


def test_leader_rk4_converges_at_fourth_order():
    """Halving dt divides the end-point error by ~16 (classical RK4), against dt/16."""
    leader = Leader(LeaderConfig())

    def run(dt, T=2.0):
        s = leader.initial_state()
        for k in range(int(round(T / dt))):
            s = leader.step(k * dt, s, dt)
        return s

    ref = run(1e-3 / 16)
    e1, e2 = np.abs(run(1e-2) - ref).max(), np.abs(run(5e-3) - ref).max()
    assert 12 < e1 / e2 < 20
