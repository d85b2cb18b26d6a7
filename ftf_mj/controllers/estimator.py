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

The exponent is gamma for k < m and beta for k = m, as (E0)/(Ea) print (the proof's estimated error
uses gamma for every k, a slip; docs/deviations.md). Leader terms are masked with ``pinning > 0``,
so an unpinned agent's derivative never depends on its (zero) leader row.

Symbols (paper -> code):

    xhat_{i,k}     state["xhat"][..., i, k-1, :]   estimate of the leader state x_{0,k}
    eta_i          state["eta"]                    estimate of x_{0,m}' (the leader's input)
    rho_i, xi_i    state["rho"], state["xi"]       super-twisting differentiator of x_{0,m}
    kappa_k        gains.kappa[k-1]                (kappa_{ki}; k = m multiplies sig^beta)
    kappa_eta, kappa_xi, kappa_rho                 gains of (Eb), (Fa), (Fb)
    alpha, beta, gamma                             exponents in (0.5, 1)
    a_ij, a_i0     graph.adjacency, graph.pinning (with communication faults: a_ij(t), a_i0(t) of
                   the interval of ``graph.schedule`` containing t, ``ftf_mj.comm``)

Communication faults (docs/communication.md): with a schedule, ``derivative(state, leader, t)``
uses the interval's graph, and a follower j with an active stale hold contributes its held
broadcast b_j = (xhat_j, eta_j)(t_k) instead of its state to its neighbours' sums
sum_j a_ij(t) (b_j - own_i) (``broadcast``; the compiled law keeps the held values in
userdata, refreshed at the first physics step at or after every t_k = start + k tau).

The compiled twin is ``ftf_mj.native.estimator`` (the engine runs it before every compiled law).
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


def order_major(xhat: np.ndarray) -> np.ndarray:
    """A copy of ``xhat`` (..., N, m, n) stored order by order (the order axis outermost in
    memory), so that every ``xhat[..., k, :]`` is contiguous.

    ``derivative`` returns ``dstate["xhat"]`` in this layout and numpy's elementwise ops keep
    it, so an estimate that starts order-major stays so under the loop's Euler update. The
    layout only changes speed (numpy is about 3x slower on strided operands), never values.
    """
    ndim = xhat.ndim
    blocks = np.ascontiguousarray(np.moveaxis(xhat, -2, 0), dtype=float)
    return blocks.transpose(*range(1, ndim - 1), 0, ndim - 1)


class LeaderEstimator:
    """Estimator of the leader state (x_{0,1}, ..., x_{0,m}) for all N followers at once.

    Stateless: ``initial_state`` builds the state, ``derivative`` maps (state, leader) to its
    time derivative. Arrays carry any leading batch axes in front of the agent axis N; so may
    the graph (a stack of G graphs, ``adjacency`` (G, N, N) and ``pinning`` (G, N), for a batch
    of G simulations with different graphs).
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
        self.order = m = int(order)
        self.dim = d = int(dim)
        self._shape = (graph.n_followers, m, d)
        self._A = np.asarray(graph.adjacency, dtype=float)  # (..., N, N): a_ij
        self._degree = self._A.sum(axis=-1)[..., None]  # (..., N, 1): d_ii
        self._pinning = np.asarray(graph.pinning, dtype=float)[..., None]  # (..., N, 1): a_i0
        self._pinned = self._pinning > 0
        self._graph_batch = self._A.shape[:-2]
        # one (a_ij, d_ii, a_i0, a_i0 > 0) per interval of the communication schedule (one
        # entry, the graph's own, without one)
        self.schedule = getattr(graph, "schedule", None)  # a stack of graphs has none
        self._topologies = [(self._A, self._degree, self._pinning, self._pinned)]
        if self.schedule is not None:
            self._topologies = []
            for A, b in zip(self.schedule.adjacency, self.schedule.pinning):
                A = np.asarray(A, dtype=float)
                pinning = np.asarray(b, dtype=float)[..., None]
                self._topologies.append((A, A.sum(axis=-1)[..., None], pinning, pinning > 0))
        # One call works on m + 2 blocks of shape (..., N, n): own = [xhat_1 .. xhat_m, eta, xi]
        # against target = [x_{0,1} .. x_{0,m}, rho, x_{0,m}]. The first m + 1 blocks are
        # consensus errors (e_{i,k}, e^eta_i), the last is the error x_{0,m} - xi_i of (Fa),
        # (Fb), which has no neighbour terms and leader weight 1 instead of a_i0. The block
        # axis leads, so that a block is one contiguous piece, and the per-block constants are
        # expanded to the full shape once per batch shape (``_constants``): numpy is about 3x
        # slower on strided or broadcast operands than on equal-shaped contiguous ones.
        self._blocks = m + 1  # consensus blocks
        # exponent per block: gamma for k < m, beta for k = m, as (E0) and (Ea) print; alpha
        # for (Eb). The 1/2 of (Fa) stays a square root (what ``x ** 0.5`` computes).
        self._exponent = [gains.gamma] * (m - 1) + [gains.beta, gains.alpha]
        self._cache: dict[tuple[int, ...], dict[str, np.ndarray]] = {}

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
        return {"xhat": order_major(xhat), "eta": zeros.copy(), "xi": zeros.copy(),
                "rho": zeros.copy()}

    def _inputs(self, state: State, leader: np.ndarray) -> tuple[np.ndarray, ...]:
        """(xhat, eta, xi, rho, leader) as float arrays with one common batch shape."""
        xhat = np.asarray(state["xhat"], dtype=float)
        eta = np.asarray(state["eta"], dtype=float)
        xi = np.asarray(state["xi"], dtype=float)
        rho = np.asarray(state["rho"], dtype=float)
        leader = np.asarray(leader, dtype=float)
        batch = xhat.shape[:-3]
        rows = batch + self._shape[::2]  # (..., N, n)
        if (xhat.shape[-3:] == self._shape and leader.shape == xhat.shape
                and eta.shape == xi.shape == rho.shape == rows
                and self._graph_batch in ((), batch)):
            return xhat, eta, xi, rho, leader  # the usual case: nothing to broadcast
        n, m, d = self._shape
        if xhat.shape[-3:] != self._shape or leader.shape[-3:] != self._shape:
            raise ConfigError(f"estimator expects xhat and leader of shape (..., {n}, {m}, {d}),"
                              f" got {xhat.shape} and {leader.shape}")
        batch = np.broadcast_shapes(xhat.shape[:-3], leader.shape[:-3], eta.shape[:-2],
                                    xi.shape[:-2], rho.shape[:-2], self._graph_batch)
        return (np.broadcast_to(xhat, batch + self._shape),
                *(np.broadcast_to(v, batch + (n, d)) for v in (eta, xi, rho)),
                np.broadcast_to(leader, batch + self._shape))

    def _constants(self, batch: tuple[int, ...], k: int = 0) -> dict[str, np.ndarray]:
        """Gains and graph weights (of interval ``k``) expanded to the block shapes of a call
        with these batch axes (built on first use and kept in ``_cache``: they depend on
        nothing else)."""
        g, m, c = self.gains, self.order, self._blocks
        A, degree, pinning, pinned = self._topologies[k]
        rows = batch + (self.graph.n_followers, self.dim)  # (..., N, n)
        pinning = np.broadcast_to(pinning, rows)
        ndim = len(batch)
        const = {
            "axes": (ndim + 1, *range(ndim + 1), ndim + 2),  # (..., N, m, n) -> (m, ..., N, n)
            "inverse": (*range(1, ndim + 2), 0, ndim + 2),  # and back
            "A": A,
            "pinned": np.broadcast_to(pinned, (m + 2,) + rows).copy(),
            "weight": np.stack([pinning] * c + [np.ones(rows)]),  # a_i0, and 1 for (Fa)/(Fb)
            "degree": np.stack([np.broadcast_to(degree, rows)] * c),
            "exponent": np.stack([np.full(rows, a) for a in self._exponent]),
            "kappa": np.stack([np.full(rows, k) for k in g.kappa]),  # kappa_k
            "kappa_eta": np.array(g.kappa_eta, dtype=float),  # 0-d: cheaper than a float
            "kappa_xi": g.kappa_xi * pinning,  # kappa_xi a_i0 of (Fa)
            "kappa_rho": g.kappa_rho * pinning,  # kappa_rho a_i0 of (Fb)
        }
        self._cache[(batch, k)] = const
        return const

    def _interval(self, t: float | None, broadcast: State | None) -> int:
        """The schedule's interval at t (0 without a schedule); checks what t needs."""
        schedule = self.schedule
        if schedule is None:
            return 0
        if t is None:
            if len(schedule.intervals) > 1 or schedule.stale:
                raise ConfigError("LeaderEstimator.derivative needs the time t: the graph has "
                                  "a communication-fault schedule")
            return 0
        if broadcast is None and schedule.stale_rows(t):
            raise ConfigError(f"a stale broadcast is active at t = {t:g} s: pass the held "
                              f"values (broadcast=...); the numpy law does not keep them "
                              f"(run stale faults with sim.law = 'native')")
        return schedule.index(t)

    def derivative(self, state: State, leader: np.ndarray, t: float | None = None,
                   broadcast: State | None = None) -> State:
        """Time derivative of every state entry (same keys and shapes as ``state``).

        ``leader``: (..., N, m, n), the leader state x_{0,1..m} seen by each follower (rows
        with a_i0 = 0 are ignored). ``dstate["xhat"]`` is also the derivative of the local
        reference, which the controllers reuse. ``t``: the time (needed with a
        communication-fault schedule: the graph of its interval); ``broadcast``: the (xhat,
        eta) each follower's neighbours receive (default: the state itself;
        ``CommSchedule.broadcast`` builds it for stale holds).
        """
        xhat, eta, xi, rho, leader = self._inputs(state, leader)
        k = self._interval(t, broadcast)
        const = self._cache.get((xhat.shape[:-3], k)) or self._constants(xhat.shape[:-3], k)
        m, c = self.order, self._blocks
        axes = const["axes"]
        by_order = leader.transpose(axes)  # (m, ..., N, n): x_{0,k}
        own = np.concatenate((xhat.transpose(axes), eta[None], xi[None]))
        target = np.concatenate((by_order, rho[None], by_order[m - 1:]))
        # leader terms a_i0 (target_i - own_i), only in rows with a_i0 > 0 (masked, never
        # multiplied by 0, so a NaN in an unpinned leader row cannot leak)
        e = np.zeros(own.shape)
        np.multiply(const["weight"], target - own, out=e, where=const["pinned"])
        # + sum_j a_ij (own_j - own_i): e_{i,k} and e^eta_i
        mine = own[:c]
        if broadcast is None:
            local = const["A"] @ mine
        else:  # the neighbours' broadcasts b_j in place of their states
            sent = np.concatenate((np.asarray(broadcast["xhat"], dtype=float).transpose(axes),
                                   np.asarray(broadcast["eta"], dtype=float)[None]))
            local = const["A"] @ sent
        local -= const["degree"] * mine
        e[:c] += local
        # sig^a(e) = sgn(e) |e|^a of every block at once (a: gamma, beta, alpha, 1/2)
        sign = np.sign(e)
        magnitude = np.abs(e)
        power = np.empty(e.shape)
        np.power(magnitude[:c], const["exponent"], out=power[:c])
        np.sqrt(magnitude[c], out=power[c])
        s = sign * power
        # (E0), (Ea): xhat_{i,k}' = xhat_{i,k+1} (eta_i for k = m) + kappa_k sig(e_{i,k}),
        # returned order-major (see ``order_major``)
        dxhat = own[1:c] + const["kappa"] * s[:m]
        deta = const["kappa_eta"] * (s[m] + sign[m])  # (Eb)
        drho = const["kappa_rho"] * sign[c]  # (Fb)
        dxi = rho + const["kappa_xi"] * s[c]  # (Fa)
        return {"xhat": dxhat.transpose(const["inverse"]), "eta": deta, "xi": dxi, "rho": drho}


__all__ = ["STATE_KEYS", "LeaderEstimator", "order_major", "sgn", "sig"]
