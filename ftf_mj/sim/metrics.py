"""Run metrics: estimation settling, formation / tracking errors, inputs, adaptive ranges, status.

The schema of ``metrics.json`` is documented in ``docs/outputs.md``. Errors are evaluated on
the recorded trajectory (every ``record_every`` steps).

=========================  =====================================================================
estimation_settling_time   first recorded time after which max_k ||x_hat_{i,k} - x_{0,k}|| stays
                           below ``estimation_tol`` (1e-3) until the end; null if never
rms_tracking_error         RMS over the final window of ||y_i - y_0 - Delta_i|| (agents) or
                           ||x_i - x_d|| (arms): ``window_rms``, the one definition the suite's
                           success test and the campaigns use too
window                     the domain's ``metric_window`` (5 s agents, 10 s arms), clipped to
                           the second half of shorter runs
status                     "converged" (completed, every RMS error below ``tracking_tol``),
                           "not_converged", "diverged", "interrupted"
=========================  =====================================================================
"""

from __future__ import annotations

import math

import numpy as np

from ftf_mj.domains import DOMAINS, domain_of
from ftf_mj.sim import trajectory
from ftf_mj.sim.loop import RunResult

#: Per domain (``Domain.metric_window``, ``Domain.tracking_tol``), for reading.
WINDOW = {name: d.metric_window for name, d in DOMAINS.items()}
TRACKING_TOL = {name: d.tracking_tol for name, d in DOMAINS.items()}
ESTIMATION_TOL = 1e-3


def _range(a: np.ndarray | None) -> list[float] | None:
    if a is None or a.size == 0 or not np.isfinite(a).any():
        return None
    return [float(np.nanmin(a)), float(np.nanmax(a))]


def _f(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def settling_time(t: np.ndarray, err: np.ndarray, tol: float) -> float | None:
    """First time after which err (K,) stays below tol; None if it never settles."""
    if err.size == 0:
        return None
    above = np.flatnonzero(~(err < tol))
    if above.size == 0:
        return float(t[0])
    k = above[-1] + 1
    return float(t[k]) if k < t.size else None


def window_rms(t: np.ndarray, err: np.ndarray, window: float) -> np.ndarray:
    """(N,) RMS of each follower's error ``err`` (K, N) over the final window: the samples at
    times ``t`` (K,) with t >= t[-1] - window. The one definition of "RMS over the final
    window": ``compute_metrics`` (the CLI, the campaigns) and the suite's success test
    (``ftf_mj.suite.rows.window_metrics``, each family's window) call it."""
    last = t >= t[-1] - window
    return np.array([np.sqrt(np.mean(err[last, i] ** 2)) for i in range(err.shape[1])])


def finite_number(value) -> float | None:
    """``value`` (a number or its text, e.g. a CSV cell) as a finite float, else None."""
    if value is None or value == "":
        return None
    try:
        f = float(value)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def finite_percentiles(values, q=(10, 50, 90)) -> list[float | None]:
    """The percentiles ``q`` of the finite numbers among ``values`` (None each when there are
    none): the statistics the suite's atlas and the campaigns' summaries report."""
    vals = [x for x in (finite_number(v) for v in values) if x is not None]
    if not vals:
        return [None] * len(q)
    return [float(p) for p in np.percentile(vals, q)]


def tracking_errors(result: RunResult) -> tuple[np.ndarray, np.ndarray]:
    """(K, N) position error norms and velocity error norms against the leader / x_d."""
    return trajectory.tracking_errors(result.scenario, result.trajectory)


def estimation_errors(result: RunResult) -> np.ndarray | None:
    """(K, N) max over orders of ||x_hat_{i,k} - x_{0,k}||, or None without an estimator."""
    norms = trajectory.estimation_error_norms(result.trajectory)
    return None if norms is None else norms.max(axis=-1)


def compute_metrics(result: RunResult) -> dict:
    sc = result.scenario
    tr = result.trajectory
    kind = sc.kind
    domain = domain_of(sc)
    n = sc.n_followers
    t = tr.get("t", np.zeros(0))
    metrics: dict = {
        "scenario": sc.name, "controller": result.controller, "kind": kind,
        "status": result.status, "diverged_at": result.diverged_at, "cause": result.cause,
        "diverged_agent": result.agent, "diverged_quantity": result.quantity,
        "simulated_time": float(result.steps * sc.sim.dt), "steps": result.steps,
        "dt": sc.sim.dt, "integrator": sc.sim.integrator,
        "wall_time": result.wall_time,
        "tracking_tolerance": domain.tracking_tol, "estimation_tolerance": ESTIMATION_TOL,
    }
    if t.size == 0:
        metrics["per_agent"] = []
        return metrics
    t_end = float(t[-1])
    window = min(domain.metric_window, t_end / 2) if t_end > 0 else 0.0
    metrics["window"] = [t_end - window, t_end]
    last = t >= t_end - window
    pos_err, vel_err = tracking_errors(result)
    est_err = estimation_errors(result)
    nus = tr.get("signal/nussbaum")
    per_agent = []
    pos_rms, vel_rms = window_rms(t, pos_err, window), window_rms(t, vel_err, window)
    for i in range(n):
        agent = {"agent": i + 1}
        agent["estimation_settling_time"] = (
            settling_time(t, est_err[:, i], ESTIMATION_TOL) if est_err is not None else None)
        agent["rms_tracking_error"] = _f(pos_rms[i])
        agent["max_tracking_error"] = _f(pos_err[last, i].max())
        agent["rms_velocity_error"] = _f(vel_rms[i])
        agent["max_velocity_error"] = _f(vel_err[last, i].max())
        agent["max_abs_input"] = _f(np.abs(tr["u"][:, i]).max())
        acts = np.flatnonzero(np.arange(tr["applied"].shape[1]) // 2 == i)
        agent["max_abs_applied"] = _f(np.abs(tr["applied"][:, acts]).max())
        agent["kappa_range"] = _range(tr.get("state/kappa", np.zeros((0, n)))[:, i]) \
            if "state/kappa" in tr else None
        agent["max_abs_nussbaum"] = _f(np.abs(nus[:, i]).max()) if nus is not None else None
        for key, name in (("state/eps_hat", "eps_hat_range"),
                          ("state/theta_hat", "theta_hat_range"),
                          ("state/a_hat", "a_hat_range")):
            agent[name] = _range(tr[key][:, i]) if key in tr else None
        per_agent.append(agent)
    metrics["per_agent"] = per_agent
    rms = [a["rms_tracking_error"] for a in per_agent]
    metrics["max_rms_tracking_error"] = max((r for r in rms if r is not None), default=None)
    settle = [a["estimation_settling_time"] for a in per_agent]
    metrics["max_estimation_settling_time"] = (None if any(s is None for s in settle)
                                               else max(settle))
    agent = result.agent
    if result.status == "diverged" and agent and "coefficient" in tr and tr["coefficient"].size:
        g = tr["coefficient"][-1, 2 * (agent - 1)]
        if g < 0:
            metrics["note"] = (f"follower {agent}'s control coefficient is negative (g = {g:.3g}):"
                               f" a law that assumes the nominal positive direction pushes it the "
                               f"wrong way")
    if result.status == "completed":
        ok = all(r is not None and r < domain.tracking_tol for r in rms)
        metrics["status"] = "converged" if ok else "not_converged"
    return metrics


def format_table(metrics: dict) -> str:
    """A readable per-agent table plus the status line."""
    unit = domain_of(metrics["kind"]).error_unit
    lines = [f"{metrics['scenario']} / controller {metrics['controller']}: "
             f"{metrics['simulated_time']:.2f} s simulated, dt = {metrics['dt']:g} s "
             f"({metrics['integrator']}), {metrics['wall_time']:.1f} s wall"]
    head = (f"{'agent':>5} {'est. settle':>11} {'RMS err':>9} {'max err':>9} {'RMS vel':>9} "
            f"{'max|u|':>10} {'max|u_a|':>10} {'kappa range':>17} {'max|N|':>9}")
    lines.append(head)
    lines.append("-" * len(head))

    def fmt(v, spec=".3g"):
        return "-" if v is None else format(v, spec)

    for a in metrics["per_agent"]:
        kr = a["kappa_range"]
        krs = "-" if kr is None else f"[{kr[0]:.3g}, {kr[1]:.3g}]"
        st = a["estimation_settling_time"]
        lines.append(f"{a['agent']:>5} {('never' if st is None else f'{st:.3f} s'):>11} "
                     f"{fmt(a['rms_tracking_error']):>9} {fmt(a['max_tracking_error']):>9} "
                     f"{fmt(a['rms_velocity_error']):>9} {fmt(a['max_abs_input']):>10} "
                     f"{fmt(a['max_abs_applied']):>10} {krs:>17} "
                     f"{fmt(a['max_abs_nussbaum']):>9}")
    status = metrics["status"]
    if status == "diverged":
        who = f"agent {metrics['diverged_agent']}, " if metrics.get("diverged_agent") else ""
        lines.append(f"status: DIVERGED at t = {metrics['diverged_at']:.3f} s ({who}"
                     f"{metrics['diverged_quantity']}): {metrics['cause']}")
        if metrics.get("note"):
            lines.append(f"note: {metrics['note']}")
    else:
        w = metrics.get("window", [0, 0])
        lines.append(f"status: {status} (RMS error over t in [{w[0]:.1f}, {w[1]:.1f}] s vs "
                     f"tolerance {metrics['tracking_tolerance']:g}{unit}; worst "
                     f"{fmt(metrics.get('max_rms_tracking_error'))}{unit})")
        if metrics.get("cause"):
            lines.append(f"note: {metrics['cause']}")
    return "\n".join(lines)
