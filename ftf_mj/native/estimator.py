"""The distributed finite-time leader estimator compiled: (E0)-(Fb), m = 2, n = 2, in MuJoCo.

The compiled twin of ``ftf_mj.controllers.estimator.LeaderEstimator`` (its numpy reference,
whose module docstring holds the equations and the symbol table). The engine runs it on every
follower before a law's kernel, whatever the law (every compiled law's state starts with the
estimator's fields, ``ftf_mj.native.layout.ESTIMATOR_STATE``), so it lives with the engine;
``tests/test_native.py`` and ``tests/test_comm.py`` check it against the reference.

``comm_interval`` finds the communication schedule's interval containing t (the block's comm
section, ``ftf_mj.comm``); ``refresh_broadcasts`` keeps the stale broadcasts' sample-and-hold
(docs/communication.md).
"""

from __future__ import annotations

import math

from ftf_mj.native.common import jit
from ftf_mj.native.common import sig as sig_scalar
from ftf_mj.native.common import sign as sign_scalar
from ftf_mj.native.layout import (
    A_ACT,
    A_PINNING,
    B_AGENT,
    B_END,
    B_PERIOD,
    B_START,
    BROADCAST_SIZE,
    C_NINT,
    C_NSTALE,
    COMM_HEADER,
    E_ALPHA,
    E_BETA,
    E_GAMMA,
    E_KAPPA1,
    E_KAPPA2,
    E_KAPPA_ETA,
    E_KAPPA_RHO,
    E_KAPPA_XI,
    H_ADJ,
    H_AGENT,
    H_AGENT_WIDTH,
    H_COMM,
    H_DT,
    H_EST,
    H_N,
    H_RK4,
    H_UD_COMM,
    HELD_WIDTH,
    I_END,
    INTERVAL_FIELDS,
    STALE_WIDTH,
    W_LAST,
    W_SOURCE,
    X_ETA,
    X_RHO,
    X_XHAT,
    X_XI,
)


@jit
def comm_interval(P, t):
    """First entry of the comm-section row of the interval containing t (-1: fixed graph)."""
    c = int(P[H_COMM])
    if c == 0:
        return -1
    n = int(P[H_N])
    row_width = INTERVAL_FIELDS + n + n * n
    r = c + COMM_HEADER
    for _ in range(int(P[c + C_NINT]) - 1):
        if t < P[r + I_END]:
            return r
        r += row_width
    return r


@jit
def refresh_broadcasts(P, t, act, ud):
    """Stale broadcasts (sample-and-hold): at the first physics step at or after every
    t_k = start + k tau of an active hold, copy follower j's (xhat, eta) from act; point
    follower j's source at its held values (-1: live). Called at every control callback."""
    c = int(P[H_COMM])
    if c == 0 or P[c + C_NSTALE] == 0.0:
        return
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    u = int(P[H_UD_COMM])
    dt = P[H_DT]
    # a sample is the state at a step's start: on the dt grid and, for RK4, not a predicted
    # stage (stages 2-4 follow a callback at an earlier time; a step's first stage, or a
    # mj_forward, follows one at the same time: the previous step's last stage)
    on_grid = abs(t - dt * math.floor(t / dt + 0.5)) < 0.25 * dt
    if P[H_RK4] != 0.0:
        on_grid = on_grid and ud[u + W_LAST] >= t - 0.25 * dt
    ud[u + W_LAST] = t
    for j in range(n):
        ud[u + W_SOURCE + j] = -1.0
    rows = c + COMM_HEADER + int(P[c + C_NINT]) * (INTERVAL_FIELDS + n + n * n)
    for s in range(int(P[c + C_NSTALE])):
        r = rows + s * STALE_WIDTH
        start, period = P[r + B_START], P[r + B_PERIOD]
        if not (start <= t < P[r + B_END]):
            continue
        slot = u + W_SOURCE + n + s * HELD_WIDTH
        due = ud[slot] if ud[slot] > 0.0 else start
        j = int(P[r + B_AGENT])
        if on_grid and t >= due - 0.25 * dt:
            base = int(P[agent0 + j * width + A_ACT])
            for k in range(BROADCAST_SIZE):
                ud[slot + 1 + k] = act[base + k]
            ud[slot] = start + (math.floor((t - start + 0.25 * dt) / period) + 1.0) * period
        if ud[slot] > 0.0:  # sampled at least once
            ud[u + W_SOURCE + j] = slot + 1


@jit
def estimator_kernel(P, t, act, lead, dstate, ud):
    """d/dt (xhat, eta, xi, rho) of every follower into dstate (N, S) (the same offsets), on
    the graph of the interval containing t; neighbours' held broadcasts from ud."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    r = comm_interval(P, t)
    source = -1  # userdata index of the sources of the neighbours' broadcasts (-1: all live)
    if r < 0:  # the fixed graph
        adj = int(P[H_ADJ])
        pin0, pin_step = agent0 + A_PINNING, width
    else:  # a_ij(t), a_i0(t) of the interval
        adj = r + INTERVAL_FIELDS + n
        pin0, pin_step = r + INTERVAL_FIELDS, 1
        if P[int(P[H_COMM]) + C_NSTALE] != 0.0:
            source = int(P[H_UD_COMM]) + W_SOURCE
    est = int(P[H_EST])
    kappa1, kappa2 = P[est + E_KAPPA1], P[est + E_KAPPA2]
    kappa_eta, kappa_xi, kappa_rho = P[est + E_KAPPA_ETA], P[est + E_KAPPA_XI], P[est + E_KAPPA_RHO]
    alpha, beta, gamma = P[est + E_ALPHA], P[est + E_BETA], P[est + E_GAMMA]
    for i in range(n):
        row = agent0 + i * width
        base = int(P[row + A_ACT])
        pinning = P[pin0 + i * pin_step]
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
                    held = int(ud[source + j]) if source >= 0 else -1
                    if held >= 0:  # follower j's stale broadcast b_j
                        s0 += a * ud[held + X_XHAT + d]
                        s1 += a * ud[held + X_XHAT + 2 + d]
                        s2 += a * ud[held + X_ETA + d]
                    else:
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
            dstate[i, X_XHAT + d] = own1 + kappa1 * sig_scalar(e0, gamma)
            dstate[i, X_XHAT + 2 + d] = own2 + kappa2 * sig_scalar(e1, beta)
            # (Eb): eta_i' = kappa_eta [sig^alpha(e^eta) + sgn(e^eta)]
            dstate[i, X_ETA + d] = kappa_eta * (sig_scalar(e2, alpha) + sign_scalar(e2))
            # (Fb), (Fa): rho' = kappa_rho a_i0 sgn(.), xi' = rho + kappa_xi a_i0 sig^(1/2)(.)
            dstate[i, X_RHO + d] = kappa_rho * pinning * sign_scalar(e3)
            dstate[i, X_XI + d] = rho + kappa_xi * pinning * (sign_scalar(e3) * math.sqrt(abs(e3)))


__all__ = ["comm_interval", "estimator_kernel", "refresh_broadcasts"]
