"""Fault-tolerant distributed adaptive formation controller, Eqs. (S1), (S2), (S11)-(S14), m = 2.

Section III-B of the paper, for second-order followers (Example A, Section V-A). Each follower
tracks its *local* reference, the estimate xhat_i of ``LeaderEstimator`` (Eqs. (E0)-(Fb)), so
the Nussbaum gain kappa_i is decoupled per agent. For follower i:

    z_1   = y_i - xhat_{i,1} - Delta_i,   z~_1 = z_1                              (S1)
    z_2   = x_{i,2} - xhat_{i,2},   z*_2 = -k1 z~_1,   z~_2 = z_2 - z*_2            (S2)
    z*_2' = -k1 z~_1',   z~_1' = x_{i,2} - xhat_{i,1}'   (xhat' from the estimator)   (S4)
    u_bar = k2 z~_2 + z~_1 - z*_2' + f^T theta_hat + diag(z_delta) eps_hat           (S12)
            [- xhat_{i,2}'   only with FormationGains.feedforward, a deviation, see below]
    u     = N(kappa) u_bar                                                          (S11)
    eps_hat'   = Gamma_eps diag(z_delta) z~_2,  z_delta = z~_2 / sqrt(z~_2^2 + delta(t)^2)  (S13)
    kappa'     = k_kappa z~_2^T u_bar,   theta_hat' = Gamma_theta f z~_2                (S14)
    delta(t)   = delta0 exp(-delta_decay t)     (delta_decay = 0: the paper's constant delta)

Sign convention (Example A's is the mirror image of Example B's, docs/deviations.md): the closed
loop reads z~_2' = ... + (G N(kappa) + 1) u_bar - u_bar, so u_bar's terms act with a minus sign
once the Nussbaum gain has settled where G N << -1. The paper leaves the local reference's
acceleration xhat_{i,2}' out of u_bar (it is lumped into the bounded D_i as -x_{0,2}');
``feedforward=True`` subtracts it from u_bar, so that it enters the effective input with a plus
sign and cancels the -xhat_{i,2}' of z~_2'.

Symbols (paper -> code):

    Delta_i         offsets (N, n)                   formation offset
    k1, k2          FormationGains.k1, .k2           \\bar k_{1i}, \\bar k_{2i}
    kappa_i         state["kappa"] (..., N)          Nussbaum gain
    eps_hat_i       state["eps_hat"] (..., N, n)     estimate of eps_i 1_n (bound of D_i)
    theta_hat_i     state["theta_hat"] (..., N, r)   estimate of theta_i
    f_i             regressor(position, velocity)    (..., N, r, n), drift f_i^T theta_i
                                                     (Example A: ftf_mj.plant.regressor_agents)
    N(kappa)        signals["nussbaum"]              ``ftf_mj.controllers.nussbaum``

Compiled (``PAPER_FORMATION`` at the end of this file, ``ftf_mj.controllers.compiled``): the
state layout in ``act`` (``FORMATION_STATE``), the signals, the law section of the parameter
block (``L_*``: the gains and the Nussbaum function) and ``formation_kernel``, which
``tests/test_native.py`` checks against ``FormationController`` to 1e-12.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ftf_mj.config import EstimatorGains
from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.compiled import NativeLaw, register_native_law
from ftf_mj.controllers.estimator import LeaderEstimator, order_major
from ftf_mj.controllers.nussbaum import compiled_row, get_nussbaum, nussbaum_kernel
from ftf_mj.domains.agents import AGENTS, FormationGains
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.graph import CommGraph
from ftf_mj.native.common import diverge, jit
from ftf_mj.native.layout import (
    A_ACT,
    A_OFFSET0,
    ESTIMATOR_STATE,
    H_AGENT,
    H_AGENT_WIDTH,
    H_LAW,
    H_N,
    H_UD_STATUS,
    Q_KAPPA,
    X_XHAT,
    Fields,
)
from ftf_mj.plant import regressor_agents

Regressor = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: One follower's controller state in ``act``: the estimator's, then kappa, eps_hat, theta_hat.
FORMATION_STATE = Fields(*ESTIMATOR_STATE, ("kappa", ()), ("eps_hat", (2,)), ("theta_hat", (2,)))
#: One follower's signal row.
FORMATION_SIGNALS = Fields(("nussbaum", ()), ("z1", (2,)), ("z2_tilde", (2,)), ("u_bar", (2,)))
#: Where the kernel finds them: offsets in the act block (after the estimator's X_*) and in the
#: signal row.
X_KAPPA, X_EPS_HAT, X_THETA_HAT = (FORMATION_STATE.offsets[k][0]
                                   for k in ("kappa", "eps_hat", "theta_hat"))
SIG_NUSSBAUM, SIG_Z1, SIG_Z2, SIG_U_BAR = (FORMATION_SIGNALS.offsets[k][0]
                                           for k in ("nussbaum", "z1", "z2_tilde", "u_bar"))
#: The law section of the parameter block: Eq. (Controller)'s gains, then N(kappa)'s row.
(L_K1, L_K2, L_K_KAPPA, L_GAMMA_EPS, L_GAMMA_THETA, L_DELTA0, L_DELTA_DECAY, L_FEEDFORWARD,
 L_NUSSBAUM, L_NUSSBAUM_SCALE, L_KAPPA_MAX, L_NUSSBAUM_OFFSET) = range(12)


class FormationController:
    """Eq. (Controller) with the estimator (E0)-(Fb), for all N followers; m = 2.

    ``theta_hat0``, ``eps_hat0``, ``kappa0`` are the adaptive states at t = 0 (scalars or
    arrays broadcastable to (N, r), (N, n), (N,)); ``xhat0`` the estimator's (None = 0).
    """

    name = "paper"
    order = 2

    def __init__(self, graph: CommGraph, estimator_gains: EstimatorGains,
                 formation_gains: FormationGains, offsets: np.ndarray, regressor: Regressor,
                 *, theta_hat0: float | np.ndarray = 0.0, eps_hat0: float | np.ndarray = 0.0,
                 kappa0: float | np.ndarray = 0.0, xhat0: np.ndarray | None = None):
        offsets = np.asarray(offsets, dtype=float)
        n_agents = graph.n_followers
        if offsets.ndim != 2 or offsets.shape[0] != n_agents:
            raise ConfigError(f"formation offsets must have shape (N = {n_agents}, n), got "
                              f"{offsets.shape}")
        self.graph = graph
        self.gains = formation_gains
        self.offsets = offsets
        self.dim = offsets.shape[1]
        self.regressor = regressor
        self.estimator = LeaderEstimator(graph, estimator_gains, self.order, self.dim)
        self.nussbaum = get_nussbaum(formation_gains.nussbaum, formation_gains.nussbaum_scale)
        self.theta_hat0 = np.asarray(theta_hat0, dtype=float)
        self.eps_hat0 = np.asarray(eps_hat0, dtype=float)
        self.kappa0 = np.asarray(kappa0, dtype=float)
        self.xhat0 = xhat0
        # the gains as 0-d float64 arrays: the same products, cheaper for numpy than floats
        g = formation_gains
        self._k = {name: np.array(value, dtype=float) for name, value in (
            ("k1", g.k1), ("minus_k1", -g.k1), ("k2", g.k2), ("k_kappa", g.k_kappa),
            ("gamma_eps", g.gamma_eps), ("gamma_theta", g.gamma_theta),
            ("delta0_squared", g.delta0 ** 2))}

    def initial_state(self, obs: Observation) -> State:
        """Estimator state (xhat, eta, xi, rho) plus kappa, eps_hat, theta_hat at t = 0."""
        batch = np.shape(obs.position)[:-2]
        n_agents = self.graph.n_followers
        r = np.shape(self.regressor(np.asarray(obs.position), np.asarray(obs.velocity)))[-2]
        try:
            estimate = self.estimator.initial_state(self.xhat0)
            state = {"xhat": order_major(np.broadcast_to(
                estimate["xhat"], batch + (n_agents, self.order, self.dim)))}
            for key in ("eta", "xi", "rho"):
                state[key] = np.broadcast_to(estimate[key], batch + (n_agents, self.dim)).copy()
            state["kappa"] = np.broadcast_to(self.kappa0, batch + (n_agents,)).copy()
            state["eps_hat"] = np.broadcast_to(self.eps_hat0, batch + (n_agents, self.dim)).copy()
            state["theta_hat"] = np.broadcast_to(self.theta_hat0, batch + (n_agents, r)).copy()
        except ValueError as exc:
            raise ConfigError(f"FormationController initial adaptive values: {exc}") from None
        self.nussbaum.check(state["kappa"])
        return state

    def __call__(self, obs: Observation, state: State) -> tuple[np.ndarray, State, State]:
        return self.control(obs, state, self.estimator.derivative(state, obs.leader, obs.t))

    def control(self, obs: Observation, state: State, dstate: State
                ) -> tuple[np.ndarray, State, State]:
        """The law on the estimator's derivative ``dstate`` (of these rows; a mixed team's
        estimator runs over its whole graph, ``ftf_mj.controllers.mixed``)."""
        g, k = self.gains, self._k
        y = np.asarray(obs.position, dtype=float)
        v = np.asarray(obs.velocity, dtype=float)
        xhat, dxhat = state["xhat"], dstate["xhat"]
        kappa, eps_hat, theta_hat = state["kappa"], state["eps_hat"], state["theta_hat"]

        z1 = y - xhat[..., 0, :] - self.offsets  # (S1)
        z2_tilde = (v - xhat[..., 1, :]) + k["k1"] * z1  # (S2): z~_2 = z_2 - z*_2, z*_2 = -k1 z~_1
        dz2_star = k["minus_k1"] * (v - dxhat[..., 0, :])  # (S4), local information only
        f = self.regressor(y, v)  # (..., N, r, n)
        if g.delta_decay == 0:
            delta_squared = k["delta0_squared"]
        else:
            delta_squared = (g.delta0 * np.exp(-g.delta_decay * obs.t)) ** 2
        z_delta = z2_tilde / np.sqrt(z2_tilde ** 2 + delta_squared)  # (S13)
        drift = (f * theta_hat[..., :, None]).sum(axis=-2)  # f^T theta_hat
        u_bar = k["k2"] * z2_tilde + z1 - dz2_star + drift + z_delta * eps_hat  # (S12)
        if g.feedforward:  # deviation: local reference acceleration, see the module docstring
            u_bar = u_bar - dxhat[..., 1, :]
        try:
            nussbaum = self.nussbaum(kappa)  # (S11)
        except Divergence as exc:
            raise exc.at(obs.t) from None
        u = nussbaum[..., None] * u_bar
        if np.count_nonzero(np.isfinite(u)) != u.size:  # any non-finite (cheaper than all())
            agent = int(np.argwhere(~np.isfinite(u))[0][-2]) + 1
            raise Divergence("commanded input u = N(kappa) u_bar is not finite", t=obs.t,
                             agent=agent, quantity="u")
        dstate["eps_hat"] = k["gamma_eps"] * z_delta * z2_tilde  # (S13)
        dstate["kappa"] = k["k_kappa"] * (z2_tilde * u_bar).sum(axis=-1)  # (S14)
        dstate["theta_hat"] = k["gamma_theta"] * (f * z2_tilde[..., None, :]).sum(axis=-1)  # (S14)
        signals = {"nussbaum": nussbaum, "z1": z1, "z2_tilde": z2_tilde, "u_bar": u_bar}
        return u, dstate, signals


def formation_row(g: FormationGains) -> tuple[float, ...]:
    """The gains' part of the law section (``L_K1`` .. ``L_FEEDFORWARD``)."""
    return (g.k1, g.k2, g.k_kappa, g.gamma_eps, g.gamma_theta, g.delta0, g.delta_decay,
            float(g.feedforward))


def formation_gains(law: FormationController) -> tuple[float, ...]:
    """The law section of the parameter block (``L_*``): the gains, then N(kappa)'s row."""
    return formation_row(law.gains) + compiled_row(law.nussbaum)


def paper_formation(scenario, graph) -> FormationController:
    """Feng & Hu, Example A: finite-time leader estimator + Nussbaum formation law."""
    init = scenario.initial
    xhat0 = None
    if init.estimate == "own":
        xhat0 = np.stack([np.asarray(init.positions, float) - np.asarray(scenario.plant.offsets),
                          np.asarray(init.velocities, float)], axis=-2)
    return FormationController(graph, scenario.estimator, scenario.gains,
                               np.asarray(scenario.plant.offsets), regressor_agents,
                               theta_hat0=init.theta_hat, eps_hat0=init.eps_hat,
                               kappa0=init.kappa, xhat0=xhat0)


__all__ = ["FORMATION_SIGNALS", "FORMATION_STATE", "PAPER_FORMATION", "FormationController",
           "formation_gains", "formation_kernel", "formation_row", "paper_formation"]


# -- the compiled twin (ftf_mj.native: runs inside MuJoCo; tests/test_native.py checks it) --

@jit
def formation_kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud):
    """Eq. (Controller), m = 2, for every follower: u (N, 2), d/dt of kappa, eps_hat, theta_hat
    (``q``, ``qd``: unused, the point masses' joints are their outputs)."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    law = int(P[H_LAW])
    k1, k2, k_kappa = P[law + L_K1], P[law + L_K2], P[law + L_K_KAPPA]
    gamma_eps, gamma_theta = P[law + L_GAMMA_EPS], P[law + L_GAMMA_THETA]
    delta0, decay = P[law + L_DELTA0], P[law + L_DELTA_DECAY]
    feedforward = P[law + L_FEEDFORWARD] != 0.0
    status = int(P[H_UD_STATUS])
    if decay == 0.0:
        delta_sq = delta0 ** 2
    else:
        delta_sq = (delta0 * math.exp(-decay * t)) ** 2
    for i in range(n):
        row = agent0 + i * width
        base = int(P[row + A_ACT])
        kappa = act[base + X_KAPPA]
        if not abs(kappa) <= P[law + L_KAPPA_MAX]:
            diverge(ud, status, t, i, Q_KAPPA, kappa)
        # (S11)
        nu = nussbaum_kernel(P[law + L_NUSSBAUM], P[law + L_NUSSBAUM_SCALE],
                             P[law + L_NUSSBAUM_OFFSET], kappa)
        y0, y1 = position[i, 0], position[i, 1]
        v0, v1 = velocity[i, 0], velocity[i, 1]
        th0, th1 = act[base + X_THETA_HAT], act[base + X_THETA_HAT + 1]
        # f = [[-sin y1, v2], [v1, -y2]] (rows: parameters); drift = f^T theta_hat
        f00, f01, f10, f11 = -math.sin(y0), v1, v0, -y1
        drift0 = f00 * th0 + f10 * th1
        drift1 = f01 * th0 + f11 * th1
        dkappa = 0.0
        for d in range(2):
            z1 = position[i, d] - act[base + X_XHAT + d] - P[row + A_OFFSET0 + d]  # (S1)
            z2 = (velocity[i, d] - act[base + X_XHAT + 2 + d]) + k1 * z1  # (S2)
            dz2_star = -k1 * (velocity[i, d] - dstate[i, X_XHAT + d])  # (S4)
            z_delta = z2 / math.sqrt(z2 ** 2 + delta_sq)  # (S13)
            drift = drift0 if d == 0 else drift1
            ub = k2 * z2 + z1 - dz2_star + drift + z_delta * act[base + X_EPS_HAT + d]  # (S12)
            if feedforward:
                ub = ub - dstate[i, X_XHAT + 2 + d]
            u[i, d] = nu * ub  # (S11)
            dstate[i, X_EPS_HAT + d] = gamma_eps * z_delta * z2  # (S13)
            dkappa += z2 * ub
            signals[i, SIG_Z1 + d], signals[i, SIG_Z2 + d], signals[i, SIG_U_BAR + d] = z1, z2, ub
        z2_0, z2_1 = signals[i, SIG_Z2], signals[i, SIG_Z2 + 1]
        dstate[i, X_KAPPA] = k_kappa * dkappa  # (S14)
        dstate[i, X_THETA_HAT] = gamma_theta * (f00 * z2_0 + f01 * z2_1)  # (S14)
        dstate[i, X_THETA_HAT + 1] = gamma_theta * (f10 * z2_0 + f11 * z2_1)
        signals[i, SIG_NUSSBAUM] = nu


PAPER_FORMATION = register_native_law(NativeLaw(
    name=AGENTS.law, domain=AGENTS, reference=FormationController, state=FORMATION_STATE,
    signals=FORMATION_SIGNALS, kernel=formation_kernel, gains=formation_gains,
    description=(paper_formation.__doc__ or "").splitlines()[0]), build=paper_formation)
