"""Learning curves of benchmarks/train_rl.py's runs: mean +- std over the training seeds.

    python benchmarks/learning_curves.py                   # every run in ftf_mj/assets/models

Reads ``<algo>_<task>_s<seed>.curve.csv`` (per ended training episode: env steps, team
return, success) and ``.json`` (wall time, env steps/s), averages each seed's episodes that
ended at the same env step (the copies end together), and writes
``docs/figures/learning_curves.png`` (the team return over T = 10 s, i.e. 1000 x the mean
per-step reward, mean +- std over seeds, one panel per task; the
diagnosis runs of ``benchmarks/results/rl`` dashed) and prints one Markdown row per (algo,
task): seeds, env steps, wall time, env steps/s, the last point's return and training
success (stochastic policy).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
NAME = re.compile(r"^(?P<algo>[a-z-]+)_ftf_mj_(?P<task>.+)_s(?P<seed>\d+)\.curve\.csv$")


def runs(folder: Path) -> dict:
    """{(algo, task): {seed: (steps, returns, success, settings)}}."""
    found: dict = defaultdict(dict)
    for path in sorted(folder.glob("*_s*.curve.csv")):
        m = NAME.match(path.name)
        if not m:
            continue
        with path.open() as fh:
            rows = list(csv.DictReader(fh))
        steps = np.array([float(r["env_steps"]) for r in rows])
        ret = np.array([float(r["return"]) for r in rows])
        ok = np.array([float(r["success"]) for r in rows])
        meta = path.with_name(path.name.replace(".curve.csv", ".json"))
        settings = json.loads(meta.read_text()) if meta.exists() else {}
        found[(m["algo"], m["task"])][int(m["seed"])] = (steps, ret, ok, settings)
    return dict(found)


def by_steps(seeds: dict):
    """The env-step points where episodes ended and (seeds, points) arrays of each seed's mean
    return and success there (NaN where a seed ended none)."""
    points = np.unique(np.concatenate([s[0] for s in seeds.values()]))
    ret = np.full((len(seeds), len(points)), np.nan)
    ok = np.full((len(seeds), len(points)), np.nan)
    for k, (steps, r, s, _) in enumerate(seeds.values()):
        for j, x in enumerate(points):
            sel = steps == x
            if sel.any():
                ret[k, j], ok[k, j] = r[sel].mean(), s[sel].mean()
    return points, ret, ok


def evidence(folder: Path) -> list:
    """The diagnosis runs kept in ``benchmarks/results/rl``: (task, label, steps, returns)."""
    out = []
    for path, task, label in [
            (folder / "diagnosis_team_reward.curve.csv", "Formation-L0-v2",
             "ppo-history, team reward (diagnosis)"),
            (folder / "first_ppo-history_ftf_mj_Manipulators-L0-v2_s0.curve.csv",
             "Manipulators-L0-v2", "ppo-history, task reward (first run)"),
            (folder / "scratch_ppo-history_ftf_mj_Manipulators-L1-v2_s0.curve.csv",
             "Manipulators-L1-v2", "ppo-history from scratch, s = 0.5 (seed 0)")]:
        if path.exists():
            with path.open() as fh:
                rows = list(csv.DictReader(fh))
            steps = np.array([float(r["env_steps"]) for r in rows])
            ret = np.array([float(r["return"]) for r in rows])
            points = np.unique(steps)
            out.append((task, label, points,
                        np.array([ret[steps == x].mean() for x in points])))
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--models", type=Path, default=ROOT / "ftf_mj" / "assets" / "models")
    p.add_argument("--evidence", type=Path, default=ROOT / "benchmarks" / "results" / "rl")
    p.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" /
                   "learning_curves.png")
    args = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    found = runs(args.models)
    tasks = sorted({task for _, task in found})
    ncols = min(4, len(tasks))
    nrows = -(-len(tasks) // ncols)
    fig, grid = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.4 * nrows), squeeze=False)
    for ax in grid.flat[len(tasks):]:
        ax.set_visible(False)
    axes = list(grid.flat)  # one panel per task
    print("| algorithm | task | seeds | env steps | wall time (min) | env steps/s | "
          "last return (mean ± std) | last training success |")
    print("|---|---|---|---|---|---|---|---|")
    for (algo, task), seeds in sorted(found.items()):
        ax = axes[tasks.index(task)]
        centre, ret, ok = by_steps(seeds)
        mean, std = np.nanmean(ret, axis=0), np.nanstd(ret, axis=0)
        settings = [s[3] for s in seeds.values()]
        shaped = settings[0].get("train_tracking_scale")
        label = f"{algo} ({len(seeds)} seed{'s' if len(seeds) > 1 else ''})"
        if shaped:
            label += f", training reward s = {shaped}"
        start = re.search(r"ftf_mj_(.+?)_s\d", settings[0].get("init") or "")
        if start:
            label += f", fine-tuned from {start[1]}"
        line, = ax.plot(centre / 1e3, mean, label=label)
        ax.fill_between(centre / 1e3, mean - std, mean + std, alpha=0.25,
                        color=line.get_color())
        ax.set_title(task, fontsize=9)
        ax.set_xlabel("env steps (thousands)")
        ax.set_ylabel("team return over 10 s")
        ax.set_ylim(0, 1000)
        ax.legend(fontsize=6.5, loc="best")
        wall = np.mean([s.get("wall_time", np.nan) for s in settings]) / 60
        sps = np.mean([s.get("env_steps_per_s", np.nan) for s in settings])
        budgets = sorted({s.get("timesteps", 0) for s in settings})
        steps = "-".join(f"{b:,}" for b in budgets)
        last_r = ret[:, -1]
        print(f"| {algo} | {task} | {len(seeds)} | {steps} | {wall:.1f} | {sps:.0f} | "
              f"{np.nanmean(last_r):.0f} ± {np.nanstd(last_r):.0f} | "
              f"{np.nanmean(ok[:, -1]):.0%} |")
    for task, label, steps, ret in evidence(args.evidence):
        if task in tasks:
            ax = axes[tasks.index(task)]
            ax.plot(steps / 1e3, ret, "--", color="grey", label=label)
            ax.legend(fontsize=6.5, loc="best")
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110)
    print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
