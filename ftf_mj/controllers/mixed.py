"""The heterogeneous team's law: one distributed estimator, each follower its own kind's law.

A mixed team (``ftf_mj.domains.mixed``, docs/mixed.md) has arms (rows ``rows[ARMS]``) and point
masses (rows ``rows[AGENTS]``). Both of the paper's laws are built on the same estimator,
(E0)-(Fb) = (EEstimator) with m = 2, n = 2 (x_hat_{i,1}, x_hat_{i,2}, eta_i, xi_i, rho_i), so
the team runs *one* ``LeaderEstimator`` over its whole graph (an arm may hear a point mass's
estimate and the other way round) and hands every follower its own rows of the estimate and of
its derivative:

    arms:         chi_i = x_hat_{i,1}, vartheta_i = x_hat_{i,2}  -> (SlidingError)-(AdaptiveLawZ2)
    point masses: x_hat_{i,1}, x_hat_{i,2} (+ Delta_i)           -> (S1)-(S14)

through ``TaskSpaceController.control`` and ``FormationController.control``, which are the two
laws without their own estimator call. The state and signal dicts are the union of the two
kinds' keys (``ftf_mj.native.mixed_layout``: zero where a kind has no such entry), so the
runner integrates and records them as any other law's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ftf_mj.config import EstimatorGains
from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.estimator import STATE_KEYS, LeaderEstimator
from ftf_mj.errors import Divergence
from ftf_mj.graph import CommGraph
from ftf_mj.native.layout import AGENTS, ARMS, SIGNAL_FIELDS
from ftf_mj.native.mixed_layout import SIGNALS, STATE, merge, split

_TRAILING = {"xhat": 2, "eta": 1, "xi": 1, "rho": 1}  # axes after the follower axis


@dataclass(frozen=True)
class KindRows:
    """The graph a kind's own law is built with: only its size counts, because the law's own
    estimator is never run (``control`` gets the team estimator's rows)."""

    n_followers: int
    adjacency: np.ndarray = field(init=False)
    pinning: np.ndarray = field(init=False)
    schedule: None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "adjacency", np.zeros((self.n_followers,) * 2))
        object.__setattr__(self, "pinning", np.zeros(self.n_followers))


def _take(value: np.ndarray, rows: np.ndarray, trailing: int) -> np.ndarray:
    value = np.asarray(value)
    return value[(slice(None),) * (value.ndim - 1 - trailing) + (rows,)]


def _rows_of(obs: Observation, rows: np.ndarray) -> Observation:
    return Observation(obs.t, _take(obs.position, rows, 1), _take(obs.velocity, rows, 1),
                       _take(obs.leader, rows, 2), np.asarray(obs.pinning)[rows],
                       None if obs.q is None else _take(obs.q, rows, 1),
                       None if obs.qdot is None else _take(obs.qdot, rows, 1))


class MixedController:
    """One ``LeaderEstimator`` over ``graph`` and the kinds' laws on their rows.

    ``arms``: a ``TaskSpaceController`` for the rows ``arm_rows``; ``agents``: a
    ``FormationController`` for ``agent_rows`` (each built for its rows alone, ``KindRows``).
    """

    name = "paper"
    native = True  # ftf_mj.native compiles exactly this class's arithmetic (a subclass must
    #                declare it again to run compiled: its overrides are not in the kernel)

    def __init__(self, graph: CommGraph, estimator_gains: EstimatorGains, arms, agents,
                 arm_rows, agent_rows):
        self.graph = graph
        self.estimator = LeaderEstimator(graph, estimator_gains, order=2, dim=2)
        self.arms, self.agents = arms, agents
        self.rows = {ARMS: np.asarray(arm_rows, dtype=int),
                     AGENTS: np.asarray(agent_rows, dtype=int)}
        codes = np.zeros(graph.n_followers, dtype=int)
        for code, rows in self.rows.items():
            codes[rows] = code
        self.codes = tuple(int(c) for c in codes)  # the per-row domain codes

    def law_of(self, agent: int):
        """The law of follower ``agent`` (1-based): its kind's controller."""
        return self.arms if agent - 1 in self.rows[ARMS] else self.agents

    def _laws(self):
        return ((ARMS, self.arms), (AGENTS, self.agents))

    def initial_state(self, obs: Observation) -> State:
        """Each kind's own initial state (its estimator rows included), merged."""
        parts = [(self.rows[code], law.initial_state(_rows_of(obs, self.rows[code])))
                 for code, law in self._laws()]
        return merge(parts, self.graph.n_followers, STATE)

    def __call__(self, obs: Observation, state: State) -> tuple[np.ndarray, State, State]:
        # one estimator over the whole team (EEstimator) = (E0)-(Fb)
        dest = self.estimator.derivative({k: state[k] for k in STATE_KEYS}, obs.leader, obs.t)
        n = self.graph.n_followers
        u = np.zeros(np.shape(obs.position)[:-2] + (n, 2))
        dparts, sparts = [], []
        for code, law in self._laws():
            rows = self.rows[code]
            own = {k: _take(v, rows, _TRAILING[k]).copy() for k, v in dest.items()}
            try:
                u_k, d_k, s_k = law.control(_rows_of(obs, rows), split(state, rows, code), own)
            except Divergence as exc:  # the kind's row -> the team's follower number
                agent = None if exc.agent is None else int(rows[exc.agent - 1]) + 1
                raise Divergence(exc.cause, t=exc.t, agent=agent, quantity=exc.quantity
                                 ) from None
            u[..., rows, :] = u_k
            dparts.append((rows, d_k))
            sparts.append((rows, {k: s_k[k] for k in SIGNAL_FIELDS[code]}))
        return u, merge(dparts, n, STATE), merge(sparts, n, SIGNALS)


__all__ = ["KindRows", "MixedController"]
