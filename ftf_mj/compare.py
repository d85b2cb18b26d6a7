"""``python -m ftf_mj.run compare SCENARIO``: every registered controller on one scenario.

Each distinct controller registered for the scenario's domain
(``ftf_mj.controllers.distinct_controllers``: the alias ``paper`` stands for the domain's own
law, so the law runs once) runs through ``rollout`` on its own fresh ``Simulation`` of the
*same* resolved scenario (same seed, same graph, same faults); the metrics are
``ftf_mj.sim.metrics.compute_metrics``'s. One table is printed and written as
``comparison.csv`` and ``comparison.json`` (the table rows, each controller's full metrics and
the scenario's config) into ``--out`` (default ``runs/compare/<scenario>/<stamp>/``).

Columns: controller, status (converged / not_converged / diverged / interrupted),
diverged_at (s), est_settle = max over agents of the estimation settling time (s; "never" if
some agent never settles, "-" for laws without an estimator), worst_rms = the worst agent's
RMS tracking error over the final window, max_abs_u = max |u| over agents, inputs and time,
wall_time (s).

Examples::

    python -m ftf_mj.run compare manipulators --duration 5
    python -m ftf_mj.run compare agents --duration 2 --controllers paper,consensus --out /tmp/c
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

from ftf_mj.arguments import add_scenario_arguments, resolve_scenario
from ftf_mj.controllers import controller_names, distinct_controllers, make_controller
from ftf_mj.domains import domain_of
from ftf_mj.entry import command
from ftf_mj.errors import ConfigError
from ftf_mj.sim.io import (
    atomic_write_bytes,
    check_output_dir,
    default_run_dir,
    scenario_config,
    write_json,
)
from ftf_mj.sim.loop import Simulation, rollout
from ftf_mj.sim.metrics import compute_metrics

COLUMNS = ("controller", "status", "diverged_at", "est_settle", "worst_rms", "max_abs_u",
           "wall_time")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m ftf_mj.run compare",
                                description="Run every registered controller of the scenario's "
                                            "domain on the same scenario and seed; print one "
                                            "table.")
    p.add_argument("scenario", help="scenario name (python -m ftf_mj.run --list)")
    add_scenario_arguments(p)
    p.add_argument("--controllers", metavar="NAMES",
                   help="comma-separated subset of controllers (default: all registered for the "
                        "domain; --controller NAME runs just one)")
    p.add_argument("--out", type=Path,
                   help="output directory (default runs/compare/<scenario>/<time>)")
    p.add_argument("--quiet", action="store_true", help="no progress bars, table only")
    return p


def select_controllers(kind: str, controllers: str | None, single: str | None) -> list[str]:
    """The controllers to run on a scenario of domain ``kind``: ``single``, the
    comma-separated ``controllers``, or by default one per distinct law."""
    domain = domain_of(kind)
    available = controller_names(domain)
    if controllers and single:
        raise ConfigError("give either --controllers or --controller, not both")
    if single:
        wanted = [single]
    elif controllers:
        wanted = [c.strip() for c in controllers.split(",") if c.strip()]
    else:
        return distinct_controllers(domain)
    unknown = [c for c in wanted if c not in available]
    if unknown:
        raise ConfigError(f"unknown controller(s) {', '.join(unknown)} for {domain.name}; "
                          f"available: "
                          f"{', '.join(available)}")
    return wanted


def row_of(metrics: dict, has_estimator: bool) -> dict:
    """The table row of one run's metrics (numbers, or None where undefined)."""
    per_agent = metrics.get("per_agent", [])
    u = [a["max_abs_input"] for a in per_agent if a["max_abs_input"] is not None]
    return {
        "controller": metrics["controller"],
        "status": metrics["status"],
        "diverged_at": metrics.get("diverged_at"),
        "est_settle": metrics.get("max_estimation_settling_time") if has_estimator else None,
        "has_estimator": bool(has_estimator),
        "worst_rms": metrics.get("max_rms_tracking_error"),
        "max_abs_u": max(u) if u else None,
        "wall_time": metrics.get("wall_time"),
        "cause": metrics.get("cause"),
    }


def format_comparison(rows: list[dict], title: str = "") -> str:
    def num(v, spec=".4g"):
        return "-" if v is None else format(v, spec)

    head = (f"{'controller':<12} {'status':<14} {'diverged_at':>11} {'est_settle':>10} "
            f"{'worst_rms':>10} {'max_abs_u':>10} {'wall_time':>9}")
    lines = [title] if title else []
    lines += [head, "-" * len(head)]
    for r in rows:
        settle = num(r["est_settle"], ".3f") if r["est_settle"] is not None else (
            "never" if r["has_estimator"] else "-")
        lines.append(f"{r['controller']:<12} {r['status']:<14} {num(r['diverged_at'], '.4f'):>11} "
                     f"{settle:>10} {num(r['worst_rms']):>10} {num(r['max_abs_u']):>10} "
                     f"{num(r['wall_time'], '.2f'):>9}")
    return "\n".join(lines)


def csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(COLUMNS) + ["cause"], extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in writer.fieldnames})
    return buf.getvalue()


def compare(scenario, controllers: list[str], progress: bool = False) -> tuple[list[dict], dict]:
    """Run each controller on ``scenario``; returns (table rows, {name: metrics})."""
    rows, all_metrics = [], {}
    for name in controllers:
        sim = Simulation(scenario)
        controller = make_controller(scenario, sim.graph, name)
        result = rollout(scenario, controller, simulation=sim, progress=progress)
        metrics = compute_metrics(result)
        metrics["controller"] = name
        rows.append(row_of(metrics, "state/xhat" in result.trajectory))
        all_metrics[name] = metrics
        if result.status == "interrupted":
            break
    return rows, all_metrics


@command
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        sc = resolve_scenario(args)
        names = select_controllers(sc.kind, args.controllers, args.controller)
        out = Path(args.out) if args.out else default_run_dir(sc.name,
                                                               root=Path("runs") / "compare")
        check_output_dir(out, "--out")  # before any run: results are never lost at the end
        rows, metrics = compare(sc, names, progress=not args.quiet)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    title = (f"compare {sc.name}: {sc.sim.duration:g} s simulated, dt = {sc.sim.dt:g} s, "
             f"seed {sc.sim.seed}, graph {sc.graph.preset}")
    print(format_comparison(rows, title))
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "comparison.csv", csv_text(rows).encode())
    write_json(out / "comparison.json", {"scenario": sc.name, "columns": list(COLUMNS),
                                         "rows": rows, "metrics": metrics,
                                         "config": scenario_config(sc)})
    print(f"outputs: {out}")
    return 0


__all__ = ["COLUMNS", "compare", "format_comparison", "main", "select_controllers"]
