"""Analytic two-link planar arm: M, C, G, friction, regressors Y and Z.

Section V-B and Eqs. (M1), (cartesian)-(cartesianadaptive) of the paper.

Every function is vectorised: angles ``q`` have shape (..., 2) with any leading axes (arms ``N``,
batches ``B``), parameters broadcast against them ((..., 5) for theta, (..., 2) for lengths and
scale factors, (..., 4) for the kinematic parameter vector). Nothing loops over arms.

Joint convention (the paper's, and MuJoCo's with hinge axis (0, -1, 0), checked against MuJoCo in
tests/test_physics.py): q1 is the shoulder angle from the horizontal x-axis, q2 the elbow angle
relative to link 1, gravity acts along -y of the arm plane, so G contains cos q1 and cos(q1 + q2).

Symbols (paper name -> code):

=============================  =================  ============================================
paper                          code               meaning
=============================  =================  ============================================
q_i = (q_1i, q_2i)             ``q``              joint angles (rad)
q̇_i                            ``qd``             joint velocities (rad/s)
q̇_ri, q̈_ri                     ``qd_r, qdd_r``    joint reference velocity / acceleration
theta_i (5,)                   ``theta``          dynamic parameters, Property 3
M_i, C_i, G_i                  ``mass_matrix`` …  inertia, Coriolis/centrifugal, gravity
Y_i (2, 5)                     ``regressor``      M qdd_r + C qd_r + G = Y theta (Property 3)
F_i                            ``friction``       F_v tanh(q̇) + F_c sgn(q̇)
S_i, J_i                       ``forward_kinematics``, ``jacobian``   x = S(q), ẋ = J q̇ (M1)
v_1i, v_2i                     ``v``              task-space scaling factors (cartesian)
a_i (4,)                       ``a``              kinematic parameters (l1 v1, l2 v1, l1 v2, l2 v2)
Z_i (2, 4)                     ``kinematic_regressor``  J q̇ = Z a (Property 4)
Ĵ_i, d/dt Ĵ_i                  ``jacobian_from_params``, ``jacobian_dot_from_params``
=============================  =================  ============================================

Two slips of the printed example are handled here (docs/deviations.md):

* theta_4 and theta_5. The paper prints theta_4 = (m1 + m2) l1 and theta_5 = m2 l2, which is what
  the gravity vector would be with point masses at the link *ends*; its theta_1..theta_3 use
  centre-of-mass inertias (theta_1 = I1 + m1 lc1^2 + m2 l1^2, theta_3 = m2 l1 lc2). The physical,
  self-consistent values are theta_4 = m1 lc1 + m2 l1 and theta_5 = m2 lc2; they are what MuJoCo
  simulates from Table I. ``theta_physical`` returns these, ``theta_printed`` the printed ones.
  The regressor Y is the same for both; only the true parameter value differs.
* The order of a_i. The paper prints a = (l1 v1, l1 v2, l2 v1, l2 v2), which does not match its
  own regressor Z; the order consistent with Z (and used here) is a = (l1 v1, l2 v1, l1 v2, l2 v2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ftf_mj.errors import ConfigError

GRAVITY = 9.81  # m/s^2, the paper's g


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of one two-link arm (Table I): masses (kg), inertias about the
    centre of mass (kg m^2), link lengths (m), distances joint -> centre of mass (m)."""

    m1: float
    m2: float
    I1: float
    I2: float
    l1: float
    l2: float
    lc1: float
    lc2: float

    def __post_init__(self) -> None:
        for name, low in (("m1", 0), ("m2", 0), ("I1", 0), ("I2", 0), ("l1", 0), ("l2", 0),
                          ("lc1", None), ("lc2", None)):
            v = getattr(self, name)
            ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(
                v, (bool, np.bool_)) and math.isfinite(v)
            if not ok or (low is not None and v <= low) or (low is None and v < 0):
                what = "non-negative" if low is None else "positive"
                raise ConfigError(f"ArmParams.{name} must be a finite {what} number (a mass, "
                                  f"inertia or length of Table I), got {v!r}")
            object.__setattr__(self, name, float(v))


# Table I of the paper (robots 1..6 are rows 0..5). The inertias are those of uniform rods,
# I = m l^2 / 12 about the centre of mass, and lc = l / 2.
TABLE_I: tuple[ArmParams, ...] = (
    ArmParams(m1=1.5, m2=1.3, I1=0.50, I2=0.43, l1=2.0, l2=2.0, lc1=1.00, lc2=1.00),
    ArmParams(m1=1.2, m2=1.5, I1=0.53, I2=0.36, l1=2.3, l2=1.7, lc1=1.15, lc2=0.85),
    ArmParams(m1=1.2, m2=1.3, I1=0.32, I2=0.52, l1=1.8, l2=2.2, lc1=0.90, lc2=1.10),
    ArmParams(m1=1.8, m2=1.5, I1=0.66, I2=0.45, l1=2.1, l2=1.9, lc1=1.05, lc2=0.95),
    ArmParams(m1=1.7, m2=1.6, I1=0.56, I2=0.43, l1=2.0, l2=1.8, lc1=1.00, lc2=0.90),
    ArmParams(m1=1.9, m2=1.3, I1=0.46, I2=0.48, l1=1.7, l2=2.1, lc1=0.85, lc2=1.05),
)


def _fields(params: ArmParams | Sequence[ArmParams]) -> dict[str, np.ndarray]:
    """Field name -> float array, shape () for one arm or (N,) for a sequence of arms."""
    if isinstance(params, ArmParams):
        return {k: np.asarray(float(v)) for k, v in vars(params).items()}
    rows = list(params)
    return {k: np.array([getattr(p, k) for p in rows], dtype=float) for k in vars(rows[0])}


def theta_physical(params: ArmParams | Sequence[ArmParams]) -> np.ndarray:
    """(..., 5) theta = (I1 + m1 lc1^2 + m2 l1^2, I2 + m2 lc2^2, m2 l1 lc2, m1 lc1 + m2 l1, m2 lc2).

    The parameters MuJoCo simulates (centre-of-mass model); see the module docstring.
    """
    p = _fields(params)
    return np.stack([
        p["I1"] + p["m1"] * p["lc1"] ** 2 + p["m2"] * p["l1"] ** 2,
        p["I2"] + p["m2"] * p["lc2"] ** 2,
        p["m2"] * p["l1"] * p["lc2"],
        p["m1"] * p["lc1"] + p["m2"] * p["l1"],
        p["m2"] * p["lc2"],
    ], axis=-1)


def theta_printed(params: ArmParams | Sequence[ArmParams]) -> np.ndarray:
    """(..., 5) theta as printed in Section V-B: theta_4 = (m1 + m2) l1, theta_5 = m2 l2.

    Inconsistent with theta_1..theta_3 (docs/deviations.md); kept to document the slip and for
    comparison.
    """
    p = _fields(params)
    th = theta_physical(params)
    th[..., 3] = (p["m1"] + p["m2"]) * p["l1"]
    th[..., 4] = p["m2"] * p["l2"]
    return th


def link_lengths(params: ArmParams | Sequence[ArmParams]) -> np.ndarray:
    """(..., 2) link lengths (l1, l2) in m."""
    p = _fields(params)
    return np.stack([p["l1"], p["l2"]], axis=-1)


# --------------------------------------------------------------------------------------------
# Dynamics, Section V-B


def mass_matrix(q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(..., 2, 2) M(q) = [[th1 + th2 + 2 th3 c2, th2 + th3 c2], [th2 + th3 c2, th2]]."""
    theta = np.asarray(theta, dtype=float)
    c2 = np.cos(q[..., 1])
    th1, th2, th3 = theta[..., 0], theta[..., 1], theta[..., 2]
    m11 = th1 + th2 + 2.0 * th3 * c2
    m12 = th2 + th3 * c2
    m22 = np.broadcast_to(th2, m12.shape)
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)


def coriolis(q: np.ndarray, qd: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(..., 2, 2) C(q, q̇) = [[-th3 s2 q̇2, -th3 s2 (q̇1 + q̇2)], [th3 s2 q̇1, 0]]."""
    theta = np.asarray(theta, dtype=float)
    h = -theta[..., 2] * np.sin(q[..., 1])
    c11 = h * qd[..., 1]
    c12 = h * (qd[..., 0] + qd[..., 1])
    c21 = -h * qd[..., 0]
    return np.stack([np.stack([c11, c12], -1), np.stack([c21, np.zeros_like(c21)], -1)], -2)


def gravity(q: np.ndarray, theta: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """(..., 2) G(q) = (th4 g c1 + th5 g c12, th5 g c12)."""
    theta = np.asarray(theta, dtype=float)
    c1 = np.cos(q[..., 0])
    c12 = np.cos(q[..., 0] + q[..., 1])
    g2 = theta[..., 4] * g * c12
    return np.stack([theta[..., 3] * g * c1 + g2, g2], -1)


def friction(qd: np.ndarray, fv: np.ndarray | None = None, fc: np.ndarray | None = None
             ) -> np.ndarray:
    """(..., 2) F(q̇) = F_v tanh(q̇) + F_c sgn(q̇).

    Defaults F_v = I, F_c = [[1, 1], [1, 1]] (Section V-B).

    F_c couples the Coulomb friction of both joints, as printed (kept; docs/deviations.md).
    sgn(0) = 0.
    """
    fv = np.eye(2) if fv is None else np.asarray(fv, dtype=float)
    fc = np.ones((2, 2)) if fc is None else np.asarray(fc, dtype=float)
    return (np.einsum("...jk,...k->...j", fv, np.tanh(qd))
            + np.einsum("...jk,...k->...j", fc, np.sign(qd)))


def regressor(q: np.ndarray, qd: np.ndarray, qd_r: np.ndarray, qdd_r: np.ndarray,
              g: float = GRAVITY) -> np.ndarray:
    """(..., 2, 5) Y(q, q̇, q̇_r, q̈_r) with Y theta = M(q) q̈_r + C(q, q̇) q̇_r + G(q) (Property 3)."""
    c1 = np.cos(q[..., 0])
    c2, s2 = np.cos(q[..., 1]), np.sin(q[..., 1])
    c12 = np.cos(q[..., 0] + q[..., 1])
    a1, a2 = qdd_r[..., 0], qdd_r[..., 1]
    r1, r2 = qd_r[..., 0], qd_r[..., 1]
    w1, w2 = qd[..., 0], qd[..., 1]
    zero = np.zeros_like(a1 + c1)
    row1 = np.stack([
        a1 + zero,
        a1 + a2 + zero,
        c2 * (2.0 * a1 + a2) - s2 * (w2 * r1 + (w1 + w2) * r2),
        g * c1 + zero,
        g * c12 + zero,
    ], -1)
    row2 = np.stack([
        zero,
        a1 + a2 + zero,
        c2 * a1 + s2 * w1 * r1,
        zero,
        g * c12 + zero,
    ], -1)
    return np.stack([row1, row2], -2)


def joint_acceleration(q: np.ndarray, qd: np.ndarray, torque: np.ndarray, theta: np.ndarray,
                       g: float = GRAVITY) -> np.ndarray:
    """(..., 2) q̈ = M(q)^{-1} (torque - C(q, q̇) q̇ - G(q)); ``torque`` is the net joint torque."""
    m = mass_matrix(q, theta)
    rhs = (torque - np.einsum("...jk,...k->...j", coriolis(q, qd, theta), qd)
           - gravity(q, theta, g))
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]
    return np.stack([m[..., 1, 1] * rhs[..., 0] - m[..., 0, 1] * rhs[..., 1],
                     m[..., 0, 0] * rhs[..., 1] - m[..., 1, 0] * rhs[..., 0]], -1) / det[..., None]


# --------------------------------------------------------------------------------------------
# Kinematics, Eqs. (cartesian), (Kinematicscartesian), (cartesianadaptive)


def forward_kinematics(q: np.ndarray, l: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 2) x = S(q) = (v1 (l1 c1 + l2 c12), v2 (l1 s1 + l2 s12)), Eq. (cartesian)."""
    l = np.asarray(l, dtype=float)
    v = np.asarray(v, dtype=float)
    q12 = q[..., 0] + q[..., 1]
    px = l[..., 0] * np.cos(q[..., 0]) + l[..., 1] * np.cos(q12)
    py = l[..., 0] * np.sin(q[..., 0]) + l[..., 1] * np.sin(q12)
    return np.stack([v[..., 0] * px, v[..., 1] * py], -1)


def kinematic_params(l: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 4) a = (l1 v1, l2 v1, l1 v2, l2 v2), the order consistent with Z.

    The printed order is not (docs/deviations.md)."""
    l = np.asarray(l, dtype=float)
    v = np.asarray(v, dtype=float)
    l1, l2, v1, v2 = l[..., 0], l[..., 1], v[..., 0], v[..., 1]
    return np.stack([l1 * v1, l2 * v1, l1 * v2, l2 * v2], -1)


def jacobian_from_params(q: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(..., 2, 2) J(q) written in the kinematic parameters a; Ĵ when ``a`` is the estimate â.

    J = [[-(a1 s1 + a2 s12), -a2 s12], [a3 c1 + a4 c12, a4 c12]], Eq. (Kinematicscartesian).
    """
    a = np.asarray(a, dtype=float)
    q12 = q[..., 0] + q[..., 1]
    s1, c1 = np.sin(q[..., 0]), np.cos(q[..., 0])
    s12, c12 = np.sin(q12), np.cos(q12)
    j12 = -a[..., 1] * s12
    j22 = a[..., 3] * c12
    j11 = j12 - a[..., 0] * s1
    j21 = j22 + a[..., 2] * c1
    return np.stack([np.stack([j11, j12], -1), np.stack([j21, j22], -1)], -2)


def jacobian(q: np.ndarray, l: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 2, 2) J(q) = dS/dq, Eq. (Kinematicscartesian)."""
    return jacobian_from_params(q, kinematic_params(l, v))


def jacobian_dot_from_params(q: np.ndarray, qd: np.ndarray, a: np.ndarray, a_dot: np.ndarray
                             ) -> np.ndarray:
    """(..., 2, 2) d/dt Ĵ(q, â) = (dĴ/dq) q̇ + (dĴ/dâ) â̇, analytic (used in (SS3))."""
    a = np.asarray(a, dtype=float)
    a_dot = np.asarray(a_dot, dtype=float)
    q12 = q[..., 0] + q[..., 1]
    w1 = qd[..., 0]
    w12 = qd[..., 0] + qd[..., 1]
    s1, c1 = np.sin(q[..., 0]), np.cos(q[..., 0])
    s12, c12 = np.sin(q12), np.cos(q12)
    j12 = -a_dot[..., 1] * s12 - a[..., 1] * c12 * w12
    j22 = a_dot[..., 3] * c12 - a[..., 3] * s12 * w12
    j11 = j12 - a_dot[..., 0] * s1 - a[..., 0] * c1 * w1
    j21 = j22 + a_dot[..., 2] * c1 - a[..., 2] * s1 * w1
    return np.stack([np.stack([j11, j12], -1), np.stack([j21, j22], -1)], -2)


def kinematic_regressor(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """(..., 2, 4) Z(q, q̇) with Z a = J q̇, Eq. (cartesianadaptive):

    Z = [[-s1 q̇1, -s12 (q̇1 + q̇2), 0, 0], [0, 0, c1 q̇1, c12 (q̇1 + q̇2)]].
    """
    q12 = q[..., 0] + q[..., 1]
    w1 = qd[..., 0]
    w12 = qd[..., 0] + qd[..., 1]
    zero = np.zeros_like(w1 + q12)
    row1 = np.stack([-np.sin(q[..., 0]) * w1, -np.sin(q12) * w12, zero, zero], -1)
    row2 = np.stack([zero, zero, np.cos(q[..., 0]) * w1, np.cos(q12) * w12], -1)
    return np.stack([row1, row2], -2)


def inverse_kinematics(x: np.ndarray, l: np.ndarray, v: np.ndarray, elbow: float = 1.0
                       ) -> np.ndarray:
    """(..., 2) joint angles q with S(q) = x; ``elbow`` = +1 (q2 > 0) or -1 (q2 < 0).

    Raises ValueError when the physical tip point (x1 / v1, x2 / v2) lies outside the annulus
    |l1 - l2| <= r <= l1 + l2.
    """
    l = np.asarray(l, dtype=float)
    v = np.asarray(v, dtype=float)
    px, py = x[..., 0] / v[..., 0], x[..., 1] / v[..., 1]
    l1, l2 = l[..., 0], l[..., 1]
    c2 = (px ** 2 + py ** 2 - l1 ** 2 - l2 ** 2) / (2.0 * l1 * l2)
    if np.any(np.abs(c2) > 1.0):
        raise ValueError("inverse_kinematics: target outside the workspace "
                         "|l1 - l2| <= r <= l1 + l2")
    q2 = elbow * np.arccos(c2)
    q1 = np.arctan2(py, px) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.stack([q1, q2], -1)


__all__ = [
    "GRAVITY",
    "TABLE_I",
    "ArmParams",
    "coriolis",
    "forward_kinematics",
    "friction",
    "gravity",
    "inverse_kinematics",
    "jacobian",
    "jacobian_dot_from_params",
    "jacobian_from_params",
    "joint_acceleration",
    "kinematic_params",
    "kinematic_regressor",
    "link_lengths",
    "mass_matrix",
    "regressor",
    "theta_physical",
    "theta_printed",
]
