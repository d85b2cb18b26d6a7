"""Distributed finite-time leader estimator, Eqs. (E0), (Ea), (Eb), (Fa), (Fb), Section III-A.

The same law with order m = 2 is the task-space estimator (EEstimator) of Section IV: there
chi_i = xhat_{i,1}, vartheta_i = xhat_{i,2}, and eta_i estimates xdd_d. One implementation
serves both. For every follower i (rows of the arrays) and k = 1..m-1:

    xhat_{i,k}' = xhat_{i,k+1} + kappa_k sig^gamma(e_{i,k})                          (E0)
    xhat_{i,m}' = eta_i        + kappa_m sig^beta (e_{i,m})                          (Ea)
    eta_i'      = kappa_eta [sig^alpha(e^eta_i) + sgn(e^eta_i)]                      (Eb)
    rho_i'      = kappa_rho a_i0 sgn(x_{0,m} - xi_i),                rho_i(0) = 0    (Fb)
    xi_i'       = rho_i + kappa_xi a_i0 sig^(1/2)(x_{0,m} - xi_i),   xi_i(0)  = 0    (Fa)

    e_{i,k}  = sum_j a_ij (xhat_{j,k} - xhat_{i,k}) + a_i0 (x_{0,k} - xhat_{i,k})
    e^eta_i  = sum_j a_ij (eta_j - eta_i) + a_i0 (rho_i - eta_i)

The exponent is gamma for k < m and beta for k = m, as (E0)/(Ea) print (ERRATA: the proof's
estimated error uses gamma for every k). Leader terms are masked with ``pinning > 0``, so an
unpinned agent's derivative never depends on its (zero) leader row.

Symbols (paper -> code):

    xhat_{i,k}     state["xhat"][..., i, k-1, :]   estimate of the leader state x_{0,k}
    eta_i          state["eta"]                    estimate of x_{0,m}' (the leader's input)
    rho_i, xi_i    state["rho"], state["xi"]       super-twisting differentiator of x_{0,m}
    kappa_k        gains.kappa[k-1]                (kappa_{ki}; k = m multiplies sig^beta)
    kappa_eta, kappa_xi, kappa_rho                 gains of (Eb), (Fa), (Fb)
    alpha, beta, gamma                             exponents in (0.5, 1)
    a_ij, a_i0     graph.adjacency, graph.pinning
"""

from __future__ import annotations

import numpy as np

from ftf_mj.config import EstimatorGains
from ftf_mj.controllers.base import State
from ftf_mj.errors import ConfigError
from ftf_mj.graph import CommGraph

STATE_KEYS = ("xhat", "eta", "xi", "rho")


def sig(x: np.ndarray, a: float) -> np.ndarray:
    """sig^a(x) = sgn(x) |x|^a, elementwise (Section II-A)."""
    return np.sign(x) * np.abs(x) ** a


def sgn(x: np.ndarray) -> np.ndarray:
    """Signum, elementwise, with sgn(0) = 0."""
    return np.sign(x)


class LeaderEstimator:
    """Estimator of the leader state (x_{0,1}, ..., x_{0,m}) for all N followers at once.

    Stateless: ``initial_state`` builds the state, ``derivative`` maps (state, leader) to its
    time derivative. Arrays carry any leading batch axes in front of the agent axis N.
    """

    def __init__(self, graph: CommGraph, gains: EstimatorGains, order: int, dim: int):
        if not isinstance(order, (int, np.integer)) or order < 2:
            raise ConfigError(f"LeaderEstimator order m must be an integer >= 2 (m = 1 has no "
                              f"eta cascade), got {order!r}")
        if not isinstance(dim, (int, np.integer)) or dim < 1:
            raise ConfigError(f"LeaderEstimator dim n must be a positive integer, got {dim!r}")
        if len(gains.kappa) != order:
            raise ConfigError(f"EstimatorGains.kappa has {len(gains.kappa)} entries; order "
                              f"m = {order} needs one per state (kappa_1..kappa_m)")
        self.graph = graph
        self.gains = gains
        self.order = int(order)
        self.dim = int(dim)
        n = graph.n_followers
        self._A = np.asarray(graph.adjacency)
        self._degree = self._A.sum(axis=1)[:, None]  # (N, 1): d_ii
        self._pinning = np.asarray(graph.pinning)[:, None]  # (N, 1): a_i0
        self._pinned = self._pinning > 0
        self._kappa = np.asarray(gains.kappa)[:, None]  # (m, 1)
        # exponent per order: gamma for k < m, beta for k = m, as (E0) and (Ea) print
        self._exponent = np.array([gains.gamma] * (order - 1) + [gains.beta])[:, None]
        self._shape = (n, self.order, self.dim)

    @property
    def n_followers(self) -> int:
        return self.graph.n_followers

    def initial_state(self, xhat0: np.ndarray | None = None) -> State:
        """State at t = 0: xi(0) = rho(0) = 0, eta(0) = 0; xhat(0) = ``xhat0`` or 0.

        ``xhat0`` may be (..., N, m, n), or (..., N, n) for the first order only (e.g. an arm's
        own tip position); the remaining orders start at 0.
        """
        n, m, d = self._shape
        if xhat0 is None:
            xhat = np.zeros(self._shape)
        else:
            xhat0 = np.asarray(xhat0, dtype=float)
            if xhat0.shape[-2:] == (n, d):
                xhat = np.zeros(xhat0.shape[:-2] + self._shape)
                xhat[..., 0, :] = xhat0
            elif xhat0.shape[-3:] == self._shape:
                xhat = xhat0.copy()
            else:
                raise ConfigError(f"xhat0 must have shape (..., {n}, {m}, {d}) or "
                                  f"(..., {n}, {d}), got {xhat0.shape}")
        batch = xhat.shape[:-3]
        zeros = np.zeros(batch + (n, d))
        return {"xhat": xhat, "eta": zeros.copy(), "xi": zeros.copy(), "rho": zeros.copy()}

    def _disagreement(self, own: np.ndarray, target: np.ndarray) -> np.ndarray:
        """sum_j a_ij (own_j - own_i) + a_i0 (target_i - own_i); own, target (..., N, X).

        ``target`` enters only through rows with a_i0 > 0 (masked, never multiplied by 0, so a
        NaN in an unpinned leader row cannot leak).
        """
        local = self._A @ own - self._degree * own
        leader_term = np.where(self._pinned, self._pinning * (target - own), 0.0)
        return local + leader_term

    def derivative(self, state: State, leader: np.ndarray) -> State:
        """Time derivative of every state entry (same keys and shapes as ``state``).

        ``leader``: (..., N, m, n), the leader state x_{0,1..m} seen by each follower (rows
        with a_i0 = 0 are ignored). ``dstate["xhat"]`` is also the derivative of the local
        reference, which the controllers reuse.
        """
        g = self.gains
        xhat, eta, xi, rho = (np.asarray(state[k], dtype=float) for k in STATE_KEYS)
        leader = np.asarray(leader, dtype=float)
        n, m, d = self._shape
        if xhat.shape[-3:] != self._shape or leader.shape[-3:] != self._shape:
            raise ConfigError(f"estimator expects xhat and leader of shape (..., {n}, {m}, {d}),"
                              f" got {xhat.shape} and {leader.shape}")
        batch = np.broadcast_shapes(xhat.shape[:-3], leader.shape[:-3])
        xhat = np.broadcast_to(xhat, batch + self._shape)
        leader = np.broadcast_to(leader, batch + self._shape)
        # consensus errors of all orders at once: flatten (m, n) -> m*n columns for A @ x
        e_x = self._disagreement(xhat.reshape(batch + (n, m * d)),
                                 leader.reshape(batch + (n, m * d))).reshape(batch + self._shape)
        drive = np.concatenate([xhat[..., 1:, :], eta[..., None, :]], axis=-2)
        dxhat = drive + self._kappa * sig(e_x, self._exponent)  # (E0), (Ea)
        e_eta = self._disagreement(eta, rho)
        deta = g.kappa_eta * (sig(e_eta, g.alpha) + sgn(e_eta))  # (Eb)
        leader_m = leader[..., m - 1, :]
        err = np.where(self._pinned, leader_m - xi, 0.0)
        drho = g.kappa_rho * self._pinning * sgn(err)  # (Fb)
        dxi = rho + g.kappa_xi * self._pinning * sig(err, 0.5)  # (Fa)
        return {"xhat": dxhat, "eta": deta, "xi": dxi, "rho": drho}


__all__ = ["LeaderEstimator", "sig", "sgn", "STATE_KEYS"]
