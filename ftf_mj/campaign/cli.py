"""``python -m ftf_mj.run sweep CAMPAIGN.toml`` (or ``python -m ftf_mj.campaign``): the
command line of a campaign, its flags and exit codes (0 done, 2 bad input, 130 Ctrl-C)."""

from __future__ import annotations

import argparse
import json
import sys

from ftf_mj.arguments import EXIT_CODES, add_memory_argument
from ftf_mj.campaign.backends import run_campaign
from ftf_mj.campaign.spec import BACKENDS, plan_campaign
from ftf_mj.entry import OneLineParser, command, path_arg
from ftf_mj.errors import ConfigError


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value

def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="python -m ftf_mj.run sweep",
                      description="Run a campaign (grid / random draws over scenario fields) "
                                  "and summarise it. One sweep at a time per output directory; "
                                  "Ctrl-C stops it with the finished runs saved (run the same "
                                  "command again to resume).", epilog=EXIT_CODES)
    p.add_argument("campaign", type=path_arg, help="campaign file (TOML), e.g. campaigns/"
                                                   "agents_sweep.toml")
    p.add_argument("--backend", choices=BACKENDS, help="local (default) or ray")
    p.add_argument("--address", help="Ray cluster address (backend ray; default: start a "
                                     "local Ray)")
    p.add_argument("--workers", type=positive_int, help="local backend: processes (default 1)")
    p.add_argument("--batch", type=positive_int,
                   help="runs per batched simulation (1 = serial)")
    p.add_argument("--out", type=path_arg,
                   help="output directory (default runs/campaigns/<name>)")
    p.add_argument("--dry-run", action="store_true", help="list the planned runs and exit")
    add_memory_argument(p)
    p.set_defaults(max_memory=None)
    return p

@command
def main(argv: list[str] | None = None) -> int:
    try:
        args = parser().parse_args(argv)
        if args.dry_run:
            plan = plan_campaign(args.campaign, backend=args.backend, address=args.address,
                                 workers=args.workers, batch=args.batch,
                                 max_memory=args.max_memory)
            for run in plan.runs:
                print(run.index, run.run_id, json.dumps(run.params, default=str))
            print(f"{len(plan.runs)} runs", file=sys.stderr)
            return 0
        result = run_campaign(args.campaign, backend=args.backend, out=args.out,
                              address=args.address, workers=args.workers, batch=args.batch,
                              max_memory=args.max_memory)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: finished runs are saved; run the same command again to resume",
              file=sys.stderr)
        return 130
    print(result.summary_text)
    print(f"outputs: {result.out} ({', '.join(p.name for p in result.files)})")
    return 0


__all__ = ["main", "parser", "positive_int"]
