"""A team of parts compiled: two domains' blocks in one model, their kernels composed.

A team whose followers are of two kinds (``Domain.parts``: the mixed team's arms and point
masses) has one parameter block for the whole team (header, one row per follower, the graph,
the estimator gains, the shared leader) whose law section (``H_LAW``) is the *team table*: one
row per part, pointing at a complete block of that part's domain (its own header, rows, law
gains, fault section, plant terms; written by ``ftf_mj.native.block.part_block``) that shares
the team's userdata. Each part's own kernels run on its block and its rows, unchanged:

* ``faults``, ``plant_force``, ``markers``, ``measure``: each part's (its coefficient g_i and
  fault masks, its plant terms, its markers, its followers' outputs);
* the leader and the estimator run on the team's block (one estimator over the whole graph);
* ``laws``: part k's rows run the k-th kernel of the team's compiled law (``law0``, ``law1``),
  and a divergence it reports is renumbered from the part's row to the team's follower.

A domain of parts binds these to its parts' kernels (``ftf_mj.domains.mixed``); the stage
itself is the homogeneous one (``ftf_mj.native.kernels.stage``). On the Python side every
follower's act block has the larger part's size; a follower uses the leading part in its
part's law layout (``Fields``), the rest stays 0: as a dict the team's state is the union of
the parts' keys at the larger shape (``union``), zero where a part has no such entry (a point
mass's a_hat, int_sx, theta_hat[2:]); the signals likewise (``RowFields``).
"""

from __future__ import annotations

import numpy as np

from ftf_mj.native import kernels
from ftf_mj.native.common import jit, template
from ftf_mj.native.layout import H_LAW, H_UD_STATUS, U_AGENT, U_CODE, Fields

# -- the team table (the law section of a team's block) ---------------------------------------
T_NPARTS = 0
TEAM_HEADER = 1
T_START, T_FIRST, T_COUNT = range(3)  # the part's block (absolute start), its first row, rows
TEAM_WIDTH = 3


@jit
def part(P, k):
    """Part k's block (a view), its first row and its number of rows."""
    row = int(P[H_LAW]) + TEAM_HEADER + k * TEAM_WIDTH
    start = int(P[row + T_START])
    return P[start:], int(P[row + T_FIRST]), int(P[row + T_COUNT])


@template
def faults(P, t, qpos, qvel, ud, kinds):
    """Each part's fault gains g phi, g psi (its own coefficient and fault masks)."""
    S, a, c = part(P, 0)
    kernels.fault_gains(S, t, qpos, qvel, ud, kinds)
    S, a, c = part(P, 1)
    kernels.fault_gains(S, t, qpos, qvel, ud, kinds)


@template
def plant_force(P, t, qpos, qvel, qfrc, ud, plant0, plant1):
    """Each part's plant terms (``plant0`` on part 0's block, ``plant1`` on part 1's)."""
    S, a, c = part(P, 0)
    plant0(S, t, qpos, qvel, qfrc, ud)
    S, a, c = part(P, 1)
    plant1(S, t, qpos, qvel, qfrc, ud)


@template
def markers(P, lead, mocap_pos, markers0, markers1):
    """Each part's markers of the team's leader."""
    S, a, c = part(P, 0)
    markers0(S, lead, mocap_pos)
    S, a, c = part(P, 1)
    markers1(S, lead, mocap_pos)


@template
def measure(P, qpos, qvel, site_xpos, cvel, subtree_com, position, velocity, q, qd, measure0,
            measure1):
    """Each part's followers' outputs and joints, into the team's rows."""
    S, a, c = part(P, 0)
    measure0(S, qpos, qvel, site_xpos, cvel, subtree_com, position[a:a + c], velocity[a:a + c],
             q[a:a + c], qd[a:a + c])
    S, a, c = part(P, 1)
    measure1(S, qpos, qvel, site_xpos, cvel, subtree_com, position[a:a + c], velocity[a:a + c],
             q[a:a + c], qd[a:a + c])


@template
def laws(P, t, position, velocity, q, qd, act, dstate, u, signals, ud, law0, law1):
    """Part k's law kernel on its block and rows; a divergence it reports names the team's
    follower (the part's row + its first row)."""
    status = int(P[H_UD_STATUS])
    S, a, c = part(P, 0)
    ok = ud[status + U_CODE] == 0.0
    law0(S, t, position[a:a + c], velocity[a:a + c], q[a:a + c], qd[a:a + c], act,
         dstate[a:a + c], u[a:a + c], signals[a:a + c], ud)
    if ok and ud[status + U_CODE] != 0.0:
        ud[status + U_AGENT] += a
    S, a, c = part(P, 1)
    ok = ud[status + U_CODE] == 0.0
    law1(S, t, position[a:a + c], velocity[a:a + c], q[a:a + c], qd[a:a + c], act,
         dstate[a:a + c], u[a:a + c], signals[a:a + c], ud)
    if ok and ud[status + U_CODE] != 0.0:
        ud[status + U_AGENT] += a


# -- the team's state and signals as Python dicts -------------------------------------------


def union(parts: tuple[Fields, ...]) -> dict[str, tuple[int, ...]]:
    """The team's keys with their (larger) shapes per follower, in the parts' order."""
    out: dict[str, tuple[int, ...]] = {}
    for fields in parts:
        for name, (_, shape) in fields.items():
            old = out.get(name)
            out[name] = shape if old is None or (shape and shape[0] > old[0]) else old
    return out


def merge(parts: list[tuple[np.ndarray, dict]], n: int, shapes: dict) -> dict[str, np.ndarray]:
    """Per-part dicts (rows, {key: (..., rows, *shape)}) -> the team's dict (..., N, *shape),
    each part's entries in the leading part of the larger shape, zeros elsewhere."""
    out: dict[str, np.ndarray] = {}
    for rows, values in parts:
        for key, v in values.items():
            v = np.asarray(v, dtype=float)
            lead = v.shape[:v.ndim - 1 - len(shapes[key])]
            if key not in out:
                out[key] = np.zeros(lead + (n,) + shapes[key])
            out[key][(Ellipsis, rows) + tuple(slice(0, s) for s in v.shape[len(lead) + 1:])] = v
    return out


def split(values: dict[str, np.ndarray], rows: np.ndarray, fields: Fields,
          shapes: dict) -> dict[str, np.ndarray]:
    """The team's dict -> one part's dict on ``rows`` (its own keys and shapes)."""
    out = {}
    for key, (_, shape) in fields.items():
        full = np.asarray(values[key])
        v = full[(slice(None),) * (full.ndim - 1 - len(shapes[key])) + (rows,)]
        out[key] = v[(Ellipsis,) + tuple(slice(0, s) for s in shape)].copy()
    return out


class RowFields:
    """The rows of a team of parts: row i laid out as ``rows[i]`` (a part's ``Fields``), all
    padded to the largest ``size``; ``unpack`` / ``pack`` as ``Fields`` do, on the union."""

    def __init__(self, rows: tuple[Fields, ...]):
        self.rows = tuple(rows)
        self.parts = tuple(dict.fromkeys(self.rows))  # distinct, in order of first row
        self.size = max(f.size for f in self.parts)
        self.shapes = union(self.parts)
        self._rows = [np.flatnonzero([r == k for r in self.rows]) for k in self.parts]

    def unpack(self, block: np.ndarray) -> dict[str, np.ndarray]:
        """(..., N, size) rows -> the team's dict."""
        parts = [(rows, fields.unpack(block[..., rows, :fields.size]))
                 for fields, rows in zip(self.parts, self._rows)]
        return merge(parts, len(self.rows), self.shapes)

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """The inverse of ``unpack``: (..., N, size)."""
        key = next(iter(self.shapes))
        full = np.shape(values[key])
        lead = full[:len(full) - 1 - len(self.shapes[key])]
        block = np.zeros(lead + (len(self.rows), self.size))
        for fields, rows in zip(self.parts, self._rows):
            block[..., rows, :fields.size] = fields.pack(split(values, rows, fields,
                                                               self.shapes))
        return block


__all__ = ["T_COUNT", "T_FIRST", "T_NPARTS", "T_START", "TEAM_HEADER", "TEAM_WIDTH", "RowFields",
           "faults", "laws", "markers", "measure", "merge", "part", "plant_force", "split",
           "union"]
