"""Per-step cost of the physics, the closed loop and the batched loop.

For each scene (the ``agents`` and ``manipulators`` presets, with their integrator and dt) and
each controller this prints, in microseconds per simulated step of one scenario:

=================  ==========================================================================
raw                ``mujoco.mj_step`` from Python on the scene's model, zero ctrl
raw batch          ``mujoco.batch.Batch.step`` of B copies, zero ctrl, per member (for the arms
                   with the velocity stage the batched loop needs for the tip sensors)
closed loop        ``rollout``: faults + plant terms + estimator + controller + checks +
                   recording around ``mj_step`` (wall time / steps)
batched            ``batch_rollout`` of B members (each its own random spanning tree and seed),
                   wall time / (B x steps), setup included
=================  ==========================================================================

and the ratios closed/raw and batched/raw against the targets (closed loop <= 3x
raw, batched <= 1.5x raw per member). It never asserts on time. A run that diverges
before the end is flagged: its per-step cost covers only the steps it ran (and the setup).

    python benchmarks/bench_physics.py                   # both scenes, paper + pd, B = 16, 64
    python benchmarks/bench_physics.py --scene agents --controllers pd --batch 64 --duration 0.2
    python benchmarks/bench_physics.py --json bench_physics.json --profile
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import subprocess
import sys
import time
from pathlib import Path

TARGET_CLOSED = 3.0
TARGET_BATCHED = 1.5


def machine() -> dict:
    """nproc, CPU model, load average and versions: what the numbers were measured on."""
    import mujoco
    import numpy

    info = {"nproc": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": numpy.__version__,
            "mujoco": mujoco.__version__, "load_average": os.getloadavg()}
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10,
                               check=False).stdout
        for line in lscpu.splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("Model name", "CPU(s)", "Thread(s) per core", "L3 cache"):
                info[key.strip()] = value.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return info


def scenario(name: str, controller: str, duration: float, seed: int = 0, random_graph=False):
    from ftf_mj.config import apply_overrides
    from ftf_mj.scenarios import get_scenario

    sets = [f"sim.duration={duration}", f"controller={controller}", f"sim.seed={seed}"]
    if random_graph:
        sets += ["graph.preset=random", "graph.extra_edges=0"]
    return apply_overrides(get_scenario(name), sets)


def raw_step_us(sc, steps: int) -> float:
    import mujoco

    from ftf_mj.sim.loop import build_model

    m = build_model(sc)
    d = mujoco.MjData(m)
    for _ in range(100):
        mujoco.mj_step(m, d)
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return 1e6 * (time.perf_counter() - start) / steps


def raw_batch_us(sc, nsim: int, steps: int) -> float:
    """Batch.step per member, with the stage the batched loop asks for (arms: the velocity
    stage, which computes the tip sensors of the new state, as the serial mj_forward)."""
    import mujoco
    from mujoco.batch import Batch

    from ftf_mj.sim.loop import build_model

    bt = Batch(build_model(sc), nsim, nthread=1)
    arms = sc.kind == "manipulators"
    stage = mujoco.mjtStage.mjSTAGE_VEL if arms else mujoco.mjtStage.mjSTAGE_NONE
    if arms:
        bt.bind("sensordata")
    bt.step(nstep=1)
    start = time.perf_counter()
    for _ in range(steps):
        bt.step(stage=int(stage))
    return 1e6 * (time.perf_counter() - start) / (steps * nsim)


def closed_loop(sc, profile: bool) -> dict:
    from ftf_mj.sim.loop import rollout

    prof = cProfile.Profile() if profile else None
    start = time.perf_counter()
    if prof:
        prof.enable()
    result = rollout(sc)
    if prof:
        prof.disable()
    wall = time.perf_counter() - start
    steps = max(result.steps, 1)
    return {"us_per_step": 1e6 * wall / steps, "steps": result.steps,
            "planned_steps": sc.sim.n_steps, "status": result.status,
            "diverged_at": result.diverged_at, "profile": _top(prof)}


def batched(name: str, controller: str, duration: float, nsim: int, profile: bool) -> dict:
    from ftf_mj.sim.batch import batch_rollout

    scs = [scenario(name, controller, duration, seed=b, random_graph=True) for b in range(nsim)]
    prof = cProfile.Profile() if profile else None
    start = time.perf_counter()
    if prof:
        prof.enable()
    results = batch_rollout(scs)
    if prof:
        prof.disable()
    wall = time.perf_counter() - start
    steps = sum(r.steps for r in results)
    statuses = sorted({r.status for r in results})
    return {"us_per_member_step": 1e6 * wall / max(steps, 1), "nsim": nsim,
            "member_steps": steps, "planned_member_steps": nsim * scs[0].sim.n_steps,
            "statuses": statuses, "profile": _top(prof)}


def _top(prof, n: int = 15) -> str | None:
    if prof is None:
        return None
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(n)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", action="append", choices=["agents", "manipulators"],
                   help="scene(s) to time (default both)")
    p.add_argument("--controllers", default="paper,pd", help="comma-separated (default paper,pd)")
    p.add_argument("--batch", default="16,64", help="batch sizes B (default 16,64)")
    p.add_argument("--duration", type=float, default=0.5,
                   help="simulated seconds per closed-loop / batched run (default 0.5)")
    p.add_argument("--raw-steps", type=int, default=20000, help="steps of the raw timings")
    p.add_argument("--profile", action="store_true", help="print cProfile's top functions")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the figures as JSON")
    args = p.parse_args(argv)
    scenes = args.scene or ["agents", "manipulators"]
    controllers = [c for c in args.controllers.split(",") if c]
    sizes = [int(b) for b in args.batch.split(",") if b]
    info = machine()
    print(f"machine: {info.get('Model name', platform.processor())}, {info['nproc']} CPUs, "
          f"load average {', '.join(f'{v:.2f}' for v in info['load_average'])}; "
          f"mujoco {info['mujoco']}, numpy {info['numpy']}")
    rows = []
    for name in scenes:
        base = scenario(name, controllers[0], args.duration)
        raw = raw_step_us(base, args.raw_steps)
        raw_b = {b: raw_batch_us(base, b, max(args.raw_steps // b, 200)) for b in sizes}
        for controller in controllers:
            sc = scenario(name, controller, args.duration)
            closed = closed_loop(sc, args.profile)
            row = {"scene": name, "integrator": sc.sim.integrator, "dt": sc.sim.dt,
                   "controller": controller, "raw_us": raw, "raw_batch_us": raw_b,
                   "closed": closed, "batched": {}}
            for b in sizes:
                row["batched"][b] = batched(name, controller, args.duration, b, args.profile)
            rows.append(row)
    head = (f"{'scene':>12} {'ctrl':>6} {'raw':>7} {'closed':>8} {'closed/raw':>10} "
            + " ".join(f"{'rawB' + str(b):>7} {'B=' + str(b):>7} {'B/raw':>6}" for b in sizes)
            + "  notes")
    print(f"\nmicroseconds per simulated step of one scenario (targets: closed/raw <= "
          f"{TARGET_CLOSED:g}, B/raw <= {TARGET_BATCHED:g})")
    print(head)
    print("-" * len(head))
    for row in rows:
        c = row["closed"]
        notes = []
        if c["steps"] < c["planned_steps"]:
            notes.append(f"closed loop {c['status']} after {c['steps']} steps")
        line = (f"{row['scene']:>12} {row['controller']:>6} {row['raw_us']:>7.1f} "
                f"{c['us_per_step']:>8.1f} {c['us_per_step'] / row['raw_us']:>10.1f} ")
        for b in sizes:
            bt = row["batched"][b]
            line += (f"{row['raw_batch_us'][b]:>7.1f} {bt['us_per_member_step']:>7.1f} "
                     f"{bt['us_per_member_step'] / row['raw_us']:>6.1f} ")
            if bt["member_steps"] < bt["planned_member_steps"]:
                notes.append(f"B={b}: {'/'.join(bt['statuses'])}, {bt['member_steps']} of "
                             f"{bt['planned_member_steps']} member-steps")
        print(line + " " + "; ".join(notes))
    if args.profile:
        for row in rows:
            print(f"\n== {row['scene']} / {row['controller']}: closed loop ==")
            print(row["closed"]["profile"])
            for b in sizes:
                print(f"== {row['scene']} / {row['controller']}: batched B={b} ==")
                print(row["batched"][b]["profile"])
    if args.json:
        for row in rows:
            row["closed"].pop("profile", None)
            for bt in row["batched"].values():
                bt.pop("profile", None)
        args.json.write_text(json.dumps({"machine": info, "duration": args.duration,
                                         "rows": rows}, indent=2, default=str) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
