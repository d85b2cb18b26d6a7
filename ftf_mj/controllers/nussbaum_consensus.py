"""Nussbaum-gain adaptive consensus: a literature baseline that needs no control direction.

The classic way to control a system whose control direction (the sign of its input gain) is
unknown is the Nussbaum gain (R. D. Nussbaum, Systems & Control Letters 3(5), 1983), made a
design tool for nonlinear systems by X. Ye and J. Jiang, "Adaptive nonlinear design without a
priori knowledge of control directions", IEEE TAC 43(11), 1998, and carried to leader-following
consensus of multi-agent systems by, e.g., W. Chen, X. Li, W. Ren and C. Wen, "Adaptive
consensus of multi-agent systems with unknown identical control directions based on a novel
Nussbaum-type function", IEEE TAC 59(7), 2014 (citations from memory). Each follower builds a
sliding variable from the *measured* disagreement with the followers it hears and, where
pinned, with the leader, and multiplies a PD-like term by N(zeta_i) whose own gain zeta_i grows
with the squared sliding error, so that N sweeps both signs until it finds the direction:

    s_i      = sum_j a_ij [(y_i' - y_j') + lam (y~_i - y~_j)]
               + a_i0 [(y_i' - y_{0,2}) + lam (y~_i - y_{0,1})]           (sliding variable)
    alpha_i  = k s_i                     (point masses; y~_i = y_i - Delta_i)
    alpha_i  = k J_nom^T s_i - G_nom     (arms, task space, nominal Jacobian and gravity)
    u_i      = N(zeta_i) alpha_i,        zeta_i' = gamma sbar_i . alpha_i
    sbar_i   = s_i (point masses),  J_nom^T s_i (arms)

with N(zeta) = zeta^2 cos(zeta) (``ftf_mj.controllers.nussbaum.kappa2_cos``) and zeta_i(0) = 0.
With alpha_i the nominal law for a positive unit direction (u = -alpha), the usual argument
(d/dt s^2/2 = -k s^2 + (b N(zeta) + 1) zeta') bounds zeta for a constant unknown direction.

What it lacks next to the paper's law: no finite-time leader estimator (unpinned followers see
the leader only through their neighbours' measured states), no compensation of the float
faults psi(t) or of the leader's acceleration, and no guarantee for a direction that changes
in time. It is the fair "unknown direction, no fault model" reference.

Symbols: ``lam`` the sliding slope lambda, ``k`` the feedback gain, ``gamma`` the adaptation
rate of zeta_i (state key ``"kappa"``, the name of every Nussbaum argument in this package),
a_ij / a_i0 adjacency and pinning, Delta_i the formation offsets,
G_nom / J_nom the nominal gravity vector and Jacobian (Table I values).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.consensus import _disagreement, _Graph
from ftf_mj.controllers.nussbaum import kappa2_cos
from ftf_mj.dynamics import GRAVITY, gravity, jacobian_from_params
from ftf_mj.graph import CommGraph


@dataclass(frozen=True)
class NussbaumConsensusGains:
    lam: float  # sliding slope lambda, 1/s
    k: float  # feedback gain
    gamma: float  # adaptation rate of zeta_i
    kappa_max: float = 60.0  # |zeta| above this is a divergence (N ~ 3.6e3 k s there)


class NussbaumConsensus:
    """Both teams: u_i = N(zeta_i) alpha_i on the measured disagreement (module docstring).

    ``arms`` (theta_nominal, a_nominal) switches to the task-space form with the nominal
    Jacobian and gravity; without it the followers are point masses with offsets Delta_i.
    """

    name = "nussbaum-consensus"

    def __init__(self, graph: CommGraph, gains: NussbaumConsensusGains,
                 offsets: np.ndarray | None = None, theta_nominal: np.ndarray | None = None,
                 a_nominal: np.ndarray | None = None, g: float = GRAVITY):
        self.graph = graph
        self._graph = _Graph(graph)
        self.gains = gains
        self.offsets = None if offsets is None else np.asarray(offsets, float)
        self.theta = None if theta_nominal is None else np.asarray(theta_nominal, float)
        self.a = None if a_nominal is None else np.asarray(a_nominal, float)
        self.g = g
        self.nussbaum = replace(kappa2_cos(), kappa_max=gains.kappa_max)

    def initial_state(self, obs: Observation) -> State:
        return {"kappa": np.zeros(np.shape(obs.position)[:-1])}  # zeta_i, as the package names it

    def __call__(self, obs: Observation, state: State):
        g = self.gains
        y = np.asarray(obs.position, float)
        if self.offsets is not None:
            y = y - self.offsets
        v = np.asarray(obs.velocity, float)
        leader = np.asarray(obs.leader, float)
        s = (_disagreement(self._graph, v, leader[..., 1, :])
             + g.lam * _disagreement(self._graph, y, leader[..., 0, :]))  # s_i
        if self.theta is None:  # point masses
            sbar = s
            alpha = g.k * s
        else:  # arms: alpha_i = k J^T s_i - G_nom(q_i)
            jac = jacobian_from_params(obs.q, self.a)
            sbar = np.einsum("...ji,...j->...i", jac, s)
            alpha = g.k * sbar - gravity(obs.q, self.theta, self.g)
        zeta = state["kappa"]
        n_zeta = self.nussbaum(zeta)  # raises Divergence(quantity="kappa") past kappa_max
        u = n_zeta[..., None] * alpha  # u_i = N(zeta_i) alpha_i
        dzeta = g.gamma * np.einsum("...i,...i->...", sbar, alpha)  # zeta_i' = gamma sbar.alpha
        return u, {"kappa": dzeta}, {"nussbaum": n_zeta}


__all__ = ["NussbaumConsensus", "NussbaumConsensusGains"]
