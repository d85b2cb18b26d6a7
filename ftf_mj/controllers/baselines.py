"""Baselines that assume the nominal (positive, unit) control direction: PD with gravity
compensation, fed by the same distributed leader estimator as the paper's controller.

They are what a practitioner would try first. With the paper's negative control coefficients
(p_i < 0 for odd i) they push the wrong way and diverge or drift — which is the point of the
paper. Both act through the Observation only.

Symbols: ``x_hat`` (N, m, n) the local estimate of the leader (reference), Delta_i the formation
offset, k_p / k_d the PD gains, G_nom(q) the gravity vector from the *nominal* Table I model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftf_mj.config import EstimatorGains
from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.estimator import LeaderEstimator
from ftf_mj.dynamics import GRAVITY, gravity, jacobian_from_params
from ftf_mj.graph import CommGraph


@dataclass(frozen=True)
class PDGains:
    k_p: float = 25.0
    k_d: float = 10.0


class FormationPD:
    """Point masses:
    u_i = x_hat_{i,2}' + k_p (x_hat_{i,1} + Delta_i - y_i) + k_d (x_hat_{i,2} - x_{i,2})
    (nominal unit coefficient, no fault compensation)."""

    name = "pd"

    def __init__(self, graph: CommGraph, estimator_gains: EstimatorGains, offsets: np.ndarray,
                 gains: PDGains = PDGains()):
        self.estimator = LeaderEstimator(graph, estimator_gains, order=2, dim=2)
        self.offsets = np.asarray(offsets, float)
        self.gains = gains

    def initial_state(self, obs: Observation) -> State:
        """The estimator's zero state, with the observation's batch axes."""
        return self.estimator.initial_state(np.zeros(np.shape(obs.position)))

    def __call__(self, obs: Observation, state: State):
        d = self.estimator.derivative(state, obs.leader, obs.t)
        xhat = state["xhat"]
        g = self.gains
        u = (d["xhat"][..., 1, :] + g.k_p * (xhat[..., 0, :] + self.offsets - obs.position)
             + g.k_d * (xhat[..., 1, :] - obs.velocity))
        return u, d, {}


class TaskSpacePD:
    """Arms: tau_i = G_nom(q_i) + J_nom(q_i)^T (k_p (chi_i - x_i) + k_d (vartheta_i - x_i')), with
    the nominal gravity parameters and kinematic parameters (a model-based prior)."""

    name = "pd"

    def __init__(self, graph: CommGraph, estimator_gains: EstimatorGains, theta_nominal: np.ndarray,
                 a_nominal: np.ndarray, gains: PDGains = PDGains(k_p=400.0, k_d=60.0),
                 g: float = GRAVITY):
        self.estimator = LeaderEstimator(graph, estimator_gains, order=2, dim=2)
        self.theta = np.asarray(theta_nominal, float)
        self.a = np.asarray(a_nominal, float)
        self.gains = gains
        self.g = g

    def initial_state(self, obs: Observation) -> State:
        xhat0 = np.stack([obs.position, np.zeros_like(obs.position)], axis=-2)
        return self.estimator.initial_state(xhat0=xhat0)

    def __call__(self, obs: Observation, state: State):
        d = self.estimator.derivative(state, obs.leader, obs.t)
        xhat = state["xhat"]
        g = self.gains
        force = g.k_p * (xhat[..., 0, :] - obs.position) + g.k_d * (xhat[..., 1, :] - obs.velocity)
        jac = jacobian_from_params(obs.q, self.a)
        tau = gravity(obs.q, self.theta, self.g) + np.einsum("...ji,...j->...i", jac, force)
        return tau, d, {}
