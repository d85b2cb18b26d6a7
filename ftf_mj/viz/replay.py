"""``python -m ftf_mj.run replay DIR``: rebuild a saved run's recording and figures (issue #6).

Reads ``DIR/config.json``, ``DIR/metrics.json`` and ``DIR/trajectory.npz`` (``ftf_mj.sim.io``),
rebuilds the Scenario (``scenario_from_dict``) and the communication graph actually used
(``resolved_graph``), and writes the Rerun recording and/or the paper's figures without
simulating anything. The same trajectory gives the same figures, byte for byte.

Examples::

    python -m ftf_mj.run replay runs/agents/<stamp>                 # both, into DIR
    python -m ftf_mj.run replay runs/agents/<stamp> --plots --out /tmp/figs
    python -m ftf_mj.run replay runs/agents/<stamp> --rerun run.rrd
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ftf_mj.errors import ConfigError

RECORDING_NAME = "recording.rrd"
FIGURES_DIR = "figures"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m ftf_mj.run replay",
        description="Rebuild the Rerun recording and/or the figures of a saved run directory "
                    "(config.json + trajectory.npz) without re-simulating. With neither "
                    "--rerun nor --plots, both are written.")
    p.add_argument("run_dir", type=Path, metavar="DIR", help="a run directory (save_run output)")
    p.add_argument("--rerun", nargs="?", type=Path, const=True, default=None, metavar="PATH",
                   help=f"write a Rerun recording (default OUT/{RECORDING_NAME})")
    p.add_argument("--plots", action="store_true", help=f"write the figures into OUT/{FIGURES_DIR}")
    p.add_argument("--spawn", action="store_true", help="also open the Rerun viewer")
    p.add_argument("--out", type=Path, metavar="DIR", help="output directory (default: DIR)")
    return p


def load(run_dir: Path):
    """(scenario, graph, config, metrics, trajectory) of a saved run."""
    from ftf_mj.graph import CommGraph, build_graph
    from ftf_mj.scenarios import scenario_from_dict
    from ftf_mj.sim.io import load_run

    run_dir = Path(run_dir)
    missing = [f for f in ("config.json", "trajectory.npz") if not (run_dir / f).is_file()]
    if missing:
        raise ConfigError(f"{run_dir} is not a run directory (missing {', '.join(missing)})")
    if not (run_dir / "metrics.json").is_file():
        raise ConfigError(f"{run_dir} has no metrics.json")
    config, metrics, trajectory = load_run(run_dir)
    data = dict(config)
    resolved = data.pop("resolved_graph", None)  # written by save_run, not a Scenario field
    scenario = scenario_from_dict(data)
    if resolved and resolved.get("edges"):
        graph = CommGraph.from_edges([tuple(e) for e in resolved["edges"]],
                                     int(resolved.get("n_followers", scenario.n_followers)))
    else:
        graph = build_graph(scenario.graph, scenario.n_followers, scenario.sim.seed)
    return scenario, graph, config, metrics, trajectory


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        scenario, graph, config, metrics, trajectory = load(args.run_dir)
    except (ConfigError, OSError, ValueError, KeyError, TypeError) as exc:
        print(f"error: replay {args.run_dir}: {exc}", file=sys.stderr)
        return 2
    out = args.out or args.run_dir
    both = args.rerun is None and not args.plots
    if args.rerun is not None or both or args.spawn:
        from ftf_mj.viz.rerun_recorder import record_run

        path = None
        if args.rerun is not None or both:
            path = out / RECORDING_NAME if args.rerun in (None, True) else args.rerun
        written = record_run(trajectory, metrics, path, spawn=args.spawn, scenario=scenario,
                             graph=graph, config=config)
        if written:
            print(f"rerun recording: {written}")
    if args.plots or both:
        from ftf_mj.viz.figures import write_figures

        for fig in write_figures(scenario, trajectory, Path(out) / FIGURES_DIR):
            print(f"figure: {fig}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
