"""The scale figure: wall time of N runs of 30 s of Example B against the 1,000-runs target.

Draws, from measurements already on disk:

* the measured curve of an atlas campaign (``bench_scale.py --families ... --keep``: the
  cumulative wall time after every chunk of real suite runs, kept in the atlas);
* the measured points of ``benchmarks/bench_scale.py`` (``results/suite_scale.json``: N runs of
  a family through ``ftf_mj.suite.run_family``, with the machine's load average), each
  extrapolated linearly to 1,000 runs;
* the floor set by the physics alone: 1,000 runs x (30 s / dt) steps x the raw MuJoCo step
  (``results/bench_native.json``: the same scene with no callbacks) over the cores, and the
  same with the compiled law (the closed-loop step);
* the target, 1,000 runs in 10 minutes.

    python benchmarks/scale_figure.py          # docs/figures/benchmark_scale.png

Nothing is run: rerun ``bench_scale.py`` and ``bench_native.py`` to refresh the inputs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).parent
RUNS = 1000
TARGET_MIN = 10.0


def floors(native: dict, dt: float, duration: float, cpus: int) -> dict[str, float]:
    """Minutes for RUNS runs with the physics alone and with the compiled law, all cores busy."""
    steps = duration / dt
    arms = native["manipulators"]
    return {name: RUNS * steps * arms[key] * 1e-6 / cpus / 60.0
            for name, key in (("raw MuJoCo step", "raw_us"), ("closed loop", "native_us"))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scale", default=str(HERE / "results" / "suite_scale.json"))
    p.add_argument("--native", default=str(HERE / "results" / "bench_native.json"))
    p.add_argument("--out", default=str(HERE.parent / "docs" / "figures" / "benchmark_scale.png"))
    a = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # full-length runs only (a family that diverges early is no measure of 30 s runs), and no
    # entry marked superseded (kept in the JSON with the reason)
    points = [m for m in json.loads(Path(a.scale).read_text())
              if m.get("domain") == "manipulators" and m.get("duration") == 30.0
              and not m.get("superseded")
              and (m.get("campaign") or m.get("simulated_fraction", 1.0) >= 0.9)]
    native = json.loads(Path(a.native).read_text())
    cpus = int(native["machine"]["cpus"])
    fig, ax = plt.subplots(figsize=(8.0, 6.4), dpi=150)
    for m in [m for m in points if m.get("campaign") and m.get("progress")]:
        runs = [0] + [r for r, _ in m["progress"]]
        minutes = [0.0] + [w / 60.0 for _, w in m["progress"]]
        load = m.get("loadavg_before", [float("nan")])[0]
        at = next((w for r, w in zip(runs, minutes) if r >= RUNS), None)
        fams = ", ".join(f["family"] for f in m["families"] if f["runs"])
        label = (f"atlas campaign, dt {m['dt']:g}: {m['runs']} runs measured in "
                 f"{m['wall_s'] / 60:.0f} min (load {load:.1f} at start)\n  ({fams})")
        if at is not None:
            label += f"; run {RUNS} at {at:.0f} min"
        ax.plot(runs, minutes, "-", lw=2, label=label)
    for m in [m for m in points if not m.get("campaign")]:
        per_run = m["wall_s"] / m["runs"] / 60.0
        load = m.get("loadavg_before", [float("nan")])[0]
        label = f"{m['family']}, dt {m['dt']:g}: {m['runs']} runs measured (load {load:.1f})"
        ax.plot([m["runs"]], [m["wall_s"] / 60.0], "o")
        ax.plot([m["runs"], RUNS], [m["wall_s"] / 60.0, per_run * RUNS], "--",
                color=ax.lines[-1].get_color(), label=label + f" -> {per_run * RUNS:.0f} min")
    dts = sorted({m["dt"] for m in points}) or [2e-4]
    for dt in dts:
        for name, minutes in floors(native, dt, 30.0, cpus).items():
            ax.plot([0, RUNS], [0, minutes], ":", label=f"{name} at dt {dt:g}, {cpus} quiet "
                                                        f"cores: {minutes:.0f} min")
    ax.axhline(TARGET_MIN, color="k", lw=1)
    ax.text(RUNS * 0.02, TARGET_MIN * 1.08, f"target: {RUNS} runs in {TARGET_MIN:g} min")
    ax.set_xlabel("runs of 30 s (Example B)")
    ax.set_ylabel("wall time (min)")
    ax.set_xlim(0, max([RUNS] + [m["runs"] for m in points]) * 1.02)
    ax.set_ylim(0, None)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1)
    ax.set_title("Runs at scale on this machine (2 vCPUs)")
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out)
    print(a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
