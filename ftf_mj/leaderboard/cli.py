"""``python -m ftf_mj.leaderboard``: policies x tasks, records with intervals, the page.

    python -m ftf_mj.leaderboard --tasks ftf_mj/Formation-L0-v2,ftf_mj/Formation-L2-v2 \\
        --policies paper,pd,zero --seeds 10 --json records.json

plays each (task, policy) for seeds 0..N-1 (``--seed-start`` moves them), plus the score's
references ``zero`` and ``oracle`` on the same seeds where they were not asked for, and writes
one record per asked (task, policy): ``task``, ``policy``, ``episodes``, ``success``,
``success_ci95``, ``score``, ``score_ci95`` (and the mean return, divergences, median RMS).
``--store`` keeps every episode in a JSON-lines file and resumes from it; ``--out`` and
``--figure`` write the page and its plot, ``--calibration`` the ladder's calibration table;
``--from-store`` draws them from stores without playing (their episodes of the asked seeds,
tasks and policies; every policy when ``--policies`` is not given).
"""

from __future__ import annotations

import argparse
import json
import sys

from ftf_mj.entry import OneLineParser, command, path_arg
from ftf_mj.errors import ConfigError
from ftf_mj.leaderboard import calibration
from ftf_mj.leaderboard.evaluate import (
    evaluate,
    load_plugins,
    print_progress,
    read_store,
)
from ftf_mj.leaderboard.page import figure, markdown
from ftf_mj.leaderboard.registry import registered_policies
from ftf_mj.outputs import check_output_file, is_stream, write_text
from ftf_mj.scores import CEILING, FLOOR, records

DEFAULT_POLICIES = ("zero", "random", "pd", "nussbaum-consensus", "paper", "oracle")


def _names(values: list[str] | None) -> list[str]:
    """Space- or comma-separated names, in order, without repeats."""
    out = []
    for value in values or []:
        out += [v for v in value.split(",") if v]
    return list(dict.fromkeys(out))


def _integer(low: int):
    """An argparse type: an integer >= ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {value}")
        return value

    return parse


def parser() -> OneLineParser:
    p = OneLineParser(prog="python -m ftf_mj.leaderboard", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="*", help="task ids (default: every ladder task)")
    p.add_argument("--policies", nargs="*",
                   help=f"policy names (default: {', '.join(DEFAULT_POLICIES)})")
    p.add_argument("--seeds", type=_integer(1), default=20, help="episodes per (task, policy)")
    p.add_argument("--seed-start", type=_integer(0), default=0, help="the first seed (>= 0)")
    p.add_argument("--workers", type=_integer(1), default=1, help="processes playing episodes")
    p.add_argument("--store", type=path_arg, help="JSON-lines file of every episode (resumed)")
    p.add_argument("--json", type=path_arg, help="write the records (one per task and policy)")
    p.add_argument("--out", type=path_arg, help="write the markdown page (- for stdout)")
    p.add_argument("--figure", type=path_arg, help="write the page's figure (PNG)")
    p.add_argument("--calibration", type=path_arg,
                   help="write the ladder's calibration table (markdown)")
    p.add_argument("--import", dest="imports", nargs="*", default=[],
                   help="modules or .py files to import first (they register policies)")
    p.add_argument("--from-store", type=path_arg, nargs="+",
                   help="draw the page from stores (their episodes together), play nothing")
    return p


@command
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    command_line = "python -m ftf_mj.leaderboard" + (" " + " ".join(argv) if argv else "")
    import ftf_mj

    load_plugins(args.imports)
    entries = registered_policies()
    for flag, what in (("tasks", "task"), ("policies", "policy")):
        if getattr(args, flag) is not None and not _names(getattr(args, flag)):
            raise ConfigError(f"--{flag}: give at least one {what}")
    tasks = _names(args.tasks) or list(ftf_mj.LADDER_IDS)
    bad = [t for t in tasks if t not in ftf_mj.ENV_SPECS]
    if bad:
        raise ConfigError(f"--tasks: unknown task {bad[0]!r}; tasks: "
                          f"{', '.join(ftf_mj.ENV_SPECS)}")
    asked = _names(args.policies) or list(DEFAULT_POLICIES)
    unknown = [p for p in asked if p not in entries]
    if unknown:
        raise ConfigError(f"--policies: unknown policy {unknown[0]!r}; registered: "
                          f"{', '.join(entries)}")
    # every output checked before any episode runs (ftf_mj.outputs: no special files, no
    # writing through links; - is standard output)
    for flag in ("json", "out", "figure", "calibration"):
        if getattr(args, flag) is not None:
            check_output_file(getattr(args, flag), f"--{flag}")
    if args.store is not None:
        check_output_file(args.store, "--store", stream=False)
    if args.from_store:
        rows = {}
        for path in args.from_store:
            found = read_store(path)
            if not found or not all(isinstance(r, dict) and {"task", "policy", "seed",
                                                              "return"} <= set(r)
                                    for r in found):
                raise ConfigError(f"--from-store {path}: expected the episodes a leaderboard "
                                  f"run keeps with --store (task, policy, seed, return, ...)")
            for r in found:  # a later store's episode replaces an earlier one's
                rows[(r["task"], r["policy"], r["seed"])] = r
        seeds = range(args.seed_start, args.seed_start + args.seeds)  # the asked seeds only
        rows = [r for r in rows.values() if r["seed"] in seeds
                and (args.tasks is None or r["task"] in tasks)
                and (args.policies is None or r["policy"] in asked + [FLOOR, CEILING])]
    else:
        seeds = list(range(args.seed_start, args.seed_start + args.seeds))
        played = asked + [r for r in (FLOOR, CEILING) if r not in asked]
        rows = evaluate(tasks, played, seeds, workers=args.workers, store=args.store,
                        imports=args.imports, progress=print_progress)
    show_all = args.from_store and args.policies is None
    shown = [r for r in rows if show_all or r["policy"] in asked]
    recs = [r for r in records(rows) if show_all or r["policy"] in asked]
    if args.json:
        write_text(args.json, json.dumps(recs, indent=1) + "\n", "--json")
    if args.out:
        write_text(args.out, markdown(shown, command_line), "--out")
    if args.figure:
        figure(shown, args.figure)
    if args.calibration:
        write_text(args.calibration, calibration.markdown(records(rows), command_line),
                   "--calibration")
    report = sys.stderr if any(is_stream(p) for p in (args.json, args.out, args.calibration)
                               if p is not None) else sys.stdout
    for path in (args.json, args.out, args.figure, args.calibration):
        if path is not None and not is_stream(path):
            print(f"wrote {path}", file=report)
    for rec in recs:
        ci = rec["success_ci95"]
        print(f"{rec['task']:<30} {rec['policy']:<20} success {rec['success']:6.1%} "
              f"[{ci[0]:.0%}, {ci[1]:.0%}]  score {rec['score']:7.3f}  "
              f"({rec['episodes']} episodes, {rec['diverged']} diverged)", file=report)
    return 0


__all__ = ["DEFAULT_POLICIES", "main", "parser"]
