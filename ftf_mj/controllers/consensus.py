"""Leader-following PD consensus without the leader estimator: a literature baseline.

The classic second-order consensus law with a (pinned) leader (W. Ren and R. W. Beard,
*Distributed Consensus in Multi-vehicle Cooperative Control*, Springer 2008, ch. 4; W. Ren,
"Multi-vehicle consensus with a time-varying reference state", Systems & Control Letters 56,
2007; citations from memory): each follower feeds back the *measured* disagreement with the
followers it hears and, where pinned, with the leader. There is no estimator (no x_hat, no
finite-time cascade), no adaptation and no Nussbaum gain: the law assumes the nominal, positive
and unit control direction and knows nothing of the faults. It is what the paper improves on.

Point masses (Example A), with y~_i = y_i - Delta_i::

    u_i = - sum_j a_ij [k_p (y~_i - y~_j) + k_d (y_i' - y_j')]
          - a_i0 [k_p (y~_i - y_{0,1}) + k_d (y_i' - y_{0,2})]

Arms (Example B), the same force in task space mapped through the *nominal* Jacobian and with
nominal gravity compensation (Table I values, as ``TaskSpacePD``)::

    F_i   = - sum_j a_ij [k_p (x_i - x_j) + k_d (x_i' - x_j')]
            - a_i0 [k_p (x_i - x_d) + k_d (x_i' - x_d')] - k_damp x_i'
    tau_i = G_nom(q_i) + J_nom(q_i)^T F_i

(``k_damp`` adds absolute damping so that unpinned arms do not oscillate together.) Neighbour
terms use only what follower i hears: rows of the measured states combined through the
adjacency A, and the leader row only where a_i0 > 0 (``Observation.leader`` is zero elsewhere
and is masked again here). The controller has no state: ``initial_state`` returns ``{}``.

Symbols: ``k_p``, ``k_d`` the consensus gains, ``k_damp`` absolute damping (arms), a_ij / a_i0
the graph's adjacency and pinning, Delta_i the formation offsets, G_nom / J_nom the nominal
gravity vector and Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftf_mj.controllers.base import Observation, State
from ftf_mj.dynamics import GRAVITY, gravity, jacobian_from_params
from ftf_mj.graph import CommGraph


@dataclass(frozen=True)
class ConsensusGains:
    k_p: float = 25.0
    k_d: float = 10.0
    k_damp: float = 0.0


class _Graph:
    """A graph's arrays for ``_disagreement``, with any leading (stacked-graph) axes."""

    def __init__(self, graph: CommGraph):
        self.adjacency = np.asarray(graph.adjacency, dtype=float)  # (..., N, N)
        self.degree = self.adjacency.sum(axis=-1)[..., None]  # (..., N, 1)
        self.pinning = np.asarray(graph.pinning, dtype=float)[..., None]  # (..., N, 1)
        self.pinned = self.pinning > 0


def _disagreement(graph: _Graph, x: np.ndarray, leader: np.ndarray) -> np.ndarray:
    """sum_j a_ij (x_i - x_j) + a_i0 (x_i - leader_i) for x (..., N, n), leader (..., N, n);
    the leader row enters only where a_i0 > 0 (never multiplied by 0: no NaN can leak)."""
    local = graph.degree * x - graph.adjacency @ x
    return local + np.where(graph.pinned, graph.pinning * (x - leader), 0.0)


class FormationConsensus:
    """Point masses: leader-following PD consensus on measured states (no estimator)."""

    name = "consensus"

    def __init__(self, graph: CommGraph, offsets: np.ndarray,
                 gains: ConsensusGains = ConsensusGains()):
        self.graph = graph
        self._graph = _Graph(graph)
        self.offsets = np.asarray(offsets, float)
        self.gains = gains

    def initial_state(self, obs: Observation) -> State:
        return {}

    def __call__(self, obs: Observation, state: State):
        g = self.gains
        y = np.asarray(obs.position, float) - self.offsets
        v = np.asarray(obs.velocity, float)
        leader = np.asarray(obs.leader, float)
        u = -(g.k_p * _disagreement(self._graph, y, leader[..., 0, :])
              + g.k_d * _disagreement(self._graph, v, leader[..., 1, :]))
        return u, {}, {}


class TaskSpaceConsensus:
    """Arms: task-space PD consensus through the nominal Jacobian, nominal gravity compensation."""

    name = "consensus"

    def __init__(self, graph: CommGraph, theta_nominal: np.ndarray, a_nominal: np.ndarray,
                 gains: ConsensusGains = ConsensusGains(k_p=400.0, k_d=60.0, k_damp=20.0),
                 g: float = GRAVITY):
        self.graph = graph
        self._graph = _Graph(graph)
        self.theta = np.asarray(theta_nominal, float)
        self.a = np.asarray(a_nominal, float)
        self.gains = gains
        self.g = g

    def initial_state(self, obs: Observation) -> State:
        return {}

    def __call__(self, obs: Observation, state: State):
        g = self.gains
        x = np.asarray(obs.position, float)
        xdot = np.asarray(obs.velocity, float)
        leader = np.asarray(obs.leader, float)
        force = -(g.k_p * _disagreement(self._graph, x, leader[..., 0, :])
                  + g.k_d * _disagreement(self._graph, xdot, leader[..., 1, :])
                  + g.k_damp * xdot)
        jac = jacobian_from_params(obs.q, self.a)
        tau = gravity(obs.q, self.theta, self.g) + np.einsum("...ji,...j->...i", jac, force)
        return tau, {}, {}


__all__ = ["ConsensusGains", "FormationConsensus", "TaskSpaceConsensus"]
