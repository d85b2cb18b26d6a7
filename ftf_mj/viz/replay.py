"""``python -m ftf_mj.run replay DIR``: rebuild a saved run's recording and figures.

Reads ``DIR/config.json``, ``DIR/metrics.json`` and ``DIR/trajectory.npz`` (``ftf_mj.sim.io``),
rebuilds the Scenario (``scenario_from_dict``) and the communication graph actually used
(``resolved_graph``), and writes the Rerun recording and/or the paper's figures without
simulating anything. The same trajectory gives the same figures, byte for byte.

A run directory is untrusted input: a truncated or corrupt file, a missing column, columns of
inconsistent shapes, an absurd follower count or files of two different saves (their
``manifest.json``) are reported as one line (exit code 2) before anything is written. The
recording is written under a temporary name and renamed, so a symbolic link named
``recording.rrd`` is replaced, never followed.

Examples::

    python -m ftf_mj.run replay runs/agents/<stamp>                 # both, into DIR
    python -m ftf_mj.run replay runs/agents/<stamp> --plots --out /tmp/figs
    python -m ftf_mj.run replay runs/agents/<stamp> --rerun run.rrd
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ftf_mj.arguments import EXIT_CODES
from ftf_mj.domains import domain_of
from ftf_mj.entry import OneLineParser, command, path_arg
from ftf_mj.errors import ConfigError
from ftf_mj.graph import CommGraph, build_graph
from ftf_mj.scenarios import scenario_from_dict
from ftf_mj.sim.io import (
    RUN_FILES,
    check_link_free_dir,
    check_manifest,
    check_output_file,
    load_run,
)
from ftf_mj.viz.figures import write_figures

RECORDING_NAME = "recording.rrd"
FIGURES_DIR = "figures"
#: More followers than this is not a run of this benchmark (the presets have 6).
MAX_FOLLOWERS = 256
#: Columns every saved run has, (K, N, 2) unless listed in ``_SHAPES``; a domain whose output
#: is not its joints (``Domain.joint_observation``) also records ``JOINT_COLUMNS``.
REQUIRED = ("t", "position", "velocity", "leader")
JOINT_COLUMNS = ("q", "qdot")


def parser() -> OneLineParser:
    p = OneLineParser(
        prog="python -m ftf_mj.run replay",
        description="Rebuild the Rerun recording and/or the figures of a saved run directory "
                    "(config.json + trajectory.npz) without re-simulating. With neither "
                    "--rerun nor --plots, both are written.", epilog=EXIT_CODES)
    p.add_argument("run_dir", type=path_arg, metavar="DIR",
                   help="a run directory (save_run output)")
    p.add_argument("--rerun", nargs="?", type=path_arg, const=True, default=None, metavar="PATH",
                   help=f"write a Rerun recording (default OUT/{RECORDING_NAME})")
    p.add_argument("--plots", action="store_true", help=f"write the figures into OUT/{FIGURES_DIR}")
    p.add_argument("--spawn", action="store_true", help="also open the Rerun viewer")
    p.add_argument("--out", type=path_arg, metavar="DIR", help="output directory (default: DIR)")
    return p


def _expected_shape(name: str, k: int, n: int) -> tuple | None:
    """The shape column ``name`` must have (None: only its first two axes are checked)."""
    if name == "t":
        return (k,)
    if name == "leader":
        return (k, 2, 2)
    if name == "leader_acc":
        return (k, 2)
    if name in ("gain", "bias", "coefficient", "applied"):
        return (k, 2 * n)
    if name in ("position", "velocity", "u", "plant_force", "q", "qdot"):
        return (k, n, 2)
    return None


def check_trajectory(scenario, trajectory: dict[str, np.ndarray]) -> None:
    """ConfigError unless ``trajectory`` has the columns and shapes of a run of ``scenario``:
    every column numeric with one row per entry of ``t``, ``t`` finite and non-decreasing,
    followers' columns with ``scenario.n_followers`` rows."""
    n = scenario.n_followers
    required = REQUIRED + (JOINT_COLUMNS if domain_of(scenario).joint_observation else ())
    missing = [name for name in required if name not in trajectory]
    if missing:
        raise ConfigError(f"trajectory.npz lacks the column(s) {', '.join(missing)}")
    t = trajectory["t"]
    if t.ndim != 1 or t.size < 1:
        raise ConfigError(f"trajectory.npz: column 't' must be a non-empty vector, got shape "
                          f"{t.shape}")
    if not np.isfinite(t).all() or (np.diff(t) < 0).any():
        raise ConfigError("trajectory.npz: column 't' must be finite and non-decreasing")
    k = t.size
    for name, values in trajectory.items():
        expected = _expected_shape(name, k, n)
        if expected is not None:
            ok = values.shape == expected
        else:  # state/<name>, signal/<name>: (K, N, ...)
            ok = values.ndim >= 2 and values.shape[:2] == (k, n)
        if not ok:
            want = expected if expected is not None else f"({k}, {n}, ...)"
            raise ConfigError(f"trajectory.npz: column {name!r} has shape {values.shape}, "
                              f"expected {want} ({k} rows, {n} followers)")


def _graph(scenario, resolved):
    """The graph the run used: ``resolved_graph`` when saved, else rebuilt from the config."""
    if not resolved:
        return build_graph(scenario.graph, scenario.n_followers, scenario.sim.seed)
    if not isinstance(resolved, dict) or not isinstance(resolved.get("edges"), list):
        raise ConfigError("config.json: resolved_graph must be a table with a list of edges")
    n = resolved.get("n_followers", scenario.n_followers)
    if n != scenario.n_followers:
        raise ConfigError(f"config.json: resolved_graph has {n!r} followers, the scenario "
                          f"{scenario.n_followers}")
    try:
        return CommGraph.from_edges([tuple(e) for e in resolved["edges"]], scenario.n_followers)
    except ConfigError as exc:
        raise ConfigError(f"config.json: resolved_graph: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"config.json: resolved_graph has unreadable edges ({exc})") from None


def load(run_dir: Path):
    """(scenario, graph, config, metrics, trajectory) of a saved run, each checked."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir} is not a run directory (not a directory)")
    missing = [f for f in RUN_FILES if not (run_dir / f).is_file()]
    if {"config.json", "trajectory.npz"} & set(missing):
        raise ConfigError(f"{run_dir} is not a run directory (missing {', '.join(missing)})")
    if missing:
        raise ConfigError(f"{run_dir} has no metrics.json")
    config, metrics, trajectory = load_run(run_dir, verify=False)  # the manifest: last
    data = dict(config)
    resolved = data.pop("resolved_graph", None)  # written by save_run, not a Scenario field
    try:
        scenario = scenario_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"config.json: {exc}") from None
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise ConfigError(f"config.json is not a run's config ({type(exc).__name__}: "
                          f"{exc})") from None
    if not 1 <= scenario.n_followers <= MAX_FOLLOWERS:
        raise ConfigError(f"config.json: {scenario.n_followers} followers; a run of this "
                          f"benchmark has 1 to {MAX_FOLLOWERS}")
    graph = _graph(scenario, resolved)
    check_trajectory(scenario, trajectory)
    check_manifest(run_dir)  # every file sound, but are they of one save?
    return scenario, graph, config, metrics, trajectory


def write_recording(source, metrics: dict | None, path: str | Path | None, spawn: bool = False,
                    **context) -> Path | None:
    """``record_run`` into ``path`` (written through ``ftf_mj.outputs``: a temporary file
    renamed onto it, a symbolic link at ``path`` replaced, not followed; ``-`` is standard
    output); with ``spawn``, then open a viewer. Returns the path written, or None."""
    from ftf_mj.viz.rerun_recorder import record_run  # rerun: only when a recording is asked

    written = None
    if path is not None:
        record_run(source, metrics, path, **context)
        written = Path(path)
    if spawn:
        record_run(source, metrics, None, spawn=True, **context)
    return written


def _outputs(args, out: Path) -> tuple[Path | None, bool]:
    """(recording path or None, whether to write figures), checked before anything runs."""
    both = args.rerun is None and not args.plots
    recording = None
    if args.rerun is not None or both:
        recording = out / RECORDING_NAME if args.rerun in (None, True) else args.rerun
        check_output_file(recording, "--rerun" if args.rerun not in (None, True) else "--out")
    plots = args.plots or both
    if plots:
        check_link_free_dir(out / FIGURES_DIR, "--out")
    return recording, plots


def _replay(args) -> int:
    scenario, graph, config, metrics, trajectory = load(args.run_dir)
    out = args.out or args.run_dir
    recording, plots = _outputs(args, out)
    context = {"scenario": scenario, "graph": graph, "config": config}
    try:
        if recording is not None or args.spawn:
            written = write_recording(trajectory, metrics, recording, spawn=args.spawn, **context)
            if written:
                print(f"rerun recording: {written}")
        if plots:
            for fig in write_figures(scenario, trajectory, Path(out) / FIGURES_DIR):
                print(f"figure: {fig}")
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"the run's files do not fit together ({type(exc).__name__}: "
                          f"{exc})") from None
    return 0


@command
def main(argv: list[str] | None = None) -> int:
    try:
        args = parser().parse_args(argv)
    except ConfigError as exc:
        print(f"error: replay: {exc}", file=sys.stderr)
        return 2
    try:
        return _replay(args)
    except ConfigError as exc:
        print(f"error: replay {args.run_dir}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
