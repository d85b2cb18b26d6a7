"""The world's stage compiled: what every team shares at one evaluation inside MuJoCo (numba).

One evaluation of the closed loop (``stage``) is the same for every team; what differs is
passed in as kernels, composed when the engine plugin of a (domain, law) pair is compiled
(``ftf_mj.native.plugin``), so nothing is dispatched at run time and no line here names a
domain. A domain's file declares its own (``ftf_mj.domains``):

==================  ============================================================  ============
kernel              what it does (the domain's numpy reference)                   paper
==================  ============================================================  ============
``plant_force``     plant terms into ``qfrc_passive`` (``ftf_mj.plant``)          (SFollower)
``leader``          the leader / desired state (3, 2) (``ftf_mj.reference``)      (leaderinp.)
``markers``         moves the leader / desired-point markers (mocap, visual)
``measure``         each follower's output and joints (``Simulation.observe``)
``faults``, ``laws``  a team of parts only: each part's (``ftf_mj.native.team``); one
                    kind uses ``fault_gains`` and ``one_law`` below
==================  ============================================================  ============

The engine plugin's act_dot callback runs ``stage`` with them (``ftf_mj.native.engine``), the
compute callback ``plant_force`` and ``input_forces``.

Shared here: the fault gains (``fault_gains``; reference ``ftf_mj.faults.FaultInjector``), the
law's evaluation (``law``: measure, check, the estimator ``ftf_mj.native.estimator``, the law's
kernel, ctrl), the zero-order hold, and the plugin's act_dot and actuator-force steps
(``write_act_dot``, ``input_forces``). The laws' kernels live next to their numpy versions
(``ftf_mj.controllers``). ``tests/test_native.py`` checks every output against the references
on random states to 1e-12 relative. The kernels read the parameter block ``P``
(``ftf_mj.native.layout``) and plain arrays; ``ftf_mj.native.engine`` maps MuJoCo's raw
pointers onto those arrays.

Information pattern: follower i's law reads its own measurements, the leader only where
a_i0 > 0 (``A_PINNING``), and its in-neighbours' estimates xhat_j (a_ij > 0); with
communication faults a_ij(t), a_i0(t) of the interval containing t (the block's comm section)
and, for a stale neighbour, its held broadcast (``refresh_broadcasts``, docs/communication.md).
"""

from __future__ import annotations

import math

from ftf_mj.native.common import diverge, jit, template
from ftf_mj.native.estimator import estimator_kernel, refresh_broadcasts
from ftf_mj.native.layout import (
    A_ACT,
    A_CTRL0,
    A_CTRL1,
    A_DOF0,
    A_DOF1,
    A_P,
    A_QPOS0,
    A_QPOS1,
    CONTINUOUS,
    EXTERNAL,
    F_COEF_KIND,
    F_COEF_OFFSET,
    F_ENABLED,
    F_NSPEC,
    F_WIDTH,
    FAULT_HEADER,
    G_CONSTANT,
    G_NONE,
    G_PAPER_AGENTS,
    G_PAPER_ARMS,
    H_AGENT,
    H_AGENT_WIDTH,
    H_DT,
    H_FAULT,
    H_FIRST_LAW_ACTUATOR,
    H_LEADER_ACT,
    H_LEADER_ACTUATOR,
    H_MAX_CTRL,
    H_MODE,
    H_N,
    H_NSIGNAL,
    H_NU,
    H_PERIOD,
    H_RK4,
    H_STATE,
    H_UD_BIAS,
    H_UD_COEF,
    H_UD_DSTATE,
    H_UD_GAIN,
    H_UD_LEADER,
    H_UD_SCRATCH,
    H_UD_SIGNAL,
    H_UD_STATUS,
    H_UD_ZOH,
    K_CONSTANT,
    K_DEAD,
    K_INTERMITTENT,
    K_PAPER,
    K_RAMP,
    K_SIGN_REVERSAL,
    K_SINUSOID,
    K_STEP,
    K_STUCK,
    LAW_SCRATCH,
    LEADER_SIZE,
    MAX_CTRL,
    Q_CTRL,
    Q_MEASUREMENT,
    Q_STATE,
    S_AMPLITUDE,
    S_BIAS,
    S_DUTY,
    S_END,
    S_FREQUENCY,
    S_GAIN,
    S_KIND,
    S_PERIOD,
    S_PHASE,
    S_START,
    SPEC_FIELDS,
    U_CODE,
    Z_LAST,
    Z_NEXT,
    ZOH,
)

# -- faults: gain g phi and bias g psi per follower input ------------------------------------


@jit
def paper_profile(t, dim, sin_t, cos_t, sin_01t):
    """The paper's piecewise (phi, psi), Eqs. (gfunction)/(ggfunction) (sines of t given)."""
    if t < 3.0:
        return 1.0, 0.0
    if t < 6.0:
        return 0.2 * sin_t + 0.4, 2.0 if dim == 0 else 2.0 * cos_t
    return 0.3 * cos_t + 0.6, sin_01t if dim == 0 else 3.0


@jit
def coefficient(P, i, cos_t, p0, p1, v0, v1):
    """g_i(x_i, t) of follower i (``ftf_mj.faults.coefficient``; cos t given)."""
    f = int(P[H_FAULT])
    kind = P[f + F_COEF_KIND]
    p = P[int(P[H_AGENT]) + i * int(P[H_AGENT_WIDTH]) + A_P]
    if kind == G_NONE:
        return 1.0
    if kind == G_CONSTANT:
        return p
    if kind == G_PAPER_ARMS:
        return p * (cos_t + P[f + F_COEF_OFFSET])
    r2 = (p0 * p0 + p1 * p1) + (v0 * v0 + v1 * v1)  # |x_{i,1}|^2 + |x_{i,2}|^2
    if kind == G_PAPER_AGENTS:
        return p * math.cos(r2)
    return p * (math.cos(r2) + P[f + F_COEF_OFFSET])  # shifted_agents


@jit
def no_fault_kind(P, r, kind, t, phi, psi):
    """The registered-kinds slot of a plugin whose scenes use none: (phi, psi) unchanged."""
    return phi, psi


@template
def profile(P, k, t, sin_t, cos_t, sin_01t, kinds):
    """(phi, psi) of follower input k (agent-major, 2 i + d): the specs composed in order
    (``kinds(P, r, code, t, phi, psi)``: the kinds registered from outside the package)."""
    f = int(P[H_FAULT])
    phi, psi = 1.0, 0.0
    if P[f + F_ENABLED] == 0.0:
        return phi, psi
    width = int(P[f + F_WIDTH])
    for s in range(int(P[f + F_NSPEC])):
        r = f + FAULT_HEADER + s * width
        if P[r + SPEC_FIELDS + k] == 0.0:
            continue
        kind = P[r + S_KIND]
        start, end = P[r + S_START], P[r + S_END]
        if kind == K_RAMP:  # held at r = 1 after its end
            if t < start:
                continue
        elif not (start <= t < end):
            continue
        if kind == K_PAPER:
            a, b = paper_profile(t, k % 2, sin_t, cos_t, sin_01t)
            phi *= a
            psi += b
        elif kind == K_CONSTANT or kind == K_STEP:
            phi *= P[r + S_GAIN]
            psi += P[r + S_BIAS]
        elif kind == K_INTERMITTENT:  # on during the first duty part of every period
            period = P[r + S_PERIOD]
            if ((t - start) % period) < P[r + S_DUTY] * period:
                phi *= P[r + S_GAIN]
                psi += P[r + S_BIAS]
        elif kind == K_RAMP:
            ramp = min(1.0, (t - start) / (end - start))
            phi *= 1.0 + (P[r + S_GAIN] - 1.0) * ramp
            psi += P[r + S_BIAS] * ramp
        elif kind == K_SINUSOID:
            phi *= P[r + S_GAIN] + P[r + S_AMPLITUDE] * math.sin(
                2 * math.pi * P[r + S_FREQUENCY] * t + P[r + S_PHASE])
            psi += P[r + S_BIAS]
        elif kind == K_SIGN_REVERSAL:
            phi *= -1.0
            psi *= -1.0
        elif kind == K_STUCK:
            phi = 0.0
            psi = P[r + S_BIAS]
        elif kind == K_DEAD:
            phi = 0.0
            psi = 0.0
        else:  # a kind registered from outside the package
            phi, psi = kinds(P, r, kind, t, phi, psi)
    return phi, psi


@template
def fault_gains(P, t, qpos, qvel, ud, kinds):
    """actuator gain g phi, bias g psi and g of every follower input, into userdata."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    gain, bias, coef = int(P[H_UD_GAIN]), int(P[H_UD_BIAS]), int(P[H_UD_COEF])
    sin_t, cos_t, sin_01t = math.sin(t), math.cos(t), math.sin(0.1 * t)  # once per stage
    for i in range(n):
        row = agent0 + i * width
        p0, p1 = qpos[int(P[row + A_QPOS0])], qpos[int(P[row + A_QPOS1])]
        v0, v1 = qvel[int(P[row + A_DOF0])], qvel[int(P[row + A_DOF1])]
        g = coefficient(P, i, cos_t, p0, p1, v0, v1)
        for d in range(2):
            phi, psi = profile(P, 2 * i + d, t, sin_t, cos_t, sin_01t, kinds)
            act = int(P[row + A_CTRL0 + d])
            ud[gain + act] = g * phi
            ud[bias + act] = g * psi
            ud[coef + act] = g


# -- one control evaluation ------------------------------------------------------------------------


@template
def one_law(P, t, position, velocity, q, qd, act, dstate, u, signals, ud, law0, law1):
    """The law's kernel ``law0`` on every follower (a homogeneous team; ``law1`` unused)."""
    law0(P, t, position, velocity, q, qd, act, dstate, u, signals, ud)


@template
def law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud, measure, laws,
        law0, law1):
    """Measure (the domain's ``measure``), estimate, control (``laws`` runs the law's kernels
    ``law0``, ``law1`` on their rows): write ctrl and the state derivatives (userdata)."""
    n = int(P[H_N])
    size = int(P[H_STATE])
    nsig = int(P[H_NSIGNAL])
    scratch = int(P[H_UD_SCRATCH])  # working arrays in userdata: nothing is allocated
    position = ud[scratch:scratch + 2 * n].reshape((n, 2))
    velocity = ud[scratch + 2 * n:scratch + 4 * n].reshape((n, 2))
    q = ud[scratch + 4 * n:scratch + 6 * n].reshape((n, 2))
    qd = ud[scratch + 6 * n:scratch + 8 * n].reshape((n, 2))
    u = ud[scratch + 8 * n:scratch + 10 * n].reshape((n, 2))
    dst = int(P[H_UD_DSTATE])
    dstate = ud[dst:dst + n * size].reshape((n, size))  # written in place
    sig0 = int(P[H_UD_SIGNAL])
    signals = ud[sig0:sig0 + n * nsig].reshape((n, nsig))
    measure(P, qpos, qvel, site_xpos, cvel, subtree_com, position, velocity, q, qd)
    if not inputs_finite(P, t, act, position, velocity, ud):
        return False
    estimator_kernel(P, t, act, lead, dstate, ud)  # one estimator over the whole team
    laws(P, t, position, velocity, q, qd, act, dstate, u, signals, ud, law0, law1)
    return write_ctrl(P, t, u, ctrl, ud)


@jit
def inputs_finite(P, t, act, position, velocity, ud):
    """Whether every follower's measurement and controller state is finite; else the status
    word names the first that is not (a divergence) and the law is not evaluated."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    status, size = int(P[H_UD_STATUS]), int(P[H_STATE])
    for i in range(n):
        if not (math.isfinite(position[i, 0]) and math.isfinite(position[i, 1])
                and math.isfinite(velocity[i, 0]) and math.isfinite(velocity[i, 1])):
            diverge(ud, status, t, i, Q_MEASUREMENT, 0.0)
        base = int(P[agent0 + i * width + A_ACT])
        for k in range(size):
            if not math.isfinite(act[base + k]):
                diverge(ud, status, t, i, Q_STATE, act[base + k])
    return ud[status + U_CODE] == 0.0


@jit
def write_ctrl(P, t, u, ctrl, ud):
    """The law's inputs u (N, 2) into ``ctrl``, or a divergence (status word) if one is not
    finite or beyond MuJoCo's bound; False when the law is to be frozen."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    status = int(P[H_UD_STATUS])
    max_ctrl = P[H_MAX_CTRL]
    for i in range(n):
        for d in range(2):
            if not abs(u[i, d]) < max_ctrl:  # NaN too
                diverge(ud, status, t, i, Q_CTRL, u[i, d])
    if ud[status + U_CODE] != 0.0:
        return False
    for i in range(n):
        row = agent0 + i * width
        ctrl[int(P[row + A_CTRL0])] = u[i, 0]
        ctrl[int(P[row + A_CTRL1])] = u[i, 1]
    return True


@jit
def freeze(P, ctrl, ud):
    """After a divergence: zero input, zero state derivatives (the status word says why)."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    dst, size = int(P[H_UD_DSTATE]), int(P[H_STATE])
    for i in range(n):
        row = agent0 + i * width
        ctrl[int(P[row + A_CTRL0])] = 0.0
        ctrl[int(P[row + A_CTRL1])] = 0.0
        for k in range(size):
            ud[dst + i * size + k] = 0.0


@jit
def stage_leader(P, ud):
    """The leader of the current stage (3, 2), in the scratch after the law's working arrays
    (``stage`` writes it; the env's estimator reads it, ``ftf_mj.native.estimate``)."""
    scratch = int(P[H_UD_SCRATCH]) + LAW_SCRATCH * int(P[H_N])
    return ud[scratch:scratch + 6].reshape((3, 2))


@template
def stage(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, mocap_pos, ctrl, ud, kinds,
          faults, leader, markers, measure, laws, law0, law1):
    """The world at one integrator stage: the faults (``faults``), the leader (``leader``,
    which also writes its own state's derivative when it has one), the markers, then by mode
    the law (``law``: ``measure``, the estimator, ``laws`` with the law's kernels)."""
    lead = stage_leader(P, ud)
    faults(P, t, qpos, qvel, ud, kinds)
    leader(P, t, act, lead, ud)
    markers(P, lead, mocap_pos)
    mode = P[H_MODE]
    if mode != EXTERNAL:
        refresh_broadcasts(P, t, act, ud)  # stale broadcasts' sample-and-hold (comm faults)
    if mode == CONTINUOUS:
        if not law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud, measure,
                   laws, law0, law1):
            freeze(P, ctrl, ud)
    elif mode == ZOH:
        zoh = int(P[H_UD_ZOH])
        period, dt = P[H_PERIOD], P[H_DT]
        due = t >= ud[zoh + Z_NEXT] - 0.25 * dt
        if P[H_RK4] != 0.0:  # RK4's last stage of the previous step shares this time
            due = due and ud[zoh + Z_LAST] >= ud[zoh + Z_NEXT] - 0.25 * dt
        ud[zoh + Z_LAST] = t
        if due:
            if law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud, measure,
                   laws, law0, law1):
                # one explicit Euler update of the controller states over the period
                n, size = int(P[H_N]), int(P[H_STATE])
                agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
                dst = int(P[H_UD_DSTATE])
                for i in range(n):
                    base = int(P[agent0 + i * width + A_ACT])
                    for k in range(size):
                        act[base + k] += period * ud[dst + i * size + k]
            else:
                freeze(P, ctrl, ud)
            ud[zoh + Z_NEXT] = (math.floor((t + 0.25 * dt) / period) + 1.0) * period


@jit
def no_law(P, t, position, velocity, q, qd, act, dstate, u, signals, ud):
    """The law slot of a plugin without a compiled law (external ctrl): never called."""
    return


@jit
def write_act_dot(P, act_dot, ud):
    """The derivatives of the leader's state and (continuous mode) the followers' controller
    states into ``act_dot`` (zero-order hold: the states change only at samples)."""
    if int(P[H_LEADER_ACTUATOR]) >= 0:
        adr, out = int(P[H_LEADER_ACT]), int(P[H_UD_LEADER])
        for k in range(LEADER_SIZE):
            act_dot[adr + k] = ud[out + k]
    if int(P[H_FIRST_LAW_ACTUATOR]) < 0 or P[H_MODE] != CONTINUOUS:
        return
    size = int(P[H_STATE])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    dst = int(P[H_UD_DSTATE])
    for i in range(int(P[H_N])):
        adr = int(P[agent0 + i * width + A_ACT])
        for k in range(size):
            act_dot[adr + k] = ud[dst + i * size + k]


@jit
def input_forces(P, ctrl, force, ud):
    """The followers' inputs' actuator force g phi ctrl + g psi, as MuJoCo computes a built-in
    actuator's (``gain * ctrl``, then ``+ bias``; every ctrl read as 0 when one is NaN or
    beyond mjMAXVAL, MuJoCo's bad-ctrl rule)."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    gain, bias = int(P[H_UD_GAIN]), int(P[H_UD_BIAS])
    bad = False
    for k in range(int(P[H_NU])):
        x = ctrl[k]
        if x != x or x > MAX_CTRL or x < -MAX_CTRL:
            bad = True
            break
    for i in range(n):
        row = agent0 + i * width
        for d in range(2):
            a = int(P[row + A_CTRL0 + d])
            c = 0.0 if bad else ctrl[a]
            force[a] = ud[gain + a] * c + ud[bias + a]


__all__ = ["coefficient", "fault_gains", "freeze", "input_forces", "inputs_finite", "law",
           "no_fault_kind", "no_law", "one_law", "paper_profile", "profile", "stage",
           "stage_leader", "write_act_dot", "write_ctrl"]
