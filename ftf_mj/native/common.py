"""Small compiled pieces shared by every kernel: numba's settings, sgn, sig^a, the status word."""

from __future__ import annotations

import numba

from ftf_mj.native.layout import STATUS_DIVERGED, U_AGENT, U_CODE, U_QUANTITY, U_TIME, U_VALUE

jit = numba.njit(cache=True, fastmath=False, error_model="numpy")
#: A function that takes kernels as arguments (a world's stage, a team's parts): compiled into
#: each engine plugin's cfuncs, which are cached on disk keyed on every source involved
#: (``ftf_mj.native.plugin``), never cached on its own.
template = numba.njit(cache=False, fastmath=False, error_model="numpy")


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
def diverge(ud, status, t, agent, quantity, value):
    """Record the first divergence in the status word (time, 1-based agent, quantity)."""
    if ud[status + U_CODE] == 0.0:
        ud[status + U_CODE] = STATUS_DIVERGED
        ud[status + U_TIME] = t
        ud[status + U_AGENT] = agent + 1
        ud[status + U_QUANTITY] = quantity
        ud[status + U_VALUE] = value
