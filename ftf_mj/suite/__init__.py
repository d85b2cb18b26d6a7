"""Benchmark suite: named scenario families (domains x tasks x difficulty levels), seeded.

A *family* is a seeded generator of scenarios for a domain (any registered in
``ftf_mj.domains``: ``agents`` = Example A, ``manipulators`` = Example B), in the spirit of
dm_control's domains x tasks. Each family draws, per run, a few *parameters* from documented
distributions (one table per difficulty level, ``easy`` / ``medium`` / ``hard``) and turns
them into overrides of the domain's preset (``ftf_mj.scenarios.get_scenario(domain)``,
whatever its current gains and dt). Every family also draws a shift of the initial condition
(``ic_dx``, ``ic_dy``; the domain's ``Domain.initial_shift`` and ``shift_initial``) so that no
two runs of one family are the same simulation.

Determinism: run ``index`` of ``(family, domain, level, seed)`` draws from
``numpy.random.default_rng([seed, index, crc32(family/domain/level)])``: it does not depend on
``n_runs`` (a longer suite extends a shorter one) nor on the controller (the paper's law and
the baselines see the very same scenarios).

Families (ranges per level ``easy | medium | hard``; U = uniform, U{a..b} = uniform integer,
``agents`` = a random subset of the followers of that size, every actuator of each):

======================  ==========================================================================
nominal                 faults off (``faults.enabled=false``; the signed coefficient g stays)
paper                   the paper's piecewise profile phi(t), psi(t) on every actuator
loss                    loss of effectiveness from a random onset: phi *= phi_level for
                        t >= onset; phi U(0.5,1) | U(0.2,0.5) | U(0.05,0.2); onset U(1,10) s;
                        agents U{1..2} | U{1..4} | U{1..6}
float                   float (bias) fault from a random onset: psi += psi_level (random sign);
                        |psi| U(0.5,2) | U(2,5) | U(5,10); onset U(1,10) s; agents as ``loss``
stuck                   single actuators (one joint / one axis) frozen at output ``bias`` on
                        [onset, onset + duration): duration U(0.5,2) | U(2,5) | permanent;
                        |bias| U(0,1) | U(0,3) | U(0,5) (random sign); actuators 1 | U{1..2} |
                        U{1..3}; onset U(2,10) s
intermittent            actuators of random agents drop to phi_on = 0.5 | 0.2 | 0 during the first
                        ``duty`` of every ``period`` after onset: period U(0.5,5) s; duty
                        U(0.1,0.3) | U(0.2,0.5) | U(0.4,0.8); agents U{1..2} | U{1..4} | U{1..6};
                        onset U(1,5) s
sign-flip               the control direction of random agents reverses at t_flip (phi, psi
                        *= -1): t_flip U(5,40) s of a 60 s run; agents 1 | U{1..3} | U{4..6}
time-varying-direction  phi *= c + A sin(2 pi f t + phase), A > c so that g changes sign twice
                        per period: c U(0.3,1); A/c U(1.1,1.5) | U(1.5,3) | U(3,6); f U(0.01,0.03)
                        | U(0.03,0.1) | U(0.1,0.3) Hz; phase U(0, 2 pi); agents U{1..2} |
                        U{1..4} | U{1..6}; 60 s run
random-graph            faults off, ``graph.preset=random`` (random recursive spanning tree
                        rooted at the leader + extra follower edges): extra U{3..6} | U{1..3} |
                        0; graph seed U{0..2^31-1}
A+B                     any two families combined (their fault lists concatenated, the graph of
                        the one that sets it, the longer duration); registered: paper+random-graph,
                        loss+random-graph, sign-flip+random-graph, loss+float
======================  ==========================================================================

Initial shift (every family, ``Domain.initial_shift``): Example B ``initial.start_offset`` =
preset + (ic_dx, ic_dy), each U(-0.02,0.02) | U(-0.05,0.05) | U(-0.1,0.1) m; Example A every
follower's initial position + (ic_dx, ic_dy), each U(-0.25,0.25) | U(-0.5,0.5) | U(-1,1).

Derived columns (computed from the built scenario): ``depth`` (graph depth of the deepest
faulty follower, leader = 0; for families without targeted agents, the graph's depth) and
``n_faulty``.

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
