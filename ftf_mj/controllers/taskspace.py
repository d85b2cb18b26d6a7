"""Fault-tolerant task-space coordination of manipulators, Eqs. (SlidingError)-(KDAdaptiveLaw), Section IV.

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
    â' = Lambda Z^T(q, q') (s_x + alpha_r ∫ s_x - Ĵ s)                                (AdaptiveLawZ2)

Ĵ = J(q; â) is the Jacobian with the kinematic parameters a replaced by their estimate
(``dynamics.jacobian_from_params``). For the planar two-link arm Ĵ is 2 x 2, so
Ĵ^+ = Ĵ^T (Ĵ Ĵ^T)^{-1} = Ĵ^{-1} and (d/dt Ĵ^+) Ĵ q'_r = -Ĵ^{-1} (d/dt Ĵ) q'_r; d/dt Ĵ is analytic
in (q, q', â, â') and uses â' of the same instant (computed first). The sign convention is
Example B's (u = +Yθ̂ - ..., kappa' = -k_kappa s^T u), the mirror image of Example A's
(``shared/paper/ERRATA.md``); each is self-consistent, they must not be mixed.

Note that s_x + alpha_r ∫ s_x - Ĵ s = x' - Ĵ q' = -Z ã, so (AdaptiveLawZ2) is a gradient law on
the task-velocity prediction error; it needs the measured task velocity x' (ERRATA).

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
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np

from ftf_mj import dynamics
from ftf_mj.config import EstimatorGains, TaskSpaceGains
from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.estimator import LeaderEstimator
from ftf_mj.controllers.nussbaum import get_nussbaum
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.graph import CommGraph

N_THETA = 5  # dynamic parameters of the two-link arm (Section V-B)
N_A = 4  # kinematic parameters (l1 v1, l2 v1, l1 v2, l2 v2)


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
        kappa0: initial Nussbaum argument kappa(0), scalar or (N,); default ``gains.kappa0``.
        g: gravity used in the regressor Y (m/s^2).
        eps_hat0: initial ε̂(0), scalar or (N, 2); default 0.
        estimate_from_tip: start chi_i(0) at the arm's measured task position x_i(0) and
            vartheta_i(0) at x_i'(0) (ERRATA: chi(0) = 0 blows up at once); False starts both at 0.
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
        self.kappa0 = _as_rows(gains.kappa0 if kappa0 is None else kappa0, n, None, "kappa0")
        self.eps_hat0 = _as_rows(eps_hat0, n, 2, "eps_hat0")
        self.estimate_from_tip = bool(estimate_from_tip)
        self.nussbaum = (get_nussbaum(gains.nussbaum, gains.nussbaum_scale) if nussbaum is None
                         else nussbaum)

    # ----------------------------------------------------------------------------------------

    def initial_state(self, obs: Observation) -> State:
        """State at t = 0; batch axes are taken from ``obs.position`` (..., N, 2)."""
        x = np.asarray(obs.position, dtype=float)
        batch = x.shape[:-2]
        if self.estimate_from_tip:
            xhat0 = np.stack([x, np.asarray(obs.velocity, dtype=float)], axis=-2)
        else:
            xhat0 = np.zeros(batch + (self.n, 2, 2))
        state = self.estimator.initial_state(xhat0)
        state["int_sx"] = np.zeros(batch + (self.n, 2))
        state["kappa"] = np.broadcast_to(self.kappa0, batch + (self.n,)).copy()
        state["eps_hat"] = np.broadcast_to(self.eps_hat0, batch + (self.n, 2)).copy()
        state["theta_hat"] = np.broadcast_to(self.theta_hat0, batch + (self.n, N_THETA)).copy()
        state["a_hat"] = np.broadcast_to(self.a_hat0, batch + (self.n, N_A)).copy()
        return state

    def __call__(self, obs: Observation, state: State) -> tuple[np.ndarray, State, State]:
        gn = self.gains
        ax, ar = gn.alpha_x, gn.alpha_r
        x, xd = obs.position, obs.velocity
        q, qd = obs.q, obs.qdot
        est = {k: state[k] for k in ("xhat", "eta", "xi", "rho")}
        dest = self.estimator.derivative(est, obs.leader)  # (EEstimator)
        chi, vt = state["xhat"][..., 0, :], state["xhat"][..., 1, :]
        chi_dot, vt_dot = dest["xhat"][..., 0, :], dest["xhat"][..., 1, :]
        int_sx, a_hat = state["int_sx"], state["a_hat"]

        e_x = x - chi  # (SlidingError)
        s_x = (xd - vt) + ax * e_x
        jh = dynamics.jacobian_from_params(q, a_hat)  # Ĵ = J(q; â)
        det = jh[..., 0, 0] * jh[..., 1, 1] - jh[..., 0, 1] * jh[..., 1, 0]
        bad = ~(np.abs(det) >= gn.singular_tol)
        if np.any(bad):
            arm = int(np.argwhere(bad)[0][-1]) + 1
            raise Divergence(f"approximate Jacobian singular: |det Ĵ| = "
                             f"{float(np.abs(det[bad]).min()):.3g} < singular_tol = "
                             f"{gn.singular_tol:g} (Ĵ^+ in (SS2) undefined)", t=obs.t, agent=arm,
                             quantity="J_hat")
        # Ĵ^{-1} = adj(Ĵ) / det Ĵ (2 x 2, so Ĵ^+ = Ĵ^{-1})
        jinv = np.stack([np.stack([jh[..., 1, 1], -jh[..., 0, 1]], -1),
                         np.stack([-jh[..., 1, 0], jh[..., 0, 0]], -1)], -2) / det[..., None, None]
        qd_r = np.einsum("...ij,...j->...i", jinv, vt - ax * e_x - ar * int_sx)  # (SS2)
        s = qd - qd_r

        z = dynamics.kinematic_regressor(q, qd)
        jh_s = np.einsum("...ij,...j->...i", jh, s)
        a_dot = gn.lambda_a * np.einsum("...ji,...j->...i", z, s_x + ar * int_sx - jh_s)  # (Z2)
        jh_dot = dynamics.jacobian_dot_from_params(q, qd, a_hat, a_dot)
        ex_dot = xd - chi_dot
        rhs = vt_dot - ax * ex_dot - ar * s_x - np.einsum("...ij,...j->...i", jh_dot, qd_r)
        qdd_r = np.einsum("...ij,...j->...i", jinv, rhs)  # (SS3)

        y = dynamics.regressor(q, qd, qd_r, qdd_r, g=self.g)  # Property 3
        delta = gn.delta0 * np.exp(-gn.delta_decay * obs.t)
        s_delta = s / np.sqrt(s * s + delta * delta)  # (B777)
        eps_hat = state["eps_hat"]
        u = (np.einsum("...ij,...j->...i", y, state["theta_hat"])
             - gn.k_s * np.einsum("...ji,...j->...i", jh, jh_s)
             - s_delta * eps_hat)  # (B77)
        kappa = state["kappa"]
        nu = self.nussbaum(kappa)
        tau = nu[..., None] * u  # (B7)
        if not np.all(np.isfinite(tau)):
            arm = int(np.argwhere(~np.isfinite(tau))[0][-2]) + 1
            raise Divergence("commanded torque not finite", t=obs.t, agent=arm, quantity="tau")

        dstate = dict(dest)
        dstate["int_sx"] = s_x
        dstate["kappa"] = -gn.k_kappa * np.einsum("...i,...i->...", s, u)  # (B77)
        dstate["eps_hat"] = gn.gamma_eps * s_delta * s  # (B777)
        dstate["theta_hat"] = -gn.gamma_theta * np.einsum("...ji,...j->...i", y, s)  # (AdaptiveLawY)
        dstate["a_hat"] = a_dot  # (AdaptiveLawZ2)
        signals = {"nussbaum": nu, "e_x": e_x, "s": s, "det_J_hat": det}
        return tau, dstate, signals


__all__ = ["TaskSpaceController", "check_gains"]
