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
With communication faults a_ij, a_i0 are those of the interval containing t (``ftf_mj.comm``);
the neighbours' measured states are live (a stale broadcast holds estimates, which this law
does not read).

What it lacks next to the paper's law: no finite-time leader estimator (unpinned followers see
the leader only through their neighbours' measured states), no compensation of the float
faults psi(t) or of the leader's acceleration, and no guarantee for a direction that changes
in time. It is the fair "unknown direction, no fault model" reference.

**Compiled.** Like the paper's law, it is a continuous-time law and runs compiled inside the
physics (``nussbaum_consensus_agents_kernel``, ``nussbaum_consensus_arms_kernel``, at every
integrator stage; ``ftf_mj.controllers.compiled``); ``NussbaumConsensus`` is the numpy
reference (``tests/test_nussbaum_consensus.py`` checks the two to 1e-12 on random states).
Sampled at the ladder's 10 ms control period behind the env's input bound (the numpy law as
a ``ControllerPolicy``) it fails: with the ladder's gains below, every episode tried (seeds
0-2 of Formation and Manipulators L0 and L2) ends with |zeta_i| past kappa_max, where the
compiled law succeeds on all of them. The compiled layout
starts with the estimator's fields, as every compiled law's does (the engine integrates the
distributed estimator on them); this law carries them and never reads them, so the reference
integrates them too (``LeaderEstimator``), and a run's trajectory leaves them out
(``reads_estimate=False``): no metric reports an estimate the law does not use.

**Gains per preset** (``gains_for``): Example A / B keep the gains of their hand search; the
ladder's presets (``agents-ladder``, ``manipulators-ladder``, every rung's draw keeps the
preset's name) have their own, measured on L0 and L2 draws (the table ``GAINS`` says how).

Symbols: ``lam`` the sliding slope lambda, ``k`` the feedback gain, ``gamma`` the adaptation
rate of zeta_i (state key ``"kappa"``, the name of every Nussbaum argument in this package),
``kappa_max`` the bound of |zeta_i| beyond which the run is a divergence, a_ij / a_i0
adjacency and pinning, Delta_i the formation offsets, G_nom / J_nom the nominal gravity vector
and Jacobian (Table I values), s_i the sliding variable (signal ``"s"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ftf_mj.config import EstimatorGains
from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.compiled import NativeLaw, register_native_law
from ftf_mj.controllers.consensus import _disagreement, _Graph
from ftf_mj.controllers.estimator import STATE_KEYS, LeaderEstimator
from ftf_mj.controllers.nominal import nominal_arm_model
from ftf_mj.controllers.nussbaum import kappa2_cos
from ftf_mj.domains import DOMAINS, domain_of
from ftf_mj.domains.agents import AGENTS
from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.dynamics import GRAVITY, gravity, jacobian_from_params
from ftf_mj.graph import CommGraph
from ftf_mj.native.common import diverge, jit
from ftf_mj.native.estimator import comm_interval
from ftf_mj.native.layout import (
    A_ACT,
    A_OFFSET0,
    A_PINNING,
    ESTIMATOR_STATE,
    H_ADJ,
    H_AGENT,
    H_AGENT_WIDTH,
    H_LAW,
    H_N,
    H_UD_SCRATCH,
    H_UD_STATUS,
    INTERVAL_FIELDS,
    Q_KAPPA,
    Fields,
)
from ftf_mj.scenarios import get_scenario


@dataclass(frozen=True)
class NussbaumConsensusGains:
    lam: float  # sliding slope lambda, 1/s
    k: float  # feedback gain
    gamma: float  # adaptation rate of zeta_i
    kappa_max: float = 60.0  # |zeta| above this is a divergence (N ~ 3.6e3 k s there)


#: The gains per preset (``gains_for``); a preset not listed takes its domain's entry.
#:
#: * ``agents``, ``manipulators`` (Examples A, B): a coarse hand search on the presets (30 s,
#:   the preset's dt and faults), sampled at every physics step. Agents: (lam, k, gamma) =
#:   (5, 400, 3e-5) ends at RMS 0.23 (0.18 with faults off); k = 50 or gamma = 1e-3 diverge,
#:   smaller k or lam settle slower. Arms: (20, 100, 1e-3) ends at 0.0199 m; (10, 100, 1e-3)
#:   0.043 m, gamma = 3e-3 or k = 400 diverge (|zeta| past kappa_max or a state blow-up).
#:   That search ran the numpy law at every physics step (zeta by explicit Euler); compiled,
#:   the presets end at 0.24 and 0.0201 m. A steeper slope does better, lam = 20 (A: 0.036)
#:   and lam = 40 (B: 0.0094 m; 12 of 12 suite runs of nominal, paper, loss against 8 of 12),
#:   kept out of these entries because the atlas's rows were measured with them
#:   (docs/results.md).
#: * ``agents-ladder``, ``manipulators-ladder``: a grid search on ladder draws (the suite's L0
#:   and L2 runs 0-3 of seed 1, then 0-5 of seed 2 for the survivors; 10 s, the preset's dt,
#:   compiled; success = the ladder's: RMS over the last 2 s below 0.1 m | 0.04 m).
#:   Point masses (dt 1e-3, |g_i| in [0.5, 3] against Example A's [0.02, 1.3]): Example A's
#:   (5, 400, 3e-5) blows up within 0.08 s on every L0 draw. Over lam {1, 2, 3, 5, 10},
#:   k {5, 10, 20, 40}, gamma {1e-3 .. 0.3}, (2, 10, 0.1) succeeds 10 of 10 on L0 (worst RMS
#:   0.022) and 10 of 10 on L2 (0.075), and so do k = 5 and 20 and gamma = 0.3 beside it;
#:   k = 40 diverges (4 of 4 on L2); gamma = 1e-3 .. 3e-2 (1-4 of 4-6) and lam = 1 (4 of 6)
#:   miss the tolerance on L2.
#:   Arms (dt 2e-4): Example B's (20, 100, 1e-3) ends L2 at 0.037-0.057 (2 of 4; lam = 10 or
#:   gamma = 3e-4 there: 0 of 4); accuracy grows with lam k up to about lam k = 8000, where
#:   runs diverge (40 x 200 and 80 x 100 at gamma 1e-3: 1 and 2 of 4). (40, 100, 3e-3)
#:   succeeds 10 of 10 on L0 (worst RMS 0.007) and 10 of 10 on L2 (0.020); (40, 100, 1e-3),
#:   (40, 50, 1e-3) and (40, 200, 3e-3) beside it succeed on every draw tried too.
GAINS: dict[str, NussbaumConsensusGains] = {
    AGENTS.name: NussbaumConsensusGains(lam=5.0, k=400.0, gamma=3e-5),
    MANIPULATORS.name: NussbaumConsensusGains(lam=20.0, k=100.0, gamma=1e-3),
    "agents-ladder": NussbaumConsensusGains(lam=2.0, k=10.0, gamma=0.1),
    "manipulators-ladder": NussbaumConsensusGains(lam=40.0, k=100.0, gamma=3e-3),
}


def preset_of(scenario) -> str:
    """The key of ``GAINS`` whose gains ``scenario`` takes: its name where ``GAINS`` lists it;
    else a listed preset of its kind with the same control coefficient (kind and offset: what
    the gains are tuned for; the ladder's rungs name their draws ``L2-medium``, ... and keep
    the coefficient g_i = p_i (cos t + 2) of ``agents-ladder`` / ``manipulators-ladder``); else
    its domain's name (the Example's gains)."""
    if scenario.name in GAINS:
        return scenario.name
    domain = domain_of(scenario).name
    mine = scenario.faults.coefficient
    for name in GAINS:
        if name in DOMAINS:
            continue
        preset = get_scenario(name)
        theirs = preset.faults.coefficient
        if (preset.kind == scenario.kind and theirs.kind == mine.kind
                and theirs.offset == mine.offset):
            return name
    return domain


def gains_for(scenario) -> NussbaumConsensusGains:
    """The gains of the scenario's preset (``preset_of``)."""
    return GAINS[preset_of(scenario)]


class NussbaumConsensus:
    """Both teams: u_i = N(zeta_i) alpha_i on the measured disagreement (module docstring).

    ``arms`` (theta_nominal, a_nominal) switches to the task-space form with the nominal
    Jacobian and gravity; without it the followers are point masses with offsets Delta_i.
    ``estimator``: the gains of the distributed estimator the compiled layout carries (its
    state is integrated, never read by the law).
    """

    name = "nussbaum-consensus"

    def __init__(self, graph: CommGraph, gains: NussbaumConsensusGains,
                 estimator: EstimatorGains, offsets: np.ndarray | None = None,
                 theta_nominal: np.ndarray | None = None, a_nominal: np.ndarray | None = None,
                 g: float = GRAVITY):
        self.graph = graph
        self.estimator = LeaderEstimator(graph, estimator, order=2, dim=2)
        schedule = getattr(graph, "schedule", None)
        self._schedule = schedule
        # one _Graph per interval of the communication schedule (the graph's own without one)
        self._graphs = [_Graph(graph)] if schedule is None else [
            _Graph(iv.graph) for iv in schedule.intervals]
        self.gains = gains
        self.offsets = None if offsets is None else np.asarray(offsets, float)
        self.theta = None if theta_nominal is None else np.asarray(theta_nominal, float)
        self.a = None if a_nominal is None else np.asarray(a_nominal, float)
        self.g = g
        self.nussbaum = replace(kappa2_cos(), kappa_max=gains.kappa_max)

    def _output(self, obs: Observation) -> np.ndarray:
        y = np.asarray(obs.position, float)
        return y if self.offsets is None else y - self.offsets

    def initial_state(self, obs: Observation) -> State:
        """zeta_i(0) = 0; the carried estimate starts at the follower's own (shifted) state."""
        xhat0 = np.stack([self._output(obs), np.asarray(obs.velocity, float)], axis=-2)
        state = self.estimator.initial_state(xhat0)
        state["kappa"] = np.zeros(np.shape(obs.position)[:-1])  # zeta_i, as the package names it
        return state

    def __call__(self, obs: Observation, state: State):
        g = self.gains
        dstate = self.estimator.derivative({k: state[k] for k in STATE_KEYS}, obs.leader, obs.t)
        graph = self._graphs[0 if self._schedule is None else self._schedule.index(obs.t)]
        y = self._output(obs)
        v = np.asarray(obs.velocity, float)
        leader = np.asarray(obs.leader, float)
        s = (_disagreement(graph, v, leader[..., 1, :])
             + g.lam * _disagreement(graph, y, leader[..., 0, :]))  # s_i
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
        dstate["kappa"] = g.gamma * np.einsum("...i,...i->...", sbar, alpha)  # gamma sbar.alpha
        return u, dstate, {"nussbaum": n_zeta, "s": s}


# -- the compiled twin -------------------------------------------------------------------------

#: One follower's controller state in ``act``: the estimator's (carried, unused), then zeta_i.
STATE = Fields(*ESTIMATOR_STATE, ("kappa", ()))
#: One follower's signal row: N(zeta_i), s_i.
SIGNALS = Fields(("nussbaum", ()), ("s", (2,)))
#: The law section: the gains; the arms' then g and per follower th_4, th_5, a_1..a_4.
C_LAM, C_K, C_GAMMA, C_KAPPA_MAX, C_G = range(5)
C_ARM0, ARM_WIDTH = 5, 6
_KAPPA = STATE.offsets["kappa"][0]


@jit
def sliding(P, t, position, velocity, ud, i, offsets, lam):
    """s_i (two components) of follower i on the graph of the interval containing t. The
    leader enters only where a_i0 > 0; it is the world's, which ``control`` leaves in the
    scratch right after the followers' working arrays (``ftf_mj.native.kernels.control``)."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    r = comm_interval(P, t)
    if r < 0:  # the fixed graph
        adj = int(P[H_ADJ])
        pinning = P[agent0 + i * width + A_PINNING]
    else:  # a_ij(t), a_i0(t) of the interval
        adj = r + INTERVAL_FIELDS + n
        pinning = P[r + INTERVAL_FIELDS + i]
    lead = int(P[H_UD_SCRATCH]) + 10 * n  # lead (3, 2), row-major: x_{0,1}, x_{0,2}, x_{0,2}'
    row = agent0 + i * width
    s0 = 0.0
    s1 = 0.0
    for d in range(2):
        yi = position[i, d] - (P[row + A_OFFSET0 + d] if offsets else 0.0)
        vi = velocity[i, d]
        sy = 0.0  # sum_j a_ij y~_j, then the disagreement of y~
        sv = 0.0  # the same on the velocities
        deg = 0.0
        for j in range(n):
            a = P[adj + i * n + j]
            if a != 0.0:
                yj = position[j, d]
                if offsets:
                    yj -= P[agent0 + j * width + A_OFFSET0 + d]
                sy += a * yj
                sv += a * velocity[j, d]
                deg += a
        sy = deg * yi - sy
        sv = deg * vi - sv
        if pinning > 0.0:  # + a_i0 (own - leader), only where pinned
            sy += pinning * (yi - ud[lead + d])
            sv += pinning * (vi - ud[lead + 2 + d])
        if d == 0:
            s0 = sv + lam * sy
        else:
            s1 = sv + lam * sy
    return s0, s1


@jit
def nussbaum_of(P, t, act, i, law, ud):
    """zeta_i and N(zeta_i) = zeta_i^2 cos(zeta_i); a divergence past kappa_max."""
    base = int(P[int(P[H_AGENT]) + i * int(P[H_AGENT_WIDTH]) + A_ACT])
    zeta = act[base + _KAPPA]
    if not abs(zeta) <= P[law + C_KAPPA_MAX]:  # NaN too
        diverge(ud, int(P[H_UD_STATUS]), t, i, Q_KAPPA, zeta)
    return zeta * zeta * math.cos(zeta)


@jit
def nussbaum_consensus_agents_kernel(P, t, position, velocity, q, qd, act, dstate, u, signals,
                                     ud):
    """Point masses: u_i = N(zeta_i) k s_i, zeta_i' = gamma k |s_i|^2 (``q``, ``qd``: unused)."""
    law = int(P[H_LAW])
    lam, k, gamma = P[law + C_LAM], P[law + C_K], P[law + C_GAMMA]
    for i in range(int(P[H_N])):
        s0, s1 = sliding(P, t, position, velocity, ud, i, True, lam)
        nu = nussbaum_of(P, t, act, i, law, ud)
        a0, a1 = k * s0, k * s1
        u[i, 0], u[i, 1] = nu * a0, nu * a1
        dstate[i, _KAPPA] = gamma * (s0 * a0 + s1 * a1)
        signals[i, 0], signals[i, 1], signals[i, 2] = nu, s0, s1


@jit
def nussbaum_consensus_arms_kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud):
    """Arms: sbar_i = J_nom^T s_i, alpha_i = k sbar_i - G_nom(q_i), u_i = N(zeta_i) alpha_i,
    zeta_i' = gamma sbar_i . alpha_i."""
    law = int(P[H_LAW])
    lam, k, gamma, grav = P[law + C_LAM], P[law + C_K], P[law + C_GAMMA], P[law + C_G]
    for i in range(int(P[H_N])):
        s0, s1 = sliding(P, t, position, velocity, ud, i, False, lam)
        nu = nussbaum_of(P, t, act, i, law, ud)
        arm = law + C_ARM0 + i * ARM_WIDTH
        th3, th4 = P[arm], P[arm + 1]
        a1, a2, a3, a4 = P[arm + 2], P[arm + 3], P[arm + 4], P[arm + 5]
        q12 = q[i, 0] + q[i, 1]
        s1q, c1q = math.sin(q[i, 0]), math.cos(q[i, 0])
        s12, c12 = math.sin(q12), math.cos(q12)
        # J = [[-(a1 s1 + a2 s12), -a2 s12], [a3 c1 + a4 c12, a4 c12]] (jacobian_from_params)
        j12 = -a2 * s12
        j22 = a4 * c12
        j11 = j12 - a1 * s1q
        j21 = j22 + a3 * c1q
        b0 = j11 * s0 + j21 * s1  # J^T s
        b1 = j12 * s0 + j22 * s1
        g2 = th4 * grav * c12  # G = (th_4 g c1 + th_5 g c12, th_5 g c12) (dynamics.gravity)
        al0 = k * b0 - (th3 * grav * c1q + g2)
        al1 = k * b1 - g2
        u[i, 0], u[i, 1] = nu * al0, nu * al1
        dstate[i, _KAPPA] = gamma * (b0 * al0 + b1 * al1)
        signals[i, 0], signals[i, 1], signals[i, 2] = nu, s0, s1


def _agents_section(law: NussbaumConsensus) -> tuple[float, ...]:
    g = law.gains
    return (g.lam, g.k, g.gamma, g.kappa_max)


def _arms_section(law: NussbaumConsensus) -> tuple[float, ...]:
    g = law.gains
    n = law.graph.n_followers
    theta = np.broadcast_to(law.theta, (n, law.theta.shape[-1]))
    a = np.broadcast_to(law.a, (n, 4))
    arms = np.column_stack([theta[:, 3], theta[:, 4], a]).ravel()
    return (g.lam, g.k, g.gamma, g.kappa_max, law.g, *arms)


def nussbaum_consensus_agents(scenario, graph) -> NussbaumConsensus:
    """The point masses' law with the preset's gains (``gains_for``)."""
    return NussbaumConsensus(graph, gains_for(scenario), scenario.estimator,
                             offsets=np.asarray(scenario.plant.offsets))


def nussbaum_consensus_arms(scenario, graph) -> NussbaumConsensus:
    """The arms' law with the preset's gains and the nominal Table I model."""
    theta, a = nominal_arm_model(scenario)
    return NussbaumConsensus(graph, gains_for(scenario), scenario.estimator,
                             theta_nominal=theta, a_nominal=a)


_DESCRIPTION = ("Nussbaum-gain adaptive consensus on neighbours' measured states (no estimator, "
                "control direction unknown; Ye & Jiang 1998, Chen et al. 2014), compiled")

NUSSBAUM_CONSENSUS_AGENTS = register_native_law(NativeLaw(
    name="nussbaum-consensus", domain=AGENTS, reference=NussbaumConsensus, state=STATE,
    signals=SIGNALS, kernel=nussbaum_consensus_agents_kernel, gains=_agents_section,
    description=_DESCRIPTION, reads_estimate=False), build=nussbaum_consensus_agents)
NUSSBAUM_CONSENSUS_ARMS = register_native_law(NativeLaw(
    name="nussbaum-consensus", domain=MANIPULATORS, reference=NussbaumConsensus, state=STATE,
    signals=SIGNALS, kernel=nussbaum_consensus_arms_kernel, gains=_arms_section,
    description=_DESCRIPTION, reads_estimate=False), build=nussbaum_consensus_arms)

__all__ = ["GAINS", "NUSSBAUM_CONSENSUS_AGENTS", "NUSSBAUM_CONSENSUS_ARMS", "NussbaumConsensus",
           "NussbaumConsensusGains", "gains_for", "nussbaum_consensus_agents",
           "nussbaum_consensus_arms", "preset_of"]
