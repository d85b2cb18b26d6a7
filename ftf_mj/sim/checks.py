"""The divergence checks of a simulation step, as messages: what ``Simulation.check`` raises.

Divergence is never silent (``ftf_mj.sim.loop``): a non-finite or oversized input, MuJoCo's
bad-qacc / qvel / qpos / ctrl warnings, a non-finite state and a state beyond the physical
ranges each become a ``Divergence`` naming the time, the follower and the quantity. The
compiled step (``ftf_mj.native.envstep``) runs the same checks as one verdict; these name it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ftf_mj.errors import Divergence
from ftf_mj.native.layout import MAX_CTRL

#: Physical ranges: a run whose state leaves them has diverged (reported with the cause), even
#: if the numbers are still finite. Far beyond anything the examples reach when they work
#: (|q'| < 50 rad/s, |x| < 100 m over 30 s), far below where floating point gives out.
MAX_SPEED = 1e4  # rad/s (arms) or m/s (point masses)
MAX_POSITION = 1e6  # rad or m
BAD_WARNINGS = {
    int(mujoco.mjtWarning.mjWARN_BADQACC): "qacc",
    int(mujoco.mjtWarning.mjWARN_BADQVEL): "qvel",
    int(mujoco.mjtWarning.mjWARN_BADQPOS): "qpos",
    int(mujoco.mjtWarning.mjWARN_BADCTRL): "ctrl",
}


def all_finite(x: np.ndarray) -> bool:
    """``np.isfinite(x).all()``, cheaper on small arrays (count_nonzero is no ufunc reduction)."""
    return np.count_nonzero(np.isfinite(x)) == np.size(x)


def inputs_ok(u: np.ndarray) -> bool:
    """Whether every |u| < MAX_CTRL (False for NaN too): the check (3) of the loop."""
    return np.count_nonzero(np.abs(u) < MAX_CTRL) == np.size(u)


def input_divergence(u: np.ndarray, t: float) -> Divergence | None:
    """The check (3) of the loop on one simulation's input u (N, n): a Divergence naming the
    first follower whose input is not finite or beyond MAX_CTRL, else None."""
    bad = ~(np.abs(u) < MAX_CTRL)  # NaN compares False
    if not bad.any():
        return None
    i = int(np.argwhere(bad)[0][0])
    return Divergence(f"commanded input {np.asarray(u)[i].tolist()} is not finite or exceeds "
                      f"{MAX_CTRL:g} (MuJoCo would silently zero it)", t=t, agent=i + 1,
                      quantity="ctrl")


def warning_divergence(number, lastinfo, dof_adr: np.ndarray, t: float) -> Divergence | None:
    """A Divergence for the first MuJoCo bad-qacc / bad-qvel / bad-qpos / bad-ctrl warning of
    one simulation, else None. ``number[code]``, ``lastinfo[code]``: MuJoCo's warning counters
    (``MjData.warning``), ``dof_adr`` (N, 2) to name the follower."""
    for code, name in BAD_WARNINGS.items():
        if number[code] > 0:
            dof = int(lastinfo[code])
            agent = None
            for i, adr in enumerate(dof_adr):
                if dof in adr:
                    agent = i + 1
            return Divergence(f"MuJoCo warning mjWARN_BAD{name.upper()} (info {dof})", t=t,
                              agent=agent, quantity=name)
    return None


def state_divergence(qpos: np.ndarray, qvel: np.ndarray, qpos_adr: np.ndarray,
                     dof_adr: np.ndarray, t: float) -> Divergence | None:
    """A Divergence naming the first follower with a non-finite joint position (then
    velocity) in one simulation's qpos / qvel, else None."""
    if all_finite(qvel) and all_finite(qpos):
        return None
    for name, arr, adr in (("qpos", qpos, qpos_adr), ("qvel", qvel, dof_adr)):
        bad = ~np.isfinite(arr[adr])
        if bad.any():
            i = int(np.argwhere(bad)[0][0])
            return Divergence("MuJoCo state became non-finite", t=t, agent=i + 1, quantity=name)
    return Divergence("MuJoCo state became non-finite", t=t, quantity="state")



__all__ = ["BAD_WARNINGS", "MAX_POSITION", "MAX_SPEED", "all_finite", "input_divergence",
           "inputs_ok", "state_divergence", "warning_divergence"]
