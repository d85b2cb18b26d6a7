"""A suite run's CSV row: its columns, the success test, the cause classes, and the resumable
CSV files (one per family, domain, level and controller)."""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ftf_mj.errors import ConfigError
from ftf_mj.families import Family, SuiteRun, get_family
from ftf_mj.outputs import atomic_path, atomic_write_bytes, read_csv, repair_tail
from ftf_mj.sim.metrics import compute_metrics, settling_time, tracking_errors, window_rms

BASE_COLUMNS = ["key", "family", "domain", "level", "controller", "seed", "index"]
METRIC_COLUMNS = ["status", "success", "cause_class", "diverged_at", "diverged_quantity",
                  "diverged_agent", "max_rms_error", "mean_rms_error", "rms_error_last10",
                  "settling_time", "peak_effort", "peak_applied", "kappa_max", "simulated_time",
                  "wall_time"]
CAUSE_CLASSES = ("converged", "not_converged", "kappa_overflow", "singular_J_hat",
                 "state_blowup", "diverged_other", "error")
SUCCESS_WINDOW = 10.0  # s: success = every follower's RMS error over the last 10 s < tolerance


def cause_class(status: str, quantity: str | None, success: bool) -> str:
    if status == "error":
        return "error"
    if status == "diverged":
        if quantity == "kappa":
            return "kappa_overflow"
        if quantity == "J_hat":
            return "singular_J_hat"
        if quantity in ("qacc", "qvel", "qpos", "ctrl", "state"):
            return "state_blowup"
        return "diverged_other"
    return "converged" if success else "not_converged"


def window_metrics(t: np.ndarray, pos_err: np.ndarray, tol: float,
                   window: float = SUCCESS_WINDOW) -> tuple[float | None, float, bool]:
    """(settling time, worst follower's RMS error over the last ``SUCCESS_WINDOW`` s, success)
    of tracking errors ``pos_err`` (K, N) sampled at times ``t`` (K,): success = every
    follower's RMS over the window below ``tol``."""
    settle = settling_time(t, pos_err.max(axis=1), tol)
    per_rms = window_rms(t, pos_err, window)
    return settle, float(per_rms.max()), bool(np.all(per_rms < tol))


def success_test(run: SuiteRun) -> tuple[float, float]:
    """(tolerance, window) of a run's success test: its family's (``Family.tolerance_of``,
    ``Family.success_window``), by default the domain's tolerance over the last 10 s."""
    fam = get_family(run.family)
    return fam.tolerance_of(run.domain), fam.success_window or SUCCESS_WINDOW


def run_columns(run: SuiteRun) -> dict:
    """The identity and drawn parameters of a run: the first columns of its row."""
    return {"key": run.key, "family": run.family, "domain": run.domain, "level": run.level,
            "controller": run.controller, "seed": run.seed, "index": run.index, **run.params}


def result_row(run: SuiteRun, result) -> dict:
    """One CSV row for a finished run (metrics from ``ftf_mj.sim.metrics``)."""
    row = run_columns(run)
    if result.status == "error":
        row.update(status="error", success=0, cause_class="error", wall_time=result.wall_time)
        return row
    m = compute_metrics(result)
    per = m.get("per_agent", [])
    tol, window = success_test(run)
    rms = [a["rms_tracking_error"] for a in per if a["rms_tracking_error"] is not None]
    tr = result.trajectory
    t = tr.get("t", np.zeros(0))
    settle = last10 = None
    success = False
    if result.status == "completed" and t.size:
        settle, last10, success = window_metrics(t, tracking_errors(result)[0], tol, window)
    kappas = [max(abs(a["kappa_range"][0]), abs(a["kappa_range"][1])) for a in per
              if a.get("kappa_range")]
    inputs = [a["max_abs_input"] for a in per if a.get("max_abs_input") is not None]
    applied = [a["max_abs_applied"] for a in per if a.get("max_abs_applied") is not None]
    row.update(status=m["status"], success=int(success),
               cause_class=cause_class(m["status"], m["diverged_quantity"], success),
               diverged_at=m["diverged_at"], diverged_quantity=m["diverged_quantity"],
               diverged_agent=m["diverged_agent"],
               max_rms_error=m.get("max_rms_tracking_error"),
               mean_rms_error=float(np.mean(rms)) if rms else None, rms_error_last10=last10,
               settling_time=settle, peak_effort=max(inputs) if inputs else None,
               peak_applied=max(applied) if applied else None,
               kappa_max=max(kappas) if kappas else None,
               simulated_time=m["simulated_time"], wall_time=result.wall_time)
    return row


def csv_path(out: Path, family: str, domain: str, level: str, controller: str) -> Path:
    return Path(out) / f"suite_{family}_{domain}_{level}_{controller}.csv"


def read_rows(path: Path) -> list[dict]:
    """The rows of a suite CSV ([] when it does not exist); ConfigError naming the file for
    one that is not a CSV this program wrote (``ftf_mj.outputs.read_csv``)."""
    if not Path(path).exists():
        return []
    return read_csv(path)[1]


def columns(family: Family) -> list[str]:
    params = ["ic_dx", "ic_dy", *family.param_names(), "n_faulty", "depth", "faulty"]
    return BASE_COLUMNS + params + METRIC_COLUMNS + ["overrides", "config"]


def resume_rows(path: Path, runs: Sequence[SuiteRun], tag: str, names: list[str],
                progress: Callable[[str], None] | None = None) -> dict[str, dict]:
    """The rows of ``path`` that count as done for ``runs``: same key, same overrides and the
    same resolved configuration (``SuiteRun.config``). A row whose configuration differs (a
    preset or gain changed since it was written) is dropped from the file and run again; the
    file is rewritten through a temporary file, so an interruption loses nothing. A file
    without the ``config`` column is refused in one line: its rows cannot be checked."""
    if not (path.exists() or path.is_symlink()):
        buf = io.StringIO()
        csv.writer(buf).writerow(names)
        atomic_write_bytes(path, buf.getvalue().encode(), "--out")
        return {}
    dropped = repair_tail(path)  # a row cut short (a killed or full-disk write): run again
    if dropped and progress:
        progress(f"{path.name}: dropped an incomplete last row ({len(dropped)} bytes); its run "
                 f"runs again")
    header = read_csv(path)[0]
    if header != names:
        raise ConfigError(f"{path} has other columns than this family's rows (missing: "
                          f"{', '.join(c for c in names if c not in header) or 'none'}): "
                          f"written by another version; move it away or pass --fresh")
    wanted = {r.key: r.config for r in runs}
    rows = read_rows(path)
    def is_stale(r):
        return (r.get("overrides") or "") == tag and r["config"] != wanted.get(r["key"],
                                                                                r["config"])
    stale = sum(map(is_stale, rows))
    if stale:
        keep = [r for r in rows if not is_stale(r)]
        with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=names)
            w.writeheader()
            w.writerows(keep)
        rows = keep
        if progress:
            progress(f"{path.name}: {stale} rows made under another configuration "
                     f"are run again")
    return {r["key"]: r for r in rows if (r.get("overrides") or "") == tag
            and r["key"] in wanted}


def format_cell(v):
    """A CSV cell: empty for None, 6 significant digits for a float."""
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


__all__ = ["BASE_COLUMNS", "CAUSE_CLASSES", "METRIC_COLUMNS", "SUCCESS_WINDOW", "cause_class",
           "columns", "csv_path", "format_cell", "read_rows", "result_row", "resume_rows",
           "run_columns", "success_test", "window_metrics"]
