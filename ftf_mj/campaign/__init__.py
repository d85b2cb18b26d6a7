"""Campaigns: ``python -m ftf_mj.run sweep CAMPAIGN.toml``, a grid and/or seeded random draws
over scenario fields, run batched, one results table, a summary and a figure.

A campaign file (TOML; ``campaigns/*.toml`` are examples)::

    [campaign]
    name = "agents_sweep"        # default output directory runs/campaigns/<name>
    scenario = "agents"          # the preset every run starts from (python -m ftf_mj.run --list)
    seed = 7                     # seeds the random draws (default 0)
    samples = 32                 # random draws per grid point (default 1)
    batch = 16                   # runs per mujoco.batch.Batch; 1 = the serial rollout
    workers = 1                  # local backend: processes (each runs whole batches)
    backend = "local"            # local | ray  (--backend overrides)
    group_by = ["controller"]    # columns the summary groups by

    [set]                        # fixed values for every run (dotted keys, as --set)
    "sim.duration" = 5.0
    "faults.faults" = [{ kind = "paper" }, { kind = "sign_reversal", actuators = ["agent1"] }]

    [grid]                       # every combination of these lists
    controller = ["paper", "pd"]

    [random]                     # one draw per sample and key
    "sim.seed" = { integers = [0, 1000000] }               # [lo, hi)
    graph = { spanning_tree = { extra_edges = 0 } }        # random tree rooted at the leader
    "faults.faults[1].start" = { uniform = [1.0, 4.0] }
    "faults.faults[1].actuators" = { choice = [["agent1"], ["agent3"], ["agent5"]] }

Keys are dotted paths into the ``Scenario`` (``ftf_mj/config.py``), ``[i]`` indexes a tuple
field such as ``faults.faults``; a table value on a dataclass field updates the fields it
names, a list of tables on ``faults.faults`` replaces the specs. Distributions: ``uniform``,
``loguniform``, ``normal`` = [a, b]; ``integers`` = [lo, hi); ``choice`` = [values];
``spanning_tree`` = {extra_edges = k} (key ``graph``: resolved to explicit ``custom`` edges).
Run r = (grid point g, sample s) applies ``[set]``, then the grid point, then the draws of
sample s. Each draw depends on (seed, s, key) only, so every grid point sees the same random
scenarios (a paired comparison of, e.g., controllers) and adding a key changes no other draw.

Keys and values go through the same engine as the command line's ``--set``
(``ftf_mj.config.override``), so both report the same error for the same bad key or value.

The package, by job: ``spec`` (the file parsed and checked, distributions, the planned runs:
``plan_campaign``), ``backends`` (batches on this process, supervised worker processes or Ray;
the run store and the output directory's lock: ``run_campaign``), ``report`` (rows, table,
summary, figure), ``cli`` (the command line: ``main``). Everything public is re-exported here.

Everything is resolved and validated before anything runs: a campaign file that is not UTF-8
TOML, an unknown table, option or scenario field, a value of the wrong type, an empty grid, a
bad distribution, a negative seed, a fault on an actuator the scene does not have, a run whose
recorded trajectory would exceed the memory budget (``--max-memory``), a name that is not one
path component, an integer option beyond its bound, a grid listing a value twice, more than
``MAX_RUNS`` planned runs (checked before planning), an output directory (or its ``runs/``)
that cannot be written or holds another campaign, a Ray address that does not answer, or a
backend that is not installed is a ``ConfigError`` (exit code 2, one line). A run that fails
(diverged, or an error while building or stepping it) is a row with its status, never a
crashed campaign.

Outputs in ``--out`` (default ``runs/campaigns/<name>``), all written atomically:

=====================  =========================================================================
``runs/<id>.json``     one per run, written as soon as its batch finishes; ``id`` is a hash of
                       the resolved config, so a restarted campaign skips what is done (a
                       record that cannot be read, or lacks its row, runs again)
``results.csv``        one row per run: parameters, status, metrics summary (``COLUMNS``);
``results.parquet``    the same table, when pyarrow is installed
``summary.json/.txt``  per ``group_by`` value: runs, success rate (status converged), status
                       counts, p10/p50/p90 of the tracking settling time and of the worst RMS
                       tracking error
``summary.png``        RMS error distribution and status counts per group (matplotlib Agg)
``campaign.json``      the campaign as parsed, and the planned run ids
=====================  =========================================================================

Backends: ``local`` runs the batches in this process, or on ``workers`` processes;
``ray`` runs each batch as a Ray task (``ray.init(address=...)``, or the Ray instance already
initialised in this process). Both give the same rows: a run's numbers do not depend on the
batch it ran in (``tests/test_batch.py``) nor on the machine's thread count.

Supervision (local backend with ``workers`` > 1): each worker process runs one batch at a time
and this process watches them. A worker that dies (killed by a signal, out of memory) has its
batch run again on a fresh worker, at most ``MAX_RETRIES`` times; after that its runs are
``error`` rows naming the signal (``worker process killed by SIGKILL``), kept in this table
but not stored, so a restart runs them again. Workers die with this process: on Linux the
kernel kills them when it exits (``PR_SET_PDEATHSIG``), elsewhere they notice within a second
that their parent is gone; they ignore Ctrl-C, which this process handles.

One sweep per output directory: a sweep holds an exclusive lock on ``--out/.lock`` (``flock``,
released by the kernel when the process ends, however it ends) for as long as it runs; a
second sweep into the same directory refuses at once with exit code 2 and a message naming
the process holding it, rather than waiting. (Where ``fcntl`` is missing, nothing is locked.)

Ctrl-C stops a sweep cleanly: the workers are stopped, every finished run is already stored
and the table and summary of what is done are written; the exit code is 130 (SIGTERM does the
same, with exit code 143). Running the same command again resumes: the stored runs are
skipped and the final table is byte for byte the one an uninterrupted sweep writes.
"""

from __future__ import annotations

import importlib.util  # noqa: F401  (``ftf_mj.campaign.importlib.util``: the backend check's)

from ftf_mj.campaign.backends import (
    LOCK_NAME,
    MAX_RETRIES,
    check_out_dir,
    exclusive,
    read_json_like,
    run_campaign,
    run_chunk,
)
from ftf_mj.campaign.cli import main, parser, positive_int
from ftf_mj.campaign.report import (
    COLUMNS,
    COMPLETED,
    OUTPUT_FILES,
    STATUSES,
    CampaignResult,
    build_table,
    format_summary,
    summarize,
    write_figure,
    write_table,
)
from ftf_mj.campaign.spec import (
    BACKENDS,
    CAMPAIGN_OPTIONS,
    DISTRIBUTIONS,
    MAX_RUNS,
    TABLES,
    Plan,
    Run,
    actuators,
    check_backend,
    check_faults,
    config_hash,
    draw,
    load_campaign,
    plan_campaign,
)
from ftf_mj.config import parse_path, set_fields

__all__ = ["BACKENDS", "CAMPAIGN_OPTIONS", "COLUMNS", "COMPLETED", "DISTRIBUTIONS", "LOCK_NAME",
           "MAX_RETRIES", "MAX_RUNS", "OUTPUT_FILES", "STATUSES", "TABLES", "CampaignResult",
           "Plan", "Run", "actuators", "build_table", "check_backend", "check_faults",
           "check_out_dir", "config_hash", "draw", "exclusive", "format_summary", "load_campaign",
           "main", "parse_path", "parser", "plan_campaign", "positive_int", "read_json_like",
           "run_campaign", "run_chunk", "set_fields", "summarize", "write_figure", "write_table"]
