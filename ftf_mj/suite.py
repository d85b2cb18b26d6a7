"""Benchmark suite: named scenario families (domains x tasks x difficulty levels), seeded.

A *family* is a seeded generator of scenarios for a domain (any registered in
``ftf_mj.domains``: ``agents`` = Example A, ``manipulators`` = Example B), in the spirit of
dm_control's domains x tasks. Each family draws, per run, a few *parameters* from documented
distributions (one table per difficulty level, ``easy`` / ``medium`` / ``hard``) and turns
them into overrides of the domain's preset (``ftf_mj.scenarios.get_scenario(domain)``,
whatever its current gains and dt). Every family also draws a shift of the initial condition
(``ic_dx``, ``ic_dy``; the domain's ``Domain.initial_shift`` and ``shift_initial``) so that no
two runs of one family are the same simulation.

Determinism: run ``index`` of ``(family, domain, level, seed)`` draws from
``numpy.random.default_rng([seed, index, crc32(family/domain/level)])``: it does not depend on
``n_runs`` (a longer suite extends a shorter one) nor on the controller (the paper's law and
the baselines see the very same scenarios).

Families (ranges per level ``easy | medium | hard``; U = uniform, U{a..b} = uniform integer,
``agents`` = a random subset of the followers of that size, every actuator of each):

======================  ==========================================================================
nominal                 faults off (``faults.enabled=false``; the signed coefficient g stays)
paper                   the paper's piecewise profile phi(t), psi(t) on every actuator
loss                    loss of effectiveness from a random onset: phi *= phi_level for
                        t >= onset; phi U(0.5,1) | U(0.2,0.5) | U(0.05,0.2); onset U(1,10) s;
                        agents U{1..2} | U{1..4} | U{1..6}
float                   float (bias) fault from a random onset: psi += psi_level (random sign);
                        |psi| U(0.5,2) | U(2,5) | U(5,10); onset U(1,10) s; agents as ``loss``
stuck                   single actuators (one joint / one axis) frozen at output ``bias`` on
                        [onset, onset + duration): duration U(0.5,2) | U(2,5) | permanent;
                        |bias| U(0,1) | U(0,3) | U(0,5) (random sign); actuators 1 | U{1..2} |
                        U{1..3}; onset U(2,10) s
intermittent            actuators of random agents drop to phi_on = 0.5 | 0.2 | 0 during the first
                        ``duty`` of every ``period`` after onset: period U(0.5,5) s; duty
                        U(0.1,0.3) | U(0.2,0.5) | U(0.4,0.8); agents U{1..2} | U{1..4} | U{1..6};
                        onset U(1,5) s
sign-flip               the control direction of random agents reverses at t_flip (phi, psi
                        *= -1): t_flip U(5,40) s of a 60 s run; agents 1 | U{1..3} | U{4..6}
time-varying-direction  phi *= c + A sin(2 pi f t + phase), A > c so that g changes sign twice
                        per period: c U(0.3,1); A/c U(1.1,1.5) | U(1.5,3) | U(3,6); f U(0.01,0.03)
                        | U(0.03,0.1) | U(0.1,0.3) Hz; phase U(0, 2 pi); agents U{1..2} |
                        U{1..4} | U{1..6}; 60 s run
random-graph            faults off, ``graph.preset=random`` (random recursive spanning tree
                        rooted at the leader + extra follower edges): extra U{3..6} | U{1..3} |
                        0; graph seed U{0..2^31-1}
A+B                     any two families combined (their fault lists concatenated, the graph of
                        the one that sets it, the longer duration); registered: paper+random-graph,
                        loss+random-graph, sign-flip+random-graph, loss+float
======================  ==========================================================================

Initial shift (every family, ``Domain.initial_shift``): Example B ``initial.start_offset`` =
preset + (ic_dx, ic_dy), each U(-0.02,0.02) | U(-0.05,0.05) | U(-0.1,0.1) m; Example A every
follower's initial position + (ic_dx, ic_dy), each U(-0.25,0.25) | U(-0.5,0.5) | U(-1,1).

Derived columns (computed from the built scenario): ``depth`` (graph depth of the deepest
faulty follower, leader = 0; for families without targeted agents, the graph's depth) and
``n_faulty``.

Running: ``run_family`` runs a family through ``ftf_mj.sim.batch.batch_rollout`` in chunks and
appends one CSV row per run (resumable: rows already in the file are skipped; rows appended
whole, an incomplete last row dropped and run again, one suite per folder: ``ftf_mj.outputs``);
``main`` is the ``suite`` command line; ``report`` builds the robustness atlas (tables +
figures) from the CSVs.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import math
import os
import sys
import time
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

import ftf_mj.ladder  # noqa: F401  (registers the ladder's rungs L0..L4 as families)
from ftf_mj import raycluster

# the generators (families, distributions, runs) live in ftf_mj.families; re-exported here,
# the suite's public names since the first atlas
from ftf_mj.distributions import Const, Dist, Integers, Sign, Uniform  # noqa: F401
from ftf_mj.domains import domain_names
from ftf_mj.entry import OneLineParser, command
from ftf_mj.errors import ConfigError
from ftf_mj.families import (  # noqa: F401
    AGENTS_SUBSET,
    CONTROLLERS,
    DEFAULT_DOMAIN,
    FAMILIES,
    LEVELS,
    N_FOLLOWERS,
    ONSET,
    PAPER,
    SEED_MAX,
    Draw,
    Family,
    SuiteRun,
    combine,
    draw_params,
    get_family,
    graph_depths,
    list_families,
    make_run,
    register,
    run_rng,
)
from ftf_mj.outputs import (
    append_bytes,
    atomic_path,
    atomic_write_bytes,
    check_output_dir,
    check_output_file,
    exclusive,
    read_csv,
    repair_tail,
)
from ftf_mj.scores import wilson_interval  # noqa: F401  (the suite's name since the atlas)
from ftf_mj.sim.batch import batch_rollout
from ftf_mj.sim.io import write_json
from ftf_mj.sim.metrics import compute_metrics, settling_time, tracking_errors
from ftf_mj.suite_policies import check_controller, is_env_policy, policy_rows

# -- running -----------------------------------------------------------------------------------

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
    win = t >= t[-1] - window
    per_rms = np.sqrt(np.mean(pos_err[win] ** 2, axis=0))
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


def _columns(family: Family) -> list[str]:
    params = ["ic_dx", "ic_dy", *family.param_names(), "n_faulty", "depth", "faulty"]
    return BASE_COLUMNS + params + METRIC_COLUMNS + ["overrides", "config"]


def resume_rows(path: Path, runs: Sequence[SuiteRun], tag: str, columns: list[str],
                progress: Callable[[str], None] | None = None) -> dict[str, dict]:
    """The rows of ``path`` that count as done for ``runs``: same key, same overrides and the
    same resolved configuration (``SuiteRun.config``). A row whose configuration differs (a
    preset or gain changed since it was written) is dropped from the file and run again; the
    file is rewritten through a temporary file, so an interruption loses nothing. A file
    without the ``config`` column is refused in one line: its rows cannot be checked."""
    if not (path.exists() or path.is_symlink()):
        buf = io.StringIO()
        csv.writer(buf).writerow(columns)
        atomic_write_bytes(path, buf.getvalue().encode(), "--out")
        return {}
    dropped = repair_tail(path)  # a row cut short (a killed or full-disk write): run again
    if dropped and progress:
        progress(f"{path.name}: dropped an incomplete last row ({len(dropped)} bytes); its run "
                 f"runs again")
    header = read_csv(path)[0]
    if header != columns:
        raise ConfigError(f"{path} has other columns than this family's rows (missing: "
                          f"{', '.join(c for c in columns if c not in header) or 'none'}): "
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
            w = csv.DictWriter(fh, fieldnames=columns)
            w.writeheader()
            w.writerows(keep)
        rows = keep
        if progress:
            progress(f"{path.name}: {stale} rows made under another configuration "
                     f"are run again")
    return {r["key"]: r for r in rows if (r.get("overrides") or "") == tag
            and r["key"] in wanted}


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


BACKENDS = ("local", "ray")


def chunk_rows(part: list[SuiteRun], nthread: int, tag: str) -> list[dict]:
    """The CSV rows of one chunk of runs (``batch_rollout``: each member equals its serial run;
    an env-facing policy such as ``ppo``: one env episode per run, ``ftf_mj.suite_policies``)."""
    if part and is_env_policy(part[0].controller):
        rows = policy_rows(part)
        return [{**run_columns(r), **row, "overrides": tag, "config": r.config}
                for r, row in zip(part, rows)]
    results = batch_rollout([r.scenario for r in part], nthread=nthread)
    return [{**result_row(r, res), "overrides": tag, "config": r.config}
            for r, res in zip(part, results)]


def _chunk_results(parts: list[list[SuiteRun]], nthread: int, tag: str, backend: str,
                   address: str | None):
    """(chunk, rows) in chunk order, run here or as Ray tasks."""
    if backend == "local":
        for part in parts:
            yield part, chunk_rows(part, nthread, tag)
        return
    try:
        import ray  # optional: the ray extra
    except ImportError:
        raise ConfigError("the ray backend needs the ray extra: pip install 'ftf_mj[ray]'") \
            from None
    started = raycluster.start(address)  # bounded connect; its processes end with this one
    try:
        task = ray.remote(num_cpus=1)(chunk_rows)
        refs = [task.remote(part, 1, tag) for part in parts]  # all submitted, read in order
        for part, ref in zip(parts, refs):
            yield part, ray.get(ref)
    finally:
        if started:
            raycluster.stop()


def run_family(family: str | Family, domain: str = DEFAULT_DOMAIN, n_runs: int = 10,
               seed: int = 0, level: str = "medium", *, controller: str = PAPER,
               out: str | Path | None = None, nthread: int = 2, chunk: int | None = None,
               overrides: Sequence[str] = (), progress: Callable[[str], None] | None = print,
               resume: bool = True, backend: str = "local", address: str | None = None,
               on_chunk: Callable[[int], None] | None = None) -> list[dict]:
    """Run ``n_runs`` runs of a family through ``batch_rollout`` in chunks; with ``out``, append
    each chunk's rows to ``csv_path(out, ...)`` (rows whose key is already there are skipped when
    ``resume``). Returns the rows of all ``n_runs`` runs (read back ones included).

    ``backend="ray"`` (the ray extra) runs every chunk as a Ray task (one CPU each, its members
    one after the other; ``address`` an existing cluster, else a local one is started). Rows
    are written in the same order and equal the local backend's but for ``wall_time``.
    ``on_chunk(n)``: called after each chunk with the number of runs done so far by this call
    (the skipped ones not counted), e.g. to time a campaign."""
    if backend not in BACKENDS:
        raise ConfigError(f"suite backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        raycluster.check_address(address)
    for what, v, low in (("runs", n_runs, 1), ("seed", seed, 0), ("threads", nthread, 1),
                         ("chunk", 1 if chunk is None else chunk, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
            raise ConfigError(f"suite {what} must be an integer >= {low}, got {v!r}")
    fam = get_family(family) if isinstance(family, str) else family
    check_controller(controller, domain)
    runs = fam.scenarios(domain, n_runs, seed, level, controller=controller, overrides=overrides)
    tag = ";".join(overrides)
    columns = _columns(fam)
    path = csv_path(check_output_dir(out), fam.name, domain, level, controller) \
        if out is not None else None
    with contextlib.ExitStack() as stack:
        done: dict[str, dict] = {}
        if path is not None:
            check_output_file(path, "--out", stream=False)
            path.parent.mkdir(parents=True, exist_ok=True)
            stack.enter_context(exclusive(path.parent, "suite"))  # one writer per folder
            if not resume and (path.exists() or path.is_symlink()):
                path.unlink()
            done = resume_rows(path, runs, tag, columns, progress)
        return _run_todo(fam, domain, level, controller, runs, done, path, columns, nthread,
                         chunk, tag, backend, address, on_chunk, progress)


def _run_todo(fam, domain, level, controller, runs, done, path, columns, nthread, chunk, tag,
              backend, address, on_chunk, progress) -> list[dict]:
    """``run_family`` after its checks: the runs not in ``done``, chunk by chunk."""
    todo = [r for r in runs if r.key not in done]
    chunk = chunk or max(1, 4 * nthread)
    rows: dict[str, dict] = {}
    start = time.perf_counter()
    ran = 0
    parts = [todo[c:c + chunk] for c in range(0, len(todo), chunk)]
    for part, new in _chunk_results(parts, nthread, tag, backend, address):
        if path is not None:  # a written row is returned as it reads back, so a resumed
            # campaign summarises to the same numbers as a fresh one and as `report`
            new = [{k: str(_fmt(r.get(k))) for k in columns} for r in new]
            buf = io.StringIO()
            csv.DictWriter(buf, fieldnames=columns).writerows(new)
            append_bytes(path, buf.getvalue().encode())  # whole rows, or none on failure
        for r in new:
            rows[r["key"]] = r
        ran += len(part)
        if on_chunk is not None:
            on_chunk(ran)
        if progress:
            el = time.perf_counter() - start
            ok = sum(int(float(r["success"] or 0)) for r in rows.values())
            eta = el / ran * (len(todo) - ran)
            progress(f"[{fam.name} {domain} {level} {controller}] {ran}/{len(todo)} runs "
                     f"({len(done)} skipped), {ok}/{ran} success, {el:.0f} s elapsed, "
                     f"{ran / el * 60:.1f} runs/min, eta {eta:.0f} s")
    return [rows.get(r.key, done.get(r.key)) for r in runs]


# -- summaries and the atlas -------------------------------------------------------------------


def _num(v) -> float | None:
    if v is None or v == "":
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def percentiles(values, q=(10, 50, 90)) -> list[float | None]:
    vals = [x for x in (_num(v) for v in values) if x is not None]
    if not vals:
        return [None] * len(q)
    return [float(p) for p in np.percentile(vals, q)]


def summarize(rows: list[dict]) -> dict:
    """Success rate with its 95 % Wilson interval, cause classes and p10/p50/p90 of settling
    time (successful runs), RMS error over the last 10 s and peak effort (completed runs),
    kappa max (all)."""
    n = len(rows)
    succ = [r for r in rows if int(float(r["success"] or 0))]
    done = [r for r in rows if r["status"] in ("converged", "not_converged")]
    causes = {c: sum(1 for r in rows if r["cause_class"] == c) for c in CAUSE_CLASSES}
    ci = wilson_interval(len(succ), n)
    return {"runs": n, "success_rate": len(succ) / n if n else None,
            "success_ci95": list(ci) if ci else None, "causes": causes,
            "settling_time": percentiles([r["settling_time"] for r in succ]),
            "rms_error_last10": percentiles([r["rms_error_last10"] for r in done]),
            "peak_effort": percentiles([r["peak_effort"] for r in done]),
            "kappa_max": percentiles([r["kappa_max"] for r in rows])}


def _p(v: list) -> str:
    return " / ".join("-" if x is None else f"{x:.3g}" for x in v)


def _ci(s: dict) -> str:
    ci = s.get("success_ci95")
    return "-" if not ci else f"{ci[0]:.0%}–{ci[1]:.0%}"


def format_summary(title: str, s: dict) -> str:
    causes = ", ".join(f"{k} {v}" for k, v in s["causes"].items() if v)
    return (f"{title}: {s['runs']} runs, success {s['success_rate']:.1%} "
            f"(95 % CI {_ci(s)})\n"
            f"  causes: {causes}\n"
            f"  settling time p10/p50/p90 (s, successful runs): {_p(s['settling_time'])}\n"
            f"  RMS error last 10 s p10/p50/p90 (completed runs): {_p(s['rms_error_last10'])}\n"
            f"  peak effort max|u| p10/p50/p90 (completed runs): {_p(s['peak_effort'])}\n"
            f"  kappa max p10/p50/p90: {_p(s['kappa_max'])}")


#: The two parameters of each family's success-rate map (x, y) and their bin counts.
MAPS = {"loss": ("onset", "phi"), "float": ("onset", "psi"), "stuck": ("duration", "bias"),
        "intermittent": ("period", "duty"), "sign-flip": ("t_flip", "depth"),
        "time-varying-direction": ("frequency", "ratio"),
        "random-graph": ("extra_edges", "depth"), "paper+random-graph": ("extra_edges", "depth"),
        "loss+random-graph": ("phi", "depth"), "sign-flip+random-graph": ("t_flip", "depth"),
        "loss+float": ("phi", "psi"), "nominal": ("ic_dx", "ic_dy"),
        "paper": ("ic_dx", "ic_dy"), "link-loss": ("duration", "n_edges"),
        "switching": ("ic_dx", "ic_dy")}


def _axis(values: np.ndarray, bins: int, span: tuple[float, float] | None = None):
    """(labels, bin index per value, discrete?): integer parameters with <= 8 values keep their
    values, others get ``bins`` equal bins over ``span`` (default: their observed range)."""
    u = np.unique(values[np.isfinite(values)])
    if u.size <= 8 and np.all(u == np.round(u)):
        return [f"{v:g}" for v in u], np.searchsorted(u, values), True
    lo, hi = span or (float(np.nanmin(values)), float(np.nanmax(values)))
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
    idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, bins - 1)
    return [f"{0.5 * (a + b):.3g}" for a, b in zip(edges[:-1], edges[1:])], idx, False


def param_span(family: str, name: str, levels: Sequence[str]) -> tuple[float, float] | None:
    """The documented range of a parameter over some levels (None unless uniform)."""
    try:
        dists = [get_family(family).levels[lv].get(name) for lv in levels]
    except ConfigError:
        return None
    if not dists or not all(isinstance(d, Uniform) for d in dists):
        return None
    return min(d.lo for d in dists), max(d.hi for d in dists)


def success_map(rows: list[dict], x: str, y: str, bins: int = 6, spans: dict | None = None):
    """(x labels, y labels, success-rate grid (ny, nx), count grid) over parameters x, y."""
    spans = spans or {}
    xs = np.array([np.nan if _num(r.get(x)) is None else _num(r.get(x)) for r in rows], float)
    ys = np.array([np.nan if _num(r.get(y)) is None else _num(r.get(y)) for r in rows], float)
    ok = np.array([int(float(r["success"] or 0)) for r in rows], float)
    xl, xi, _ = _axis(xs, bins, spans.get(x))
    yl, yi, _ = _axis(ys, bins, spans.get(y))
    count = np.zeros((len(yl), len(xl)))
    good = np.zeros_like(count)
    for a, b, s in zip(xi, yi, ok):
        count[b, a] += 1
        good[b, a] += s
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(count > 0, good / count, np.nan)
    return xl, yl, rate, count


def plot_map(rows: list[dict], family: str, title: str, path: Path) -> Path | None:
    """Success-rate map of a family over its two parameters ``MAPS[family]`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, y = MAPS.get(family, ("ic_dx", "ic_dy"))
    if not rows or any(all(_num(r.get(k)) is None for r in rows) for k in (x, y)):
        return None
    levels = sorted({r["level"] for r in rows})
    xl, yl, rate, count = success_map(rows, x, y, spans={k: param_span(family, k, levels)
                                                         for k in (x, y)})
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    im = ax.imshow(rate, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    for j in range(rate.shape[0]):
        for i in range(rate.shape[1]):
            if count[j, i]:
                ax.text(i, j, f"{rate[j, i]:.0%}\nn={int(count[j, i])}", ha="center",
                        va="center", fontsize=7)
    ax.set_xticks(range(len(xl)), xl, fontsize=7)
    ax.set_yticks(range(len(yl)), yl, fontsize=7)
    ax.set_xlabel(f"{x} (bin centre)" if len(xl) and "." in "".join(xl) else x)
    ax.set_ylabel(y)
    ax.set_title(title, fontsize=8)
    fig.colorbar(im, ax=ax, label="success rate")
    fig.tight_layout()
    with atomic_path(path, "--figures") as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def report(results: str | Path, figures: str | Path | None = None, json_out: str | Path | None
           = None) -> str:
    """The atlas from every ``suite_*.csv`` under ``results``: a markdown table per domain
    (family x controller: runs, success, causes, percentiles), success-rate maps per family
    (paper's law) into ``figures``, and the numbers as JSON."""
    results = Path(results)
    if figures is not None:  # the outputs, before reading anything
        check_output_dir(figures, "--figures")
    if json_out is not None:
        check_output_file(json_out, "--json")
    paths = sorted(results.glob("suite_*.csv"))
    if not paths:
        raise ConfigError(f"no suite_*.csv under {results} (run a family with --out first)")
    groups: dict[tuple, list[dict]] = {}
    stale: dict[str, int] = {}
    for path in paths:
        rows, old = current_rows(read_rows(path))
        if old:
            stale[path.name] = old
        for r in rows:
            groups.setdefault((r["domain"], r["family"], r["level"], r["controller"],
                               r.get("overrides") or ""), []).append(r)
    def name(k):
        return "/".join(k[:4]) + (f" [{k[4]}]" if k[4] else "")

    atlas = {name(k): summarize(v) for k, v in groups.items()}
    lines = []
    for domain in domain_names():
        keys = sorted(k for k in groups if k[0] == domain)
        if not keys:
            continue
        lines += [f"### {domain}", "",
                  "| family | level | controller | runs | success | 95 % CI | causes (conv / "
                  "notconv / kappa / J_hat / blow-up / error) | settle p10/p50/p90 (s) | "
                  "RMS last 10 s "
                  "p10/p50/p90 | peak effort p10/p50/p90 | kappa max p50 |",
                  "|---|---|---|---:|---:|---:|---|---|---|---|---:|"]
        order = {f: i for i, f in enumerate(FAMILIES)}
        ctrl = {c: i for i, c in enumerate(CONTROLLERS)}
        keys.sort(key=lambda k: (order.get(k[1], 99), k[1], LEVELS.index(k[2]),
                                 ctrl.get(k[3], 9)))
        for k in keys:
            s = atlas[name(k)]
            label = k[1] if not k[4] else f"{k[1]} (`{k[4]}`)"
            c = s["causes"]
            cs = (f"{c['converged']} / {c['not_converged']} / {c['kappa_overflow']} / "
                  f"{c['singular_J_hat']} / {c['state_blowup'] + c['diverged_other']} / "
                  f"{c['error']}")
            km = s["kappa_max"][1]
            lines.append(f"| {label} | {k[2]} | {k[3]} | {s['runs']} | "
                         f"{s['success_rate']:.0%} | {_ci(s)} | {cs} | {_p(s['settling_time'])} | "
                         f"{_p(s['rms_error_last10'])} | {_p(s['peak_effort'])} | "
                         f"{'-' if km is None else f'{km:.3g}'} |")
        lines.append("")
    if figures is not None:
        merged: dict[tuple, list[dict]] = {}
        for (domain, family, level, controller, tag), rows in groups.items():
            if controller != PAPER or family in ("nominal", "paper"):
                continue
            merged.setdefault((domain, family, "all", tag), []).extend(rows)
            merged[(domain, family, level, tag)] = rows
        for (domain, family, level, tag), rows in merged.items():
            levels = sorted({r["level"] for r in rows})
            if level == "all" and len(levels) < 2:
                continue
            name = f"benchmark_{domain}_{family}_{level}.png".replace("+", "_")
            if tag:
                name = name.replace(".png", f"_{zlib.crc32(tag.encode()):08x}.png")
            what = "levels " + "+".join(levels) if level == "all" else level
            plot_map(rows, family, f"{family} ({what}), {domain}\npaper's law: success rate "
                     f"(n={len(rows)})", Path(figures) / name)
    if stale:
        lines += ["Rows of an earlier configuration (another preset or gain set than today's, "
                  "`config` column), left out of the tables: "
                  + ", ".join(f"{n} in `{f}`" for f, n in sorted(stale.items())) + ".", ""]
    if json_out is not None:
        atomic_write_bytes(json_out, (json.dumps(atlas, indent=1, sort_keys=True) + "\n")
                           .encode(), "--json")
    return "\n".join(lines)


def current_rows(rows: list[dict]) -> tuple[list[dict], int]:
    """(the rows made under today's configuration, the number of the others): a row counts
    when its ``config`` equals the hash of its run regenerated now (``make_run`` with its
    family, domain, level, seed, index, controller and overrides)."""
    keep, old = [], 0
    for r in rows:
        try:
            tag = r.get("overrides") or ""
            run = make_run(r["family"], r["domain"], r["level"], int(r["seed"]), int(r["index"]),
                           r["controller"], [t for t in tag.split(";") if t])
        except (ConfigError, KeyError, ValueError):
            old += 1
            continue
        if run.config == r.get("config"):
            keep.append(r)
        else:
            old += 1
    return keep, old


# -- command line ------------------------------------------------------------------------------


def parser(prog: str = "python -m ftf_mj.suite") -> argparse.ArgumentParser:
    p = OneLineParser(prog=prog, description="Benchmark suite: scenario families "
                                "(--list), runs at scale, the robustness atlas (report DIR).")
    p.add_argument("family", nargs="?", help="family name (see --list), or 'report'")
    p.add_argument("results", nargs="?", help="for 'report': the folder of suite_*.csv")
    p.add_argument("--list", action="store_true", help="list the families and exit")
    p.add_argument("--domain", default=DEFAULT_DOMAIN, choices=domain_names())
    p.add_argument("--level", default="medium", choices=LEVELS)
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--controller", default=PAPER,
                   help="comma-separated controllers (paper, pd, consensus, "
                   "nussbaum-consensus) or env-facing policies of the leaderboard (ppo: the "
                   "learned policy, the rl extra; zero)")
    p.add_argument("--out", default=None, help="folder for suite_<family>_<domain>_<level>_"
                   "<controller>.csv (resumable) and its .json summary")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    p.add_argument("--chunk", type=int, default=None, help="runs per batch (default 4 x threads)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override on every scenario (e.g. sim.duration=0.2)")
    p.add_argument("--fresh", action="store_true", help="start the CSV over (no resume)")
    p.add_argument("--backend", default="local", choices=BACKENDS,
                   help="local threads, or Ray tasks (the ray extra; rows equal local ones)")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start one)")
    p.add_argument("--figures", default=None, help="for 'report': folder for the maps")
    p.add_argument("--json", default=None, help="for 'report': write the atlas as JSON")
    return p


@command
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if args.list:
            print(list_families())
            return 0
        if args.family == "report":
            print(report(args.results or "benchmarks/results", args.figures, args.json))
            return 0
        if not args.family:
            print("error: give a family (see --list)", file=sys.stderr)
            return 2
        fam = get_family(args.family)
        controllers = [c.strip() for c in args.controller.split(",") if c.strip()]
        if not controllers:
            raise ConfigError("--controller names no controller (see --help)")
        if args.out is not None:  # every output of every controller, before any run
            check_output_dir(args.out, "--out")
            for controller in controllers:
                check_controller(controller, args.domain)
                path = csv_path(args.out, fam.name, args.domain, args.level, controller)
                check_output_file(path, "--out", stream=False)
                check_output_file(path.with_suffix(".json"), "--out", stream=False)
        for controller in controllers:
            rows = run_family(fam, args.domain, args.runs, args.seed, args.level,
                              controller=controller, out=args.out, nthread=args.threads,
                              chunk=args.chunk, overrides=args.set,
                              progress=lambda s: print(s, file=sys.stderr, flush=True),
                              resume=not args.fresh, backend=args.backend,
                              address=args.address)
            s = summarize(rows)
            print(format_summary(f"{fam.name} / {args.domain} / {args.level} / {controller}",
                                 s))
            if args.out:
                path = csv_path(args.out, fam.name, args.domain, args.level, controller)
                write_json(path.with_suffix(".json"), s)  # temp file, then rename
                print(f"  rows: {path}")
        return 0
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted (rows written so far are kept; rerun to resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
