"""The mixed team's compiled world: the homogeneous kernels, per kind.

A mixed block (``ftf_mj.native.mixed_layout``) holds one sub-block per kind of follower. At
every integrator stage ``control`` runs, in the order of ``ftf_mj.native.kernels.control``:

* each kind's fault gains g phi, g psi (``fault_gains`` on its sub-block: the kind's
  coefficient g_i and fault masks), the shared leader x_d(t) (``leader`` on the team block),
  each kind's markers;
* the law (``law`` below): each kind measures its rows (task-space tip or position), *one*
  ``estimator_kernel`` on the team block (its whole graph, every follower's act), then kind
  k's law kernel (the k-th part of the team's compiled law, ``law0`` / ``law1``: the
  task-space law for the arms, the formation law for the point masses) on its sub-block and
  rows; then the checks and ctrl, as ``kernels.law``.

``plant_force`` adds each kind's plant terms. The act_dot step is the homogeneous
``kernels.write_act_dot`` on the team block (every follower's state has the same size there).
The numpy reference is ``ftf_mj.controllers.mixed.MixedController`` (tests/test_mixed.py checks
the two agree to 1e-12 relative).
"""

from __future__ import annotations

import math

from ftf_mj.controllers.estimator import estimator_kernel, refresh_broadcasts
from ftf_mj.native import kernels
from ftf_mj.native.common import jit
from ftf_mj.native.kernels import template
from ftf_mj.native.layout import (
    A_ACT,
    CONTINUOUS,
    EXTERNAL,
    H_AGENT,
    H_AGENT_WIDTH,
    H_DT,
    H_LAW,
    H_MODE,
    H_N,
    H_NSIGNAL,
    H_PERIOD,
    H_RK4,
    H_STATE,
    H_UD_DSTATE,
    H_UD_SCRATCH,
    H_UD_SIGNAL,
    H_UD_STATUS,
    H_UD_ZOH,
    U_AGENT,
    U_CODE,
    Z_LAST,
    Z_NEXT,
    ZOH,
)
from ftf_mj.native.mixed_layout import (
    M_NTEAMS,
    T_COUNT,
    T_DOMAIN,
    T_FIRST,
    T_START,
    TEAM_HEADER,
    TEAM_WIDTH,
)


@jit
def team(P, k):
    """Kind k's sub-block (a view), its first row and its number of rows, its domain code."""
    row = int(P[H_LAW]) + TEAM_HEADER + k * TEAM_WIDTH
    start = int(P[row + T_START])
    return P[start:], int(P[row + T_FIRST]), int(P[row + T_COUNT]), P[row + T_DOMAIN]


@jit
def n_teams(P):
    return int(P[int(P[H_LAW]) + M_NTEAMS])


@jit
def plant_force(P, t, qpos, qvel, qfrc, ud):
    """Each kind's plant terms (friction and d_i(t), or f^T theta and d_i(x, t))."""
    for k in range(n_teams(P)):
        S, first, count, domain = team(P, k)
        kernels.plant_force(S, t, qpos, qvel, qfrc, ud)


@template
def law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud, law0, law1):
    """Measure (per kind), estimate (the team), control (kind k: ``law<k>``): ctrl and d/dt
    of the states; the checks of ``kernels.law``."""
    n = int(P[H_N])
    size = int(P[H_STATE])
    status = int(P[H_UD_STATUS])
    nsig = int(P[H_NSIGNAL])
    scratch = int(P[H_UD_SCRATCH])
    position = ud[scratch:scratch + 2 * n].reshape((n, 2))
    velocity = ud[scratch + 2 * n:scratch + 4 * n].reshape((n, 2))
    q = ud[scratch + 4 * n:scratch + 6 * n].reshape((n, 2))
    qd = ud[scratch + 6 * n:scratch + 8 * n].reshape((n, 2))
    u = ud[scratch + 8 * n:scratch + 10 * n].reshape((n, 2))
    dst = int(P[H_UD_DSTATE])
    dstate = ud[dst:dst + n * size].reshape((n, size))
    sig0 = int(P[H_UD_SIGNAL])
    signals = ud[sig0:sig0 + n * nsig].reshape((n, nsig))
    for k in range(n_teams(P)):
        S, a, c, domain = team(P, k)
        kernels.measure(S, qpos, qvel, site_xpos, cvel, subtree_com, position[a:a + c],
                        velocity[a:a + c], q[a:a + c], qd[a:a + c])
    if not kernels.inputs_finite(P, t, act, position, velocity, ud):
        return False
    estimator_kernel(P, t, act, lead, dstate, ud)  # one estimator over the whole team
    for k in range(n_teams(P)):
        S, a, c, domain = team(P, k)
        ok = ud[status + U_CODE] == 0.0
        if k == 0:
            law0(S, t, position[a:a + c], velocity[a:a + c], q[a:a + c], qd[a:a + c], act,
                 dstate[a:a + c], u[a:a + c], signals[a:a + c], ud)
        else:
            law1(S, t, position[a:a + c], velocity[a:a + c], q[a:a + c], qd[a:a + c], act,
                 dstate[a:a + c], u[a:a + c], signals[a:a + c], ud)
        if ok and ud[status + U_CODE] != 0.0:  # the kind's row -> the team's follower
            ud[status + U_AGENT] += a
    return kernels.write_ctrl(P, t, u, ctrl, ud)


@template
def control(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, mocap_pos, ctrl, ud, law0,
            law1):
    """``kernels.control`` for a mixed team: per-kind faults and markers, the leader x_d(t),
    then the law by mode (kind k's rows: ``law<k>``)."""
    n = int(P[H_N])
    scratch = int(P[H_UD_SCRATCH]) + 10 * n
    lead = ud[scratch:scratch + 6].reshape((3, 2))
    for k in range(n_teams(P)):
        S, a, c, domain = team(P, k)
        kernels.fault_gains(S, t, qpos, qvel, ud)
    kernels.leader(P, t, act, lead)  # x_d(t): the team block is not an agents block
    for k in range(n_teams(P)):
        S, a, c, domain = team(P, k)
        kernels.markers(S, lead, mocap_pos)
    mode = P[H_MODE]
    if mode != EXTERNAL:
        refresh_broadcasts(P, t, act, ud)
    if mode == CONTINUOUS:
        if not law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud, law0,
                   law1):
            kernels.freeze(P, ctrl, ud)
    elif mode == ZOH:  # as kernels.control
        zoh = int(P[H_UD_ZOH])
        period, dt = P[H_PERIOD], P[H_DT]
        due = t >= ud[zoh + Z_NEXT] - 0.25 * dt
        if P[H_RK4] != 0.0:
            due = due and ud[zoh + Z_LAST] >= ud[zoh + Z_NEXT] - 0.25 * dt
        ud[zoh + Z_LAST] = t
        if due:
            if law(P, t, qpos, qvel, act, site_xpos, cvel, subtree_com, lead, ctrl, ud, law0,
                   law1):
                size = int(P[H_STATE])
                agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
                dst = int(P[H_UD_DSTATE])
                for i in range(n):
                    base = int(P[agent0 + i * width + A_ACT])
                    for k in range(size):
                        act[base + k] += period * ud[dst + i * size + k]
            else:
                kernels.freeze(P, ctrl, ud)
            ud[zoh + Z_NEXT] = (math.floor((t + 0.25 * dt) / period) + 1.0) * period


__all__ = ["control", "law", "plant_force"]
