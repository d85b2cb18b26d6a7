"""A mixed team's parameter block and controller state: per-follower kind, one estimator.

The block of a mixed scene (``H_DOMAIN = MIXED``) is an ordinary block for the whole team
(header, one row per follower, the graph, the estimator gains, the leader x_d(t)) whose law
section (``H_LAW``) is the *team table*: one row per kind of follower, pointing at a complete
sub-block of that kind (its own header, rows, law gains, fault section, plant terms), written
by ``ftf_mj.native.mixed_scene``. The kernels of ``ftf_mj.native.mixed_kernels`` run the
estimator on the team's block and every per-kind part (faults, plant terms, measurement, law,
markers) on its sub-block, on the kind's rows.

Every follower's act block has the larger kind's size; a follower uses the leading part in its
kind's law layout (``Fields``), the rest stays 0. As a Python dict the team's state is the
union of the kinds' keys at the larger shape (``union``), zero where a kind has no such entry
(a point mass's a_hat, int_sx, theta_hat[2:]); the signals likewise (``RowFields``).
"""

from __future__ import annotations

import numpy as np

from ftf_mj.native.layout import Fields

# -- the team table (the law section of a mixed block) ---------------------------------------
M_NTEAMS = 0
TEAM_HEADER = 1
T_START, T_FIRST, T_COUNT, T_DOMAIN = range(4)  # sub-block start (absolute), rows, kind
TEAM_WIDTH = 4


def union(kinds: tuple[Fields, ...]) -> dict[str, tuple[int, ...]]:
    """The team's keys with their (larger) shapes per follower, in the kinds' order."""
    out: dict[str, tuple[int, ...]] = {}
    for fields in kinds:
        for name, (_, shape) in fields.items():
            old = out.get(name)
            out[name] = shape if old is None or (shape and shape[0] > old[0]) else old
    return out


def merge(parts: list[tuple[np.ndarray, dict]], n: int, shapes: dict) -> dict[str, np.ndarray]:
    """Per-kind dicts (rows, {key: (..., rows, *shape)}) -> the team's dict (..., N, *shape),
    each kind's entries in the leading part of the larger shape, zeros elsewhere."""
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
    """The team's dict -> one kind's dict on ``rows`` (its own keys and shapes)."""
    out = {}
    for key, (_, shape) in fields.items():
        full = np.asarray(values[key])
        v = full[(slice(None),) * (full.ndim - 1 - len(shapes[key])) + (rows,)]
        out[key] = v[(Ellipsis,) + tuple(slice(0, s) for s in shape)].copy()
    return out


class RowFields:
    """The rows of a team of kinds: row i laid out as ``rows[i]`` (a kind's ``Fields``), all
    padded to the largest ``size``; ``unpack`` / ``pack`` as ``Fields`` do, on the union."""

    def __init__(self, rows: tuple[Fields, ...]):
        self.rows = tuple(rows)
        self.kinds = tuple(dict.fromkeys(self.rows))  # distinct, in order of first row
        self.size = max(f.size for f in self.kinds)
        self.shapes = union(self.kinds)
        self._rows = [np.flatnonzero([r == k for r in self.rows]) for k in self.kinds]

    def unpack(self, block: np.ndarray) -> dict[str, np.ndarray]:
        """(..., N, size) rows -> the team's dict."""
        parts = [(rows, kind.unpack(block[..., rows, :kind.size]))
                 for kind, rows in zip(self.kinds, self._rows)]
        return merge(parts, len(self.rows), self.shapes)

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """The inverse of ``unpack``: (..., N, size)."""
        key = next(iter(self.shapes))
        full = np.shape(values[key])
        lead = full[:len(full) - 1 - len(self.shapes[key])]
        block = np.zeros(lead + (len(self.rows), self.size))
        for kind, rows in zip(self.kinds, self._rows):
            block[..., rows, :kind.size] = kind.pack(split(values, rows, kind, self.shapes))
        return block


__all__ = ["M_NTEAMS", "T_COUNT", "T_DOMAIN", "T_FIRST", "T_START", "TEAM_HEADER", "TEAM_WIDTH",
           "RowFields", "merge", "split", "union"]
