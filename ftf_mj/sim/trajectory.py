"""Derived quantities of a recorded Trajectory: errors, fault flags, world positions.

A Trajectory is the dict of numpy columns a run records (``RunResult.trajectory``, or the
columns of a saved ``trajectory.npz``; ``docs/outputs.md``): ``t`` (K,), ``position`` and
``velocity`` (K, N, 2) the followers' outputs, ``leader`` (K, m, 2) the leader's state x_0
(x_d for the arms), ``q`` (K, N, 2) where the domain records joints, ``state/<name>`` the
controller's states, ``gain``/``bias``/``coefficient`` (K, 2N) the actuators' g phi, g psi
and g. Everything here is numpy on those columns and the scenario's domain
(``ftf_mj.domains``): the metrics (``ftf_mj.sim.metrics``), the figures and the Rerun
recording (``ftf_mj.viz``) all read the errors and positions from this one module.

Symbols: e_{i,1} = y_i - y_0 - Delta_i (agents) or x_i - x_d (arms) the position error,
e_{i,2} the velocity error, x~_{i,k} = x_hat_{i,k} - x_{0,k} the estimation error of order k.
"""

from __future__ import annotations

import numpy as np

from ftf_mj.domains import domain_of
from ftf_mj.reference import make_reference

Trajectory = dict[str, np.ndarray]

FAULT_TOL = 1e-9  # |g phi - g| or |g psi| above this (relative to max(1, |g|)) = faulty
REFERENCE_STEP = 0.01  # s, RK4 step of a leader path drawn beyond the recorded rows
CIRCLE_SAMPLES = 73  # points of a drawn circle x_d (5 degrees apart, closed)


def finite(a) -> np.ndarray:
    """Non-finite -> NaN (a gap in a plot, never an infinite axis)."""
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, np.nan)


# -- errors ------------------------------------------------------------------------------------


def position_error(scenario, tr: Trajectory) -> np.ndarray:
    """(K, N, 2) e_{i,1}: y_i - y_0 - Delta_i (agents) or x_i - x_d (arms)."""
    return domain_of(scenario).position_error(scenario, tr["position"], tr["leader"][:, 0, :])


def velocity_error(tr: Trajectory) -> np.ndarray:
    """(K, N, 2) e_{i,2}: the followers' velocity minus the leader's."""
    return tr["velocity"] - tr["leader"][:, None, 1, :]


def tracking_errors(scenario, tr: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(K, N) ||e_{i,1}|| and (K, N) ||e_{i,2}||."""
    return (np.linalg.norm(position_error(scenario, tr), axis=-1),
            np.linalg.norm(velocity_error(tr), axis=-1))


def estimation_error(tr: Trajectory) -> np.ndarray | None:
    """(K, N, m, 2) x~_{i,k} = x_hat_{i,k} - x_{0,k}, or None without an estimator."""
    if "state/xhat" not in tr or "leader" not in tr:
        return None
    return tr["state/xhat"] - tr["leader"][:, None]


def estimation_error_norms(tr: Trajectory) -> np.ndarray | None:
    """(K, N, m) ||x~_{i,k}||, or None without an estimator."""
    diff = estimation_error(tr)
    return None if diff is None else np.linalg.norm(diff, axis=-1)


def error_norms(scenario, tr: Trajectory) -> dict[str, np.ndarray]:
    """Tracking (``tracking/position``, ``tracking/velocity``) and estimation
    (``estimation/error_k``, k = 1..m) error norms, (K, N) each, as far as recorded."""
    out = {}
    if "leader" in tr and "position" in tr:
        out["tracking/position"], out["tracking/velocity"] = tracking_errors(scenario, tr)
    norms = estimation_error_norms(tr)
    if norms is not None:
        for k in range(norms.shape[-1]):
            out[f"estimation/error_{k + 1}"] = norms[..., k]
    return out


# -- actuators ---------------------------------------------------------------------------------


def by_agent(values: np.ndarray, n: int) -> np.ndarray:
    """(K, 2N) actuator columns -> (K, N, 2) in (follower, input) order."""
    return np.asarray(values).reshape(values.shape[0], n, -1)


def actuator_labels(scenario) -> list[str]:
    """One label per actuator in ctrl order, e.g. ``arm1/τ1`` (the domain's input labels)."""
    domain = domain_of(scenario)
    return [domain.element(i, label) for i in range(scenario.n_followers)
            for label in domain.input_labels]


def fault_active(tr: Trajectory) -> np.ndarray | None:
    """(K, 2N) bool: gain != healthy gain g or bias != 0 (None if not recorded)."""
    if not {"gain", "bias", "coefficient"} <= tr.keys():
        return None
    g, gain, bias = tr["coefficient"], tr["gain"], tr["bias"]
    scale = np.maximum(1.0, np.abs(g))
    with np.errstate(invalid="ignore"):
        return (np.abs(gain - g) > FAULT_TOL * scale) | (np.abs(bias) > FAULT_TOL * scale)


def fault_events(t: np.ndarray, active: np.ndarray, labels: list[str]) -> list[tuple[float, str]]:
    """(time, text) at each change of the set of faulty actuators."""
    events = []
    prev = np.zeros(active.shape[1], dtype=bool)
    for k in range(active.shape[0]):
        on = active[k] & ~prev
        off = prev & ~active[k]
        if on.any():
            events.append((float(t[k]), "fault active: " + ", ".join(
                labels[a] for a in np.flatnonzero(on))))
        if off.any():
            events.append((float(t[k]), "fault cleared: " + ", ".join(
                labels[a] for a in np.flatnonzero(off))))
        prev = active[k]
    return events


# -- world positions ---------------------------------------------------------------------------


def frames(scenario) -> np.ndarray:
    """(N + 1, 3) world origins of the leader's and the followers' task frames."""
    return np.asarray(domain_of(scenario).frames(scenario), dtype=float)


def to_world(scenario, x: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Task-space points x (..., 2) -> world points (..., 3) about ``origin``."""
    return domain_of(scenario).to_world(scenario, x, origin)


def node_positions(scenario, tr: Trajectory) -> np.ndarray:
    """(K, N + 1, 3) world positions of the graph's nodes: leader (node 0), then followers."""
    origin = frames(scenario)
    leader = to_world(scenario, tr["leader"][:, 0], origin[0])
    followers = to_world(scenario, tr["position"], origin[1:])
    return np.concatenate([leader[:, None], followers], 1)


def target_positions(scenario, tr: Trajectory) -> np.ndarray:
    """(K, N, 3) world positions each follower should be at: y_0 + Delta_i (agents) or x_d in
    each arm's frame (arms)."""
    offsets = np.asarray(domain_of(scenario).offsets(scenario), dtype=float)
    lead = tr["leader"][:, 0]
    return to_world(scenario, lead[:, None] + offsets[None], frames(scenario)[1:])


def link_points(scenario, q: np.ndarray) -> np.ndarray | None:
    """(..., N, P, 3) world points along each follower's links from its joints q (..., N, 2)
    (the domain's kinematics), or None for followers without links (point masses)."""
    links = domain_of(scenario).links
    return None if links is None else links(scenario, np.asarray(q, dtype=float))


def reference_path(scenario, tr: Trajectory | None = None) -> tuple[np.ndarray, bool]:
    """(P, 2) the leader's output path in task space and whether it is closed: a reference
    known in closed form (``closed_path``: the circle x_d) is drawn whole (``CIRCLE_SAMPLES``
    points); a leader path is the recorded one, continued
    to the scenario's duration from its last finite row (RK4, ``REFERENCE_STEP``: a drawing)
    when the run stopped early."""
    ref = scenario.reference
    closed = getattr(make_reference(ref), "closed_path", None)  # known in closed form
    if closed is not None:
        return closed(CIRCLE_SAMPLES), True
    if tr is None or "leader" not in tr:
        return np.zeros((0, 2)), False
    lead = finite(tr["leader"][:, 0])
    rows = np.flatnonzero(np.isfinite(tr["leader"]).all((1, 2)))
    if rows.size:
        k = rows[-1]
        t, state = float(tr["t"][k]), np.array(tr["leader"][k], dtype=float)
        reference, h = make_reference(ref), REFERENCE_STEP
        extra = []
        while t < scenario.sim.duration - 1e-9:
            state = reference.step(t, state, h)
            t += h
            extra.append(state[0].copy())
        if extra:
            lead = np.concatenate([lead, np.array(extra)])
    return lead[np.isfinite(lead).all(-1)], False


def distinct_frames(scenario) -> np.ndarray:
    """(F, 3) the distinct origins of ``frames`` in order (where a reference is drawn)."""
    origin = frames(scenario)
    keep = [k for k in range(origin.shape[0])
            if not any(np.array_equal(origin[k], origin[j]) for j in range(k))]
    return origin[keep]


__all__ = ["FAULT_TOL", "Trajectory", "actuator_labels", "by_agent", "distinct_frames",
           "error_norms", "estimation_error", "estimation_error_norms", "fault_active",
           "fault_events", "finite", "frames", "link_points", "node_positions",
           "position_error", "reference_path", "target_positions", "to_world",
           "tracking_errors", "velocity_error"]
