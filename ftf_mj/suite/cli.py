"""``python -m ftf_mj.suite`` (and ``python -m ftf_mj.run suite``): list the families, run one
(or several controllers) with resumable CSVs, or build the atlas (``report DIR``)."""

from __future__ import annotations

import argparse
import os
import sys

from ftf_mj.arguments import import_modules
from ftf_mj.domains import domain_names
from ftf_mj.entry import OneLineParser, command
from ftf_mj.errors import ConfigError
from ftf_mj.families import DEFAULT_DOMAIN, LEVELS, PAPER, get_family, list_families
from ftf_mj.outputs import check_output_dir, check_output_file
from ftf_mj.sim.io import write_json
from ftf_mj.suite.atlas import format_summary, report, summarize
from ftf_mj.suite.policies import check_controller
from ftf_mj.suite.rows import csv_path
from ftf_mj.suite.runner import BACKENDS, run_family


def parser(prog: str = "python -m ftf_mj.suite") -> argparse.ArgumentParser:
    p = OneLineParser(prog=prog, description="Benchmark suite: scenario families "
                                "(--list), runs at scale, the robustness atlas (report DIR).")
    p.add_argument("family", nargs="?", help="family name (see --list), or 'report'")
    p.add_argument("results", nargs="?", help="for 'report': the folder of suite_*.csv")
    p.add_argument("--list", action="store_true", help="list the families and exit")
    p.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                   help="import a module first (a dotted name, or a path to a .py file), e.g. "
                        "one that registers its own family, fault kind or domain (repeatable)")
    p.add_argument("--domain", default=DEFAULT_DOMAIN,
                   help=f"the followers' domain ({', '.join(domain_names())}, or one an "
                        f"--import registers)")
    p.add_argument("--level", default="medium", choices=LEVELS)
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--controller", default=PAPER,
                   help="comma-separated controllers (paper, pd, consensus, "
                   "nussbaum-consensus) or env-facing policies of the leaderboard (ppo: the "
                   "learned policy, the rl extra; zero)")
    p.add_argument("--out", default=None, help="folder for suite_<family>_<domain>_<level>_"
                   "<controller>.csv (resumable) and its .json summary")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    p.add_argument("--chunk", type=int, default=None, help="runs per batch (default 4 x threads)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override on every scenario (e.g. sim.duration=0.2)")
    p.add_argument("--fresh", action="store_true", help="start the CSV over (no resume)")
    p.add_argument("--backend", default="local", choices=BACKENDS,
                   help="local threads, or Ray tasks (the ray extra; rows equal local ones)")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start one)")
    p.add_argument("--figures", default=None, help="for 'report': folder for the maps")
    p.add_argument("--json", default=None, help="for 'report': write the atlas as JSON")
    return p


@command
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        import_modules(args.imports)
        if args.domain not in domain_names():
            raise ConfigError(f"--domain: unknown domain {args.domain!r}; domains: "
                              f"{', '.join(domain_names())}")
        if args.list:
            print(list_families())
            return 0
        if args.family == "report":
            print(report(args.results or "benchmarks/results", args.figures, args.json))
            return 0
        if not args.family:
            print("error: give a family (see --list)", file=sys.stderr)
            return 2
        fam = get_family(args.family)
        controllers = [c.strip() for c in args.controller.split(",") if c.strip()]
        if not controllers:
            raise ConfigError("--controller names no controller (see --help)")
        if args.out is not None:  # every output of every controller, before any run
            check_output_dir(args.out, "--out")
            for controller in controllers:
                check_controller(controller, args.domain)
                path = csv_path(args.out, fam.name, args.domain, args.level, controller)
                check_output_file(path, "--out", stream=False)
                check_output_file(path.with_suffix(".json"), "--out", stream=False)
        for controller in controllers:
            rows = run_family(fam, args.domain, args.runs, args.seed, args.level,
                              controller=controller, out=args.out, nthread=args.threads,
                              chunk=args.chunk, overrides=args.set,
                              progress=lambda s: print(s, file=sys.stderr, flush=True),
                              resume=not args.fresh, backend=args.backend,
                              address=args.address)
            s = summarize(rows)
            print(format_summary(f"{fam.name} / {args.domain} / {args.level} / {controller}",
                                 s))
            if args.out:
                path = csv_path(args.out, fam.name, args.domain, args.level, controller)
                write_json(path.with_suffix(".json"), s)  # temp file, then rename
                print(f"  rows: {path}")
        return 0
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted (rows written so far are kept; rerun to resume)", file=sys.stderr)
        return 130


__all__ = ["main", "parser"]
