"""The command-line pieces the subcommands share: a scenario's flags and overrides
(``add_scenario_arguments``, ``resolve_scenario``), ``--import``, the memory budget of a run's
recording (``--max-memory``), the exit codes' line.

``python -m ftf_mj.run`` and its subcommands (``compare``, ``sweep``, ``replay``) import them
from here, so that no subcommand imports the command line that dispatches to it.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import math
import os
import sys
from pathlib import Path

from ftf_mj.config import GraphConfig, apply_overrides, override
from ftf_mj.errors import ConfigError
from ftf_mj.scenarios import get_scenario

EXIT_CODES = ("exit codes: 0 run completed (whatever its status), 2 bad input or an output "
              "that cannot be written (one line on stderr), 130 interrupted by Ctrl-C, 143 by "
              "SIGTERM (what was finished is saved first)")
#: Default memory budget of one run's recorded trajectory (``--max-memory``), GiB.
MAX_MEMORY_GIB = 2.0
#: Upper bound of the floats one recorded row holds per follower (the presets record about
#: 40 for the agents and 51 for the arms), plus the follower-independent ones.
VALUES_PER_FOLLOWER, VALUES_PER_ROW = 64, 16


def memory_arg(text: str) -> float:
    """An argparse type: a positive, finite number of GiB."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of GiB, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of GiB, got {text!r}")
    return value


def add_memory_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-memory", type=memory_arg, default=MAX_MEMORY_GIB, metavar="GB",
                   help=f"memory budget (GiB) of a run's recorded trajectory, checked before it "
                        f"starts (default {MAX_MEMORY_GIB:g})")


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                   help="import a module first (a dotted name, or a path to a .py file), e.g. "
                        "one that registers its own controller or compiled law (repeatable)")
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


def import_modules(names) -> None:
    """``--import``: each a dotted module name or a path to a ``.py`` file (ConfigError if it
    cannot be imported), so that what it registers is known before the scenario resolves."""
    for name in names:
        try:
            if name.endswith(".py") or os.sep in name:
                path = Path(name).resolve()
                spec = importlib.util.spec_from_file_location(path.stem, path)
                if spec is None or not path.is_file():
                    raise ImportError(f"no such file {name}")
                module = importlib.util.module_from_spec(spec)
                sys.modules[path.stem] = module
                spec.loader.exec_module(module)
            else:
                if "" not in sys.path and os.getcwd() not in sys.path:  # as python -m does
                    sys.path.insert(0, os.getcwd())
                importlib.import_module(name)
        except ImportError as exc:
            raise ConfigError(f"--import {name}: {exc}") from None


def resolve_scenario(args: argparse.Namespace, name: str | None = None):
    """Preset + CLI flags + --set overrides -> a validated Scenario (after ``--import``)."""
    import_modules(getattr(args, "imports", ()))
    sc = get_scenario(name or args.scenario)
    sim = {key: value for key, value in (("duration", args.duration), ("dt", args.dt),
                                         ("seed", args.seed)) if value is not None}
    if sim:  # one table, so that --duration and --dt are checked together, not one by one
        try:
            sc = override(sc, "sim", sim, text=False)
        except ConfigError as exc:
            flags = " ".join(f"--{key} {value}" for key, value in sim.items())
            raise ConfigError(f"{flags}: {exc}") from None
    sets = []
    if args.controller is not None:
        sets.append(f"controller={args.controller}")
    if args.no_faults:
        sets.append("faults.enabled=false")
    sc = apply_overrides(sc, sets + list(args.set))
    if args.graph is not None:
        if not args.graph.strip():
            raise ConfigError("--graph: empty; give a preset (default, chain, star, random) or "
                              "an edge list such as '0-1,1-2'")
        if any(ch.isdigit() for ch in args.graph):
            graph = GraphConfig(preset="custom", edges=parse_edges(args.graph),
                                weight=sc.graph.weight, faults=sc.graph.faults)
        else:
            graph = dataclasses.replace(sc.graph, preset=args.graph)
        sc = dataclasses.replace(sc, graph=graph)
    return sc


def trajectory_bytes(scenario) -> float:
    """A conservative estimate of the bytes a run's recorded trajectory takes (float; inf for
    sizes beyond any machine): rows (steps / record_every) x values per row x 8."""
    sim = scenario.sim
    rows = sim.duration / sim.dt / sim.record_every + 2
    values = VALUES_PER_FOLLOWER * scenario.n_followers + VALUES_PER_ROW
    return rows * values * 8.0


def check_memory(scenario, max_gib: float = MAX_MEMORY_GIB, *, runs: int = 1,
                 what: str = "the run") -> None:
    """ConfigError naming the budget and ``--max-memory`` when ``runs`` runs of ``scenario``
    held at once would record more than ``max_gib`` GiB."""
    need = trajectory_bytes(scenario) * runs
    if not need <= max_gib * 2**30:
        sim = scenario.sim
        rows = sim.duration / sim.dt / sim.record_every
        size = f"{need / 2**30:.3g} GiB" if math.isfinite(need) else "more than any memory"
        raise ConfigError(f"{what} would record about {size} ({rows:.3g} rows: sim.duration / "
                          f"sim.dt / sim.record_every), above the memory budget of "
                          f"{max_gib:g} GiB; shorten it, raise sim.record_every or pass "
                          f"--max-memory GB")



__all__ = ["EXIT_CODES", "MAX_MEMORY_GIB", "add_memory_argument", "add_scenario_arguments",
           "check_memory", "import_modules", "memory_arg", "parse_edges", "resolve_scenario",
           "trajectory_bytes"]
