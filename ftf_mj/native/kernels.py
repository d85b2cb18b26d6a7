"""The paper's world compiled: faults, plant terms, reference, estimator and both laws (numba).

These are the compiled twins of the numpy references, line for line:

=====================  =========================================  ============================
kernel                 numpy reference                            paper
=====================  =========================================  ============================
``fault_gains``        ``ftf_mj.faults.FaultInjector.evaluate``   (Fault), (FaultManipulator)
``plant_force``        ``ftf_mj.plant.AgentsPlant/ArmsPlant``     (SFollower), Section V-B
``leader``             ``ftf_mj.reference.Leader/Circle``         (leaderinput), (Desired...)
``estimator``          ``ftf_mj.controllers.estimator``           (E0)-(Fb), (EEstimator)
``formation_law``      ``ftf_mj.controllers.formation``           (S1)-(S14)
``taskspace_law``      ``ftf_mj.controllers.taskspace``           (SlidingError)-(AdaptiveLawZ2)
``nussbaum``           ``ftf_mj.controllers.nussbaum``            (S11), (B7)
=====================  =========================================  ============================

``tests/test_native.py`` checks every output against the reference on random states to 1e-12
relative. The kernels read the parameter block ``P`` (``ftf_mj.native.layout``) and plain
arrays; ``ftf_mj.native.callbacks`` maps MuJoCo's raw pointers onto those arrays. The estimator
kernel is written for the paper's order m = 2 in the plane (n = 2), the case of both examples.

Information pattern: follower i's law reads its own measurements, the leader only where
a_i0 > 0 (``A_PINNING``), and its in-neighbours' estimates xhat_j (a_ij > 0).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ftf_mj.native.layout import (
    A_ACT, A_BASE_X, A_BASE_Z, A_BODY, A_CTRL0, A_CTRL1, A_DOF0, A_DOF1, A_MOCAP, A_OFFSET0,
    A_OFFSET1, A_P, A_PINNING, A_QPOS0, A_QPOS1, A_ROOT, A_SITE, A_THETA0, A_THETA1, AGENTS,
    CONTINUOUS, E_ALPHA, E_BETA, E_GAMMA, E_KAPPA1, E_KAPPA2, E_KAPPA_ETA, E_KAPPA_RHO,
    E_KAPPA_XI, F_COEF_KIND, F_COEF_OFFSET, F_ENABLED, F_NSPEC, F_WIDTH, FAULT_HEADER, H_ADJ,
    H_AGENT, H_AGENT_WIDTH, H_DOMAIN, H_FIRST_LAW_ACTUATOR, H_LEADER_ACT, H_LEADER_ACTUATOR, H_EST, H_FAULT, H_KAPPA_MAX, H_LAW, H_MAX_CTRL, H_MODE,
    H_N, H_NSIGNAL, H_NUSSBAUM, H_NUSSBAUM_OFFSET, H_NUSSBAUM_SCALE, H_PERIOD, H_PLANT, H_REF,
    H_RK4, H_STATE, H_UD_COEF, H_UD_DSTATE, H_UD_GAIN, H_UD_BIAS, H_UD_LEADER, H_UD_PLANT,
    H_UD_SCRATCH, H_UD_SIGNAL, H_UD_STATUS, H_UD_ZOH, H_DT, L_DELTA0, L_DELTA_DECAY, L_FEEDFORWARD,
    L_GAMMA_EPS, L_GAMMA_THETA, L_K1, L_K2, L_K_KAPPA, P_FC, P_FV, P_ON1, P_ON2, P_SCALE,
    Q_CTRL, Q_J_HAT, Q_KAPPA, Q_MEASUREMENT, Q_STATE, R_AMPLITUDE, R_CENTER0, R_CENTER1, R_MOCAP,
    R_OMEGA, R_RADIUS, S_AMPLITUDE, S_BIAS, S_DUTY, S_END, S_FREQUENCY, S_GAIN, S_KIND, S_PERIOD,
    S_PHASE, S_START, SPEC_FIELDS, STATUS_DIVERGED, T_ALPHA_R, T_ALPHA_X, T_DELTA0,
    T_DELTA_DECAY, T_GAMMA_EPS, T_GAMMA_THETA, T_GRAVITY, T_K_KAPPA, T_K_S, T_LAMBDA_A,
    T_SINGULAR_TOL, U_AGENT, U_CODE, U_QUANTITY, U_TIME, U_VALUE, X_ETA, X_RHO, X_XHAT, X_XI,
    Z_LAST, Z_NEXT, ZOH,
)

jit = numba.njit(cache=True, fastmath=False, error_model="numpy")


# -- small pieces ------------------------------------------------------------------------------


@jit
def sign(x):
    """sgn(x) with sgn(0) = 0 (numpy's ``np.sign``)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0 * x  # 0, or NaN for NaN


@jit
def sig(x, a):
    """sig^a(x) = sgn(x) |x|^a (Section II-A)."""
    return sign(x) * abs(x) ** a


@jit
def nussbaum(code, scale, offset, kappa):
    """N(kappa) of the registered families (``ftf_mj.controllers.nussbaum``)."""
    if code == 1:  # paper: exp(k^2) cos(pi k / 2)
        core = math.exp(kappa * kappa) * math.cos(0.5 * math.pi * kappa)
    elif code == 2:  # kappa2_cos
        core = kappa * kappa * math.cos(kappa)
    else:  # sqrt_cos
        core = kappa * math.cos(math.sqrt(abs(kappa)))
    return scale * core + offset


@jit
def diverge(ud, status, t, agent, quantity, value):
    """Record the first divergence in the status word (time, 1-based agent, quantity)."""
    if ud[status + U_CODE] == 0.0:
        ud[status + U_CODE] = STATUS_DIVERGED
        ud[status + U_TIME] = t
        ud[status + U_AGENT] = agent + 1
        ud[status + U_QUANTITY] = quantity
        ud[status + U_VALUE] = value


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


@jit
def estimator(P, act, lead, dstate):
    """d/dt (xhat, eta, xi, rho) of every follower into dstate (N, S) (the same offsets)."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    adj = int(P[H_ADJ])
    est = int(P[H_EST])
    kappa1, kappa2 = P[est + E_KAPPA1], P[est + E_KAPPA2]
    kappa_eta, kappa_xi, kappa_rho = P[est + E_KAPPA_ETA], P[est + E_KAPPA_XI], P[est + E_KAPPA_RHO]
    alpha, beta, gamma = P[est + E_ALPHA], P[est + E_BETA], P[est + E_GAMMA]
    for i in range(n):
        row = agent0 + i * width
        base = int(P[row + A_ACT])
        pinning = P[row + A_PINNING]
        for d in range(2):
            own0 = act[base + X_XHAT + d]  # xhat_{i,1}
            own1 = act[base + X_XHAT + 2 + d]  # xhat_{i,2}
            own2 = act[base + X_ETA + d]  # eta_i
            own3 = act[base + X_XI + d]  # xi_i
            rho = act[base + X_RHO + d]
            # consensus errors of the blocks xhat_1, xhat_2, eta, and the (Fa)/(Fb) error
            e0 = 0.0
            e1 = 0.0
            e2 = 0.0
            e3 = 0.0
            if pinning > 0.0:  # leader terms a_i0 (target - own), only where pinned
                e0 = pinning * (lead[0, d] - own0)
                e1 = pinning * (lead[1, d] - own1)
                e2 = pinning * (rho - own2)
                e3 = lead[1, d] - own3  # weight 1 in (Fa), (Fb)
            # + sum_j a_ij (own_j - own_i)
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            deg = 0.0
            for j in range(n):
                a = P[adj + i * n + j]
                if a != 0.0:
                    bj = int(P[agent0 + j * width + A_ACT])
                    s0 += a * act[bj + X_XHAT + d]
                    s1 += a * act[bj + X_XHAT + 2 + d]
                    s2 += a * act[bj + X_ETA + d]
                    deg += a
            e0 += s0 - deg * own0
            e1 += s1 - deg * own1
            e2 += s2 - deg * own2
            # (E0), (Ea): xhat_{i,1}' = xhat_{i,2} + kappa_1 sig^gamma(e_1),
            #             xhat_{i,2}' = eta_i + kappa_2 sig^beta(e_2)
            dstate[i, X_XHAT + d] = own1 + kappa1 * sig(e0, gamma)
            dstate[i, X_XHAT + 2 + d] = own2 + kappa2 * sig(e1, beta)
            # (Eb): eta_i' = kappa_eta [sig^alpha(e^eta) + sgn(e^eta)]
            dstate[i, X_ETA + d] = kappa_eta * (sig(e2, alpha) + sign(e2))
            # (Fb), (Fa): rho' = kappa_rho a_i0 sgn(.), xi' = rho + kappa_xi a_i0 sig^(1/2)(.)
            dstate[i, X_RHO + d] = kappa_rho * pinning * sign(e3)
            dstate[i, X_XI + d] = rho + kappa_xi * pinning * (sign(e3) * math.sqrt(abs(e3)))


# -- the laws ------------------------------------------------------------------------------------


@jit
def formation_law(P, t, position, velocity, act, dstate, u, signals, ud):
    """Eq. (Controller), m = 2, for every follower: u (N, 2), d/dt of kappa, eps_hat, theta_hat."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    law = int(P[H_LAW])
    k1, k2, k_kappa = P[law + L_K1], P[law + L_K2], P[law + L_K_KAPPA]
    gamma_eps, gamma_theta = P[law + L_GAMMA_EPS], P[law + L_GAMMA_THETA]
    delta0, decay = P[law + L_DELTA0], P[law + L_DELTA_DECAY]
    feedforward = P[law + L_FEEDFORWARD] != 0.0
    status = int(P[H_UD_STATUS])
    if decay == 0.0:
        delta_sq = delta0 ** 2
    else:
        delta_sq = (delta0 * math.exp(-decay * t)) ** 2
    for i in range(n):
        row = agent0 + i * width
        base = int(P[row + A_ACT])
        kappa = act[base + 10]
        if not abs(kappa) <= P[H_KAPPA_MAX]:
            diverge(ud, status, t, i, Q_KAPPA, kappa)
        nu = nussbaum(P[H_NUSSBAUM], P[H_NUSSBAUM_SCALE], P[H_NUSSBAUM_OFFSET], kappa)  # (S11)
        y0, y1 = position[i, 0], position[i, 1]
        v0, v1 = velocity[i, 0], velocity[i, 1]
        th0, th1 = act[base + 13], act[base + 14]
        # f = [[-sin y1, v2], [v1, -y2]] (rows: parameters); drift = f^T theta_hat
        f00, f01, f10, f11 = -math.sin(y0), v1, v0, -y1
        drift0 = f00 * th0 + f10 * th1
        drift1 = f01 * th0 + f11 * th1
        dkappa = 0.0
        for d in range(2):
            z1 = position[i, d] - act[base + X_XHAT + d] - P[row + A_OFFSET0 + d]  # (S1)
            z2 = (velocity[i, d] - act[base + X_XHAT + 2 + d]) + k1 * z1  # (S2)
            dz2_star = -k1 * (velocity[i, d] - dstate[i, X_XHAT + d])  # (S4)
            z_delta = z2 / math.sqrt(z2 ** 2 + delta_sq)  # (S13)
            drift = drift0 if d == 0 else drift1
            ub = k2 * z2 + z1 - dz2_star + drift + z_delta * act[base + 11 + d]  # (S12)
            if feedforward:
                ub = ub - dstate[i, X_XHAT + 2 + d]
            u[i, d] = nu * ub  # (S11)
            dstate[i, 11 + d] = gamma_eps * z_delta * z2  # (S13)
            dkappa += z2 * ub
            signals[i, 1 + d], signals[i, 3 + d], signals[i, 5 + d] = z1, z2, ub
        z2_0, z2_1 = signals[i, 3], signals[i, 4]
        dstate[i, 10] = k_kappa * dkappa  # (S14)
        dstate[i, 13] = gamma_theta * (f00 * z2_0 + f01 * z2_1)  # (S14)
        dstate[i, 14] = gamma_theta * (f10 * z2_0 + f11 * z2_1)
        signals[i, 0] = nu


@jit
def taskspace_law(P, t, position, velocity, q, qd, act, dstate, u, signals, ud):
    """Eqs. (SlidingError)-(AdaptiveLawZ2) for every arm: tau (N, 2) and the state derivatives."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    law = int(P[H_LAW])
    ax, ar, k_s = P[law + T_ALPHA_X], P[law + T_ALPHA_R], P[law + T_K_S]
    gamma_theta, lambda_a = P[law + T_GAMMA_THETA], P[law + T_LAMBDA_A]
    gamma_eps, k_kappa = P[law + T_GAMMA_EPS], P[law + T_K_KAPPA]
    delta = P[law + T_DELTA0] * math.exp(-P[law + T_DELTA_DECAY] * t)
    tol, grav = P[law + T_SINGULAR_TOL], P[law + T_GRAVITY]
    status = int(P[H_UD_STATUS])
    for i in range(n):
        base = int(P[agent0 + i * width + A_ACT])
        x0, x1 = position[i, 0], position[i, 1]
        xd0, xd1 = velocity[i, 0], velocity[i, 1]
        chi0, chi1 = act[base + X_XHAT], act[base + X_XHAT + 1]
        vt0, vt1 = act[base + X_XHAT + 2], act[base + X_XHAT + 3]
        int0, int1 = act[base + 10], act[base + 11]
        kappa = act[base + 12]
        e_x0, e_x1 = x0 - chi0, x1 - chi1  # (SlidingError)
        s_x0 = (xd0 - vt0) + ax * e_x0
        s_x1 = (xd1 - vt1) + ax * e_x1
        q1, q2 = q[i, 0], q[i, 1]
        qd1, qd2 = qd[i, 0], qd[i, 1]
        s1, s2, s12 = math.sin(q1), math.sin(q2), math.sin(q1 + q2)
        c1, c2, c12 = math.cos(q1), math.cos(q2), math.cos(q1 + q2)
        a1, a2, a3, a4 = act[base + 20], act[base + 21], act[base + 22], act[base + 23]
        # J_hat = J(q; a_hat), Eq. (Kinematicscartesian) with a -> a_hat
        j12 = -a2 * s12
        j22 = a4 * c12
        j11 = j12 - a1 * s1
        j21 = j22 + a3 * c1
        det = j11 * j22 - j12 * j21
        if not abs(det) >= tol:
            diverge(ud, status, t, i, Q_J_HAT, det)
        inv_det = 1.0 / det  # J_hat^+ = J_hat^{-1} = adj(J_hat) / det J_hat (2 x 2)
        w1 = vt0 - ax * e_x0 - ar * int0
        w2 = vt1 - ax * e_x1 - ar * int1
        r1 = (j22 * w1 - j12 * w2) * inv_det  # q'_r, (SS2)
        r2 = (j11 * w2 - j21 * w1) * inv_det
        sv1, sv2 = qd1 - r1, qd2 - r2  # s = q' - q'_r
        js1 = j11 * sv1 + j12 * sv2  # J_hat s
        js2 = j21 * sv1 + j22 * sv2
        # a_hat' = Lambda Z^T (s_x + alpha_r int s_x - J_hat s), (AdaptiveLawZ2)
        w12 = qd1 + qd2
        pred1 = lambda_a * ((s_x0 + ar * int0) - js1)
        pred2 = lambda_a * ((s_x1 + ar * int1) - js2)
        ad1, ad2 = -s1 * qd1 * pred1, -s12 * w12 * pred1
        ad3, ad4 = c1 * qd1 * pred2, c12 * w12 * pred2
        # d/dt J_hat = (dJ_hat/dq) q' + (dJ_hat/da_hat) a_hat'
        jd12 = -ad2 * s12 - a2 * c12 * w12
        jd22 = ad4 * c12 - a4 * s12 * w12
        jd11 = jd12 - ad1 * s1 - a1 * c1 * qd1
        jd21 = jd22 + ad3 * c1 - a3 * s1 * qd1
        # q''_r = J_hat^{-1} (vartheta' - alpha_x e_x' - alpha_r s_x - (d/dt J_hat) q'_r), (SS3)
        h1 = (dstate[i, X_XHAT + 2] - ax * (xd0 - dstate[i, X_XHAT]) - ar * s_x0) \
            - (jd11 * r1 + jd12 * r2)
        h2 = (dstate[i, X_XHAT + 3] - ax * (xd1 - dstate[i, X_XHAT + 1]) - ar * s_x1) \
            - (jd21 * r1 + jd22 * r2)
        acc1 = (j22 * h1 - j12 * h2) * inv_det
        acc2 = (j11 * h2 - j21 * h1) * inv_det
        # regressor Y(q, q', q'_r, q''_r) (Property 3), row by row
        y12 = acc1 + acc2
        y13 = c2 * (acc1 + y12) - s2 * (qd2 * r1 + w12 * r2)
        y23 = c2 * acc1 + s2 * qd1 * r1
        y14 = grav * c1
        y15 = grav * c12
        th1, th2, th3 = act[base + 15], act[base + 16], act[base + 17]
        th4, th5 = act[base + 18], act[base + 19]
        yth1 = th1 * acc1 + th2 * y12 + th3 * y13 + th4 * y14 + th5 * y15
        yth2 = th2 * y12 + th3 * y23 + th5 * y15
        sd1 = sv1 / math.sqrt(sv1 * sv1 + delta * delta)  # (B777)
        sd2 = sv2 / math.sqrt(sv2 * sv2 + delta * delta)
        ks_js1, ks_js2 = k_s * js1, k_s * js2
        # (B77): u = Y theta_hat - J_hat^T K_s J_hat s - diag(s_delta) eps_hat
        u1 = (yth1 - (j11 * ks_js1 + j21 * ks_js2)) - sd1 * act[base + 13]
        u2 = (yth2 - (j12 * ks_js1 + j22 * ks_js2)) - sd2 * act[base + 14]
        if not abs(kappa) <= P[H_KAPPA_MAX]:
            diverge(ud, status, t, i, Q_KAPPA, kappa)
        nu = nussbaum(P[H_NUSSBAUM], P[H_NUSSBAUM_SCALE], P[H_NUSSBAUM_OFFSET], kappa)
        u[i, 0] = nu * u1  # (B7)
        u[i, 1] = nu * u2
        dstate[i, 10] = s_x0  # d/dt int s_x
        dstate[i, 11] = s_x1
        dstate[i, 12] = -k_kappa * (sv1 * u1 + sv2 * u2)  # (B77)
        dstate[i, 13] = gamma_eps * sd1 * sv1  # (B777)
        dstate[i, 14] = gamma_eps * sd2 * sv2
        # (AdaptiveLawY): theta_hat' = -Gamma_theta Y^T s
        dstate[i, 15] = -gamma_theta * (acc1 * sv1)
        dstate[i, 16] = -gamma_theta * (y12 * (sv1 + sv2))
        dstate[i, 17] = -gamma_theta * (y13 * sv1 + y23 * sv2)
        dstate[i, 18] = -gamma_theta * (y14 * sv1)
        dstate[i, 19] = -gamma_theta * (y15 * (sv1 + sv2))
        dstate[i, 20], dstate[i, 21], dstate[i, 22], dstate[i, 23] = ad1, ad2, ad3, ad4
        signals[i, 0] = nu
        signals[i, 1], signals[i, 2] = e_x0, e_x1
        signals[i, 3], signals[i, 4] = sv1, sv2
        signals[i, 5] = det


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


@jit
def law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud):
    """Measure, estimate, control: write ctrl and the state derivatives (userdata)."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    size = int(P[H_STATE])
    status = int(P[H_UD_STATUS])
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
    for i in range(n):
        if not (math.isfinite(position[i, 0]) and math.isfinite(position[i, 1])
                and math.isfinite(velocity[i, 0]) and math.isfinite(velocity[i, 1])):
            diverge(ud, status, t, i, Q_MEASUREMENT, 0.0)
        base = int(P[agent0 + i * width + A_ACT])
        for k in range(size):
            if not math.isfinite(act[base + k]):
                diverge(ud, status, t, i, Q_STATE, act[base + k])
    if ud[status + U_CODE] != 0.0:
        return False
    estimator(P, act, lead, dstate)
    if P[H_DOMAIN] == AGENTS:
        formation_law(P, t, position, velocity, act, dstate, u, signals, ud)
    else:
        taskspace_law(P, t, position, velocity, q, qd, act, dstate, u, signals, ud)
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


@jit
def control(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, mocap_pos, ctrl, ud):
    """The control callback's work at one integrator stage: faults, leader, law (by mode)."""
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
    if mode == CONTINUOUS:
        if not law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud):
            freeze(P, ctrl, ud)
    elif mode == ZOH:
        zoh = int(P[H_UD_ZOH])
        period, dt = P[H_PERIOD], P[H_DT]
        due = t >= ud[zoh + Z_NEXT] - 0.25 * dt
        if P[H_RK4] != 0.0:  # RK4's last stage of the previous step shares this time
            due = due and ud[zoh + Z_LAST] >= ud[zoh + Z_NEXT] - 0.25 * dt
        ud[zoh + Z_LAST] = t
        if due:
            if law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud):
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
def act_dot(P, actuator, act_dot_, ud):
    """The act-dynamics callback's work for one user-dynamics actuator; returns its first entry."""
    if actuator == int(P[H_LEADER_ACTUATOR]):
        adr, out = int(P[H_LEADER_ACT]), int(P[H_UD_LEADER])
        for k in range(4):
            act_dot_[adr + k] = ud[out + k]
        return ud[out]
    first = int(P[H_FIRST_LAW_ACTUATOR])
    i = actuator - first
    if first < 0 or i < 0 or i >= int(P[H_N]) or P[H_MODE] != CONTINUOUS:
        return 0.0  # zero-order hold: the states change only at samples
    size = int(P[H_STATE])
    adr = int(P[int(P[H_AGENT]) + i * int(P[H_AGENT_WIDTH]) + A_ACT])
    dst = int(P[H_UD_DSTATE]) + i * size
    for k in range(size):
        act_dot_[adr + k] = ud[dst + k]
    return ud[dst]
