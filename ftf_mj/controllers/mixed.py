"""The heterogeneous team's law: one distributed estimator, each follower its own kind's law.

A mixed team (``ftf_mj.domains.mixed``, docs/mixed.md) has two parts: arms (rows ``rows[0]``)
and point masses (rows ``rows[1]``). Both of the paper's laws are built on the same estimator,
(E0)-(Fb) = (EEstimator) with m = 2, n = 2 (x_hat_{i,1}, x_hat_{i,2}, eta_i, xi_i, rho_i), so
the team runs *one* ``LeaderEstimator`` over its whole graph (an arm may hear a point mass's
estimate and the other way round) and hands every follower its own rows of the estimate and of
its derivative:

    arms:         chi_i = x_hat_{i,1}, vartheta_i = x_hat_{i,2}  -> (SlidingError)-(AdaptiveLawZ2)
    point masses: x_hat_{i,1}, x_hat_{i,2} (+ Delta_i)           -> (S1)-(S14)

through ``TaskSpaceController.control`` and ``FormationController.control``, which are the two
laws without their own estimator call. The state and signal dicts are the union of the two
parts' keys (``ftf_mj.native.team``: zero where a part has no such entry), so the runner
integrates and records them as any other law's.

Compiled (``PAPER_MIXED``): a law of parts, the two paper laws in the order of the team's parts
(arms, point masses); each part's rows run its law's kernel on the part's block
(``ftf_mj.native.team.laws``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ftf_mj.config import EstimatorGains
from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.compiled import NativeLaw, register_native_law
from ftf_mj.controllers.estimator import STATE_KEYS, LeaderEstimator
from ftf_mj.controllers.formation import (
    FORMATION_SIGNALS,
    FORMATION_STATE,
    PAPER_FORMATION,
    paper_formation,
)
from ftf_mj.controllers.nominal import paper_taskspace
from ftf_mj.controllers.taskspace import PAPER_TASKSPACE, TASKSPACE_SIGNALS, TASKSPACE_STATE
from ftf_mj.domains.mixed import MIXED, team_rows, team_scenarios
from ftf_mj.errors import Divergence
from ftf_mj.graph import CommGraph
from ftf_mj.native.team import merge, split, union

_STATE = (TASKSPACE_STATE, FORMATION_STATE)  # each part's law layout, in the parts' order
_SIGNALS = (TASKSPACE_SIGNALS, FORMATION_SIGNALS)
#: The team's state and signal keys with their (larger) shapes per follower.
STATE = union(_STATE)
SIGNALS = union(_SIGNALS)

_TRAILING = {"xhat": 2, "eta": 1, "xi": 1, "rho": 1}  # axes after the follower axis


@dataclass(frozen=True)
class PartRows:
    """The graph a part's own law is built with: only its size counts, because the law's own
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
    """One ``LeaderEstimator`` over ``graph`` and the parts' laws on their rows.

    ``arms``: a ``TaskSpaceController`` for the rows ``arm_rows``; ``agents``: a
    ``FormationController`` for ``agent_rows`` (each built for its rows alone, ``PartRows``).
    """

    name = "paper"

    def __init__(self, graph: CommGraph, estimator_gains: EstimatorGains, arms, agents,
                 arm_rows, agent_rows):
        self.graph = graph
        self.estimator = LeaderEstimator(graph, estimator_gains, order=2, dim=2)
        self.arms, self.agents = arms, agents
        self.rows = (np.asarray(arm_rows, dtype=int), np.asarray(agent_rows, dtype=int))

    @property
    def parts(self) -> tuple:
        """The parts' controllers, in the team's order (their compiled laws' gains)."""
        return (self.arms, self.agents)

    def law_of(self, agent: int):
        """The law of follower ``agent`` (1-based): its part's controller."""
        return self.arms if agent - 1 in self.rows[0] else self.agents

    def initial_state(self, obs: Observation) -> State:
        """Each part's own initial state (its estimator rows included), merged."""
        parts = [(rows, law.initial_state(_rows_of(obs, rows)))
                 for rows, law in zip(self.rows, self.parts)]
        return merge(parts, self.graph.n_followers, STATE)

    def __call__(self, obs: Observation, state: State) -> tuple[np.ndarray, State, State]:
        # one estimator over the whole team (EEstimator) = (E0)-(Fb)
        dest = self.estimator.derivative({k: state[k] for k in STATE_KEYS}, obs.leader, obs.t)
        n = self.graph.n_followers
        u = np.zeros(np.shape(obs.position)[:-2] + (n, 2))
        dparts, sparts = [], []
        for rows, law, fields, signals in zip(self.rows, self.parts, _STATE, _SIGNALS):
            own = {k: _take(v, rows, _TRAILING[k]).copy() for k, v in dest.items()}
            try:
                u_k, d_k, s_k = law.control(_rows_of(obs, rows), split(state, rows, fields, STATE),
                                            own)
            except Divergence as exc:  # the part's row -> the team's follower number
                agent = None if exc.agent is None else int(rows[exc.agent - 1]) + 1
                raise Divergence(exc.cause, t=exc.t, agent=agent, quantity=exc.quantity
                                 ) from None
            u[..., rows, :] = u_k
            dparts.append((rows, d_k))
            sparts.append((rows, {k: s_k[k] for k in signals}))
        return u, merge(dparts, n, STATE), merge(sparts, n, SIGNALS)


def paper_mixed(scenario, graph) -> MixedController:
    """Heterogeneous team: one estimator, Example B's law on the arms, Example A's on the rest.

    The arms run the task-space law and the point masses the formation law (docs/mixed.md)."""
    arms, agents = team_scenarios(scenario)
    arm_rows, agent_rows = team_rows(scenario)
    return MixedController(graph, scenario.estimator,
                           paper_taskspace(arms, PartRows(len(arm_rows))),
                           paper_formation(agents, PartRows(len(agent_rows))),
                           arm_rows, agent_rows)


PAPER_MIXED = register_native_law(NativeLaw(
    name=MIXED.law, domain=MIXED, reference=MixedController,
    parts=(PAPER_TASKSPACE, PAPER_FORMATION),
    description=(paper_mixed.__doc__ or "").splitlines()[0]), build=paper_mixed)


__all__ = ["PAPER_MIXED", "SIGNALS", "STATE", "PartRows", "MixedController", "paper_mixed"]
