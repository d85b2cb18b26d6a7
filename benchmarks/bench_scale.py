"""Runs at scale: N suite runs of 30 s of Example B through ``ftf_mj.suite.run_family``.

Measures wall time per run and runs/minute of a family (rows written to a scratch CSV, the
same code path as ``python -m ftf_mj.suite``), for one or more time steps, and extrapolates to
the issue's target (1,000 runs of 30 s in <= 10 minutes). The machine's load average is
recorded before and after (the machine is shared: numbers are only as quiet as it was).

    python benchmarks/bench_scale.py --runs 100 --dt 1e-3 --family nominal
    python benchmarks/bench_scale.py --runs 20 --family paper          # the preset's dt

Campaign mode times a real atlas campaign instead of a scratch one: ``--families`` runs each
family up to ``--runs`` rows in ``--keep`` (the suite's resumable CSVs, e.g.
``benchmarks/results``), one after the other, and records the runs it did (rows already there
are skipped, not counted) with their cumulative wall time after every chunk (``progress``:
[runs, wall s] pairs, the measured curve of the scale figure). Its entry is rewritten after
every family, so a campaign cut short keeps what it measured:

    python benchmarks/bench_scale.py --families loss,float,stuck --runs 500 \
        --keep benchmarks/results

Writes ``benchmarks/results/suite_scale.json`` (one entry per measurement, appended).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.io import write_json
from ftf_mj.suite import csv_path, run_family, summarize

OUT = Path(__file__).parent / "results" / "suite_scale.json"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--family", default="nominal")
    p.add_argument("--domain", default="manipulators")
    p.add_argument("--level", default="medium")
    p.add_argument("--controller", default="paper")
    p.add_argument("--dt", type=float, default=None, help="default: the preset's dt")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    p.add_argument("--chunk", type=int, default=None)
    p.add_argument("--duration", type=float, default=30.0)
    p.add_argument("--out", default=str(OUT))
    p.add_argument("--families", default=None,
                   help="campaign mode: comma-separated families, each up to --runs rows")
    p.add_argument("--keep", default=None,
                   help="campaign mode: the folder of the suite's CSVs the rows go to")
    args = p.parse_args()
    if args.families:
        if not args.keep:
            p.error("--families needs --keep (the folder the rows are kept in)")
        campaign(args)
        return

    dt = args.dt or get_scenario(args.domain).sim.dt
    sets = [f"sim.dt={dt:g}", f"sim.duration={args.duration:g}"]
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rows = run_family(args.family, args.domain, args.runs, 0, args.level,
                          controller=args.controller, out=tmp, nthread=args.threads,
                          chunk=args.chunk, overrides=sets, resume=False,
                          progress=lambda s: print(s, flush=True))
        wall = time.perf_counter() - t0
    load1 = os.getloadavg()
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[r["cause_class"]] = statuses.get(r["cause_class"], 0) + 1
    sim = sum(float(r["simulated_time"] or 0) for r in rows)
    per_run = wall / args.runs
    entry = {
        "family": args.family, "domain": args.domain, "level": args.level,
        "controller": args.controller, "dt": dt, "duration": args.duration, "runs": args.runs,
        "threads": args.threads, "cpus": os.cpu_count(), "wall_s": wall,
        "wall_per_run_s": per_run, "runs_per_min": 60.0 / per_run,
        "simulated_s": sim, "simulated_fraction": sim / (args.runs * args.duration),
        "member_wall_mean_s": sum(float(r["wall_time"] or 0) for r in rows) / args.runs,
        "extrapolated_1000_runs_min": 1000 * per_run / 60.0, "outcomes": statuses,
        "loadavg_before": load0, "loadavg_after": load1,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    print(json.dumps(entry, indent=1))
    save(Path(args.out), entry)


def save(out: Path, entry: dict) -> None:
    """Append ``entry`` (or replace the entry of the same ``id``), written atomically."""
    data = json.loads(out.read_text()) if out.exists() else []
    data = [m for m in data if "id" not in entry or m.get("id") != entry["id"]] + [entry]
    write_json(out, data)


def campaign(args) -> None:
    """Each family of ``args.families`` up to ``args.runs`` rows in ``args.keep``, timed."""
    families = [f.strip() for f in args.families.split(",") if f.strip()]
    # no override unless asked: the rows must carry the atlas's own (empty) override tag
    sets = [] if args.dt is None else [f"sim.dt={args.dt:g}"]
    dt = args.dt or get_scenario(args.domain).sim.dt
    entry = {"id": f"campaign {time.strftime('%Y-%m-%d %H:%M:%S')}", "campaign": True,
             "families": [], "domain": args.domain, "level": args.level,
             "controller": args.controller, "dt": dt, "duration": args.duration, "runs": 0,
             "threads": args.threads, "cpus": os.cpu_count(), "wall_s": 0.0, "progress": [],
             "outcomes": {}, "loadavg_before": os.getloadavg()}
    start = time.perf_counter()
    for family in families:
        done_before = entry["runs"]
        counted = {"ran": 0}  # runs this family did (the skipped ones not counted)

        def tick(ran: int, base: int = done_before, counted: dict = counted) -> None:
            counted["ran"] = ran
            entry["progress"].append([base + ran, round(time.perf_counter() - start, 3)])

        rows = run_family(family, args.domain, args.runs, 0, args.level,
                          controller=args.controller, out=args.keep, nthread=args.threads,
                          chunk=args.chunk, overrides=sets, on_chunk=tick,
                          progress=lambda s: print(s, flush=True))
        ran = counted["ran"]
        path = csv_path(Path(args.keep), family, args.domain, args.level, args.controller)
        write_json(path.with_suffix(".json"), summarize(rows))  # as the suite CLI does
        new = rows[len(rows) - ran:] if ran else []  # the runs not already in the CSV
        for r in new:
            entry["outcomes"][r["cause_class"]] = entry["outcomes"].get(r["cause_class"], 0) + 1
        # simulated seconds: a diverged run stops early, so it is cheaper than a full one
        entry["families"].append({
            "family": family, "runs": ran,
            "wall_s": time.perf_counter() - start - sum(f["wall_s"] for f in entry["families"]),
            "simulated_s": sum(float(r["simulated_time"] or 0) for r in new)})
        entry["runs"] += ran
        entry["wall_s"] = time.perf_counter() - start
        entry["loadavg_after"] = os.getloadavg()
        entry["date"] = time.strftime("%Y-%m-%d %H:%M:%S")
        if entry["runs"]:
            entry["wall_per_run_s"] = entry["wall_s"] / entry["runs"]
            entry["runs_per_min"] = 60.0 / entry["wall_per_run_s"]
        save(Path(args.out), entry)
        print(f"campaign: {entry['runs']} runs in {entry['wall_s'] / 60:.1f} min", flush=True)


if __name__ == "__main__":
    main()
