"""The paper's world compiled: one control evaluation inside MuJoCo (numba), and its parts.

The compiled twins of the numpy references, line for line; the laws' kernels live next to
their numpy versions, the world's parts here:

==========================  =========================================  =======================
kernel                      numpy reference                            paper
==========================  =========================================  =======================
``fault_gains`` (here)      ``ftf_mj.faults.FaultInjector.evaluate``   (Fault), (FaultMan...)
``plant_force`` (here)      ``ftf_mj.plant.AgentsPlant/ArmsPlant``     (SFollower), Sec. V-B
``leader`` (here)           ``ftf_mj.reference.Leader/Circle``         (leaderinput), (Desi...)
``estimator_kernel``        ``ftf_mj.controllers.estimator``           (E0)-(Fb), (EEstimator)
``formation_kernel``        ``ftf_mj.controllers.formation``           (S1)-(S14)
``taskspace_kernel``        ``ftf_mj.controllers.taskspace``           (SlidingError)-(...Z2)
``nussbaum_kernel``         ``ftf_mj.controllers.nussbaum``            (S11), (B7)
==========================  =========================================  =======================

``control`` is the world's work at one integrator stage (faults, leader, then by mode:
measure, estimate and the law's kernel, which it receives as an argument: the engine plugin of
a (domain, law) pair is compiled with that law inside, ``ftf_mj.native.plugin``);
``write_act_dot`` and ``input_forces`` are the plugin's act_dot and actuator-force steps.

``tests/test_native.py`` checks every output against the reference on random states to 1e-12
relative. The kernels read the parameter block ``P`` (``ftf_mj.native.layout``) and plain
arrays; ``ftf_mj.native.engine`` maps MuJoCo's raw pointers onto those arrays. The estimator
kernel is written for the paper's order m = 2 in the plane (n = 2), the case of both examples.

Information pattern: follower i's law reads its own measurements, the leader only where
a_i0 > 0 (``A_PINNING``), and its in-neighbours' estimates xhat_j (a_ij > 0); with
communication faults a_ij(t), a_i0(t) of the interval containing t (the block's comm section)
and, for a stale neighbour, its held broadcast (``refresh_broadcasts``, docs/communication.md).
"""

from __future__ import annotations

import math

import numba

from ftf_mj.controllers.estimator import estimator_kernel, refresh_broadcasts
from ftf_mj.native.common import diverge, jit, sign
from ftf_mj.native.layout import (
    A_ACT,
    A_BASE_X,
    A_BASE_Z,
    A_BODY,
    A_CTRL0,
    A_CTRL1,
    A_DOF0,
    A_DOF1,
    A_MOCAP,
    A_P,
    A_QPOS0,
    A_QPOS1,
    A_ROOT,
    A_SITE,
    A_THETA0,
    A_THETA1,
    AGENTS,
    CONTINUOUS,
    EXTERNAL,
    F_COEF_KIND,
    F_COEF_OFFSET,
    F_ENABLED,
    F_NSPEC,
    F_WIDTH,
    H_AGENT,
    H_AGENT_WIDTH,
    H_DOMAIN,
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
    H_PLANT,
    H_REF,
    H_RK4,
    H_STATE,
    H_UD_BIAS,
    H_UD_COEF,
    H_UD_DSTATE,
    H_UD_GAIN,
    H_UD_LEADER,
    H_UD_PLANT,
    H_UD_SCRATCH,
    H_UD_SIGNAL,
    H_UD_STATUS,
    H_UD_ZOH,
    MAX_CTRL,
    P_FC,
    P_FV,
    P_ON1,
    P_ON2,
    P_SCALE,
    Q_CTRL,
    Q_MEASUREMENT,
    Q_STATE,
    R_AMPLITUDE,
    R_CENTER0,
    R_CENTER1,
    R_MOCAP,
    R_OMEGA,
    R_RADIUS,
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

#: the functions that receive a law's kernel as an argument (``ftf_mj.native.engine``)
template = numba.njit(cache=False, fastmath=False, error_model="numpy")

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
    if kind == 0:
        return 1.0
    if kind == 1:
        return p
    if kind == 4:  # paper_arms
        return p * (cos_t + P[f + F_COEF_OFFSET])
    r2 = (p0 * p0 + p1 * p1) + (v0 * v0 + v1 * v1)  # |x_{i,1}|^2 + |x_{i,2}|^2
    if kind == 2:  # paper_agents
        return p * math.cos(r2)
    return p * (math.cos(r2) + P[f + F_COEF_OFFSET])  # shifted_agents


@jit
def profile(P, k, t, sin_t, cos_t, sin_01t):
    """(phi, psi) of follower input k (agent-major, 2 i + d): the specs composed in order."""
    f = int(P[H_FAULT])
    phi, psi = 1.0, 0.0
    if P[f + F_ENABLED] == 0.0:
        return phi, psi
    width = int(P[f + F_WIDTH])
    for s in range(int(P[f + F_NSPEC])):
        r = f + 5 + s * width
        if P[r + SPEC_FIELDS + k] == 0.0:
            continue
        kind = P[r + S_KIND]
        start, end = P[r + S_START], P[r + S_END]
        if kind == 4:  # ramp: held at r = 1 after its end
            if t < start:
                continue
        elif not (start <= t < end):
            continue
        if kind == 1:  # paper
            a, b = paper_profile(t, k % 2, sin_t, cos_t, sin_01t)
            phi *= a
            psi += b
        elif kind == 2 or kind == 3:  # constant, step
            phi *= P[r + S_GAIN]
            psi += P[r + S_BIAS]
        elif kind == 9:  # intermittent: on during the first duty part of every period
            period = P[r + S_PERIOD]
            if ((t - start) % period) < P[r + S_DUTY] * period:
                phi *= P[r + S_GAIN]
                psi += P[r + S_BIAS]
        elif kind == 4:
            ramp = min(1.0, (t - start) / (end - start))
            phi *= 1.0 + (P[r + S_GAIN] - 1.0) * ramp
            psi += P[r + S_BIAS] * ramp
        elif kind == 5:  # sinusoid
            phi *= P[r + S_GAIN] + P[r + S_AMPLITUDE] * math.sin(
                2 * math.pi * P[r + S_FREQUENCY] * t + P[r + S_PHASE])
            psi += P[r + S_BIAS]
        elif kind == 6:  # sign_reversal
            phi *= -1.0
            psi *= -1.0
        elif kind == 7:  # stuck
            phi = 0.0
            psi = P[r + S_BIAS]
        elif kind == 8:  # dead
            phi = 0.0
            psi = 0.0
    return phi, psi


@jit
def fault_gains(P, t, qpos, qvel, ud):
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
            phi, psi = profile(P, 2 * i + d, t, sin_t, cos_t, sin_01t)
            act = int(P[row + A_CTRL0 + d])
            ud[gain + act] = g * phi
            ud[bias + act] = g * psi
            ud[coef + act] = g


# -- plant terms (mjcb_passive) ------------------------------------------------------------------


@jit
def plant_force(P, t, qpos, qvel, qfrc, ud):
    """Add the paper's plant terms to qfrc (friction / drift, disturbances); keep a copy."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    pl = int(P[H_PLANT])
    out = int(P[H_UD_PLANT])
    arms = P[H_DOMAIN] != AGENTS
    for i in range(n):
        row = agent0 + i * width
        d0, d1 = int(P[row + A_DOF0]), int(P[row + A_DOF1])
        p0, p1 = qpos[int(P[row + A_QPOS0])], qpos[int(P[row + A_QPOS1])]
        v0, v1 = qvel[d0], qvel[d1]
        f0 = 0.0
        f1 = 0.0
        if arms:
            if P[pl + P_ON1] != 0.0:  # -F(q') = -(F_v tanh q' + F_c sgn q')
                t0, t1 = math.tanh(v0), math.tanh(v1)
                s0, s1 = sign(v0), sign(v1)
                f0 = -((t0 * P[pl + P_FV] + t1 * P[pl + P_FV + 1])
                       + (s0 * P[pl + P_FC] + s1 * P[pl + P_FC + 1]))
                f1 = -((t0 * P[pl + P_FV + 2] + t1 * P[pl + P_FV + 3])
                       + (s0 * P[pl + P_FC + 2] + s1 * P[pl + P_FC + 3]))
            if P[pl + P_ON2] != 0.0:  # d_i(t), i = 1..N
                w1 = math.pi * t / (10.0 * (i + 1))
                w2 = math.pi * t / (20.0 * (i + 1))
                f0 += 0.2 * math.sin(w1) + 0.4 * math.sin(w2)
                f1 += 0.4 * math.cos(w1) + 0.8 * math.cos(w2)
        else:
            if P[pl + P_ON1] != 0.0:  # f_i^T theta_i
                th0, th1 = P[row + A_THETA0], P[row + A_THETA1]
                f0 = math.sin(p0) * -th0 + v0 * th1
                f1 = v1 * th0 - p1 * th1
            if P[pl + P_ON2] != 0.0:  # d_i(x_i, t)
                f0 = f0 + (0.1 * math.sin(p0 + p1) - 0.3 * math.cos(0.3 * t))
                f1 = f1 + (0.2 * math.cos(v0 * v1) + 0.5 * math.sin(0.5 * t))
        qfrc[d0] += f0
        qfrc[d1] += f1
        ud[out + 2 * i] = f0
        ud[out + 2 * i + 1] = f1


# -- reference ---------------------------------------------------------------------------------


@jit
def leader(P, t, act, lead):
    """Leader / desired state into lead (3, 2): x_{0,1}, x_{0,2}, x_{0,2}'."""
    ref = int(P[H_REF])
    if P[H_DOMAIN] == AGENTS:
        a = int(P[H_LEADER_ACT])
        p0, p1, v0, v1 = act[a], act[a + 1], act[a + 2], act[a + 3]
        amp = P[ref + R_AMPLITUDE]
        lead[0, 0], lead[0, 1], lead[1, 0], lead[1, 1] = p0, p1, v0, v1
        # o_0 = [0.1 cos(0.1 p1 + v2) + a sin t, 0.2 sin(p2 + 0.2 v1) + a cos t]  (leaderinput)
        lead[2, 0] = 0.1 * math.cos(0.1 * p0 + v1) + amp * math.sin(t)
        lead[2, 1] = 0.2 * math.sin(p1 + 0.2 * v0) + amp * math.cos(t)
    else:
        c0, c1 = P[ref + R_CENTER0], P[ref + R_CENTER1]
        r, w = P[ref + R_RADIUS], P[ref + R_OMEGA]
        s, c = math.sin(w * t), math.cos(w * t)
        lead[0, 0], lead[0, 1] = c0 + r * s, c1 + r * c
        lead[1, 0], lead[1, 1] = r * w * c, -r * w * s
        lead[2, 0], lead[2, 1] = -r * w * w * s, -r * w * w * c


# -- estimator (E0)-(Fb), m = 2, n = 2 -----------------------------------------------------------


# -- the laws ------------------------------------------------------------------------------------


# -- measurements ------------------------------------------------------------------------------


@jit
def measure(P, qpos, qvel, site_xpos, cvel, subtree_com, position, velocity, q, qd):
    """What each follower measures: own position / velocity (task space for arms, from MuJoCo's
    site kinematics: x = (v1, v2) (tip - base) in the (x, z) plane), and joint state."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    arms = P[H_DOMAIN] != AGENTS
    pl = int(P[H_PLANT])
    for i in range(n):
        row = agent0 + i * width
        q[i, 0], q[i, 1] = qpos[int(P[row + A_QPOS0])], qpos[int(P[row + A_QPOS1])]
        qd[i, 0], qd[i, 1] = qvel[int(P[row + A_DOF0])], qvel[int(P[row + A_DOF1])]
        if not arms:
            position[i, 0], position[i, 1] = q[i, 0], q[i, 1]
            velocity[i, 0], velocity[i, 1] = qd[i, 0], qd[i, 1]
            continue
        site, body, root = int(P[row + A_SITE]), int(P[row + A_BODY]), int(P[row + A_ROOT])
        px, py, pz = site_xpos[3 * site], site_xpos[3 * site + 1], site_xpos[3 * site + 2]
        # linear velocity of the tip: lin + ang x (p - subtree_com[root])  (mj_objectVelocity)
        wx, wy, wz = cvel[6 * body], cvel[6 * body + 1], cvel[6 * body + 2]
        lx, lz = cvel[6 * body + 3], cvel[6 * body + 5]
        rx = px - subtree_com[3 * root]
        ry = py - subtree_com[3 * root + 1]
        rz = pz - subtree_com[3 * root + 2]
        vx = lx + (wy * rz - wz * ry)
        vz = lz + (wx * ry - wy * rx)
        scale0, scale1 = P[pl + P_SCALE], P[pl + P_SCALE + 1]
        position[i, 0] = (px - P[row + A_BASE_X]) * scale0
        position[i, 1] = (pz - P[row + A_BASE_Z]) * scale1
        velocity[i, 0] = vx * scale0
        velocity[i, 1] = vz * scale1


# -- one control evaluation ------------------------------------------------------------------------


@template
def law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud, kernel):
    """Measure, estimate, control (the law's ``kernel``): write ctrl and the state derivatives
    (userdata)."""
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
    estimator_kernel(P, t, act, lead, dstate, ud)
    kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud)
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
def markers(P, lead, mocap_pos):
    """Move the leader / desired-point markers (mocap bodies, visual only)."""
    if P[H_DOMAIN] == AGENTS:
        m = int(P[int(P[H_REF]) + R_MOCAP])
        mocap_pos[3 * m], mocap_pos[3 * m + 1], mocap_pos[3 * m + 2] = lead[0, 0], lead[0, 1], 0.0
        return
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    pl = int(P[H_PLANT])
    for i in range(n):
        row = agent0 + i * width
        m = int(P[row + A_MOCAP])
        mocap_pos[3 * m] = P[row + A_BASE_X] + lead[0, 0] / P[pl + P_SCALE]
        mocap_pos[3 * m + 1] = 0.0
        mocap_pos[3 * m + 2] = P[row + A_BASE_Z] + lead[0, 1] / P[pl + P_SCALE + 1]


@template
def control(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, mocap_pos, ctrl, ud, law0,
            law1):
    """The world at one integrator stage: faults, leader, then the law ``law0`` (by mode;
    ``law1``: unused, a team of kinds' second law, ``ftf_mj.native.mixed_kernels``)."""
    n = int(P[H_N])
    scratch = int(P[H_UD_SCRATCH]) + 10 * n
    lead = ud[scratch:scratch + 6].reshape((3, 2))
    fault_gains(P, t, qpos, qvel, ud)
    leader(P, t, act, lead)
    if P[H_DOMAIN] == AGENTS:  # the leader's derivative (v, o_0) for its act block
        out = int(P[H_UD_LEADER])
        ud[out], ud[out + 1] = lead[1, 0], lead[1, 1]
        ud[out + 2], ud[out + 3] = lead[2, 0], lead[2, 1]
    markers(P, lead, mocap_pos)
    mode = P[H_MODE]
    if mode != EXTERNAL:
        refresh_broadcasts(P, t, act, ud)  # stale broadcasts' sample-and-hold (comm faults)
    if mode == CONTINUOUS:
        if not law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud, law0):
            freeze(P, ctrl, ud)
    elif mode == ZOH:
        zoh = int(P[H_UD_ZOH])
        period, dt = P[H_PERIOD], P[H_DT]
        due = t >= ud[zoh + Z_NEXT] - 0.25 * dt
        if P[H_RK4] != 0.0:  # RK4's last stage of the previous step shares this time
            due = due and ud[zoh + Z_LAST] >= ud[zoh + Z_NEXT] - 0.25 * dt
        ud[zoh + Z_LAST] = t
        if due:
            if law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud, law0):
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
        for k in range(4):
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
