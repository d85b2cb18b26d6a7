"""Learning curves of benchmarks/train_rl.py's runs: mean +- std over the training seeds.

    python benchmarks/learning_curves.py                   # every run in ftf_mj/assets/models

Reads ``<algo>_<task>_s<seed>.curve.csv`` (per ended training episode: env steps, team
return, success) and ``.json`` (wall time, env steps/s), bins the episodes by env steps
(``--bins``), and writes ``docs/figures/learning_curves.png`` (the team return over T = 10 s,
i.e. 1000 x the mean per-step reward, mean +- std over seeds, one panel per task) and prints
one Markdown row per (algo, task): seeds, env steps, wall time, env steps/s, the last bin's
return and training success (stochastic policy).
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


def binned(seeds: dict, bins: int):
    """Bin edges' centres and (seeds, bins) arrays of the mean return and success per bin."""
    top = max(float(s[0].max()) for s in seeds.values() if len(s[0]))
    edges = np.linspace(0, top, bins + 1)
    centre = 0.5 * (edges[1:] + edges[:-1])
    ret = np.full((len(seeds), bins), np.nan)
    ok = np.full((len(seeds), bins), np.nan)
    for k, (steps, r, s, _) in enumerate(seeds.values()):
        idx = np.clip(np.searchsorted(edges, steps, side="left") - 1, 0, bins - 1)
        for b in range(bins):
            sel = idx == b
            if sel.any():
                ret[k, b], ok[k, b] = r[sel].mean(), s[sel].mean()
    return centre, ret, ok


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--models", type=Path, default=ROOT / "ftf_mj" / "assets" / "models")
    p.add_argument("--bins", type=int, default=10)
    p.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" /
                   "learning_curves.png")
    args = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    found = runs(args.models)
    tasks = sorted({task for _, task in found})
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks), 3.4), squeeze=False)
    print("| algorithm | task | seeds | env steps | wall time (min) | env steps/s | "
          "last return (mean ± std) | last training success |")
    print("|---|---|---|---|---|---|---|---|")
    for (algo, task), seeds in sorted(found.items()):
        ax = axes[0, tasks.index(task)]
        centre, ret, ok = binned(seeds, args.bins)
        mean, std = np.nanmean(ret, axis=0), np.nanstd(ret, axis=0)
        line, = ax.plot(centre / 1e3, mean, label=f"{algo} ({len(seeds)} seeds)")
        ax.fill_between(centre / 1e3, mean - std, mean + std, alpha=0.25,
                        color=line.get_color())
        ax.set_title(task, fontsize=9)
        ax.set_xlabel("env steps (thousands)")
        ax.set_ylabel("team return over 10 s")
        ax.set_ylim(0, 1000)
        ax.legend(fontsize=7, loc="lower right")
        settings = [s[3] for s in seeds.values()]
        wall = np.mean([s.get("wall_time", np.nan) for s in settings]) / 60
        sps = np.mean([s.get("env_steps_per_s", np.nan) for s in settings])
        steps = settings[0].get("timesteps", "?")
        last_r = ret[:, -1]
        print(f"| {algo} | {task} | {len(seeds)} | {steps:,} | {wall:.1f} | {sps:.0f} | "
              f"{np.nanmean(last_r):.0f} ± {np.nanstd(last_r):.0f} | "
              f"{np.nanmean(ok[:, -1]):.0%} |")
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110)
    print(f"wrote {args.figure.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
