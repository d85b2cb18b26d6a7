"""The env's task compiled: flat and dictionary observation, errors, reward terms and log of one
member at one time (``ftf_mj.native.envstep`` calls ``observe`` after the physics).

The numbers are the numpy formulas of the envs' reference (``ftf_mj.envs.observation``,
``ftf_mj.envs.reward``), operation for operation: elementwise arithmetic in the same order,
and every mean or sum over the followers in numpy's own summation order (``np_sum``, numpy's
pairwise sum), so that rewards, errors, the dictionary observation and the flat observation's
entries equal the numpy ones bit for bit (tests/test_env_step.py). Two numbers are left to
numpy: the v1 reward's tanh (numpy's vectorised tanh is not the C library's) and the
sum_j a_ij (z_i - z_j) of the ladder's ``nb_err`` (numpy's matmul, which these graphs' 0/1
weights make the plain sum it is here).

A member's numbers live in one float64 row ``X`` (its segments' starts in the task vector
``T``, ``x_layout``): the action handed in, the estimate, the readouts, the step's input and
frame, the errors and reward terms, and the episode's log (times, errors, leader path,
efforts); the flat observation is a float32 row, the dictionary observation a float64 row
cast to the observation's dtype when asked (``dict_layout``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True, error_model="numpy")

# -- the task vector T -----------------------------------------------------------------------
LEGACY, LADDER = 0, 1  # flat observation layouts: v1 (``feature_names``), v2 (ladder)
BOUNDED, COST, RATIO = 0, 1, 2  # reward modes
(T_LAYOUT, T_JOINTS, T_BOUND, T_HORIZON, T_ACTION_BOUND, T_NORMALIZE, T_CLIP, T_HIGH, T_REWARD,
 T_SCALE, T_EFFORT, T_W_TRACKING, T_W_VELOCITY, T_W_CONTROL, T_PERIOD, T_LP, T_LV, T_LW,
 T_FEATURES, T_LINKS) = range(20)
T_X = 24  # then the X segments' starts (X_FIELDS order)
X_FIELDS = (("action", 2), ("xhat", 4), ("time", 0), ("leader", 0), ("position", 2),
            ("velocity", 2), ("q", 2), ("qdot", 2), ("gain", 2), ("bias", 2), ("u", 2),
            ("last_u", 2), ("e", 1), ("ev", 1), ("effort", 1), ("agent_r", 1), ("terms", 0),
            ("effort_log", 0), ("umax", 0), ("clipped", 0), ("log_index", 0), ("log_t", 0),
            ("log_e", 0), ("log_leader", 0), ("log_effort", 0))
(X_ACTION, X_XHAT, X_TIME, X_LEADER, X_POSITION, X_VELOCITY, X_Q, X_QDOT, X_GAIN, X_BIAS, X_U,
 X_LAST_U, X_E, X_EV, X_EFFORT, X_AGENT_R, X_TERMS, X_EFFORT_LOG, X_UMAX, X_CLIPPED,
 X_LOG_INDEX, X_LOG_T, X_LOG_E, X_LOG_LEADER, X_LOG_EFFORT) = range(T_X, T_X + len(X_FIELDS))
T_D = T_X + len(X_FIELDS)  # then the dict buffer's field starts (DICT_FIELDS order; -1: absent)
DICT_FIELDS = ("time", "position", "velocity", "q", "qdot", "leader", "leader_mask",
               "neighbour_position", "neighbour_velocity", "adjacency", "pinning", "offset")
(D_TIME, D_POSITION, D_VELOCITY, D_Q, D_QDOT, D_LEADER, D_MASK, D_NB_POSITION, D_NB_VELOCITY,
 D_ADJACENCY, D_PINNING, D_OFFSET) = range(T_D, T_D + len(DICT_FIELDS))
T_SIZE = T_D + len(DICT_FIELDS)
TERMS = 4  # reward_tracking, reward_effort | reward_velocity, reward_control, reward

# -- a member's float row F (``ftf_mj.native.envstep``): the simulation's numbers, then the task's
F_MAX_SPEED, F_MAX_POSITION = 0, 1  # the physical ranges of ``Simulation.check``
# (2-5: unused)
F_ROWS = 8  # then one row per follower:
G_ORIGIN, G_SCALE, G_OFFSET = 0, 2, 4  # the output's origin and scale, the offset Delta_i
GROW = 8  # and after the rows (``T_LINKS``), the graph's table (``links``)


def x_layout(n: int, steps: int) -> dict[str, tuple[int, int]]:
    """Start and size of each segment of a member's X row (N followers, an episode of
    ``steps`` env steps)."""
    sizes = {"time": 1, "leader": 4, "terms": TERMS, "effort_log": 1, "umax": 1, "clipped": 2,
             "log_index": 1, "log_t": steps + 1, "log_e": (steps + 1) * n,
             "log_leader": (steps + 1) * 2, "log_effort": steps}
    out, start = {}, 0
    for name, per in X_FIELDS:
        size = per * n if per else sizes[name]
        out[name] = (start, size)
        start += size
    out["size"] = (start, 0)
    return out


def links_width(n: int, intervals: int) -> int:
    """Words of the graph's table: [count, then per interval: start, a_i0 (N), a_ij (N x N)]."""
    return 1 + intervals * (1 + n + n * n)


def links(starts, pinning, adjacency) -> np.ndarray:
    """The graph's table from its intervals' starts (K,), a_i0 (K, N) and a_ij (K, N, N)."""
    rows = [np.concatenate([[s], p, a.ravel()]) for s, p, a in zip(starts, pinning, adjacency)]
    return np.concatenate([[len(rows)]] + rows)


# -- small pieces ---------------------------------------------------------------------------------


@jit
def np_sum(a):
    """sum(a) in numpy's order (``np.add.reduce``: pairwise, 8 accumulators per block)."""
    n = a.size
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
        r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
        i = 8
        while i < n - (n % 8):
            r0 += a[i]
            r1 += a[i + 1]
            r2 += a[i + 2]
            r3 += a[i + 3]
            r4 += a[i + 4]
            r5 += a[i + 5]
            r6 += a[i + 6]
            r7 += a[i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return np_sum(a[:n2]) + np_sum(a[n2:])


@jit
def seg(x, T, field, n, width):
    """Segment ``field`` of the X row ``x`` as an (n, width) view."""
    s = int(T[field])
    return x[s:s + n * width].reshape((n, width))


@jit
def inputs(law, x, T, n):
    """The designed input u (n, 2) into the X row's ``u``: the action clipped to the Box and
    scaled (``FtfEnvBase.input_from_action``), or (a compiled law) left for its ctrl."""
    u = seg(x, T, X_U, n, 2)
    if law:
        return u
    a = seg(x, T, X_ACTION, n, 2)
    high, b = T[T_HIGH], T[T_ACTION_BOUND]
    for i in range(n):
        for d in range(2):
            v = a[i, d]
            if T[T_CLIP] != 0.0:  # np.clip: NaN stays NaN
                if v > high:
                    v = high
                elif v < -high:
                    v = -high
            if T[T_NORMALIZE] != 0.0:
                v = v * b
            u[i, d] = v
    return u


@jit
def keep_input(x, T, n):
    """The ladder's ``last_u``: the step's designed input."""
    u = seg(x, T, X_U, n, 2)
    last = seg(x, T, X_LAST_U, n, 2)
    for i in range(n):
        last[i, 0], last[i, 1] = u[i, 0], u[i, 1]


@jit
def frame_views(x, T, n):
    return seg(x, T, X_GAIN, n, 2), seg(x, T, X_BIAS, n, 2)


@jit
def output_views(x, T, n):
    lead = int(T[X_LEADER])
    xh = int(T[X_XHAT])
    return (seg(x, T, X_POSITION, n, 2), seg(x, T, X_VELOCITY, n, 2), seg(x, T, X_Q, n, 2),
            seg(x, T, X_QDOT, n, 2), x[lead:lead + 4].reshape((2, 2)),
            x[xh:xh + 4 * n].reshape((n, 2, 2)))


@jit
def interval(Frow, base, t, n):
    """Start of the a_i0 (N), a_ij (N x N) of the interval containing t in the graph's table
    at ``base`` (``CommSchedule.index``: the last interval starting at or before t)."""
    count = int(Frow[base])
    width = 1 + n + n * n
    k = 0
    for j in range(count - 1, -1, -1):
        if Frow[base + 1 + j * width] <= t:
            k = j
            break
    return base + 1 + k * width + 1


# -- the readouts ---------------------------------------------------------------------------------


@jit
def observe(stepped, t, Frow, T, x, flat, d, n):
    """After a step (``stepped``) or a reset: errors, reward terms, observations, log."""
    pos, vel, q, qd, lead, xhat = output_views(x, T, n)
    base = int(T[T_LINKS])
    p0 = interval(Frow, base, t, n)
    pin = Frow[p0:p0 + n]
    A = Frow[p0 + n:p0 + n + n * n].reshape((n, n))
    off = Frow[F_ROWS:F_ROWS + GROW * n].reshape((n, GROW))[:, G_OFFSET:G_OFFSET + 2]
    x[int(T[X_TIME])] = t
    # errors against the true leader (``errors``): ||(y_i - y_0) - Delta_i||, ||y_i' - y_0'||
    e = x[int(T[X_E]):int(T[X_E]) + n]
    ev = x[int(T[X_EV]):int(T[X_EV]) + n]
    for i in range(n):
        a0 = (pos[i, 0] - lead[0, 0]) - off[i, 0]
        a1 = (pos[i, 1] - lead[0, 1]) - off[i, 1]
        e[i] = math.sqrt(a0 * a0 + a1 * a1)
        b0 = vel[i, 0] - lead[1, 0]
        b1 = vel[i, 1] - lead[1, 1]
        ev[i] = math.sqrt(b0 * b0 + b1 * b1)
    if stepped:
        reward(x, T, n, e, ev)
    if T[T_FEATURES] > 0:
        if T[T_LAYOUT] == LADDER:
            ladder_rows(t, x, T, n, pos, vel, q, qd, lead, xhat, pin, A, off, flat)
        else:
            legacy_rows(t, T, n, pos, vel, q, qd, lead, xhat, pin, A, off, flat)
    dictionary(t, T, n, pos, vel, q, qd, lead, pin, A, off, d)
    log(stepped, t, x, T, n, e, lead)


@jit
def reward(x, T, n, e, ev):
    """effort_i = min(||u_i / b||^2 / 2, 1) and the reward terms (``ftf_mj.envs.reward``)."""
    u = seg(x, T, X_U, n, 2)
    b = T[T_ACTION_BOUND]
    effort = x[int(T[X_EFFORT]):int(T[X_EFFORT]) + n]
    sq = np.empty(n)  # ||u_i / b||^2
    for i in range(n):
        a0, a1 = u[i, 0] / b, u[i, 1] / b
        sq[i] = a0 * a0 + a1 * a1
        effort[i] = min(sq[i] / 2, 1.0)
    terms = x[int(T[X_TERMS]):int(T[X_TERMS]) + TERMS]
    mode = T[T_REWARD]
    w = T[T_EFFORT]
    if mode == RATIO:  # mean_i s / (s + e_i) (1 - w effort_i)
        s = T[T_SCALE]
        tracking = np.empty(n)
        weighted = x[int(T[X_AGENT_R]):int(T[X_AGENT_R]) + n]  # follower i's term of the mean
        for i in range(n):
            tracking[i] = s / (s + e[i])
            weighted[i] = tracking[i] * (1.0 - w * effort[i])
        r = np_sum(weighted) / n
        mean = np_sum(tracking) / n
        terms[0], terms[1], terms[2] = mean, r - mean, 0.0
        terms[3] = mean + terms[1]
    elif mode == COST:
        h = T[T_PERIOD]
        e2 = np.empty(n)
        ev2 = np.empty(n)
        for i in range(n):
            e2[i] = e[i] * e[i]
            ev2[i] = ev[i] * ev[i]
        terms[0] = -T[T_W_TRACKING] * (np_sum(e2) / n) * h
        terms[1] = -T[T_W_VELOCITY] * (np_sum(ev2) / n) * h
        terms[2] = -T[T_W_CONTROL] * (np_sum(sq) / n) * h
        terms[3] = (terms[0] + terms[1]) + terms[2]
    else:  # BOUNDED: the tracking term (numpy's tanh) and the sum are the env's
        terms[0] = math.nan
        terms[1] = -w * (np_sum(effort) / n)
        terms[2] = 0.0
        terms[3] = math.nan
    x[int(T[X_EFFORT_LOG])] = np_sum(sq) / n
    umax = 0.0
    for i in range(n):
        umax = max(umax, abs(u[i, 0]), abs(u[i, 1]))
    k = int(T[X_UMAX])
    x[k] = max(x[k], umax)


@jit
def clip(v, bound):
    """np.clip(v, -bound, bound) (NaN stays NaN)."""
    if v > bound:
        return bound
    if v < -bound:
        return -bound
    return v


@jit
def legacy_rows(t, T, n, pos, vel, q, qd, lead, xhat, pin, A, off, flat):
    """The v1 flat rows (``ftf_mj.envs.observation.legacy_rows``), clipped, float32."""
    F = int(T[T_FEATURES])
    bound = T[T_BOUND]
    phase = t / T[T_HORIZON]
    row = np.empty(F)
    for i in range(n):
        z0, z1 = pos[i, 0] - off[i, 0], pos[i, 1] - off[i, 1]
        v0, v1 = vel[i, 0], vel[i, 1]
        row[0], row[1] = z0 - xhat[i, 0, 0], z1 - xhat[i, 0, 1]
        row[2], row[3] = v0 - xhat[i, 1, 0], v1 - xhat[i, 1, 1]
        if pin[i] > 0:
            row[4], row[5] = z0 - lead[0, 0], z1 - lead[0, 1]
            row[6], row[7] = v0 - lead[1, 0], v1 - lead[1, 1]
        else:
            row[4] = row[5] = row[6] = row[7] = 0.0
        row[8] = pin[i]
        c = 9
        for j in range(n):
            if j == i:
                continue
            if A[i, j] > 0:
                row[c] = z0 - (pos[j, 0] - off[j, 0])
                row[c + 1] = z1 - (pos[j, 1] - off[j, 1])
                row[c + 2] = v0 - vel[j, 0]
                row[c + 3] = v1 - vel[j, 1]
            else:
                row[c] = row[c + 1] = row[c + 2] = row[c + 3] = 0.0
            c += 4
        for j in range(n):
            if j != i:
                row[c] = A[i, j]
                c += 1
        row[c], row[c + 1], row[c + 2], row[c + 3] = v0, v1, xhat[i, 1, 0], xhat[i, 1, 1]
        c += 4
        if T[T_JOINTS] != 0.0:
            row[c], row[c + 1] = math.sin(q[i, 0]), math.sin(q[i, 1])
            row[c + 2], row[c + 3] = math.cos(q[i, 0]), math.cos(q[i, 1])
            row[c + 4], row[c + 5] = qd[i, 0], qd[i, 1]
            c += 6
        row[c] = phase
        for f in range(F):
            flat[i * F + f] = np.float32(clip(row[f], bound))


@jit
def ladder_rows(t, x, T, n, pos, vel, q, qd, lead, xhat, pin, A, off, flat):
    """The v2 flat rows (``ftf_mj.envs.observation.ladder_rows``), clipped, float32, and the
    count of clipped entries."""
    F = int(T[T_FEATURES])
    bound = T[T_BOUND]
    lp, lv, lw, b = T[T_LP], T[T_LV], T[T_LW], T[T_ACTION_BOUND]
    phase = t / T[T_HORIZON]
    last = seg(x, T, X_LAST_U, n, 2)
    zv = np.empty((n, 4))
    for i in range(n):
        zv[i, 0], zv[i, 1] = pos[i, 0] - off[i, 0], pos[i, 1] - off[i, 1]
        zv[i, 2], zv[i, 3] = vel[i, 0], vel[i, 1]
    row = np.empty(F)
    clipped = 0
    for i in range(n):
        z0, z1, v0, v1 = zv[i, 0], zv[i, 1], zv[i, 2], zv[i, 3]
        row[0], row[1] = (z0 - xhat[i, 0, 0]) / lp, (z1 - xhat[i, 0, 1]) / lp
        row[2], row[3] = (v0 - xhat[i, 1, 0]) / lv, (v1 - xhat[i, 1, 1]) / lv
        # sum_j a_ij (zv_i - zv_j) + a_i0 (zv_i - y_0), over sum_j a_ij + a_i0
        deg = np_sum(A[i])
        weight = deg + pin[i]
        scale = 1.0 / max(weight, 1e-300) if weight > 0 else 0.0
        leader = (lead[0, 0], lead[0, 1], lead[1, 0], lead[1, 1])
        for c in range(4):
            s = 0.0
            for j in range(n):
                s += A[i, j] * zv[j, c]
            seen = leader[c] if pin[i] > 0 else 0.0  # the masked leader row
            nb = ((deg * zv[i, c] - s) + pin[i] * (zv[i, c] - seen)) * scale
            row[4 + c] = nb / lp if c < 2 else nb / lv
        row[8], row[9] = v0 / lv, v1 / lv
        row[10], row[11] = xhat[i, 1, 0] / lv, xhat[i, 1, 1] / lv
        row[12], row[13] = last[i, 0] / b, last[i, 1] / b
        c = 14
        if T[T_JOINTS] != 0.0:
            row[c], row[c + 1] = math.sin(q[i, 0]), math.sin(q[i, 1])
            row[c + 2], row[c + 3] = math.cos(q[i, 0]), math.cos(q[i, 1])
            row[c + 4], row[c + 5] = qd[i, 0] / lw, qd[i, 1] / lw
            c += 6
        row[c] = phase
        for f in range(F):
            v = np.float32(clip(row[f], bound))
            flat[i * F + f] = v
            if abs(v) >= bound:
                clipped += 1
    k = int(T[X_CLIPPED])
    x[k] += clipped
    x[k + 1] += n * F


@jit
def dictionary(t, T, n, pos, vel, q, qd, lead, pin, A, off, d):
    """The dictionary observation (``ftf_mj.envs.observation``), float64."""
    d[int(T[D_TIME])] = t
    p, v = int(T[D_POSITION]), int(T[D_VELOCITY])
    lo, mask = int(T[D_LEADER]), int(T[D_MASK])
    npos, nvel = int(T[D_NB_POSITION]), int(T[D_NB_VELOCITY])
    adj, pn, o = int(T[D_ADJACENCY]), int(T[D_PINNING]), int(T[D_OFFSET])
    jq, jqd = int(T[D_Q]), int(T[D_QDOT])
    for i in range(n):
        for c in range(2):
            d[p + 2 * i + c] = pos[i, c]
            d[v + 2 * i + c] = vel[i, c]
            if jq >= 0:
                d[jq + 2 * i + c] = q[i, c]
                d[jqd + 2 * i + c] = qd[i, c]
            if o >= 0:
                d[o + 2 * i + c] = off[i, c]
        seen = pin[i] > 0
        for r in range(2):
            for c in range(2):
                d[lo + 4 * i + 2 * r + c] = lead[r, c] if seen else 0.0
        d[mask + i] = 1.0 if seen else 0.0
        d[pn + i] = pin[i]
        for j in range(n):
            hears = A[i, j] > 0
            d[adj + n * i + j] = A[i, j]
            for c in range(2):
                d[npos + 2 * (n * i + j) + c] = pos[j, c] if hears else 0.0
                d[nvel + 2 * (n * i + j) + c] = vel[j, c] if hears else 0.0


@jit
def log(stepped, t, x, T, n, e, lead):
    """The episode's log row: time, errors, leader position (and the step's effort)."""
    s = int(x[int(T[X_LOG_INDEX])])
    x[int(T[X_LOG_T]) + s] = t
    le = int(T[X_LOG_E]) + s * n
    for i in range(n):
        x[le + i] = e[i]
    ll = int(T[X_LOG_LEADER]) + 2 * s
    x[ll], x[ll + 1] = lead[0, 0], lead[0, 1]
    if stepped:
        x[int(T[X_LOG_EFFORT]) + s - 1] = x[int(T[X_EFFORT_LOG])]


__all__ = ["BOUNDED", "COST", "DICT_FIELDS", "LADDER", "LEGACY", "RATIO", "TERMS", "T_SIZE",
           "links", "links_width", "np_sum", "observe", "x_layout"]
