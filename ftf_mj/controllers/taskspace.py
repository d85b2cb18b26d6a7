"""Fault-tolerant task-space coordination of manipulators, Eqs. (SlidingError)-(KDAdaptiveLaw).

Section IV of the paper.

Each arm i runs the distributed estimator (EEstimator) (``LeaderEstimator`` with order 2, dim 2:
chi_i estimates x_d, vartheta_i estimates x_d', eta_i estimates x_d'') and the adaptive law below,
with unknown kinematics a_i, unknown dynamics theta_i and an unknown, time-varying control
coefficient b_i(t) = g_i(t) phi_i(t) of unknown sign (handled by the Nussbaum gain N(kappa_i)):

    e_x = x - chi,  e_v = x' - vartheta,  s_x = e_v + alpha_x e_x                   (SlidingError)
    q'_r  = Ĵ^+ (vartheta - alpha_x e_x - alpha_r ∫ s_x)                             (SS2)
    q''_r = Ĵ^+ (vartheta' - alpha_x e_x' - alpha_r s_x) + (d/dt Ĵ^+) Ĵ q'_r           (SS3)
    s = q' - q'_r
    tau = N(kappa) u                                                                  (B7)
    u = Y(q, q', q'_r, q''_r) θ̂ - Ĵ^T K_s Ĵ s - diag(s_delta) ε̂,  kappa' = -k_kappa s^T u   (B77)
    ε̂' = Gamma_eps diag(s_delta) s,  s_delta_j = s_j / sqrt(s_j^2 + delta(t)^2)       (B777)
    θ̂' = -Gamma_theta Y^T s                                                           (AdaptiveLawY)
    â' = Lambda Z^T(q, q') (s_x + alpha_r ∫ s_x - Ĵ s)                             (AdaptiveLawZ2)

Ĵ = J(q; â) is the Jacobian with the kinematic parameters a replaced by their estimate
(``dynamics.jacobian_from_params``). For the planar two-link arm Ĵ is 2 x 2, so
Ĵ^+ = Ĵ^T (Ĵ Ĵ^T)^{-1} = Ĵ^{-1} and (d/dt Ĵ^+) Ĵ q'_r = -Ĵ^{-1} (d/dt Ĵ) q'_r; d/dt Ĵ is analytic
in (q, q', â, â') and uses â' of the same instant (computed first). The sign convention is
Example B's (u = +Yθ̂ - ..., kappa' = -k_kappa s^T u), the mirror image of Example A's
(docs/deviations.md); each is self-consistent, they must not be mixed.

Note that s_x + alpha_r ∫ s_x - Ĵ s = x' - Ĵ q' = -Z ã, so (AdaptiveLawZ2) is a gradient law on
the task-velocity prediction error; it needs the measured task velocity x' (docs/deviations.md).

Information pattern: the controller sees the measured task-space position/velocity and joint
state of its own arm, the leader state only where pinned (``Observation.leader``), and its
neighbours' estimates through the estimator state. It never sees the true a_i, theta_i, b_i(t).

Symbols (paper -> code), arrays with leading axes (..., N):

    chi_i, vartheta_i       state["xhat"][..., 0, :], [..., 1, :]   estimates of x_d, x_d'
    eta_i, xi_i, rho_i      state["eta"], ["xi"], ["rho"]           estimator internals
    ∫_0^t s_xi              state["int_sx"] (..., N, 2)
    kappa_i                 state["kappa"]  (..., N)                Nussbaum argument
    ε̂_i                     state["eps_hat"] (..., N, 2)            disturbance bound estimate
    θ̂_i                     state["theta_hat"] (..., N, 5)          dynamic parameter estimate
    â_i                     state["a_hat"] (..., N, 4)              kinematic parameter estimate
    alpha_xi, alpha_ri      gains.alpha_x, gains.alpha_r            scalars
    K_si, Gamma_theta_i, Lambda_i, Gamma_eps_i
                            gains.k_s, gamma_theta, lambda_a, gamma_eps (times the identity)
    k_kappa_i               gains.k_kappa
    delta_ij(t)             gains.delta0 * exp(-gains.delta_decay * t)
    N_i(.)                  ftf_mj.controllers.nussbaum.get_nussbaum(gains.nussbaum, scale)

Compiled (``PAPER_TASKSPACE`` at the end of this file, ``ftf_mj.controllers.compiled``): the
state layout in ``act`` (``TASKSPACE_STATE``), the signals, the law section of the parameter
block (``T_*``: the gains, gravity and the Nussbaum function) and ``taskspace_kernel``, which
``tests/test_native.py`` checks against ``TaskSpaceController`` to 1e-12. The builder, which
starts theta_hat and a_hat from the scenario's nominal prior, is ``ftf_mj.controllers.nominal``
(the law's module never sees the arms' true parameters).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np

from ftf_mj import dynamics
from ftf_mj.config import EstimatorGains
from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.compiled import NativeLaw, register_native_law
from ftf_mj.controllers.estimator import LeaderEstimator
from ftf_mj.controllers.nussbaum import compiled_row, get_nussbaum, nussbaum_kernel
from ftf_mj.domains.manipulators import MANIPULATORS, TaskSpaceGains
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.graph import CommGraph
from ftf_mj.native.common import diverge, jit
from ftf_mj.native.layout import (
    A_ACT,
    ESTIMATOR_STATE,
    H_AGENT,
    H_AGENT_WIDTH,
    H_LAW,
    H_N,
    H_UD_STATUS,
    Q_J_HAT,
    Q_KAPPA,
    X_XHAT,
    Fields,
)

N_THETA = 5  # dynamic parameters of the two-link arm (Section V-B)
N_A = 4  # kinematic parameters (l1 v1, l2 v1, l1 v2, l2 v2)

#: One arm's controller state in ``act``: the estimator's, then the law's.
TASKSPACE_STATE = Fields(*ESTIMATOR_STATE, ("int_sx", (2,)), ("kappa", ()), ("eps_hat", (2,)),
                         ("theta_hat", (N_THETA,)), ("a_hat", (N_A,)))
#: One arm's signal row.
TASKSPACE_SIGNALS = Fields(("nussbaum", ()), ("e_x", (2,)), ("s", (2,)), ("det_J_hat", ()))
#: Where the kernel finds them: offsets in the act block (after the estimator's X_*) and in the
#: signal row.
X_INT_SX, X_KAPPA, X_EPS_HAT, X_THETA_HAT, X_A_HAT = (
    TASKSPACE_STATE.offsets[k][0] for k in ("int_sx", "kappa", "eps_hat", "theta_hat", "a_hat"))
SIG_NUSSBAUM, SIG_E_X, SIG_S, SIG_DET_J_HAT = (TASKSPACE_SIGNALS.offsets[k][0]
                                               for k in ("nussbaum", "e_x", "s", "det_J_hat"))
#: The law section of the parameter block: the gains, gravity, then N(kappa)'s row.
(T_ALPHA_X, T_ALPHA_R, T_K_S, T_GAMMA_THETA, T_LAMBDA_A, T_GAMMA_EPS, T_K_KAPPA, T_DELTA0,
 T_DELTA_DECAY, T_SINGULAR_TOL, T_GRAVITY, T_NUSSBAUM, T_NUSSBAUM_SCALE, T_KAPPA_MAX,
 T_NUSSBAUM_OFFSET) = range(15)


def check_gains(gains: TaskSpaceGains, *, strict: bool = True) -> list[str]:
    """Check the conditions of the task-space theorem: alpha_x > 3/4 and K_s > I (k_s > 1).

    With ``strict`` (the default) a violated condition raises ``ConfigError``; with
    ``strict=False`` it is reported by ``warnings.warn`` instead (to study gains outside the
    theorem on purpose). Returns the list of violated conditions (empty when all hold).
    """
    problems = []
    if not gains.alpha_x > 0.75:
        problems.append(f"TaskSpaceGains.alpha_x = {gains.alpha_x!r} violates alpha_x > 3/4 "
                        f"(the condition of the task-space theorem, Eq. (CS12))")
    if not gains.k_s > 1.0:
        problems.append(f"TaskSpaceGains.k_s = {gains.k_s!r} violates K_s > I, i.e. k_s > 1 "
                        f"(the condition of the task-space theorem, Eq. (CS12))")
    for msg in problems:
        if strict:
            raise ConfigError(msg)
        warnings.warn(msg, stacklevel=2)
    return problems


def _as_rows(value: np.ndarray | float, n: int, width: int | None, name: str) -> np.ndarray:
    """Broadcast an initial estimate to (N, width), or (N,) when ``width`` is None."""
    shape = (n,) if width is None else (n, width)
    try:
        out = np.broadcast_to(np.asarray(value, dtype=float), shape).copy()
    except ValueError:
        raise ConfigError(f"{name} must broadcast to shape {shape}, got "
                          f"{np.shape(value)}") from None
    if not np.all(np.isfinite(out)):
        raise ConfigError(f"{name} must be finite")
    return out


class TaskSpaceController:
    """The paper's task-space fault-tolerant controller (CController) with estimator (EEstimator).

    Args:
        graph: communication digraph (leader 0, followers = arms 1..N).
        estimator_gains: gains of (EEstimator); ``kappa`` = (k_chi, k_vartheta).
        gains: controller gains (``TaskSpaceGains``).
        theta_hat0: (N, 5) or (5,) initial dynamic parameter estimate θ̂(0).
        a_hat0: (N, 4) or (4,) initial kinematic estimate â(0), order (l1 v1, l2 v1, l1 v2, l2 v2).
        kappa0: initial Nussbaum argument kappa(0), scalar or (N,) (the scenario's
            ``initial.kappa``); default 0.
        g: gravity used in the regressor Y (m/s^2).
        eps_hat0: initial ε̂(0), scalar or (N, 2); default 0.
        estimate_from_tip: start chi_i(0) at the arm's measured task position x_i(0) and
            vartheta_i(0) at x_i'(0) (chi(0) = 0 blows up at once, docs/deviations.md); False
            starts both at 0.
        check: validate the theorem's gain conditions (``check_gains``); ``"warn"`` only warns,
            False skips the check.
        nussbaum: override the Nussbaum function N(kappa) (a callable); default
            ``get_nussbaum(gains.nussbaum, gains.nussbaum_scale)``.

    The controller has no argument for the true a_i or theta_i: it cannot use them.
    """

    name = "paper"

    def __init__(self, graph: CommGraph, estimator_gains: EstimatorGains, gains: TaskSpaceGains,
                 theta_hat0: np.ndarray, a_hat0: np.ndarray, kappa0: float | np.ndarray | None
                 = None, g: float = dynamics.GRAVITY, *, eps_hat0: float | np.ndarray = 0.0,
                 estimate_from_tip: bool = True, check: bool | str = True,
                 nussbaum: Callable[[np.ndarray], np.ndarray] | None = None):
        if check not in (True, False, "warn"):
            raise ConfigError(f"check must be True, False or 'warn', got {check!r}")
        if check:
            check_gains(gains, strict=check is True)
        n = graph.n_followers
        self.graph = graph
        self.gains = gains
        self.g = float(g)
        self.estimator = LeaderEstimator(graph, estimator_gains, order=2, dim=2)
        self.n = n
        self.theta_hat0 = _as_rows(theta_hat0, n, N_THETA, "theta_hat0")
        self.a_hat0 = _as_rows(a_hat0, n, N_A, "a_hat0")
        self.kappa0 = _as_rows(0.0 if kappa0 is None else kappa0, n, None, "kappa0")
        self.eps_hat0 = _as_rows(eps_hat0, n, 2, "eps_hat0")
        self.estimate_from_tip = bool(estimate_from_tip)
        self.nussbaum = (get_nussbaum(gains.nussbaum, gains.nussbaum_scale) if nussbaum is None
                         else nussbaum)

    # ----------------------------------------------------------------------------------------

    def initial_state(self, obs: Observation) -> State:
        """State at t = 0; batch axes are taken from ``obs.position`` (..., N, 2)."""
        x = np.asarray(obs.position, dtype=float)
        batch = x.shape[:-2]
        # Built from the unbatched zero state and broadcast here: passing a (..., N, 2, 2) xhat0
        # to LeaderEstimator.initial_state is ambiguous when N == 2 (it reads as (..., N, n)).
        state = {k: np.broadcast_to(v, batch + v.shape).copy()
                 for k, v in self.estimator.initial_state().items()}
        if self.estimate_from_tip:
            state["xhat"][..., 0, :] = x
            state["xhat"][..., 1, :] = obs.velocity
        state["int_sx"] = np.zeros(batch + (self.n, 2))
        state["kappa"] = np.broadcast_to(self.kappa0, batch + (self.n,)).copy()
        state["eps_hat"] = np.broadcast_to(self.eps_hat0, batch + (self.n, 2)).copy()
        state["theta_hat"] = np.broadcast_to(self.theta_hat0, batch + (self.n, N_THETA)).copy()
        state["a_hat"] = np.broadcast_to(self.a_hat0, batch + (self.n, N_A)).copy()
        return state

    def __call__(self, obs: Observation, state: State) -> tuple[np.ndarray, State, State]:
        est = {"xhat": state["xhat"], "eta": state["eta"], "xi": state["xi"], "rho": state["rho"]}
        return self.control(obs, state, self.estimator.derivative(est, obs.leader, obs.t))

    def control(self, obs: Observation, state: State, dest: State
                ) -> tuple[np.ndarray, State, State]:
        """The law on the estimator's derivative ``dest`` (of these rows; a mixed team's
        estimator runs over its whole graph, ``ftf_mj.controllers.mixed``)."""
        # Written out in components (arrays (..., N)) rather than with dynamics.regressor /
        # jacobian_from_params and einsum: the law runs once per physics step, and small-array
        # numpy calls dominate its cost. tests/test_taskspace.py checks it against a reference
        # built from the matrix functions of ftf_mj.dynamics.
        gn = self.gains
        ax, ar, grav = gn.alpha_x, gn.alpha_r, self.g
        x, xdot = obs.position, obs.velocity
        q, qd = obs.q, obs.qdot
        xhat, dxhat = state["xhat"], dest["xhat"]
        int_sx = state["int_sx"]

        e_x = x - xhat[..., 0, :]  # (SlidingError), chi = xhat[..., 0, :]
        s_x = (xdot - xhat[..., 1, :]) + ax * e_x  # vartheta = xhat[..., 1, :]
        ang = np.concatenate([q, q[..., :1] + q[..., 1:]], axis=-1)  # (q1, q2, q1 + q2)
        sn, cs = np.sin(ang), np.cos(ang)
        s1, s2, s12 = sn[..., 0], sn[..., 1], sn[..., 2]
        c1, c2, c12 = cs[..., 0], cs[..., 1], cs[..., 2]
        a_hat = state["a_hat"]
        a1, a2, a3, a4 = a_hat[..., 0], a_hat[..., 1], a_hat[..., 2], a_hat[..., 3]
        # Ĵ = J(q; â), Eq. (Kinematicscartesian) with a -> â
        j12 = -a2 * s12
        j22 = a4 * c12
        j11 = j12 - a1 * s1
        j21 = j22 + a3 * c1
        det = j11 * j22 - j12 * j21
        bad = ~(np.abs(det) >= gn.singular_tol)
        if bad.any():
            arm = int(np.argwhere(bad)[0][-1]) + 1
            raise Divergence(f"approximate Jacobian singular: |det Ĵ| = "
                             f"{float(np.abs(det[bad]).min()):.3g} < singular_tol = "
                             f"{gn.singular_tol:g} (Ĵ^+ in (SS2) undefined)", t=obs.t, agent=arm,
                             quantity="J_hat")
        inv_det = 1.0 / det  # Ĵ^+ = Ĵ^{-1} = adj(Ĵ) / det Ĵ for the 2 x 2 Ĵ

        w = xhat[..., 1, :] - ax * e_x - ar * int_sx
        w1, w2 = w[..., 0], w[..., 1]
        r1 = (j22 * w1 - j12 * w2) * inv_det  # q'_r, (SS2)
        r2 = (j11 * w2 - j21 * w1) * inv_det
        qd1, qd2 = qd[..., 0], qd[..., 1]
        sv1, sv2 = qd1 - r1, qd2 - r2  # s = q' - q'_r
        js1 = j11 * sv1 + j12 * sv2  # Ĵ s
        js2 = j21 * sv1 + j22 * sv2

        # â' = Lambda Z^T (s_x + alpha_r ∫s_x - Ĵ s), (AdaptiveLawZ2); Z from (cartesianadaptive)
        w12 = qd1 + qd2
        rz = s_x + ar * int_sx
        rz1 = gn.lambda_a * (rz[..., 0] - js1)
        rz2 = gn.lambda_a * (rz[..., 1] - js2)
        ad1, ad2 = -s1 * qd1 * rz1, -s12 * w12 * rz1
        ad3, ad4 = c1 * qd1 * rz2, c12 * w12 * rz2
        # d/dt Ĵ = (dĴ/dq) q' + (dĴ/dâ) â' (dynamics.jacobian_dot_from_params)
        jd12 = -ad2 * s12 - a2 * c12 * w12
        jd22 = ad4 * c12 - a4 * s12 * w12
        jd11 = jd12 - ad1 * s1 - a1 * c1 * qd1
        jd21 = jd22 + ad3 * c1 - a3 * s1 * qd1

        # q''_r = Ĵ^{-1} (vartheta' - alpha_x e_x' - alpha_r s_x - (d/dt Ĵ) q'_r), (SS3)
        h = dxhat[..., 1, :] - ax * (xdot - dxhat[..., 0, :]) - ar * s_x
        h1 = h[..., 0] - (jd11 * r1 + jd12 * r2)
        h2 = h[..., 1] - (jd21 * r1 + jd22 * r2)
        ra1 = (j22 * h1 - j12 * h2) * inv_det
        ra2 = (j11 * h2 - j21 * h1) * inv_det

        # regressor Y(q, q', q'_r, q''_r) (Property 3, dynamics.regressor), row by row
        y12 = ra1 + ra2
        y13 = c2 * (ra1 + y12) - s2 * (qd2 * r1 + w12 * r2)
        y23 = c2 * ra1 + s2 * qd1 * r1
        y14 = grav * c1
        y15 = grav * c12
        th = state["theta_hat"]
        th2, th3, th5 = th[..., 1], th[..., 2], th[..., 4]
        yth1 = th[..., 0] * ra1 + th2 * y12 + th3 * y13 + th[..., 3] * y14 + th5 * y15
        yth2 = th2 * y12 + th3 * y23 + th5 * y15

        t = obs.t
        delta = gn.delta0 * np.exp(-gn.delta_decay * t)
        sv = np.stack([sv1, sv2], axis=-1)
        s_delta = sv / np.sqrt(sv * sv + delta * delta)  # (B777)
        eps_hat = state["eps_hat"]
        ks_js1, ks_js2 = gn.k_s * js1, gn.k_s * js2
        u = np.stack([yth1 - (j11 * ks_js1 + j21 * ks_js2),
                      yth2 - (j12 * ks_js1 + j22 * ks_js2)], axis=-1) - s_delta * eps_hat  # (B77)
        nu = self.nussbaum(state["kappa"])
        tau = nu[..., None] * u  # (B7)
        if not np.isfinite(tau).all():
            arm = int(np.argwhere(~np.isfinite(tau))[0][-2]) + 1
            raise Divergence("commanded torque not finite", t=t, agent=arm, quantity="tau")

        su = sv1 * u[..., 0] + sv2 * u[..., 1]
        ys = np.stack([ra1 * sv1, y12 * (sv1 + sv2), y13 * sv1 + y23 * sv2, y14 * sv1,
                       y15 * (sv1 + sv2)], axis=-1)  # Y^T s
        dstate = dest
        dstate["int_sx"] = s_x
        dstate["kappa"] = -gn.k_kappa * su  # (B77)
        dstate["eps_hat"] = gn.gamma_eps * s_delta * sv  # (B777)
        dstate["theta_hat"] = -gn.gamma_theta * ys  # (AdaptiveLawY)
        dstate["a_hat"] = np.stack([ad1, ad2, ad3, ad4], axis=-1)  # (AdaptiveLawZ2)
        signals = {"nussbaum": nu, "e_x": e_x, "s": sv, "det_J_hat": det}
        return tau, dstate, signals


def taskspace_row(g: TaskSpaceGains, gravity: float) -> tuple[float, ...]:
    """The gains' part of the law section (``T_ALPHA_X`` .. ``T_GRAVITY``)."""
    return (g.alpha_x, g.alpha_r, g.k_s, g.gamma_theta, g.lambda_a, g.gamma_eps, g.k_kappa,
            g.delta0, g.delta_decay, g.singular_tol, gravity)


def taskspace_gains(law: TaskSpaceController) -> tuple[float, ...]:
    """The law section of the parameter block (``T_*``): the gains, then N(kappa)'s row."""
    return taskspace_row(law.gains, law.g) + compiled_row(law.nussbaum)


__all__ = ["PAPER_TASKSPACE", "TASKSPACE_SIGNALS", "TASKSPACE_STATE", "TaskSpaceController",
           "check_gains", "taskspace_gains", "taskspace_kernel", "taskspace_row"]


# -- the compiled twin (ftf_mj.native: runs inside MuJoCo; tests/test_native.py checks it) --

@jit
def taskspace_kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud):
    """Eqs. (SlidingError)-(AdaptiveLawZ2) for every arm: tau (N, 2) and the state derivatives."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    law = int(P[H_LAW])
    ax, ar, k_s = P[law + T_ALPHA_X], P[law + T_ALPHA_R], P[law + T_K_S]
    gamma_theta, lambda_a = P[law + T_GAMMA_THETA], P[law + T_LAMBDA_A]
    gamma_eps, k_kappa = P[law + T_GAMMA_EPS], P[law + T_K_KAPPA]
    delta = P[law + T_DELTA0] * math.exp(-P[law + T_DELTA_DECAY] * t)
    tol, grav = P[law + T_SINGULAR_TOL], P[law + T_GRAVITY]
    status = int(P[H_UD_STATUS])
    for i in range(n):
        base = int(P[agent0 + i * width + A_ACT])
        x0, x1 = position[i, 0], position[i, 1]
        xd0, xd1 = velocity[i, 0], velocity[i, 1]
        chi0, chi1 = act[base + X_XHAT], act[base + X_XHAT + 1]
        vt0, vt1 = act[base + X_XHAT + 2], act[base + X_XHAT + 3]
        int0, int1 = act[base + X_INT_SX], act[base + X_INT_SX + 1]
        kappa = act[base + X_KAPPA]
        e_x0, e_x1 = x0 - chi0, x1 - chi1  # (SlidingError)
        s_x0 = (xd0 - vt0) + ax * e_x0
        s_x1 = (xd1 - vt1) + ax * e_x1
        q1, q2 = q[i, 0], q[i, 1]
        qd1, qd2 = qd[i, 0], qd[i, 1]
        s1, s2, s12 = math.sin(q1), math.sin(q2), math.sin(q1 + q2)
        c1, c2, c12 = math.cos(q1), math.cos(q2), math.cos(q1 + q2)
        a = base + X_A_HAT
        a1, a2, a3, a4 = act[a], act[a + 1], act[a + 2], act[a + 3]
        # J_hat = J(q; a_hat), Eq. (Kinematicscartesian) with a -> a_hat
        j12 = -a2 * s12
        j22 = a4 * c12
        j11 = j12 - a1 * s1
        j21 = j22 + a3 * c1
        det = j11 * j22 - j12 * j21
        if not abs(det) >= tol:
            diverge(ud, status, t, i, Q_J_HAT, det)
        inv_det = 1.0 / det  # J_hat^+ = J_hat^{-1} = adj(J_hat) / det J_hat (2 x 2)
        w1 = vt0 - ax * e_x0 - ar * int0
        w2 = vt1 - ax * e_x1 - ar * int1
        r1 = (j22 * w1 - j12 * w2) * inv_det  # q'_r, (SS2)
        r2 = (j11 * w2 - j21 * w1) * inv_det
        sv1, sv2 = qd1 - r1, qd2 - r2  # s = q' - q'_r
        js1 = j11 * sv1 + j12 * sv2  # J_hat s
        js2 = j21 * sv1 + j22 * sv2
        # a_hat' = Lambda Z^T (s_x + alpha_r int s_x - J_hat s), (AdaptiveLawZ2)
        w12 = qd1 + qd2
        pred1 = lambda_a * ((s_x0 + ar * int0) - js1)
        pred2 = lambda_a * ((s_x1 + ar * int1) - js2)
        ad1, ad2 = -s1 * qd1 * pred1, -s12 * w12 * pred1
        ad3, ad4 = c1 * qd1 * pred2, c12 * w12 * pred2
        # d/dt J_hat = (dJ_hat/dq) q' + (dJ_hat/da_hat) a_hat'
        jd12 = -ad2 * s12 - a2 * c12 * w12
        jd22 = ad4 * c12 - a4 * s12 * w12
        jd11 = jd12 - ad1 * s1 - a1 * c1 * qd1
        jd21 = jd22 + ad3 * c1 - a3 * s1 * qd1
        # q''_r = J_hat^{-1} (vartheta' - alpha_x e_x' - alpha_r s_x - (d/dt J_hat) q'_r), (SS3)
        h1 = (dstate[i, X_XHAT + 2] - ax * (xd0 - dstate[i, X_XHAT]) - ar * s_x0) \
            - (jd11 * r1 + jd12 * r2)
        h2 = (dstate[i, X_XHAT + 3] - ax * (xd1 - dstate[i, X_XHAT + 1]) - ar * s_x1) \
            - (jd21 * r1 + jd22 * r2)
        acc1 = (j22 * h1 - j12 * h2) * inv_det
        acc2 = (j11 * h2 - j21 * h1) * inv_det
        # regressor Y(q, q', q'_r, q''_r) (Property 3), row by row
        y12 = acc1 + acc2
        y13 = c2 * (acc1 + y12) - s2 * (qd2 * r1 + w12 * r2)
        y23 = c2 * acc1 + s2 * qd1 * r1
        y14 = grav * c1
        y15 = grav * c12
        th = base + X_THETA_HAT
        th1, th2, th3, th4, th5 = act[th], act[th + 1], act[th + 2], act[th + 3], act[th + 4]
        yth1 = th1 * acc1 + th2 * y12 + th3 * y13 + th4 * y14 + th5 * y15
        yth2 = th2 * y12 + th3 * y23 + th5 * y15
        sd1 = sv1 / math.sqrt(sv1 * sv1 + delta * delta)  # (B777)
        sd2 = sv2 / math.sqrt(sv2 * sv2 + delta * delta)
        ks_js1, ks_js2 = k_s * js1, k_s * js2
        # (B77): u = Y theta_hat - J_hat^T K_s J_hat s - diag(s_delta) eps_hat
        u1 = (yth1 - (j11 * ks_js1 + j21 * ks_js2)) - sd1 * act[base + X_EPS_HAT]
        u2 = (yth2 - (j12 * ks_js1 + j22 * ks_js2)) - sd2 * act[base + X_EPS_HAT + 1]
        if not abs(kappa) <= P[law + T_KAPPA_MAX]:
            diverge(ud, status, t, i, Q_KAPPA, kappa)
        nu = nussbaum_kernel(P[law + T_NUSSBAUM], P[law + T_NUSSBAUM_SCALE],
                             P[law + T_NUSSBAUM_OFFSET], kappa)
        u[i, 0] = nu * u1  # (B7)
        u[i, 1] = nu * u2
        dstate[i, X_INT_SX] = s_x0  # d/dt int s_x
        dstate[i, X_INT_SX + 1] = s_x1
        dstate[i, X_KAPPA] = -k_kappa * (sv1 * u1 + sv2 * u2)  # (B77)
        dstate[i, X_EPS_HAT] = gamma_eps * sd1 * sv1  # (B777)
        dstate[i, X_EPS_HAT + 1] = gamma_eps * sd2 * sv2
        # (AdaptiveLawY): theta_hat' = -Gamma_theta Y^T s
        dstate[i, X_THETA_HAT] = -gamma_theta * (acc1 * sv1)
        dstate[i, X_THETA_HAT + 1] = -gamma_theta * (y12 * (sv1 + sv2))
        dstate[i, X_THETA_HAT + 2] = -gamma_theta * (y13 * sv1 + y23 * sv2)
        dstate[i, X_THETA_HAT + 3] = -gamma_theta * (y14 * sv1)
        dstate[i, X_THETA_HAT + 4] = -gamma_theta * (y15 * (sv1 + sv2))
        dstate[i, X_A_HAT], dstate[i, X_A_HAT + 1] = ad1, ad2
        dstate[i, X_A_HAT + 2], dstate[i, X_A_HAT + 3] = ad3, ad4
        signals[i, SIG_NUSSBAUM] = nu
        signals[i, SIG_E_X], signals[i, SIG_E_X + 1] = e_x0, e_x1
        signals[i, SIG_S], signals[i, SIG_S + 1] = sv1, sv2
        signals[i, SIG_DET_J_HAT] = det


# The builder (the scenario's nominal prior for theta_hat(0), a_hat(0)) is registered by
# ftf_mj.controllers.nominal: this module never sees the arms' true parameters.
PAPER_TASKSPACE = register_native_law(NativeLaw(
    name=MANIPULATORS.law, domain=MANIPULATORS, reference=TaskSpaceController,
    state=TASKSPACE_STATE, signals=TASKSPACE_SIGNALS, kernel=taskspace_kernel,
    gains=taskspace_gains))
