"""A campaign's report: one row per run (``COLUMNS``), the results table (CSV, and Parquet
when pyarrow is installed), the summary per ``group_by`` value and the summary figure.

Rows are built from each run's metrics (``ftf_mj.sim.metrics``) and the tracking settling time
of its errors (``ftf_mj.sim.trajectory``); everything here reads stored records and writes
files atomically (``ftf_mj.sim.io``), nothing runs a simulation.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ftf_mj.campaign.spec import Plan
from ftf_mj.domains import domain_of
from ftf_mj.sim.io import atomic_write_bytes, write_json
from ftf_mj.sim.metrics import (
    compute_metrics,
    finite_number,
    finite_percentiles,
    settling_time,
    tracking_errors,
)

#: Result columns after the run's parameters (see ``docs/performance.md``).
COLUMNS = ("scenario", "controller", "status", "diverged_at", "diverged_agent",
           "diverged_quantity", "cause", "simulated_time", "steps", "max_rms_tracking_error",
           "mean_rms_tracking_error", "tracking_settling_time", "max_estimation_settling_time",
           "max_abs_input", "graph_edges")

STATUSES = ("converged", "not_converged", "diverged", "error", "interrupted")

COMPLETED = ("converged", "not_converged")  # runs whose errors and settling times mean something

#: Files a campaign writes at the top of its output directory.
OUTPUT_FILES = ("campaign.json", "results.csv", "results.parquet", "summary.json",
                "summary.txt", "summary.png")


# -- one run's record ----------------------------------------------------------------------


def _summary_row(result, metrics: dict) -> dict:
    """The table's metric columns for one RunResult."""
    per = metrics.get("per_agent", [])
    rms = [a["rms_tracking_error"] for a in per if a.get("rms_tracking_error") is not None]
    inputs = [a["max_abs_input"] for a in per if a.get("max_abs_input") is not None]
    settle = None
    if result.status == "completed" and result.trajectory.get("t", np.zeros(0)).size:
        pos_err, _ = tracking_errors(result)
        settle = settling_time(result.trajectory["t"], pos_err.max(axis=1),
                               domain_of(result.scenario).tracking_tol)
    return {"scenario": metrics["scenario"], "controller": metrics["controller"],
            "status": metrics["status"], "diverged_at": metrics["diverged_at"],
            "diverged_agent": metrics["diverged_agent"],
            "diverged_quantity": metrics["diverged_quantity"], "cause": metrics["cause"],
            "simulated_time": metrics["simulated_time"], "steps": metrics["steps"],
            "max_rms_tracking_error": metrics.get("max_rms_tracking_error"),
            "mean_rms_tracking_error": float(np.mean(rms)) if rms else None,
            "tracking_settling_time": settle,
            "max_estimation_settling_time": metrics.get("max_estimation_settling_time"),
            "max_abs_input": max(inputs) if inputs else None}

def error_record(config: dict, exc: BaseException | str) -> dict:
    """An ``error`` row for ``config``: ``exc`` an exception, or the cause as text."""
    row = {name: None for name in COLUMNS}
    cause = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
    row.update({"scenario": config.get("name"), "controller": config.get("controller"),
                "status": "error", "cause": cause})
    return {"row": row, "metrics": None, "wall_time": 0.0}

def run_record(result) -> dict:
    """A finished run's record: {"row": its table row, "metrics", "wall_time"}."""
    metrics = compute_metrics(result)
    return {"row": _summary_row(result, metrics), "metrics": metrics,
            "wall_time": result.wall_time}


# -- the table, the summary, the figure ----------------------------------------------------------


def _cell(value: Any) -> Any:
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return value

def _edges_text(config: dict) -> str:
    edges = config.get("resolved_graph", {}).get("edges", [])
    return " ".join(f"{int(j)}-{int(i)}" for j, i, *_ in edges)

def build_table(plan: Plan, stored: dict[str, dict]) -> tuple[list[str], list[dict]]:
    """(columns, rows) in plan order; a run missing from ``stored`` is left out."""
    params = [k for k in plan.param_keys if k not in COLUMNS]
    columns = ["run", "run_id", "grid_point", "sample", *params, *COLUMNS]
    rows = []
    for run in plan.runs:
        rec = stored.get(run.run_id)
        if rec is None:
            continue
        row = {"run": run.index, "run_id": run.run_id, "grid_point": run.grid_point,
               "sample": run.sample}
        for key in params:
            value = run.params[key]
            if key == "graph" and isinstance(value, dict):
                value = _edges_text(run.config)
            row[key] = _cell(value)
        row.update({k: _cell(v) for k, v in rec["row"].items() if k in COLUMNS})
        row["graph_edges"] = _edges_text(run.config)
        rows.append({c: row.get(c) for c in columns})
    return columns, rows

def _percentiles(values: list[float]) -> dict:
    """n, p10, p50, p90 of the finite values (the suite's statistics, ``finite_percentiles``)."""
    p10, p50, p90 = finite_percentiles(values)
    n = sum(1 for v in values if finite_number(v) is not None)
    return {"n": n, "p10": p10, "p50": p50, "p90": p90}

def summarize(rows: list[dict], group_by: list[str]) -> list[dict]:
    """Per value of ``group_by``: runs, success rate (converged / runs), status counts, and
    p10/p50/p90 over the completed runs of the tracking settling time and worst RMS error."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(row.get(g) for g in group_by), []).append(row)
    out = []
    for key, members in groups.items():
        counts = {s: sum(1 for r in members if r["status"] == s) for s in STATUSES}
        out.append({**dict(zip(group_by, key)), "runs": len(members),
                    "success_rate": counts["converged"] / len(members), **counts,
                    "tracking_settling_time": _percentiles(
                        [r["tracking_settling_time"] for r in members]),
                    "max_rms_tracking_error": _percentiles(
                        [r["max_rms_tracking_error"] for r in members
                         if r["status"] in COMPLETED])})
    return out

def format_summary(summary: list[dict], group_by: list[str], title: str) -> str:
    def f(v):
        return "-" if v is None else f"{v:.3g}"

    head = (" ".join(f"{g:>14}" for g in group_by)
            + f" {'runs':>5} {'success':>8} {'conv':>5} {'notconv':>7} {'diverg':>6} "
              f"{'error':>5}  {'settle p10/p50/p90 (s)':>24}  {'RMS err p10/p50/p90':>24}")
    lines = [title, "(settling time and RMS error: percentiles over the completed runs)", head,
             "-" * len(head)]
    for s in summary:
        st, rms = s["tracking_settling_time"], s["max_rms_tracking_error"]
        lines.append(" ".join(f"{s[g]!s:>14}" for g in group_by)
                     + f" {s['runs']:>5} {s['success_rate']:>8.0%} {s['converged']:>5} "
                       f"{s['not_converged']:>7} {s['diverged']:>6} {s['error']:>5}  "
                       f"{f(st['p10']) + ' / ' + f(st['p50']) + ' / ' + f(st['p90']):>24}  "
                       f"{f(rms['p10']) + ' / ' + f(rms['p50']) + ' / ' + f(rms['p90']):>24}")
    return "\n".join(lines)

def write_table(out: Path, columns: list[str], rows: list[dict]) -> list[Path]:
    """``results.csv`` (and ``results.parquet`` when pyarrow is installed) in ``out``."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    atomic_write_bytes(out / "results.csv", buf.getvalue().encode())
    paths = [out / "results.csv"]
    if importlib.util.find_spec("pyarrow") is not None:  # optional: only when installed
        import pyarrow as pa  # optional: Parquet only when pyarrow is installed
        import pyarrow.parquet as pq  # optional, as above

        data = {}
        for c in columns:
            values = [r[c] for r in rows]
            kinds = {type(v) for v in values if v is not None}
            if kinds <= {int, float} and float in kinds:
                values = [None if v is None else float(v) for v in values]
            elif len(kinds) > 1:
                values = [None if v is None else str(v) for v in values]
            data[c] = values
        sink = pa.BufferOutputStream()
        pq.write_table(pa.table(data), sink)
        atomic_write_bytes(out / "results.parquet", sink.getvalue().to_pybytes())
        paths.append(out / "results.parquet")
    return paths

def write_figure(out: Path, rows: list[dict], group_by: list[str], title: str) -> Path | None:
    """RMS error distribution (log) and status counts per group, as summary.png."""
    try:
        import matplotlib  # heavy: only when a figure is drawn

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # heavy, as above
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return None
    labels, rms, status = [], [], []
    for s in summarize(rows, group_by):
        key = tuple(s[g] for g in group_by)
        labels.append(" / ".join(str(k) for k in key))
        members = [r for r in rows if tuple(r.get(g) for g in group_by) == key]
        rms.append([r["max_rms_tracking_error"] for r in members
                    if r["status"] in COMPLETED and r["max_rms_tracking_error"] is not None
                    and math.isfinite(r["max_rms_tracking_error"])
                    and r["max_rms_tracking_error"] > 0])
        status.append([s[k] for k in STATUSES])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    pos = np.arange(len(labels))
    if any(rms):
        data = [v if v else [np.nan] for v in rms]
        ax1.boxplot(data, positions=pos, widths=0.5, showfliers=False)
        jitter = np.random.default_rng(0)  # fixed: the figure is reproducible
        for i, v in enumerate(rms):
            ax1.scatter(i + jitter.uniform(-0.15, 0.15, len(v)), v, s=10, alpha=0.6)
        ax1.set_yscale("log")
    else:
        ax1.text(0.5, 0.5, "no completed runs", ha="center", va="center",
                 transform=ax1.transAxes)
    ax1.set_xticks(pos, labels, rotation=20)
    ax1.set_ylabel("worst follower's RMS tracking error (final window)")
    ax1.set_title("RMS tracking error of the completed runs")
    bottom = np.zeros(len(labels))
    colors = {"converged": "tab:green", "not_converged": "tab:orange", "diverged": "tab:red",
              "error": "tab:gray", "interrupted": "tab:purple"}
    for k, name in enumerate(STATUSES):
        counts = np.array([s[k] for s in status], dtype=float)
        if counts.any():
            ax2.bar(pos, counts, bottom=bottom, label=name, color=colors[name], width=0.6)
            bottom += counts
    ax2.set_xticks(pos, labels, rotation=20)
    ax2.set_ylabel("runs")
    ax2.set_title("status")
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(out / "summary.png", buf.getvalue())
    return out / "summary.png"

@dataclasses.dataclass
class CampaignResult:
    """What a campaign produced: the table, the summary and where the files are."""

    name: str
    out: Path
    columns: list[str]
    rows: list[dict]
    summary: list[dict]
    summary_text: str
    files: list[Path]
    ran: int
    skipped: int
    wall_time: float

def write_outputs(plan: Plan, out_dir: Path, stored: dict[str, dict], ran: int, skipped: int,
                  wall: float, log, figure: bool = True) -> CampaignResult:
    """The table, the summary and (``figure``) the summary figure of the runs in ``stored``."""
    opts = plan.options
    columns, rows = build_table(plan, stored)
    files = write_table(out_dir, columns, rows)
    group_by = [g for g in opts["group_by"] if g in columns] or ["controller"]
    summary = summarize(rows, group_by)
    title = (f"campaign {plan.name}: {len(rows)} runs of {opts['scenario']} "
             f"({ran} run now, {skipped} reused; {wall:.1f} s, backend "
             f"{opts['backend']})")
    text = format_summary(summary, group_by, title)
    write_json(out_dir / "summary.json", {"title": title, "group_by": group_by,
                                          "groups": summary})
    atomic_write_bytes(out_dir / "summary.txt", (text + "\n").encode())
    files += [out_dir / "summary.json", out_dir / "summary.txt"]
    fig = None
    if figure:
        try:
            fig = write_figure(out_dir, rows, group_by, f"{plan.name} ({opts['scenario']})")
        except Exception as exc:  # noqa: BLE001 - the table and summary are written; say so
            log(f"warning: no summary figure ({type(exc).__name__}: {exc})")
    if fig is not None:
        files.append(fig)
    return CampaignResult(plan.name, out_dir, columns, rows, summary, text, files, ran,
                          skipped, wall)


__all__ = ["COLUMNS", "COMPLETED", "OUTPUT_FILES", "STATUSES", "CampaignResult", "build_table",
           "error_record", "format_summary", "run_record", "summarize", "write_figure",
           "write_outputs", "write_table"]
