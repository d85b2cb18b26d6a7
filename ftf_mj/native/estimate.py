"""The env's distributed estimator inside MuJoCo: (E0)-(Fb) for the observation, integrated with
the plant.

An env that observes through the paper's estimator (``ftf_mj.envs``, ``estimator="integrated"``)
compiles its scene with one more actuator of the team's plugin instance per follower
(``actdim`` = ``ESTIMATE_SIZE``: xhat (2, 2), eta, xi, rho, the estimator's part of a compiled
law's state, ``ESTIMATOR_STATE``) and no force. At every evaluation of the dynamics (every RK4
stage) the plugin's ``actuator_act_dot`` runs ``estimate`` after the world and the law
(``ftf_mj.native.engine.act_dot``): the leader of that stage, the graph of the interval
containing its time, the estimator's derivatives into ``act_dot``. MuJoCo's integrator then
integrates the estimate with the plant, as it does a compiled law's states. It feeds the
observation only; a compiled law running in the same scene keeps its own estimator.

The arithmetic is the law's estimator kernel (``ftf_mj.native.estimator.estimator_kernel``,
whose numpy reference is ``LeaderEstimator``), run on a sub-block of the parameter block: the
section ``H_ESTIMATE`` is laid out as a block of its own (header, one row per follower with its
estimate's act address and a_i0, the graph, the gains, the communication schedule), so that
the kernel reads it as it reads a law's. Stale broadcasts are not modelled (the env refuses
them).
"""

from __future__ import annotations

import numpy as np

from ftf_mj.native import layout as L
from ftf_mj.native.common import jit
from ftf_mj.native.estimator import estimator_kernel
from ftf_mj.native.kernels import stage_leader

#: act entries of one follower's estimate (``ESTIMATOR_STATE``: xhat 4, eta 2, xi 2, rho 2)
ESTIMATE_SIZE = L.Fields(*L.ESTIMATOR_STATE).size
#: userdata of the section: the derivatives (N x ESTIMATE_SIZE), then the stage's leader (3, 2)
LEAD_SIZE = 6


def userdata_size(n: int) -> int:
    """Words of userdata the estimate needs for N followers."""
    return n * ESTIMATE_SIZE + LEAD_SIZE


def gains_row(gains) -> tuple[float, ...]:
    """The estimator section of a block (``E_*``) from ``EstimatorGains``."""
    return (*gains.kappa, gains.kappa_eta, gains.kappa_xi, gains.kappa_rho, gains.alpha,
            gains.beta, gains.gamma)


def section(scenario, graph, act_adr: np.ndarray, ud: int, comm: np.ndarray | None
            ) -> np.ndarray:
    """The ``H_ESTIMATE`` sub-block: follower i's estimate at ``act[act_adr[i]:+10]``, the
    scenario's estimator gains, ``graph`` (its a_ij, a_i0) and ``comm`` (the block's
    communication section, or None); ``ud``: the start of its userdata."""
    n = scenario.n_followers
    if graph.schedule is not None and graph.schedule.stale:
        raise ValueError("the env's estimator does not model stale broadcasts")
    sub = L.Block()
    h = sub.header
    h[L.H_MAGIC], h[L.H_VERSION], h[L.H_N] = L.MAGIC, L.VERSION, n
    h[L.H_AGENT_WIDTH] = L.AGENT_WIDTH
    h[L.H_UD_DSTATE], h[L.H_UD_LEADER] = ud, ud + n * ESTIMATE_SIZE
    rows = np.zeros((n, L.AGENT_WIDTH))
    rows[:, L.A_ACT] = act_adr
    rows[:, L.A_PINNING] = graph.pinning
    sub.add(L.H_AGENT, rows)
    sub.add(L.H_ADJ, np.asarray(graph.adjacency, float))
    sub.add(L.H_EST, gains_row(scenario.estimator))
    if comm is not None:
        sub.add(L.H_COMM, comm)
    return sub.array()


@jit
def estimate(P, t, act, act_dot, ud):
    """The estimate's derivatives at this stage into ``act_dot`` (nothing without a section)."""
    s = int(P[L.H_ESTIMATE])
    if s <= 0:
        return
    Q = P[s:]
    n, size = int(Q[L.H_N]), ESTIMATE_SIZE
    lead0, dst = int(Q[L.H_UD_LEADER]), int(Q[L.H_UD_DSTATE])
    lead = ud[lead0:lead0 + LEAD_SIZE].reshape((3, 2))
    lead[:, :] = stage_leader(P, ud)  # the leader of this stage, as the stage computed it
    dstate = ud[dst:dst + n * size].reshape((n, size))
    estimator_kernel(Q, t, act, lead, dstate, ud)
    agent0, width = int(Q[L.H_AGENT]), int(Q[L.H_AGENT_WIDTH])
    for i in range(n):
        adr = int(Q[agent0 + i * width + L.A_ACT])
        for k in range(size):
            act_dot[adr + k] = dstate[i, k]


__all__ = ["ESTIMATE_SIZE", "estimate", "gains_row", "section", "userdata_size"]
