"""The oracle: the paper's laws with the true actuator fault inverted instead of N(kappa).

A privileged reference for the benchmark (registered as ``oracle`` for the point masses,
Example A, and the arms, Example B): the same distributed estimator (E0)-(Fb) and the same law
terms as ``ftf_mj.controllers.formation`` / ``taskspace``, but no Nussbaum search and no fault
estimation. It is told, at every evaluation (every integrator stage when compiled), the true
effective coefficient b_k = g_i(x, t) phi_k(t) and bias beta_k = g_i(x, t) psi_k(t) of each
actuator k (what the fault kernels compute for that stage, ``ftf_mj.faults``), and inverts the
actuator u_a = b u + beta exactly:

    Example A (S12): u_bar as in the paper; the effective input must be -u_bar (the paper's
                     Nussbaum gain settles where G N ~ -1), so  u = (-u_bar - beta) / b
    Example B (B77): u = Y theta_hat - J_hat^T K_s J_hat s - diag(s_delta) eps_hat; the
                     effective torque must be +u (b N ~ +1), so  tau = (u - beta) / b

i.e. u = -u_bar / (g phi) - psi / phi and tau = u / (g phi) - psi / phi: the applied force is
then -u_bar (or u) to round-off. The adaptive parts the paper's laws keep stay: theta_hat and
eps_hat (the drift / dynamics and the disturbance bound remain unknown), and a_hat for the
arms. kappa is held at 0 and N(kappa) at 1 (``UNIT``), so the state and signal layouts are the
paper laws' own.

Gains: the point masses' oracle runs k1 and k2 ``ORACLE_GAIN_FACTOR`` = 6 times the scenario's
(the paper's gains are set for a Nussbaum search that must stay slow; an exact inversion need not):
measured on the ladder's point-mass rungs (two draws each of L0, L1, L3, L4), the return rises from
about 818 to 960 of 1000 and the settling time falls from 4.2 s to 0.8 s, so that the oracle bounds
a fast PD or a learned policy as well as the paper's law (with the paper's gains PD's return, 899,
beat it). The arms' oracle keeps the paper's gains (it already beats PD there by a wide margin).

Guard: where |b_k| < ``MIN_GAIN`` (1e-6; a dead or stuck actuator, phi = 0, or a coefficient
crossing zero as Example A's printed g_i does) the input has no authority and the inversion no
meaning: the oracle commands u_k = 0 there (the actuator then applies its bias beta_k alone).
With the benchmark's coefficients (|g_i| >= 0.02, phi >= 0.2) this never happens.

Compiled: the paper's kernel with N = 1 and k_kappa = 0 (the law section below), then
``invert`` on its output; the numpy reference is the paper's class with N = 1, then the same
inversion through the scenario's ``FaultInjector`` (``tests/test_oracle.py`` checks the two to
1e-12 on random states). Runs unbatched (one simulation: arrays (N, 2)).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.compiled import NativeLaw, register_native_law
from ftf_mj.controllers.formation import (
    FORMATION_SIGNALS,
    FORMATION_STATE,
    L_K_KAPPA,
    FormationController,
    formation_kernel,
    formation_row,
    paper_formation,
)
from ftf_mj.controllers.nominal import paper_taskspace
from ftf_mj.controllers.nussbaum import NussbaumFunction
from ftf_mj.controllers.taskspace import (
    T_K_KAPPA,
    TASKSPACE_SIGNALS,
    TASKSPACE_STATE,
    TaskSpaceController,
    taskspace_kernel,
    taskspace_row,
)
from ftf_mj.domains import domain_of
from ftf_mj.domains.agents import AGENTS
from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.faults import FaultInjector
from ftf_mj.native.common import jit
from ftf_mj.native.layout import (
    A_CTRL0,
    H_AGENT,
    H_AGENT_WIDTH,
    H_N,
    H_UD_BIAS,
    H_UD_GAIN,
    NUSSBAUM_CODES,
)

#: |g phi| below which an actuator is taken to have no authority (the oracle commands 0).
MIN_GAIN = 1e-6
#: N(kappa) = 1: the oracle does no Nussbaum search (kappa is held at 0).
UNIT = NussbaumFunction("unit", 1e300, lambda k: 0.0 * k, lambda k: 0.0 * k, offset=1.0)
#: the same in a law section: the kappa^2 cos(kappa) row with scale 0 and offset 1
_UNIT_ROW = (NUSSBAUM_CODES["kappa2_cos"], 0.0, 1e300, 1.0)


def fault_injector(scenario) -> FaultInjector:
    """The scenario's faults over the followers' inputs in (follower, input) order."""
    domain = domain_of(scenario)
    n = scenario.n_followers
    names = [domain.element(i, name) for i in range(n) for name in domain.inputs]
    return FaultInjector(names, np.repeat(np.arange(n), 2), np.tile([0, 1], n), scenario.faults)


def invert_fault(faults: FaultInjector, obs: Observation, v: np.ndarray) -> np.ndarray:
    """The input u (N, 2) whose faulty actuators apply ``v``: (v - g psi) / (g phi), 0 where
    |g phi| < MIN_GAIN."""
    q, qd = (obs.position, obs.velocity) if obs.q is None else (obs.q, obs.qdot)
    gain, bias, _ = faults.evaluate(obs.t, np.asarray(q), np.asarray(qd))
    gain, bias = gain.reshape(np.shape(v)), bias.reshape(np.shape(v))
    ok = np.abs(gain) >= MIN_GAIN
    return np.where(ok, (v - bias) / np.where(ok, gain, 1.0), 0.0)


class OracleFormation(FormationController):
    """Example A's law (``FormationController``) with N = 1 and the true fault inverted."""

    name = "oracle"

    def __init__(self, *args, faults: FaultInjector, **kwargs):
        super().__init__(*args, **kwargs)
        self.nussbaum = UNIT
        self.faults = faults

    def initial_state(self, obs: Observation) -> State:
        state = super().initial_state(obs)
        state["kappa"] = np.zeros_like(state["kappa"])
        return state

    def control(self, obs: Observation, state: State, dstate: State
                ) -> tuple[np.ndarray, State, State]:
        u_bar, dstate, signals = super().control(obs, state, dstate)  # N = 1: u = u_bar
        dstate["kappa"] = np.zeros_like(dstate["kappa"])
        return invert_fault(self.faults, obs, -u_bar), dstate, signals


class OracleTaskSpace(TaskSpaceController):
    """Example B's law (``TaskSpaceController``) with N = 1 and the true fault inverted."""

    name = "oracle"

    def __init__(self, *args, faults: FaultInjector, **kwargs):
        super().__init__(*args, nussbaum=UNIT, **kwargs)
        self.faults = faults

    def initial_state(self, obs: Observation) -> State:
        state = super().initial_state(obs)
        state["kappa"] = np.zeros_like(state["kappa"])
        return state

    def control(self, obs: Observation, state: State, dest: State
                ) -> tuple[np.ndarray, State, State]:
        u, dstate, signals = super().control(obs, state, dest)  # N = 1: tau = u
        dstate["kappa"] = np.zeros_like(dstate["kappa"])
        return invert_fault(self.faults, obs, u), dstate, signals


# -- the compiled twin -------------------------------------------------------------------------


@jit
def invert(P, u, sign, ud):
    """u (N, 2) <- (sign u - g psi) / (g phi) per input, 0 where |g phi| < MIN_GAIN (the gain
    and bias of the stage, written by the fault kernel into userdata)."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    gain, bias = int(P[H_UD_GAIN]), int(P[H_UD_BIAS])
    for i in range(n):
        row = agent0 + i * width
        for d in range(2):
            a = int(P[row + A_CTRL0 + d])
            b = ud[gain + a]
            u[i, d] = (sign * u[i, d] - ud[bias + a]) / b if abs(b) >= MIN_GAIN else 0.0


@jit
def oracle_formation_kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud):
    """Example A's kernel with N = 1, k_kappa = 0 (u = u_bar), then u = (-u_bar - g psi)/(g phi)."""
    formation_kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud)
    invert(P, u, -1.0, ud)


@jit
def oracle_taskspace_kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud):
    """Example B's kernel with N = 1, k_kappa = 0 (tau = u), then tau = (u - g psi)/(g phi)."""
    taskspace_kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud)
    invert(P, u, 1.0, ud)


def _oracle_row(row: tuple[float, ...], k_kappa: int) -> tuple[float, ...]:
    """A paper law's gains with k_kappa = 0 (kappa held at 0), then N = 1's row."""
    row = list(row)
    row[k_kappa] = 0.0
    return tuple(row) + _UNIT_ROW


# k1 and k2 of the point masses' oracle over the scenario's (module docstring: measured)
ORACLE_GAIN_FACTOR = 6.0


def oracle_agents(scenario, graph) -> OracleFormation:
    """The paper's Example A structure with the true fault inverted instead of N(kappa), its
    k1 and k2 ``ORACLE_GAIN_FACTOR`` times the scenario's."""
    law = paper_formation(scenario, graph)
    gains = dataclasses.replace(law.gains, k1=ORACLE_GAIN_FACTOR * law.gains.k1,
                                k2=ORACLE_GAIN_FACTOR * law.gains.k2)
    return OracleFormation(law.graph, scenario.estimator, gains, law.offsets, law.regressor,
                           theta_hat0=law.theta_hat0, eps_hat0=law.eps_hat0, xhat0=law.xhat0,
                           faults=fault_injector(scenario))


def oracle_arms(scenario, graph) -> OracleTaskSpace:
    """The paper's Example B structure with the true fault inverted instead of N(kappa)."""
    law = paper_taskspace(scenario, graph)
    return OracleTaskSpace(law.graph, scenario.estimator, law.gains, law.theta_hat0,
                           law.a_hat0, g=law.g, eps_hat0=law.eps_hat0,
                           estimate_from_tip=law.estimate_from_tip, check=False,
                           faults=fault_injector(scenario))


_DESCRIPTION = ("the paper's estimator and law with the true fault inverted instead of N(kappa) "
                "(privileged reference)")

ORACLE_AGENTS = register_native_law(NativeLaw(
    name="oracle", domain=AGENTS, reference=OracleFormation, state=FORMATION_STATE,
    signals=FORMATION_SIGNALS, kernel=oracle_formation_kernel,
    gains=lambda law: _oracle_row(formation_row(law.gains), L_K_KAPPA), description=_DESCRIPTION),
    build=oracle_agents)
ORACLE_ARMS = register_native_law(NativeLaw(
    name="oracle", domain=MANIPULATORS, reference=OracleTaskSpace, state=TASKSPACE_STATE,
    signals=TASKSPACE_SIGNALS, kernel=oracle_taskspace_kernel,
    gains=lambda law: _oracle_row(taskspace_row(law.gains, law.g), T_K_KAPPA),
    description=_DESCRIPTION),
    build=oracle_arms)

__all__ = ["MIN_GAIN", "ORACLE_AGENTS", "ORACLE_ARMS", "ORACLE_GAIN_FACTOR", "UNIT",
           "OracleFormation", "OracleTaskSpace", "fault_injector", "invert_fault",
           "oracle_agents", "oracle_arms"]
