"""Regenerate the run tables of docs/results.md from the presets.

Runs every row's command (``python -m ftf_mj.run ...``) into a temporary directory and prints
the Markdown tables: status, estimate settling time, final-window RMS per follower, the largest
commanded (and, for the arms, applied) input, the largest |kappa| and the wall time. The numbers
in docs/results.md are this script's output; the text around them is written from it.

    python benchmarks/results_table.py            # both examples
    python benchmarks/results_table.py agents     # one
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

# (label, arguments of ``python -m ftf_mj.run``); the label is what the docs' table shows
AGENTS = (
    ("`agents` (paper's faults, signs unknown, fixed)", ["agents"]),
    ("`agents --duration 60` (last 5 s)", ["agents", "--duration", "60"]),
    ("`agents --duration 120` (last 5 s)", ["agents", "--duration", "120"]),
    ("`agents --no-faults`", ["agents", "--no-faults"]),
    ("`agents --controller pd`", ["agents", "--controller", "pd"]),
    ("`agents --controller consensus`", ["agents", "--controller", "consensus"]),
    ("`agents --controller nussbaum-consensus` (direction unknown, no estimator)",
     ["agents", "--controller", "nussbaum-consensus"]),
    ("`agents-paper` (as printed)", ["agents-paper"]),
)
MANIPULATORS = (
    ("`manipulators` (paper's faults, friction, disturbances, g_i(t))", ["manipulators"]),
    ("`manipulators --duration 60`", ["manipulators", "--duration", "60"]),
    ("`manipulators-no-prior` (θ̂(0) = 0, â(0) off entry by entry)", ["manipulators-no-prior"]),
    ("`manipulators-no-prior --duration 60`", ["manipulators-no-prior", "--duration", "60"]),
    ("`manipulators --no-faults`", ["manipulators", "--no-faults"]),
    ("`manipulators --controller pd`", ["manipulators", "--controller", "pd"]),
    ("`manipulators --controller consensus`", ["manipulators", "--controller", "consensus"]),
    ("`manipulators --controller nussbaum-consensus` (direction unknown, no estimator)",
     ["manipulators", "--controller", "nussbaum-consensus"]),
    ("`manipulators-paper` (paper's N(κ))", ["manipulators-paper"]),
)
TABLES = {"agents": AGENTS, "manipulators": MANIPULATORS}


def _status(m: dict) -> str:
    if m["status"] != "diverged":
        return m["status"]
    who = f"{'arm' if m['kind'] == 'manipulators' else 'agent'} {m['diverged_agent']}"
    return f"diverged at {m['diverged_at']:.3g} s ({who}, {m['diverged_quantity']})"


def _row(label: str, m: dict, arms: bool) -> str:
    agents = m["per_agent"]
    done = m["status"] != "diverged"
    settle = m.get("max_estimation_settling_time")
    settle = f"{settle:.2f}" if settle is not None else "—"
    rms = " ".join(f"{a['rms_tracking_error']:.4f}" for a in agents) if done else "—"
    commanded = max(a["max_abs_input"] for a in agents)
    effort = f"{commanded:.1e}"
    if arms:
        effort += f" / {max(a['max_abs_applied'] for a in agents):.1e}"
    kappas = [max(abs(k) for k in a["kappa_range"]) for a in agents if a.get("kappa_range")]
    kappa = f"{max(kappas):.2f}" if kappas else "—"
    return (f"| {label} | {_status(m)} | {settle} | {rms} | {effort} | {kappa} "
            f"| {m['wall_time']:.1f} |")


def table(name: str) -> str:
    arms = name == "manipulators"
    head = ("| run | status | settle (s) | RMS ‖x_i − x_d‖ (m), arms 1..6 "
            "| max \\|τ\\| commanded / applied | max κ | wall (s) |" if arms else
            "| run | status | settle (s) | RMS ‖y_i − y_0 − Δ_i‖, followers 1..6 | max \\|u\\| | "
            "max κ | wall (s) |")
    lines = [head, "|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, argv) in enumerate(TABLES[name]):
            out = Path(tmp) / f"run{i}"
            cmd = [sys.executable, "-m", "ftf_mj.run", *argv, "--quiet", "--out", str(out)]
            subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL)
            metrics = out / "metrics.json"
            if not metrics.exists():
                lines.append(f"| {label} | failed to run | — | — | — | — | — |")
                continue
            lines.append(_row(label, json.loads(metrics.read_text()), arms))
            print(lines[-1], file=sys.stderr, flush=True)
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("examples", nargs="*", help=f"any of {', '.join(TABLES)} (default: all)")
    names = parser.parse_args().examples or list(TABLES)
    unknown = [n for n in names if n not in TABLES]
    if unknown:
        parser.error(f"unknown example {unknown[0]!r}; choose from {', '.join(TABLES)}")
    for name in names:
        print(f"\n{name}\n\n{table(name)}")


if __name__ == "__main__":
    main()
