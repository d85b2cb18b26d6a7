"""Command line: ``python -m ftf_mj.run {SCENARIO | compare | sweep | replay | suite |
leaderboard} ...``.

Examples::

    python -m ftf_mj.run --list
    python -m ftf_mj.run manipulators                     # the README's main job
    python -m ftf_mj.run agents --duration 10 --graph chain --set gains.k2=40
    python -m ftf_mj.run manipulators --controller pd --out runs/pd
    python -m ftf_mj.run agents --export-xml agents.xml
    python -m ftf_mj.run manipulators --rerun run.rrd --plots
    python -m ftf_mj.run manipulators --viewer             # MuJoCo's viewer, the law inside
    python -m ftf_mj.run agents --video run.mp4            # a headless video of an episode
    python -m ftf_mj.run compare manipulators
    python -m ftf_mj.run agents --import my_law.py --controller my-law  # a law of your own
    python -m ftf_mj.run sweep campaign.toml
    python -m ftf_mj.run replay runs/agents/<stamp>
    python -m ftf_mj.run suite --list                      # the benchmark's scenario families
    python -m ftf_mj.run leaderboard                       # policies x tasks -> docs/leaderboard.md

Exit codes, the same for every subcommand:

* 0: the run completed (converged, not converged or diverged: the status is in the table and
  in metrics.json);
* 2: bad input, reported as one line on stderr naming the problem (a flag, an override, a
  campaign file, an output path that cannot be written, a corrupt run directory, a run too
  large for the memory budget): nothing is simulated and nothing is written;
* 130: interrupted by Ctrl-C, 143: by SIGTERM (``timeout``, containers, batch schedulers):
  what was finished is saved (a single run's partial trajectory, a campaign's finished runs,
  a suite's rows), then the command stops;
* 141: an output asked for on standard output (``--export-xml -``) lost its reader
  (``ftf_mj.entry``).

Output paths (``--out``, ``--rerun``, ``--export-xml``) are checked before any work. Every file
is written under a temporary name and renamed (``ftf_mj.sim.io``). A run's recorded trajectory
is estimated before it starts (``trajectory_bytes``) and refused above ``--max-memory``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
from pathlib import Path

from ftf_mj import comm
from ftf_mj.arguments import (  # noqa: F401  (import_modules, check_memory: run's names too)
    EXIT_CODES,
    MAX_MEMORY_GIB,
    add_memory_argument,
    add_scenario_arguments,
    check_memory,
    import_modules,
    resolve_scenario,
    trajectory_bytes,
)
from ftf_mj.controllers import controller_names, describe_controllers, make_controller
from ftf_mj.entry import OneLineParser, command, path_arg
from ftf_mj.errors import ConfigError
from ftf_mj.graph import build_graph
from ftf_mj.native.scene import scene_xml
from ftf_mj.scenarios import list_scenarios
from ftf_mj.sim.io import (
    atomic_write_bytes,
    check_link_free_dir,
    check_output_file,
    check_run_dir,
    default_run_dir,
    save_run,
)
from ftf_mj.sim.loop import Simulation, native_law, rollout
from ftf_mj.sim.metrics import compute_metrics, format_table
from ftf_mj.viz.figures import write_figures

SUBCOMMANDS = {"compare": "ftf_mj.compare", "sweep": "ftf_mj.campaign",
               "replay": "ftf_mj.viz.replay", "suite": "ftf_mj.suite",
               "leaderboard": "ftf_mj.leaderboard.cli"}
def scenario_parser(prog: str = "python -m ftf_mj.run") -> argparse.ArgumentParser:
    p = OneLineParser(prog=prog, description="Run a scenario of the ftf_mj benchmark.",
                      epilog=EXIT_CODES)
    p.add_argument("scenario", nargs="?", help="scenario name (see --list)")
    p.add_argument("--list", action="store_true", help="list scenarios and controllers")
    add_scenario_arguments(p)
    p.add_argument("--out", type=path_arg,
                   help="output directory (default runs/<scenario>/<time>)")
    p.add_argument("--export-xml", type=path_arg, metavar="PATH",
                   help="write the compiled scene as one MJCF file (the engine plugin it "
                        "runs with, the parameter block, the keyframe) and exit")
    p.add_argument("--rerun", type=path_arg, metavar="PATH.rrd", help="write a Rerun recording")
    p.add_argument("--rerun-spawn", action="store_true", help="open the Rerun viewer")
    p.add_argument("--plots", action="store_true", help="write the paper's figures as PNGs")
    p.add_argument("--quiet", action="store_true", help="no progress bar, table only")
    p.add_argument("--viewer", action="store_true",
                   help="open MuJoCo's interactive viewer with the law running inside the "
                        "physics (needs a display) instead of a recorded run")
    p.add_argument("--video", type=path_arg, metavar="PATH.mp4",
                   help="write a video of an episode (headless; .mp4 or .gif) instead of a "
                        "recorded run")
    add_memory_argument(p)
    return p


def check_outputs(args: argparse.Namespace) -> None:
    """The output paths the flags name, before any work (ConfigError naming the flag)."""
    if args.export_xml is not None:
        check_output_file(args.export_xml, "--export-xml")
        return
    if args.video is not None:
        if args.video.suffix.lower() not in (".mp4", ".gif"):
            raise ConfigError(f"--video: {args.video} must end in .mp4 or .gif")
        check_output_file(args.video, "--video", stream=False)
        return
    if args.viewer:
        return
    if args.out is not None:
        check_run_dir(args.out, "--out")
        if args.plots:
            check_link_free_dir(args.out / "figures", "--out")
    if args.rerun is not None:
        check_output_file(args.rerun, "--rerun")


def run_scenario(args: argparse.Namespace) -> int:
    check_outputs(args)  # first: before any work
    sc = resolve_scenario(args)
    if args.export_xml:
        atomic_write_bytes(args.export_xml, export_xml(sc).encode())
        print(f"wrote {args.export_xml}")
        return 0
    if args.viewer:
        return open_viewer(sc)
    if args.video is not None:
        from ftf_mj.envs.video import check_policy, write_video  # offscreen GL, imageio

        policy = check_policy(sc.controller, "--controller")  # the run's law, as a policy

        def given(key: str) -> bool:  # a flag or --set chose it: the env must not reset it
            return getattr(args, key) is not None or any(
                pair.startswith(f"sim.{key}=") for pair in args.set)

        path = write_video(sc, args.video, policy=policy,
                           duration=sc.sim.duration if given("duration") else None,
                           env_kwargs={"dt": sc.sim.dt} if given("dt") else None)
        print(f"video: {path}")
        return 0
    out = args.out if args.out is not None else check_run_dir(default_run_dir(sc.name))
    check_memory(sc, args.max_memory)
    graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)  # checked before the run
    if (line := comm.warning(graph)):  # Assumption 4 broken on some interval: allowed, flagged
        print(line, file=sys.stderr)
    result = rollout(sc, progress=not args.quiet, graph=graph)
    metrics = compute_metrics(result)
    if result.status == "interrupted":
        metrics["partial"] = True
    save_run(out, result, metrics)
    print(format_table(metrics))
    if args.rerun or args.rerun_spawn:
        from ftf_mj.viz.replay import write_recording  # rerun, only for a recording

        path = write_recording(result, metrics, args.rerun, spawn=args.rerun_spawn)
        if path:
            print(f"rerun recording: {path}")
    if args.plots:
        for path in write_figures(result.scenario, result.trajectory, Path(out) / "figures"):
            print(f"figure: {path}")
    print(f"outputs: {out}")
    if result.status == "interrupted":
        print(f"interrupted: {result.cause}; the partial run is saved in {out}",
              file=sys.stderr)
        return 130
    return 0


def export_xml(scenario) -> str:
    """The scenario's compiled scene as MJCF: with its controller's compiled law when it has
    one (as ``rollout`` would run it), else the external-ctrl scene."""
    graph = build_graph(scenario.graph, scenario.n_followers, scenario.sim.seed)
    law = make_controller(scenario, graph)
    sim = Simulation(scenario, graph, law=law if native_law(scenario, law) else None)
    return scene_xml(sim.spec, sim.model)


def open_viewer(scenario) -> int:
    """MuJoCo's viewer on the scenario (blocks); the process then ends at once, because the
    viewer's GL thread can crash or hang at interpreter teardown."""
    from ftf_mj.viz.viewer import launch  # a display and GL: only when asked

    try:
        launch(scenario)
    except Exception as exc:  # no display, no GL: one line, as for any bad input
        raise ConfigError(f"--viewer: could not open MuJoCo's viewer ({exc}); it needs a "
                          f"display (e.g. xvfb-run) and MUJOCO_GL unset or glfw") from None
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:  # None: the stream was closed when the process started
            stream.flush()
    os._exit(0)


def list_everything() -> str:
    lines = ["scenarios:"]
    for name, desc in list_scenarios():
        lines.append(f"  {name:20s} {desc}")
    lines.append("controllers:")
    desc = describe_controllers()
    for name in controller_names():
        lines.append(f"  {name:20s} {desc.get(name, '')}")
    lines.append("subcommands: " + ", ".join(SUBCOMMANDS))
    return "\n".join(lines)


@command
def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] in SUBCOMMANDS:  # each imports this module: loaded on demand
            return importlib.import_module(SUBCOMMANDS[argv[0]]).main(argv[1:])
        args = scenario_parser().parse_args(argv)
        if args.list:
            import_modules(args.imports)
            print(list_everything())
            return 0
        if not args.scenario:
            print("error: give a scenario (see --list)", file=sys.stderr)
            return 2
        return run_scenario(args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
