"""Benchmark suite: named scenario families (domains x tasks x difficulty levels), seeded.

The families (seeded generators of scenarios for a registered domain, their distributions per
level ``easy`` / ``medium`` / ``hard``, the initial shift, the derived columns and the
determinism of a run's draws) are ``ftf_mj.families``, whose docstring is their table.

Running: ``run_family`` runs a family through ``ftf_mj.sim.batch.batch_rollout`` in chunks and
appends one CSV row per run (resumable: rows already in the file are skipped; rows appended
whole, an incomplete last row dropped and run again, one suite per folder: ``ftf_mj.outputs``);
``main`` is the ``suite`` command line; ``report`` builds the robustness atlas (tables +
figures) from the CSVs.

The package: ``ftf_mj.families`` generates the runs (re-exported here); ``rows`` turns a run
into its CSV row (the success test, the causes) and keeps the resumable CSVs; ``runner`` runs
a family (local threads or Ray); ``policies`` runs the leaderboard's env-facing policies on the
same scenarios; ``atlas`` summarises and draws; ``cli`` is ``python -m ftf_mj.suite``.
"""

from __future__ import annotations

import ftf_mj.ladder  # noqa: F401  (registers the ladder's rungs L0..L4 as families)
from ftf_mj.distributions import Const, Dist, Integers, Sign, Uniform
from ftf_mj.families import (
    AGENTS_SUBSET,
    CONTROLLERS,
    DEFAULT_DOMAIN,
    FAMILIES,
    LEVELS,
    N_FOLLOWERS,
    ONSET,
    PAPER,
    SEED_MAX,
    Draw,
    Family,
    SuiteRun,
    combine,
    draw_params,
    get_family,
    graph_depths,
    list_families,
    make_run,
    register,
    run_rng,
)
from ftf_mj.scores import wilson_interval
from ftf_mj.suite.atlas import (
    MAPS,
    current_rows,
    format_summary,
    param_span,
    percentiles,
    plot_map,
    report,
    success_map,
    summarize,
)
from ftf_mj.suite.cli import main, parser
from ftf_mj.suite.rows import (
    BASE_COLUMNS,
    CAUSE_CLASSES,
    METRIC_COLUMNS,
    SUCCESS_WINDOW,
    cause_class,
    csv_path,
    read_rows,
    result_row,
    resume_rows,
    run_columns,
    success_test,
    window_metrics,
)
from ftf_mj.suite.rows import format_cell as _fmt
from ftf_mj.suite.runner import BACKENDS, chunk_rows, run_family

__all__ = [
    "AGENTS_SUBSET", "BACKENDS", "BASE_COLUMNS", "CAUSE_CLASSES", "CONTROLLERS", "DEFAULT_DOMAIN",
    "FAMILIES", "LEVELS", "MAPS", "METRIC_COLUMNS", "N_FOLLOWERS", "ONSET", "PAPER", "SEED_MAX",
    "SUCCESS_WINDOW", "Const", "Dist", "Draw", "Family", "Integers", "Sign", "SuiteRun",
    "Uniform", "_fmt", "cause_class", "chunk_rows", "combine", "csv_path", "current_rows",
    "draw_params", "format_summary", "get_family", "graph_depths", "list_families", "main",
    "make_run", "param_span", "parser", "percentiles", "plot_map", "read_rows", "register",
    "report", "result_row", "resume_rows", "run_columns", "run_family", "run_rng",
    "success_map", "success_test", "summarize", "wilson_interval", "window_metrics",
]
