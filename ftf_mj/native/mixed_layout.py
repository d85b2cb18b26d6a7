"""A mixed team's parameter block and controller state: per-follower domain, one estimator.

The block of a mixed scene (``H_DOMAIN = MIXED``) is an ordinary block for the whole team
(header, one row per follower, the graph, the estimator gains, the leader x_d(t)) whose law
section (``H_LAW``) is the *team table*: one row per kind of follower, pointing at a complete
sub-block of that kind (its own header, rows, law gains, Nussbaum function, fault section,
plant terms), written by ``ftf_mj.native.mixed_scene``. The kernels of
``ftf_mj.native.mixed_kernels`` run the estimator on the team's block and every per-kind part
(faults, plant terms, measurement, law, markers) on its sub-block, on the kind's rows.

Every follower's act block has ``STATE_SIZE`` entries (the larger kind's); a point mass uses
the first ``STATE_SIZE[AGENTS]`` in Example A's layout, the rest stay 0. As a Python dict the
team's state is the union of the two kinds' keys at the larger shape (``STATE``), zero where a
kind has no such entry (a point mass's a_hat, int_sx, theta_hat[2:]); the signals likewise.
"""

from __future__ import annotations

import numpy as np

from ftf_mj.native import layout as L

# -- the team table (the law section of a mixed block) ---------------------------------------
M_NTEAMS = 0
TEAM_HEADER = 1
T_START, T_FIRST, T_COUNT, T_DOMAIN = range(4)  # sub-block start (absolute), rows, kind
TEAM_WIDTH = 4

STATE_SIZE = max(L.STATE_SIZE[L.ARMS], L.STATE_SIZE[L.AGENTS])
SIGNAL_SIZE = max(L.SIGNAL_SIZE[L.ARMS], L.SIGNAL_SIZE[L.AGENTS])


def _union(fields: dict[int, dict]) -> dict[str, tuple[int, ...]]:
    out: dict[str, tuple[int, ...]] = {}
    for domain in (L.ARMS, L.AGENTS):
        for name, (_, shape) in fields[domain].items():
            old = out.get(name)
            out[name] = shape if old is None or (shape and shape[0] > old[0]) else old
    return out


#: The team's state and signal keys with their (larger) shapes per follower.
STATE = _union(L.STATE_FIELDS)
SIGNALS = _union(L.SIGNAL_FIELDS)


def rows_of(codes: tuple[int, ...], domain: int) -> np.ndarray:
    return np.flatnonzero(np.asarray(codes) == domain)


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


def split(values: dict[str, np.ndarray], rows: np.ndarray, domain: int,
          fields: dict | None = None, shapes: dict | None = None) -> dict[str, np.ndarray]:
    """The team's dict -> kind ``domain``'s dict on ``rows`` (its own keys and shapes;
    ``fields``/``shapes``: ``layout.SIGNAL_FIELDS``/``SIGNALS`` for signals)."""
    fields = (L.STATE_FIELDS if fields is None else fields)[domain]
    shapes = STATE if shapes is None else shapes
    out = {}
    for key, (_, shape) in fields.items():
        full = np.asarray(values[key])
        v = full[(slice(None),) * (full.ndim - 1 - len(shapes[key])) + (rows,)]
        out[key] = v[(Ellipsis,) + tuple(slice(0, s) for s in shape)].copy()
    return out


def unpack_rows(block: np.ndarray, codes: tuple[int, ...]) -> dict[str, np.ndarray]:
    """(..., N, STATE_SIZE) act blocks of a mixed team -> the team's state dict."""
    parts = []
    for domain in (L.ARMS, L.AGENTS):
        rows = rows_of(codes, domain)
        if rows.size:
            part = block[..., rows, :L.STATE_SIZE[domain]]
            parts.append((rows, L.unpack_state(part, domain)))
    return merge(parts, len(codes), STATE)


def pack_rows(state: dict[str, np.ndarray], codes: tuple[int, ...]) -> np.ndarray:
    """The inverse of ``unpack_rows``: (..., N, STATE_SIZE)."""
    lead = np.shape(state["kappa"])[:-1]
    block = np.zeros(lead + (len(codes), STATE_SIZE))
    for domain in (L.ARMS, L.AGENTS):
        rows = rows_of(codes, domain)
        if rows.size:
            block[..., rows, :L.STATE_SIZE[domain]] = L.pack_state(
                split(state, rows, domain), domain)
    return block


def unpack_signal_rows(block: np.ndarray, codes: tuple[int, ...]) -> dict[str, np.ndarray]:
    """(..., N, SIGNAL_SIZE) signal rows of a mixed team -> the team's signal dict."""
    parts = []
    for domain in (L.ARMS, L.AGENTS):
        rows = rows_of(codes, domain)
        if rows.size:
            part = block[..., rows, :L.SIGNAL_SIZE[domain]]
            parts.append((rows, L.unpack_signals(part, domain)))
    return merge(parts, len(codes), SIGNALS)


__all__ = ["M_NTEAMS", "SIGNALS", "SIGNAL_SIZE", "STATE", "STATE_SIZE", "T_COUNT", "T_DOMAIN",
           "T_FIRST", "T_START", "TEAM_HEADER", "TEAM_WIDTH", "merge", "pack_rows", "split",
           "unpack_rows", "unpack_signal_rows"]
