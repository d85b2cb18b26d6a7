"""Analytic identities of the two-link model in ftf_mj.dynamics (Properties 1-4, Section V-B).

The MuJoCo-vs-analytic comparison lives elsewhere; these are closed-form checks only. Random
states come from a seeded generator passed in by the fixture (seed fixed, never drawn).
"""

from __future__ import annotations

import numpy as np
import pytest

from ftf_mj import dynamics as dyn

N_STATES = 200


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240613)


def _states(rng, n=N_STATES):
    q = rng.uniform(-np.pi, np.pi, (n, 2))
    qd = rng.uniform(-5.0, 5.0, (n, 2))
    qd_r = rng.uniform(-5.0, 5.0, (n, 2))
    qdd_r = rng.uniform(-20.0, 20.0, (n, 2))
    return q, qd, qd_r, qdd_r


def _random_theta(rng, n):
    # positive parameters with th1 th2 > th3^2 so M > 0 for every q
    th = rng.uniform(0.2, 5.0, (n, 5))
    th[:, 2] = np.sqrt(th[:, 0] * th[:, 1]) * rng.uniform(0.0, 0.95, n)
    return th


def test_theta_table_i_values():
    th = dyn.theta_physical(dyn.TABLE_I)
    assert th.shape == (6, 5)
    # robot 1: I1 + m1 lc1^2 + m2 l1^2 = 0.5 + 1.5 + 5.2, I2 + m2 lc2^2 = 0.43 + 1.3, ...
    np.testing.assert_allclose(th[0], [7.2, 1.73, 2.6, 4.1, 1.3], rtol=1e-12)
    printed = dyn.theta_printed(dyn.TABLE_I)
    np.testing.assert_allclose(printed[:, :3], th[:, :3])
    np.testing.assert_allclose(printed[0, 3:], [5.6, 2.6], rtol=1e-12)  # (m1+m2) l1, m2 l2
    assert dyn.theta_physical(dyn.TABLE_I[2]).shape == (5,)


def test_regressor_identity(rng):
    q, qd, qd_r, qdd_r = _states(rng)
    theta = _random_theta(rng, N_STATES)
    lhs = np.einsum("nij,nj->ni", dyn.regressor(q, qd, qd_r, qdd_r, g=9.81), theta)
    rhs = (np.einsum("nij,nj->ni", dyn.mass_matrix(q, theta), qdd_r)
           + np.einsum("nij,nj->ni", dyn.coriolis(q, qd, theta), qd_r)
           + dyn.gravity(q, theta, g=9.81))
    scale = np.abs(rhs).max() + 1.0
    assert np.abs(lhs - rhs).max() <= 1e-9 * scale


def test_regressor_broadcasts_batch_axes(rng):
    q, qd, qd_r, qdd_r = (x.reshape(4, 50, 2) for x in _states(rng))
    y = dyn.regressor(q, qd, qd_r, qdd_r)
    assert y.shape == (4, 50, 2, 5)
    np.testing.assert_array_equal(y[2, 7], dyn.regressor(q[2, 7], qd[2, 7], qd_r[2, 7],
                                                         qdd_r[2, 7]))


def test_mass_matrix_symmetric_positive_definite(rng):
    q = rng.uniform(-np.pi, np.pi, (N_STATES, 6, 2))
    m = dyn.mass_matrix(q, dyn.theta_physical(dyn.TABLE_I))  # (n, 6, 2, 2), Property 1
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    assert np.linalg.eigvalsh(m).min() > 0.0


def test_mdot_minus_2c_skew(rng):
    """Property 2: d/dt M - 2C is skew-symmetric; d/dt M = (dM/dq2) q̇2 exactly."""
    q, qd, _, _ = _states(rng)
    theta = _random_theta(rng, N_STATES)
    s2 = np.sin(q[:, 1])
    mdot = np.zeros((N_STATES, 2, 2))
    mdot[:, 0, 0] = -2.0 * theta[:, 2] * s2 * qd[:, 1]
    mdot[:, 0, 1] = mdot[:, 1, 0] = -theta[:, 2] * s2 * qd[:, 1]
    k = mdot - 2.0 * dyn.coriolis(q, qd, theta)
    np.testing.assert_allclose(k + np.swapaxes(k, -1, -2), 0.0, atol=1e-12)
    # and d/dt M agrees with a central difference of M along q(t) = q + t q̇
    h = 1e-6
    fd = (dyn.mass_matrix(q + h * qd, theta) - dyn.mass_matrix(q - h * qd, theta)) / (2 * h)
    np.testing.assert_allclose(fd, mdot, atol=1e-6)  # O(h^2 |q̇|^3 th3) ~ 1e-10, rounding ~1e-9


def test_kinematic_regressor_identity(rng):
    q, qd, _, _ = _states(rng)
    l = rng.uniform(0.5, 3.0, (N_STATES, 2))
    v = rng.uniform(0.5, 1.5, (N_STATES, 2))
    a = dyn.kinematic_params(l, v)
    np.testing.assert_allclose(a[0], [l[0, 0] * v[0, 0], l[0, 1] * v[0, 0], l[0, 0] * v[0, 1],
                                      l[0, 1] * v[0, 1]])
    za = np.einsum("nij,nj->ni", dyn.kinematic_regressor(q, qd), a)
    jq = np.einsum("nij,nj->ni", dyn.jacobian(q, l, v), qd)
    np.testing.assert_allclose(za, jq, rtol=0, atol=1e-12)


def test_jacobian_is_derivative_of_forward_kinematics(rng):
    q, _, _, _ = _states(rng)
    l = np.array([2.0, 1.7])
    v = np.array([0.9, 1.1])
    h = 1e-5
    fk = dyn.forward_kinematics
    fd = np.stack([(fk(q + h * e, l, v) - fk(q - h * e, l, v))
                   / (2 * h) for e in np.eye(2)], -1)
    # truncation h^2/6 |S'''| <= h^2/6 * (l1 + l2) v ~ 1e-10; rounding eps |S| / h ~ 1e-10
    np.testing.assert_allclose(fd, dyn.jacobian(q, l, v), atol=1e-8)


def test_jacobian_dot_matches_finite_differences(rng):
    """Along q(t) = q0 + w t + ½ c t², â(t) = a0 + b t: d/dt Ĵ analytic vs central differences."""
    q0, w, _, _ = _states(rng, 50)
    c = rng.uniform(-3.0, 3.0, (50, 2))
    a0 = rng.uniform(0.5, 3.0, (50, 4))
    b = rng.uniform(-1.0, 1.0, (50, 4))
    h = 1e-5
    for t in (0.0, 0.3, 1.1):
        def jhat(s):
            return dyn.jacobian_from_params(q0 + w * s + 0.5 * c * s * s, a0 + b * s)

        fd = (jhat(t + h) - jhat(t - h)) / (2 * h)
        an = dyn.jacobian_dot_from_params(q0 + w * t + 0.5 * c * t * t, w + c * t, a0 + b * t, b)
        # truncation h^2/6 |d^3 Ĵ/dt^3| with |q̇| <= 9, |a| <= 3: <= 1e-10 * 3 * 9^3 ~ 2e-7
        np.testing.assert_allclose(fd, an, atol=1e-6)


def test_joint_acceleration_solves_dynamics(rng):
    q, qd, _, _ = _states(rng)
    theta = _random_theta(rng, N_STATES)
    tau = rng.uniform(-50, 50, (N_STATES, 2))
    qdd = dyn.joint_acceleration(q, qd, tau, theta)
    lhs = np.einsum("nij,nj->ni", dyn.regressor(q, qd, qd, qdd), theta)
    np.testing.assert_allclose(lhs, tau, atol=1e-9)


def test_friction_as_printed():
    qd = np.array([[0.5, -2.0], [0.0, 0.0]])
    f = dyn.friction(qd)
    np.testing.assert_allclose(f[0], [np.tanh(0.5) + 0.0, np.tanh(-2.0) + 0.0])  # sgn sum = 0
    np.testing.assert_array_equal(f[1], [0.0, 0.0])


def test_inverse_kinematics_roundtrip(rng):
    l = np.array([[2.3, 1.7]])
    v = np.array([[1.0, 1.0]])
    x = np.array([[1.2, 1.5], [1.7, 1.0], [0.8, 0.9]])
    for elbow in (1.0, -1.0):
        q = dyn.inverse_kinematics(x, l, v, elbow=elbow)
        np.testing.assert_allclose(dyn.forward_kinematics(q, l, v), x, atol=1e-12)
        assert np.all(np.sign(q[:, 1]) == elbow)
    with pytest.raises(ValueError):
        dyn.inverse_kinematics(np.array([5.0, 0.0]), l[0], v[0])
