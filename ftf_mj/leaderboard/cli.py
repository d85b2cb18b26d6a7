"""``python -m ftf_mj.leaderboard``: policies x tasks, records with intervals, the page.

    python -m ftf_mj.leaderboard --tasks ftf_mj/Formation-L0-v2,ftf_mj/Formation-L2-v2 \\
        --policies paper,pd,zero --seeds 10 --json records.json

plays each (task, policy) for seeds 0..N-1 (``--seed-start`` moves them), plus the score's
references ``zero`` and ``oracle`` on the same seeds where they were not asked for, and writes
one record per asked (task, policy): ``task``, ``policy``, ``episodes``, ``success``,
``success_ci95``, ``score``, ``score_ci95`` (and the mean return, divergences, median RMS).
``--store`` keeps every episode in a JSON-lines file and resumes from it; ``--out`` and
``--figure`` write the page and its plot; ``--from-store`` redraws them without playing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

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
from ftf_mj.scores import CEILING, FLOOR, records

DEFAULT_POLICIES = ("zero", "random", "pd", "nussbaum-consensus", "paper", "oracle")


def _names(values: list[str] | None) -> list[str]:
    """Space- or comma-separated names, in order, without repeats."""
    out = []
    for value in values or []:
        out += [v for v in value.split(",") if v]
    return list(dict.fromkeys(out))


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m ftf_mj.leaderboard", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="*", help="task ids (default: every ladder task)")
    p.add_argument("--policies", nargs="*",
                   help=f"policy names (default: {', '.join(DEFAULT_POLICIES)})")
    p.add_argument("--seeds", type=int, default=20, help="episodes per (task, policy)")
    p.add_argument("--seed-start", type=int, default=0, help="the first seed")
    p.add_argument("--workers", type=int, default=1, help="processes playing episodes")
    p.add_argument("--store", type=Path, help="JSON-lines file of every episode (resumed)")
    p.add_argument("--json", type=Path, help="write the records (one per task and policy)")
    p.add_argument("--out", type=Path, help="write the markdown page")
    p.add_argument("--figure", type=Path, help="write the page's figure (PNG)")
    p.add_argument("--calibration", type=Path,
                   help="write the ladder's calibration table (markdown)")
    p.add_argument("--import", dest="imports", nargs="*", default=[],
                   help="modules or .py files to import first (they register policies)")
    p.add_argument("--from-store", type=Path, help="draw the page from a store, play nothing")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    command = "python -m ftf_mj.leaderboard" + (" " + " ".join(argv) if argv else "")
    try:
        import ftf_mj

        if args.seeds < 1 or args.seed_start < 0 or args.workers < 1:
            raise ConfigError("--seeds and --workers must be >= 1 and --seed-start >= 0")
        load_plugins(args.imports)
        entries = registered_policies()
        tasks = _names(args.tasks) or list(ftf_mj.LADDER_IDS)
        bad = [t for t in tasks if t not in ftf_mj.ENV_SPECS]
        if bad:
            raise ConfigError(f"unknown task {bad[0]!r}; tasks: {', '.join(ftf_mj.ENV_SPECS)}")
        asked = _names(args.policies) or list(DEFAULT_POLICIES)
        unknown = [p for p in asked if p not in entries]
        if unknown:
            raise ConfigError(f"unknown policy {unknown[0]!r}; registered: "
                              f"{', '.join(entries)}")
        if args.from_store:
            rows = read_store(args.from_store)
            if not rows:
                raise ConfigError(f"{args.from_store} holds no episodes")
        else:
            seeds = list(range(args.seed_start, args.seed_start + args.seeds))
            played = asked + [r for r in (FLOOR, CEILING) if r not in asked]
            rows = evaluate(tasks, played, seeds, workers=args.workers, store=args.store,
                            imports=args.imports, progress=print_progress)
        recs = [r for r in records(rows) if args.from_store or r["policy"] in asked]
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(recs, indent=1) + "\n")
            print(f"wrote {args.json}")
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(markdown([r for r in rows if args.from_store
                                          or r["policy"] in asked], command))
            print(f"wrote {args.out}")
        if args.figure:
            figure([r for r in rows if args.from_store or r["policy"] in asked], args.figure)
            print(f"wrote {args.figure}")
        if args.calibration:
            args.calibration.parent.mkdir(parents=True, exist_ok=True)
            args.calibration.write_text(calibration.markdown(records(rows), command))
            print(f"wrote {args.calibration}")
        for rec in recs:
            ci = rec["success_ci95"]
            print(f"{rec['task']:<30} {rec['policy']:<20} success {rec['success']:6.1%} "
                  f"[{ci[0]:.0%}, {ci[1]:.0%}]  score {rec['score']:7.3f}  "
                  f"({rec['episodes']} episodes, {rec['diverged']} diverged)")
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted (episodes in --store are kept; rerun to resume)", file=sys.stderr)
        return 130
    return 0


__all__ = ["DEFAULT_POLICIES", "main", "parser"]
