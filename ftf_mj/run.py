"""Command line: ``python -m ftf_mj.run {SCENARIO | compare | sweep | replay} ...``.

Examples::

    python -m ftf_mj.run --list
    python -m ftf_mj.run manipulators                     # the README's main job
    python -m ftf_mj.run agents --duration 10 --graph chain --set gains.k2=40
    python -m ftf_mj.run manipulators --controller pd --out runs/pd
    python -m ftf_mj.run agents --export-xml agents.xml
    python -m ftf_mj.run manipulators --rerun run.rrd --plots
    python -m ftf_mj.run compare manipulators
    python -m ftf_mj.run sweep campaign.toml
    python -m ftf_mj.run replay runs/agents/<stamp>

Exit code: 0 when a run completed (converged, not converged or diverged — the status is in
the table and in metrics.json), 2 for bad input (one line on stderr naming the problem).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ftf_mj.errors import ConfigError

SUBCOMMANDS = ("compare", "sweep", "replay")


def scenario_parser(prog: str = "python -m ftf_mj.run") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description="Run a scenario of the ftf_mj benchmark.")
    p.add_argument("scenario", nargs="?", help="scenario name (see --list)")
    p.add_argument("--list", action="store_true", help="list scenarios and controllers")
    add_scenario_arguments(p)
    p.add_argument("--out", type=Path, help="output directory (default runs/<scenario>/<time>)")
    p.add_argument("--export-xml", type=Path, metavar="PATH",
                   help="write the compiled scene as one MJCF file and exit")
    p.add_argument("--rerun", type=Path, metavar="PATH.rrd", help="write a Rerun recording")
    p.add_argument("--rerun-spawn", action="store_true", help="open the Rerun viewer")
    p.add_argument("--plots", action="store_true", help="write the paper's figures as PNGs")
    p.add_argument("--quiet", action="store_true", help="no progress bar, table only")
    return p


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, help="simulated seconds")
    p.add_argument("--dt", type=float, help="time step (s), plant and controller")
    p.add_argument("--seed", type=int, help="seed (random graphs, randomised draws)")
    p.add_argument("--graph", help="graph preset (default, chain, star, random) or an edge list "
                                   "'0-1,1-2,2-3' (from-to, 0 = leader)")
    p.add_argument("--controller", help="controller name (see --list)")
    p.add_argument("--no-faults", action="store_true",
                   help="switch the actuator faults off (phi = 1, psi = 0; g(x,t) kept)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any scenario field, e.g. gains.k2=40 (repeatable)")


def parse_edges(text: str) -> tuple[tuple[int, int], ...]:
    edges = []
    for item in text.replace(" ", "").split(","):
        if not item:
            continue
        a, sep, b = item.partition("-")
        if not sep:
            a, sep, b = item.partition(">")
        try:
            edges.append((int(a), int(b)))
        except ValueError:
            raise ConfigError(f"--graph: cannot read edge {item!r}; use 'from-to' pairs like "
                              f"'0-1,1-2'") from None
    return tuple(edges)


def resolve_scenario(args: argparse.Namespace, name: str | None = None):
    """Preset + CLI flags + --set overrides -> a validated Scenario."""
    import dataclasses

    from ftf_mj.config import GraphConfig, apply_overrides
    from ftf_mj.scenarios import get_scenario

    sc = get_scenario(name or args.scenario)
    sets = []
    if args.duration is not None:
        sets.append(f"sim.duration={args.duration}")
    if args.dt is not None:
        sets.append(f"sim.dt={args.dt}")
    if args.seed is not None:
        sets.append(f"sim.seed={args.seed}")
    if args.controller is not None:
        sets.append(f"controller={args.controller}")
    if args.no_faults:
        sets.append("faults.enabled=false")
    sc = apply_overrides(sc, sets + list(args.set))
    if args.graph:
        if any(ch.isdigit() for ch in args.graph):
            graph = GraphConfig(preset="custom", edges=parse_edges(args.graph),
                                weight=sc.graph.weight)
        else:
            graph = dataclasses.replace(sc.graph, preset=args.graph)
        sc = dataclasses.replace(sc, graph=graph)
    return sc


def run_scenario(args: argparse.Namespace) -> int:
    from ftf_mj.controllers import make_controller
    from ftf_mj.sim.io import default_run_dir, save_run
    from ftf_mj.sim.loop import Simulation, build_spec, rollout
    from ftf_mj.sim.metrics import compute_metrics, format_table

    sc = resolve_scenario(args)
    if args.export_xml:
        args.export_xml.parent.mkdir(parents=True, exist_ok=True)
        args.export_xml.write_text(build_spec(sc).to_xml())
        print(f"wrote {args.export_xml}")
        return 0
    sim = Simulation(sc)
    controller = make_controller(sc, sim.graph)
    result = rollout(sc, controller, simulation=sim, progress=not args.quiet)
    metrics = compute_metrics(result)
    if result.status == "interrupted":
        metrics["partial"] = True
    out = args.out or default_run_dir(sc.name)
    save_run(out, result, metrics)
    print(format_table(metrics))
    if args.rerun or args.rerun_spawn:
        from ftf_mj.viz.rerun_recorder import record_run

        path = record_run(result, metrics, args.rerun, spawn=args.rerun_spawn)
        if path:
            print(f"rerun recording: {path}")
    if args.plots:
        from ftf_mj.viz.figures import write_figures

        for path in write_figures(result.scenario, result.trajectory, Path(out) / "figures"):
            print(f"figure: {path}")
    print(f"outputs: {out}")
    return 0


def list_everything() -> str:
    from ftf_mj.controllers import controller_names, describe_controllers
    from ftf_mj.scenarios import list_scenarios

    lines = ["scenarios:"]
    for name, desc in list_scenarios():
        lines.append(f"  {name:20s} {desc}")
    lines.append("controllers:")
    desc = describe_controllers()
    for name in controller_names():
        lines.append(f"  {name:20s} {desc.get(name, '')}")
    lines.append("subcommands: " + ", ".join(SUBCOMMANDS))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] in SUBCOMMANDS:
            import importlib

            module = {"compare": "ftf_mj.compare", "sweep": "ftf_mj.campaign",
                      "replay": "ftf_mj.viz.replay"}[argv[0]]
            return importlib.import_module(module).main(argv[1:])
        args = scenario_parser().parse_args(argv)
        if args.list:
            print(list_everything())
            return 0
        if not args.scenario:
            print("error: give a scenario (see --list)", file=sys.stderr)
            return 2
        return run_scenario(args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
