"""Cost of a Rerun recording relative to the run it records (target: total <= 1.5x the run).

Recording happens after the run, from the Trajectory's columns, so the overhead is
``import rerun`` (once per process) + ``record_run`` (build columns, send, write the .rrd).
For each scenario this runs the preset at its default settings for ``--duration`` simulated
seconds, then records it, and prints::

    run (s)  import (s)  record (s)  total/run  (total = run + import + record)

It never asserts on time (``benchmarks/`` prints ratios). A run that diverges early
is reported as such: its ratio compares the recording with a very short run.

    python benchmarks/bench_rerun.py                       # agents + manipulators, 5 s each
    python benchmarks/bench_rerun.py --duration 2 --json bench.json
    python benchmarks/bench_rerun.py --scenario agents --set controller=pd
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path


def bench(name: str, duration: float, sets: list[str], out_dir: Path) -> dict:
    from ftf_mj.config import apply_overrides
    from ftf_mj.scenarios import get_scenario
    from ftf_mj.sim.loop import rollout
    from ftf_mj.sim.metrics import compute_metrics

    sc = apply_overrides(get_scenario(name), [f"sim.duration={duration}", *sets])
    start = time.perf_counter()
    result = rollout(sc)
    metrics = compute_metrics(result)
    run_s = time.perf_counter() - start

    start = time.perf_counter()
    from ftf_mj.viz.rerun_recorder import record_run  # first call in the process pays import

    import_s = time.perf_counter() - start
    path = out_dir / f"{name}.rrd"
    start = time.perf_counter()
    record_run(result, metrics, path)
    record_s = time.perf_counter() - start
    rows = int(result.trajectory["t"].size) if "t" in result.trajectory else 0
    total = run_s + import_s + record_s
    return {
        "scenario": name, "overrides": sets, "status": result.status,
        "simulated_s": result.steps * sc.sim.dt, "steps": result.steps, "rows": rows,
        "run_s": run_s, "import_s": import_s, "record_s": record_s,
        "ratio_total_over_run": total / run_s if run_s > 0 else None,
        "ratio_without_import": (run_s + record_s) / run_s if run_s > 0 else None,
        "record_us_per_row": 1e6 * record_s / rows if rows else None,
        "rrd_bytes": path.stat().st_size,
    }


def table(results: list[dict]) -> str:
    head = (f"{'scenario':<14} {'status':<10} {'sim s':>6} {'rows':>6} {'run s':>7} "
            f"{'import s':>8} {'record s':>8} {'total/run':>9} {'w/o import':>10} "
            f"{'us/row':>7} {'rrd MB':>7}")
    lines = [head, "-" * len(head)]
    for r in results:
        def f(v, spec):
            return "-" if v is None else format(v, spec)

        lines.append(f"{r['scenario']:<14} {r['status']:<10} {r['simulated_s']:>6.2f} "
                     f"{r['rows']:>6d} {r['run_s']:>7.2f} {r['import_s']:>8.2f} "
                     f"{r['record_s']:>8.3f} {f(r['ratio_total_over_run'], '.3f'):>9} "
                     f"{f(r['ratio_without_import'], '.3f'):>10} "
                     f"{f(r['record_us_per_row'], '.0f'):>7} {r['rrd_bytes'] / 1e6:>7.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", action="append", help="preset (repeatable; default agents and "
                                                       "manipulators)")
    p.add_argument("--duration", type=float, default=5.0, help="simulated seconds (default 5)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override, as in the CLI (repeatable)")
    p.add_argument("--json", type=Path, metavar="PATH", help="also write the results as JSON")
    args = p.parse_args(argv)
    names = args.scenario or ["agents", "manipulators"]
    with tempfile.TemporaryDirectory() as tmp:
        results = [bench(name, args.duration, list(args.set), Path(tmp)) for name in names]
    print(table(results))
    print("total = run + import rerun (first recording in a process only) + record_run; "
          "target: total/run <= 1.5")
    if args.json:
        payload = {"machine": {"platform": platform.platform(), "python": sys.version.split()[0],
                               "cpus": os.cpu_count()}, "results": results}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(payload, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
