"""Gain study: search the paper's law's gains on training seeds, judge them on held-out seeds.

The presets' gains were tuned by hand on one run each (the paper's initial conditions). This
script asks whether they generalise and whether a better set exists, the way a benchmark
should: a seeded random search over the law's gains, each set scored on the *training* runs
(suite families at seed ``--train-seed``), the best ``--top`` sets and the preset then run on
*held-out* runs (the same families at seed ``--test-seed``: other initial shifts, other fault
draws). Score = success rate over the runs, ties broken by the median RMS error over the metric
window. Every run goes through ``ftf_mj.suite.run_family`` (resumable CSVs under ``--out``;
one file per family, each gain set a distinct ``overrides`` tag), so an interrupted study picks
up where it stopped and a finished one is reread, not rerun.

    python benchmarks/gain_study.py                       # Example A, the defaults below
    python benchmarks/gain_study.py --domain manipulators --sets 8 --train 8 --test 32

Writes ``<out>/gain_study_<domain>.json`` and prints the markdown table that
``docs/benchmark.md`` shows.

Search space (log-uniform factors of the preset's value, per gain, seeded by ``--seed``):
Example A ``gains.k1``, ``gains.k2``, ``gains.k_kappa``, ``gains.gamma_eps`` in [1/2, 2];
Example B ``gains.k_s``, ``gains.alpha_x``, ``gains.k_kappa``, ``gains.gamma_eps`` in [1/2, 2].
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from ftf_mj.errors import ConfigError
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.io import write_json
from ftf_mj.suite import run_family

SEARCH = {
    "agents": ("k1", "k2", "k_kappa", "gamma_eps"),
    "manipulators": ("k_s", "alpha_x", "k_kappa", "gamma_eps"),
}
FACTOR = 2.0  # each gain drawn in [preset / FACTOR, preset * FACTOR], log-uniform


def _success(row: dict) -> bool:
    return str(row.get("success")) in ("1", "True", "true")


def _rms(row: dict) -> float:
    try:
        value = float(row.get("rms_error_last10") or "nan")
    except ValueError:
        return math.nan
    return value


def gain_sets(domain: str, n_sets: int, seed: int, preset: str | None = None,
              factor: float = FACTOR) -> list[dict[str, float]]:
    """The preset's gains first, then ``n_sets`` seeded log-uniform perturbations (each gain
    in [preset / factor, preset * factor]); ``preset`` the scenario whose gains are the centre
    (None: the domain's own preset)."""
    if domain not in SEARCH:
        raise ConfigError(f"gain study: domain must be one of {', '.join(SEARCH)}, got {domain!r}")
    gains = get_scenario(preset or domain).gains
    preset = {name: float(getattr(gains, name)) for name in SEARCH[domain]}
    rng = np.random.default_rng([seed, 0x6A1])
    sets = [preset]
    for _ in range(n_sets):
        factors = np.exp(rng.uniform(-math.log(factor), math.log(factor), len(preset)))
        sets.append({k: float(f"{v * f:.4g}") for (k, v), f in zip(preset.items(), factors)})
    return sets


def overrides(gain_set: dict[str, float]) -> list[str]:
    return [f"gains.{k}={v!r}" for k, v in gain_set.items()]


def score(rows: list[dict]) -> dict:
    ok = [_success(r) for r in rows]
    rms = [_rms(r) for r in rows if _success(r)]
    return {"runs": len(rows), "success": float(np.mean(ok)) if rows else math.nan,
            "rms_p50": float(np.median(rms)) if rms else math.nan}


def evaluate(domain: str, families: list[str], gain_set: dict, n_runs: int, seed: int, out: Path,
             threads: int) -> dict:
    rows = []
    for family in families:
        rows += run_family(family, domain, n_runs, seed=seed, level="medium", out=out,
                           nthread=threads, overrides=overrides(gain_set), progress=None)
    return score(rows)


def _key(s: dict) -> tuple:
    return (-s["success"], s["rms_p50"] if math.isfinite(s["rms_p50"]) else math.inf)


def table(result: dict) -> str:
    names = SEARCH[result["domain"]]
    lines = ["| set | " + " | ".join(f"`{n}`" for n in names)
             + " | train success | train RMS p50 | held-out success | held-out RMS p50 |",
             "|---|" + "---|" * len(names) + "---|---|---|---|"]
    for entry in result["held_out"]:
        tr, te = entry["train"], entry["test"]
        values = " | ".join(f"{entry['gains'][n]:.4g}" for n in names)
        lines.append(f"| {entry['label']} | {values} | {tr['success']:.0%} | {tr['rms_p50']:.4g}"
                     f" | {te['success']:.0%} | {te['rms_p50']:.4g} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python benchmarks/gain_study.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--domain", default="agents", choices=sorted(SEARCH))
    p.add_argument("--families", default="nominal,paper",
                   help="comma-separated suite families (medium level)")
    p.add_argument("--sets", type=int, default=16, help="random gain sets besides the preset")
    p.add_argument("--train", type=int, default=12, help="training runs per family and set")
    p.add_argument("--test", type=int, default=64, help="held-out runs per family and set")
    p.add_argument("--top", type=int, default=3, help="sets carried to the held-out runs")
    p.add_argument("--seed", type=int, default=0, help="seed of the gain search")
    p.add_argument("--preset", default=None,
                   help="the scenario whose gains are the search's centre (default: the "
                        "domain's preset; e.g. agents-ladder with --families L0,L2,L3)")
    p.add_argument("--factor", type=float, default=FACTOR,
                   help="each gain drawn log-uniformly in [centre / factor, centre * factor]")
    p.add_argument("--train-seed", type=int, default=1)
    p.add_argument("--test-seed", type=int, default=2)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", default="benchmarks/results/gain_study")
    a = p.parse_args(argv)
    try:
        if min(a.sets, a.train, a.test, a.top) < 1:
            raise ConfigError("--sets, --train, --test and --top must be at least 1")
        if a.train_seed == a.test_seed:
            raise ConfigError("--train-seed and --test-seed must differ (held-out runs)")
        families = [f for f in a.families.split(",") if f]
        out = Path(a.out)
        start = time.perf_counter()
        if not a.factor > 1:
            raise ConfigError("--factor must be > 1")
        sets = gain_sets(a.domain, a.sets, a.seed, a.preset, a.factor)
        trained = []
        for i, g in enumerate(sets):
            s = evaluate(a.domain, families, g, a.train, a.train_seed, out, a.threads)
            trained.append({"label": "preset" if i == 0 else f"set {i}", "gains": g, "train": s})
            print(f"[gain study {a.domain}] train {i + 1}/{len(sets)}: success {s['success']:.0%}"
                  f", RMS p50 {s['rms_p50']:.4g}, {time.perf_counter() - start:.0f} s", flush=True)
        best = sorted(trained[1:], key=lambda e: _key(e["train"]))[:a.top]
        held = []
        for entry in [trained[0]] + best:
            s = evaluate(a.domain, families, entry["gains"], a.test, a.test_seed, out, a.threads)
            held.append({**entry, "test": s})
            print(f"[gain study {a.domain}] held-out {entry['label']}: success {s['success']:.0%}"
                  f", RMS p50 {s['rms_p50']:.4g}, {time.perf_counter() - start:.0f} s", flush=True)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: the runs done so far are saved; run again to resume", file=sys.stderr)
        return 130
    result = {"domain": a.domain, "preset": a.preset or a.domain, "families": families,
              "factor": a.factor, "seed": a.seed,
              "train_seed": a.train_seed, "test_seed": a.test_seed, "train_runs": a.train,
              "test_runs": a.test, "trained": trained, "held_out": held,
              "wall_s": time.perf_counter() - start}
    out.mkdir(parents=True, exist_ok=True)
    name = a.preset or a.domain
    write_json(out / f"gain_study_{name}.json", result)  # temp file, then rename
    print(table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
