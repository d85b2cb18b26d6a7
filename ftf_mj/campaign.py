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

Everything is resolved and validated before anything runs: a campaign file that is not UTF-8
TOML, an unknown table, option or scenario field, a value of the wrong type, an empty grid, a
bad distribution, a negative seed, a fault on an actuator the scene does not have, a run whose
recorded trajectory would exceed the memory budget (``--max-memory``), an output directory
that cannot be written, or a backend that is not installed is a ``ConfigError`` (exit code 2,
one line). A run that fails (diverged, or an error while building or stepping it) is a row
with its status, never a crashed campaign.

Outputs in ``--out`` (default ``runs/campaigns/<name>``), all written atomically:

=====================  =========================================================================
``runs/<id>.json``     one per run, written as soon as its batch finishes; ``id`` is a hash of
                       the resolved config, so a restarted campaign skips what is done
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
and the table and summary of what is done are written; the exit code is 130. Running the same
command again resumes: the stored runs are skipped and the final table is byte for byte the
one an uninterrupted sweep writes.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import copy
import csv
import dataclasses
import importlib.util
import io
import itertools
import json
import math
import os
import signal
import sys
import threading
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ftf_mj.config import override, parse_path, set_fields
from ftf_mj.errors import ConfigError
from ftf_mj.run import EXIT_CODES, MAX_MEMORY_GIB, OneLineParser, add_memory_argument, path_arg

CAMPAIGN_OPTIONS = {"name", "scenario", "description", "seed", "samples", "batch", "workers",
                    "backend", "address", "group_by", "out"}
TABLES = {"campaign", "set", "grid", "random"}
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice", "spanning_tree")
BACKENDS = ("local", "ray")
#: Result columns after the run's parameters (see ``docs/performance.md``).
COLUMNS = ("scenario", "controller", "status", "diverged_at", "diverged_agent",
           "diverged_quantity", "cause", "simulated_time", "steps", "max_rms_tracking_error",
           "mean_rms_tracking_error", "tracking_settling_time", "max_estimation_settling_time",
           "max_abs_input", "graph_edges")
STATUSES = ("converged", "not_converged", "diverged", "error", "interrupted")
COMPLETED = ("converged", "not_converged")  # runs whose errors and settling times mean something
#: Times a batch whose worker process died is run again before its runs become error rows.
MAX_RETRIES = 2
LOCK_NAME = ".lock"
#: Files a campaign writes at the top of its output directory.
OUTPUT_FILES = ("campaign.json", "results.csv", "results.parquet", "summary.json",
                "summary.txt", "summary.png")


# -- random draws ------------------------------------------------------------------------------


def _check_distribution(key: str, spec: Any) -> tuple[str, Any]:
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise ConfigError(f"random.{key} must be a table with one of {', '.join(DISTRIBUTIONS)}"
                          f" (e.g. {{ uniform = [0.0, 1.0] }}), got {spec!r}")
    kind, arg = next(iter(spec.items()))
    if kind in ("uniform", "loguniform", "normal", "integers"):
        if (not isinstance(arg, list) or len(arg) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in arg)):
            raise ConfigError(f"random.{key}: {kind} needs two numbers [a, b], got {arg!r}")
        a, b = arg
        if kind == "integers" and not (isinstance(a, int) and isinstance(b, int) and b > a):
            raise ConfigError(f"random.{key}: integers needs integers lo < hi, got {arg!r}")
        if kind in ("uniform", "loguniform") and not b > a:
            raise ConfigError(f"random.{key}: {kind} needs a < b, got {arg!r}")
        if kind == "loguniform" and a <= 0:
            raise ConfigError(f"random.{key}: loguniform needs 0 < a < b, got {arg!r}")
        if kind == "normal" and not b >= 0:
            raise ConfigError(f"random.{key}: normal needs [mean, std >= 0], got {arg!r}")
    elif kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise ConfigError(f"random.{key}: choice needs a non-empty list, got {arg!r}")
    else:  # spanning_tree
        if key != "graph":
            raise ConfigError(f"random.{key}: spanning_tree draws a whole graph; use the key "
                              f"'graph'")
        if not isinstance(arg, dict) or set(arg) - {"extra_edges"}:
            raise ConfigError(f"random.graph: spanning_tree takes {{ extra_edges = k }}, got "
                              f"{arg!r}")
        k = arg.get("extra_edges", 0)
        if not isinstance(k, int) or k < 0:
            raise ConfigError(f"random.graph: extra_edges must be an integer >= 0, got {k!r}")
    return kind, arg


def draw(key: str, spec: tuple[str, Any], seed: int, sample: int, n_followers: int) -> Any:
    """The value of ``key`` in sample ``sample``: a function of (seed, sample, key) only."""
    from ftf_mj.config import GraphConfig
    from ftf_mj.graph import build_graph

    rng = np.random.default_rng([seed, sample, zlib.crc32(key.encode())])
    kind, arg = spec
    if kind == "uniform":
        return float(rng.uniform(arg[0], arg[1]))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(arg[0]), math.log(arg[1]))))
    if kind == "normal":
        return float(rng.normal(arg[0], arg[1]))
    if kind == "integers":
        return int(rng.integers(arg[0], arg[1]))
    if kind == "choice":
        return copy.deepcopy(arg[int(rng.integers(len(arg)))])
    graph = build_graph(GraphConfig(preset="random", extra_edges=int(arg.get("extra_edges", 0))),
                        n_followers, int(rng.integers(2**31)))
    return {"preset": "custom", "edges": [[j, i] for j, i, _ in graph.edges]}


# -- planning ----------------------------------------------------------------------------------


@dataclasses.dataclass
class Run:
    """One planned run: its place in the campaign, parameters and resolved scenario."""

    index: int
    grid_point: int
    sample: int
    params: dict[str, Any]
    scenario: Any
    config: dict
    run_id: str


@dataclasses.dataclass
class Plan:
    name: str
    spec: dict
    runs: list[Run]
    param_keys: list[str]
    options: dict


def load_campaign(path_or_dict: str | Path | dict) -> dict:
    """The campaign as a dict: a parsed TOML file, or a dict of the same shape (copied); its
    tables checked to be tables."""
    if isinstance(path_or_dict, dict):
        spec = copy.deepcopy(path_or_dict)
    else:
        spec = _read_toml(Path(path_or_dict))
    for table in TABLES:
        if table in spec and not isinstance(spec[table], dict):
            raise ConfigError(f"[{table}] must be a table, got {spec[table]!r}")
    if not isinstance(path_or_dict, dict):
        spec.setdefault("campaign", {}).setdefault("name", Path(path_or_dict).stem)
    return spec


def _read_toml(path: Path) -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    if not path.is_file():
        raise ConfigError(f"campaign file {str(path)!r} does not exist")
    try:
        data = path.read_bytes()
        if len(data) > 2**20:
            raise ConfigError(f"campaign file {str(path)!r} is {len(data) / 2**20:.1f} MiB; a "
                              f"campaign is a few lines of TOML")
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"campaign file {str(path)!r} is not UTF-8 text (byte {exc.start}: "
                          f"{exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"campaign file {str(path)!r}: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"campaign file {str(path)!r}: {exc.strerror or exc}") from None


def config_hash(config: dict) -> str:
    """The run id: a hash of the resolved config (``ftf_mj.sim.io.config_hash``)."""
    from ftf_mj.sim.io import config_hash as digest

    return digest(config)


def _options(spec: dict, overrides: dict) -> dict:
    camp = spec.get("campaign", {})
    opts = {"name": camp.get("name", "campaign"), "scenario": camp.get("scenario"),
            "description": camp.get("description", ""), "seed": camp.get("seed", 0),
            "samples": camp.get("samples", 1), "batch": camp.get("batch", 16),
            "workers": camp.get("workers", 1), "backend": camp.get("backend", "local"),
            "address": camp.get("address"), "group_by": camp.get("group_by", ["controller"]),
            "out": camp.get("out"), "max_memory": MAX_MEMORY_GIB}
    opts.update({k: v for k, v in overrides.items() if v is not None})
    for name in ("seed", "samples", "batch", "workers"):
        v = opts[name]
        if not isinstance(v, int) or isinstance(v, bool):
            raise ConfigError(f"campaign.{name} must be an integer, got {v!r}")
    if opts["seed"] < 0:
        raise ConfigError(f"campaign.seed must be a non-negative integer, got {opts['seed']}")
    if not isinstance(opts["name"], str) or not opts["name"].strip():
        raise ConfigError(f"campaign.name must be a non-empty string, got {opts['name']!r}")
    if opts["out"] is not None and (not isinstance(opts["out"], (str, Path))
                                    or not str(opts["out"]).strip()):
        raise ConfigError(f"campaign.out must be a non-empty path, got {opts['out']!r}")
    max_memory = opts["max_memory"]
    if not (isinstance(max_memory, (int, float)) and not isinstance(max_memory, bool)
            and math.isfinite(max_memory) and max_memory > 0):
        raise ConfigError(f"max_memory must be a positive number of GiB, got {max_memory!r}")
    if opts["samples"] < 1:
        raise ConfigError(f"campaign.samples must be >= 1, got {opts['samples']}: the campaign "
                          f"would run nothing")
    if opts["batch"] < 1 or opts["workers"] < 1:
        raise ConfigError("campaign.batch and campaign.workers must be >= 1")
    if not isinstance(opts["scenario"], str):
        raise ConfigError("campaign.scenario must name a preset (python -m ftf_mj.run --list)")
    if not isinstance(opts["group_by"], list) or not all(isinstance(g, str)
                                                          for g in opts["group_by"]):
        raise ConfigError(f"campaign.group_by must be a list of column names, got "
                          f"{opts['group_by']!r}")
    check_backend(opts["backend"])
    return opts


def check_backend(backend: str) -> None:
    """ConfigError unless ``backend`` is known and importable."""
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; available: {', '.join(BACKENDS)}")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise ConfigError("backend 'ray' needs Ray, which is not installed: pip install "
                          "'ftf_mj[ray]' (or pip install 'ray>=2.40')")


def _import_controllers() -> None:
    """Register the controllers that live outside ``ftf_mj.controllers/__init__``."""
    import importlib

    for module in ("ftf_mj.controllers.consensus",):
        try:
            importlib.import_module(module)
        except ImportError:  # pragma: no cover - optional module of another helper
            pass


def actuators(kind: str, n: int) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(names, follower, input) of the actuators of a scene of ``n`` followers, in ctrl order,
    named as the scene names them (``agent<i>/fx``, ``agent<i>/fy``; ``arm<i>/tau1``,
    ``arm<i>/tau2``), without building it."""
    prefix, inputs = ("arm", ("tau1", "tau2")) if kind == "manipulators" else ("agent",
                                                                                  ("fx", "fy"))
    names = [f"{prefix}{i}/{a}" for i in range(1, n + 1) for a in inputs]
    k = np.arange(len(names))
    return names, k // 2, k % 2


def check_faults(scenario) -> None:
    """ConfigError where the scenario's faults name an actuator its scene does not have, or
    give a control coefficient per follower of the wrong length (as building it would)."""
    from ftf_mj.faults import FaultInjector

    names, follower, dim = actuators(scenario.kind, scenario.n_followers)
    FaultInjector(names, follower, dim, scenario.faults)


def plan_campaign(path_or_dict: str | Path | dict, **overrides) -> Plan:
    """Parse, expand and validate a campaign; nothing runs. ``overrides``: campaign options
    (backend, batch, workers, address, out) from the command line."""
    from ftf_mj.config import to_dict
    from ftf_mj.controllers import controller_names
    from ftf_mj.graph import build_graph
    from ftf_mj.run import check_memory
    from ftf_mj.scenarios import get_scenario

    _import_controllers()
    spec = load_campaign(path_or_dict)
    unknown = set(spec) - TABLES
    if unknown:
        raise ConfigError(f"unknown table(s) in the campaign: {', '.join(sorted(unknown))}; "
                          f"valid: {', '.join(sorted(TABLES))}")
    bad = set(spec.get("campaign", {})) - CAMPAIGN_OPTIONS
    if bad:
        raise ConfigError(f"unknown campaign option(s) {', '.join(sorted(bad))}; valid: "
                          f"{', '.join(sorted(CAMPAIGN_OPTIONS))}")
    opts = _options(spec, overrides)
    base = get_scenario(opts["scenario"])
    try:
        base = set_fields(base, spec.get("set", {}))
    except ConfigError as exc:
        raise ConfigError(f"[set] {exc}") from None
    grid = spec.get("grid")
    if grid is not None and not grid:
        raise ConfigError("[grid] is empty: give each swept field a list of values, or remove "
                          "the table")
    grid = grid or {}
    for key, values in grid.items():
        if not isinstance(values, list):
            raise ConfigError(f"grid.{key} must be a list of values, got {values!r}")
        if not values:
            raise ConfigError(f"grid.{key} is an empty list: the campaign would run nothing")
        parse_path(key)
    random_specs = {key: _check_distribution(key, s) for key, s in spec.get("random", {}).items()}
    for key in random_specs:
        parse_path(key)
    if opts["samples"] > 1 and not random_specs:
        raise ConfigError(f"campaign.samples = {opts['samples']} but [random] draws nothing: "
                          f"the samples would be identical runs")
    grid_points = list(itertools.product(*grid.values())) if grid else [()]
    runs: list[Run] = []
    n = base.n_followers
    for g, point in enumerate(grid_points):
        for s in range(opts["samples"]):
            params = dict(zip(grid.keys(), point))
            for key, dist in random_specs.items():
                params[key] = draw(key, dist, opts["seed"], s, n)
            index = len(runs)
            try:
                sc = base
                for key, value in params.items():
                    sc = override(sc, key, value, text=False)
                if sc.controller not in controller_names(sc.kind):
                    raise ConfigError(f"unknown controller {sc.controller!r} for {sc.kind}; "
                                      f"available: {', '.join(controller_names(sc.kind))}")
                graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
                check_faults(sc)
                check_memory(sc, opts["max_memory"], runs=min(opts["batch"], len(grid_points)
                                                               * opts["samples"]),
                             what="a batch of these runs")
            except ConfigError as exc:
                raise ConfigError(f"run {index} (grid point {g}, sample {s}): {exc}") from None
            config = to_dict(sc)
            config["resolved_graph"] = graph.to_dict()
            runs.append(Run(index, g, s, params, sc, config, config_hash(config)))
    keys = list(grid) + [k for k in random_specs if k not in grid]
    return Plan(opts["name"], spec, runs, keys, opts)


# -- running -----------------------------------------------------------------------------------


def _summary_row(result, metrics: dict) -> dict:
    """The table's metric columns for one RunResult."""
    from ftf_mj.sim.metrics import TRACKING_TOL, settling_time, tracking_errors

    per = metrics.get("per_agent", [])
    rms = [a["rms_tracking_error"] for a in per if a.get("rms_tracking_error") is not None]
    inputs = [a["max_abs_input"] for a in per if a.get("max_abs_input") is not None]
    settle = None
    if result.status == "completed" and result.trajectory.get("t", np.zeros(0)).size:
        pos_err, _ = tracking_errors(result)
        settle = settling_time(result.trajectory["t"], pos_err.max(axis=1),
                               TRACKING_TOL[result.scenario.kind])
    return {"scenario": metrics["scenario"], "controller": metrics["controller"],
            "status": metrics["status"], "diverged_at": metrics["diverged_at"],
            "diverged_agent": metrics["diverged_agent"],
            "diverged_quantity": metrics["diverged_quantity"], "cause": metrics["cause"],
            "simulated_time": metrics["simulated_time"], "steps": metrics["steps"],
            "max_rms_tracking_error": metrics.get("max_rms_tracking_error"),
            "mean_rms_tracking_error": float(np.mean(rms)) if rms else None,
            "tracking_settling_time": settle,
            "max_estimation_settling_time": metrics.get("max_estimation_settling_time"),
            "max_abs_input": max(inputs) if inputs else None}


def _error_record(config: dict, exc: BaseException | str) -> dict:
    """An ``error`` row for ``config``: ``exc`` an exception, or the cause as text."""
    row = {name: None for name in COLUMNS}
    cause = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
    row.update({"scenario": config.get("name"), "controller": config.get("controller"),
                "status": "error", "cause": cause})
    return {"row": row, "metrics": None, "wall_time": 0.0}


def _record(result) -> dict:
    from ftf_mj.sim.metrics import compute_metrics

    metrics = compute_metrics(result)
    return {"row": _summary_row(result, metrics), "metrics": metrics,
            "wall_time": result.wall_time}


def run_chunk(configs: list[dict], batch: int = 16) -> list[dict]:
    """Run resolved configs (one batch; ``batch`` = 1: the serial rollout each) and return one
    record per config: {"row", "metrics", "wall_time"}. Never raises for a bad run."""
    from ftf_mj.scenarios import scenario_from_dict
    from ftf_mj.sim.batch import batch_rollout
    from ftf_mj.sim.loop import rollout

    _import_controllers()
    scenarios = []
    for cfg in configs:
        cfg = {k: v for k, v in cfg.items() if k != "resolved_graph"}
        scenarios.append(scenario_from_dict(cfg))
    if batch > 1 and len(scenarios) > 1:
        try:
            return [_record(r) for r in batch_rollout(scenarios)]
        except KeyboardInterrupt:
            raise
        except Exception:  # noqa: BLE001, S110 - a member that cannot be built: run one by one
            pass
    records = []
    for cfg, sc in zip(configs, scenarios):
        try:
            records.append(_record(rollout(sc)))
        except KeyboardInterrupt:
            raise
        except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a crash
            records.append(_error_record(cfg, exc))
    return records


def _chunks(runs: list[Run], batch: int) -> list[list[Run]]:
    """Runs grouped by scene (``ftf_mj.sim.batch.scene_key``) and cut into batches."""
    from ftf_mj.sim.batch import scene_key

    by_scene: dict[str, list[Run]] = {}
    for run in runs:
        key = json.dumps([[name, str(v)] for name, v in scene_key(run.scenario)])
        by_scene.setdefault(key, []).append(run)
    out = []
    for members in by_scene.values():
        for i in range(0, len(members), batch):
            out.append(members[i:i + batch])
    return out


def _run_path(out: Path, run_id: str) -> Path:
    return out / "runs" / f"{run_id}.json"


def _load_done(out: Path, runs: list[Run]) -> dict[str, dict]:
    from ftf_mj.sim.io import _clean, read_json

    done = {}
    for run in runs:
        path = _run_path(out, run.run_id)
        if run.run_id in done or not path.is_file():
            continue
        try:
            stored = read_json(path)
        except (OSError, ValueError):
            continue  # unreadable: run it again
        if stored.get("config") == read_json_like(_clean(run.config)):
            done[run.run_id] = stored
    return done


def read_json_like(obj):
    """``obj`` as it reads back from JSON (inf strings restored, tuples as lists)."""
    from ftf_mj.sim.io import _restore

    return _restore(json.loads(json.dumps(obj)))


def _save(out: Path, plan: Plan, run: Run, record: dict) -> dict:
    from ftf_mj.sim.io import write_json

    stored = _clean_record(plan, run, record)
    write_json(_run_path(out, run.run_id), stored)
    return read_json_like(stored)  # as a restarted campaign reads it back


def _execute(plan: Plan, chunks: list[list[Run]], out: Path, log,
             results: dict[str, dict] | None = None) -> dict[str, dict]:
    """Run the chunks on the chosen backend; store each run as its chunk finishes, into
    ``out/runs`` and into ``results`` (returned; on KeyboardInterrupt it holds what is done)."""
    opts = plan.options
    results = {} if results is None else results
    total = sum(len(c) for c in chunks)
    finished = 0
    start = time.perf_counter()

    def collect(chunk: list[Run], records: list[dict], store: bool = True) -> bool:
        nonlocal finished
        interrupted = False
        for run, record in zip(chunk, records):
            if record["row"]["status"] == "interrupted":
                interrupted = True
                continue  # not done: a restart runs it again
            if store:
                results[run.run_id] = _save(out, plan, run, record)
            else:  # in this table only: a restart runs it again
                results[run.run_id] = read_json_like(_clean_record(plan, run, record))
        finished += len(chunk)
        counts: dict[str, int] = {}
        for record in records:
            counts[record["row"]["status"]] = counts.get(record["row"]["status"], 0) + 1
        log(f"[{finished}/{total}] {len(chunk)} {chunk[0].scenario.kind} runs: "
            + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
            + f" ({time.perf_counter() - start:.1f} s)")
        return interrupted

    payloads = [[run.config for run in chunk] for chunk in chunks]
    batch = opts["batch"]
    if opts["backend"] == "ray":
        import ray

        started = False
        if not ray.is_initialized():
            ray.init(address=opts.get("address"), include_dashboard=False,
                     log_to_driver=False)
            started = True
        try:
            task = ray.remote(num_cpus=1)(run_chunk)
            pending = {task.remote(p, batch): chunk for p, chunk in zip(payloads, chunks)}
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    chunk = pending.pop(ref)
                    collect(chunk, ray.get(ref))
        finally:
            if started:
                ray.shutdown()
    elif opts["workers"] > 1 and len(chunks) > 1:
        _supervise(chunks, payloads, batch, opts["workers"], collect, log)
    else:
        for payload, chunk in zip(payloads, chunks):
            if collect(chunk, run_chunk(payload, batch)):
                raise KeyboardInterrupt
    return results


def _clean_record(plan: Plan, run: Run, record: dict) -> dict:
    from ftf_mj.sim.io import _clean

    return _clean({"run_id": run.run_id, "campaign": plan.name, "params": run.params,
                   "config": run.config, **record})


# -- worker processes ------------------------------------------------------------------------


def _die_with_parent(parent: int) -> None:
    """Make this worker process end when its parent ``parent`` does: the kernel's parent death
    signal on Linux, and everywhere a thread that polls the parent's pid."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _worker(conn, parent: int) -> None:
    """A worker process: run the (configs, batch) it receives, send back ("ok", records) or
    ("error", cause), until it receives None or its parent ends. Ctrl-C is the parent's."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        try:
            reply = ("ok", run_chunk(*task))
        except Exception as exc:  # noqa: BLE001 - reported as the batch's error rows
            reply = ("error", f"{type(exc).__name__} in the worker process: {exc}")
        conn.send(reply)


class _Process:
    """One worker process, its pipe, and the index of the chunk it is running (or None)."""

    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(child, os.getpid()), daemon=True,
                                name="ftf_mj-campaign-worker")
        self.proc.start()
        child.close()
        self.task: int | None = None

    def give(self, task: int, payload: tuple) -> bool:
        """Send a task; False when the process is gone."""
        try:
            self.conn.send(payload)
        except (OSError, EOFError):
            return False
        self.task = task
        return True

    def reply(self):
        """The worker's reply, or None when it died without one."""
        try:
            if self.conn.poll():
                return self.conn.recv()
        except (EOFError, OSError):
            pass
        return None

    def stop(self, timeout: float = 2.0) -> None:
        """Ask the worker to exit; kill it if it is still running after ``timeout``."""
        with contextlib.suppress(OSError, EOFError, ValueError):
            self.conn.send(None)
        self.proc.join(timeout if self.task is None else 0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def _death(exitcode: int | None) -> str:
    """"killed by SIGKILL" for a process that ended with exit code ``exitcode``."""
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with code {exitcode} without replying"


def _supervise(chunks: list[list[Run]], payloads: list[list[dict]], batch: int, workers: int,
               collect, log) -> None:
    """Run the chunks on ``workers`` processes, one chunk each at a time (see the module
    docstring, Supervision): a chunk whose worker dies runs again on a fresh one, at most
    ``MAX_RETRIES`` times, then its runs are error rows naming the signal."""
    import multiprocessing
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context("spawn")
    todo = collections.deque(range(len(chunks)))
    deaths = [0] * len(chunks)
    pool: list[_Process] = []
    try:
        pool = [_Process(ctx) for _ in range(min(workers, len(chunks)))]
        while todo or any(w.task is not None for w in pool):
            for k, w in enumerate(pool):
                while w.task is None and todo:
                    i = todo.popleft()
                    if not w.give(i, (payloads[i], batch)):  # died idle: not the chunk's fault
                        todo.appendleft(i)
                        w.stop()
                        w = pool[k] = _Process(ctx)
            busy = [w for w in pool if w.task is not None]
            wait([w.conn for w in busy] + [w.proc.sentinel for w in busy])
            for k, w in enumerate(pool):
                i = w.task
                if i is None or not (w.conn.poll() or not w.proc.is_alive()):
                    continue
                reply = w.reply()
                if reply is not None:
                    w.task = None
                    status, value = reply
                    collect(chunks[i], value if status == "ok" else
                            [_error_record(cfg, value) for cfg in payloads[i]])
                    continue
                w.proc.join()
                cause = f"worker process {_death(w.proc.exitcode)}"
                w.task = None
                w.stop()
                pool[k] = _Process(ctx)
                deaths[i] += 1
                if deaths[i] <= MAX_RETRIES:
                    log(f"{cause} while running {len(chunks[i])} run(s); running them again "
                        f"({deaths[i]}/{MAX_RETRIES})")
                    todo.appendleft(i)
                else:
                    collect(chunks[i], [_error_record(cfg, f"{cause} ({deaths[i]} attempts)")
                                        for cfg in payloads[i]], store=False)
    finally:
        for w in pool:
            w.stop()


# -- one sweep per output directory ---------------------------------------------------------------


def check_out_dir(out: Path, flag: str = "--out") -> Path:
    """``out`` as a campaign's output directory: writable (``check_output_dir``), and not a
    directory holding a campaign's output files without its ``campaign.json`` (files of
    something else, which the sweep would overwrite)."""
    from ftf_mj.sim.io import check_output_dir

    out = check_output_dir(out, flag)
    if out.is_dir() and not (out / "campaign.json").is_file():
        foreign = [name for name in OUTPUT_FILES if (out / name).exists()]
        if foreign:
            raise ConfigError(f"{flag} {out} holds a {foreign[0]} but no campaign.json: not a "
                              f"campaign's directory; refusing to overwrite it (choose another "
                              f"directory)")
    return out


@contextlib.contextmanager
def exclusive(out: Path):
    """Hold the sweep lock of ``out`` (see the module docstring); ConfigError naming the
    process that holds it when another sweep does."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no locking
        yield
        return
    path = out / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
    except OSError as exc:
        raise ConfigError(f"cannot create the lock file {path}: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise ConfigError(f"another sweep (pid {holder}) is writing into {out}; wait for it "
                              f"to finish, or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def _remove_leftovers(out: Path) -> None:
    """Remove the temporary files a killed sweep may have left (only under the lock)."""
    from ftf_mj.sim.io import is_temporary

    for folder in (out, out / "runs"):
        if folder.is_dir():
            for path in folder.iterdir():
                if is_temporary(path) and path.is_file():
                    with contextlib.suppress(OSError):
                        path.unlink()


# -- the table, the summary, the figure ----------------------------------------------------------


def _cell(value: Any) -> Any:
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return value


def _edges_text(config: dict) -> str:
    edges = config.get("resolved_graph", {}).get("edges", [])
    return " ".join(f"{int(j)}-{int(i)}" for j, i, *_ in edges)


def build_table(plan: Plan, stored: dict[str, dict]) -> tuple[list[str], list[dict]]:
    """(columns, rows) in plan order; a run missing from ``stored`` is left out."""
    params = [k for k in plan.param_keys if k not in COLUMNS]
    columns = ["run", "run_id", "grid_point", "sample", *params, *COLUMNS]
    rows = []
    for run in plan.runs:
        rec = stored.get(run.run_id)
        if rec is None:
            continue
        row = {"run": run.index, "run_id": run.run_id, "grid_point": run.grid_point,
               "sample": run.sample}
        for key in params:
            value = run.params[key]
            if key == "graph" and isinstance(value, dict):
                value = _edges_text(run.config)
            row[key] = _cell(value)
        row.update({k: _cell(v) for k, v in rec["row"].items() if k in COLUMNS})
        row["graph_edges"] = _edges_text(run.config)
        rows.append({c: row.get(c) for c in columns})
    return columns, rows


def _percentiles(values: list[float]) -> dict:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    if not vals:
        return {"n": 0, "p10": None, "p50": None, "p90": None}
    p = np.percentile(vals, [10, 50, 90])
    return {"n": len(vals), "p10": float(p[0]), "p50": float(p[1]), "p90": float(p[2])}


def summarize(rows: list[dict], group_by: list[str]) -> list[dict]:
    """Per value of ``group_by``: runs, success rate (converged / runs), status counts, and
    p10/p50/p90 over the completed runs of the tracking settling time and worst RMS error."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(row.get(g) for g in group_by), []).append(row)
    out = []
    for key, members in groups.items():
        counts = {s: sum(1 for r in members if r["status"] == s) for s in STATUSES}
        out.append({**dict(zip(group_by, key)), "runs": len(members),
                    "success_rate": counts["converged"] / len(members), **counts,
                    "tracking_settling_time": _percentiles(
                        [r["tracking_settling_time"] for r in members]),
                    "max_rms_tracking_error": _percentiles(
                        [r["max_rms_tracking_error"] for r in members
                         if r["status"] in COMPLETED])})
    return out


def format_summary(summary: list[dict], group_by: list[str], title: str) -> str:
    def f(v):
        return "-" if v is None else f"{v:.3g}"

    head = (" ".join(f"{g:>14}" for g in group_by)
            + f" {'runs':>5} {'success':>8} {'conv':>5} {'notconv':>7} {'diverg':>6} "
              f"{'error':>5}  {'settle p10/p50/p90 (s)':>24}  {'RMS err p10/p50/p90':>24}")
    lines = [title, "(settling time and RMS error: percentiles over the completed runs)", head,
             "-" * len(head)]
    for s in summary:
        st, rms = s["tracking_settling_time"], s["max_rms_tracking_error"]
        lines.append(" ".join(f"{s[g]!s:>14}" for g in group_by)
                     + f" {s['runs']:>5} {s['success_rate']:>8.0%} {s['converged']:>5} "
                       f"{s['not_converged']:>7} {s['diverged']:>6} {s['error']:>5}  "
                       f"{f(st['p10']) + ' / ' + f(st['p50']) + ' / ' + f(st['p90']):>24}  "
                       f"{f(rms['p10']) + ' / ' + f(rms['p50']) + ' / ' + f(rms['p90']):>24}")
    return "\n".join(lines)


def write_table(out: Path, columns: list[str], rows: list[dict]) -> list[Path]:
    from ftf_mj.sim.io import atomic_write_bytes

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    atomic_write_bytes(out / "results.csv", buf.getvalue().encode())
    paths = [out / "results.csv"]
    if importlib.util.find_spec("pyarrow") is not None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        data = {}
        for c in columns:
            values = [r[c] for r in rows]
            kinds = {type(v) for v in values if v is not None}
            if kinds <= {int, float} and float in kinds:
                values = [None if v is None else float(v) for v in values]
            elif len(kinds) > 1:
                values = [None if v is None else str(v) for v in values]
            data[c] = values
        sink = pa.BufferOutputStream()
        pq.write_table(pa.table(data), sink)
        atomic_write_bytes(out / "results.parquet", sink.getvalue().to_pybytes())
        paths.append(out / "results.parquet")
    return paths


def write_figure(out: Path, rows: list[dict], group_by: list[str], title: str) -> Path | None:
    """RMS error distribution (log) and status counts per group, as summary.png."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return None
    from ftf_mj.sim.io import atomic_write_bytes

    labels, rms, status = [], [], []
    for s in summarize(rows, group_by):
        key = tuple(s[g] for g in group_by)
        labels.append(" / ".join(str(k) for k in key))
        members = [r for r in rows if tuple(r.get(g) for g in group_by) == key]
        rms.append([r["max_rms_tracking_error"] for r in members
                    if r["status"] in COMPLETED and r["max_rms_tracking_error"] is not None
                    and math.isfinite(r["max_rms_tracking_error"])
                    and r["max_rms_tracking_error"] > 0])
        status.append([s[k] for k in STATUSES])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    pos = np.arange(len(labels))
    if any(rms):
        data = [v if v else [np.nan] for v in rms]
        ax1.boxplot(data, positions=pos, widths=0.5, showfliers=False)
        jitter = np.random.default_rng(0)  # fixed: the figure is reproducible
        for i, v in enumerate(rms):
            ax1.scatter(i + jitter.uniform(-0.15, 0.15, len(v)), v, s=10, alpha=0.6)
        ax1.set_yscale("log")
    else:
        ax1.text(0.5, 0.5, "no completed runs", ha="center", va="center",
                 transform=ax1.transAxes)
    ax1.set_xticks(pos, labels, rotation=20)
    ax1.set_ylabel("worst follower's RMS tracking error (final window)")
    ax1.set_title("RMS tracking error of the completed runs")
    bottom = np.zeros(len(labels))
    colors = {"converged": "tab:green", "not_converged": "tab:orange", "diverged": "tab:red",
              "error": "tab:gray", "interrupted": "tab:purple"}
    for k, name in enumerate(STATUSES):
        counts = np.array([s[k] for s in status], dtype=float)
        if counts.any():
            ax2.bar(pos, counts, bottom=bottom, label=name, color=colors[name], width=0.6)
            bottom += counts
    ax2.set_xticks(pos, labels, rotation=20)
    ax2.set_ylabel("runs")
    ax2.set_title("status")
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(out / "summary.png", buf.getvalue())
    return out / "summary.png"


# -- API and CLI -------------------------------------------------------------------------------


@dataclasses.dataclass
class CampaignResult:
    """What a campaign produced: the table, the summary and where the files are."""

    name: str
    out: Path
    columns: list[str]
    rows: list[dict]
    summary: list[dict]
    summary_text: str
    files: list[Path]
    ran: int
    skipped: int
    wall_time: float


def run_campaign(path_or_dict: str | Path | dict, *, backend: str | None = None,
                 out: str | Path | None = None, address: str | None = None,
                 workers: int | None = None, batch: int | None = None,
                 max_memory: float | None = None, log=None) -> CampaignResult:
    """Plan, run (skipping runs already in ``out/runs``) and summarise a campaign.

    ``backend``/``address``/``workers``/``batch``/``max_memory`` override the file's
    ``[campaign]`` options; ``log`` (default: print to stderr) receives one line per finished
    batch. Raises ConfigError before anything runs if the campaign, or its output directory,
    is invalid, or another sweep is writing into that directory; KeyboardInterrupt after
    saving the finished runs and the table of what is done.
    """
    from ftf_mj.sim.io import write_json

    if log is None:
        def log(msg):
            print(msg, file=sys.stderr, flush=True)

    if out is not None:
        check_out_dir(Path(out))
    plan = plan_campaign(path_or_dict, backend=backend, address=address, workers=workers,
                         batch=batch, max_memory=max_memory)
    opts = plan.options
    out_dir = check_out_dir(Path(out if out is not None else opts["out"]
                                 or Path("runs/campaigns") / plan.name))
    out_dir.mkdir(parents=True, exist_ok=True)
    with exclusive(out_dir):
        _remove_leftovers(out_dir)
        write_json(out_dir / "campaign.json", {"campaign": plan.spec, "options": opts,
                                               "runs": [r.run_id for r in plan.runs]})
        start = time.perf_counter()
        stored = _load_done(out_dir, plan.runs)
        todo, seen = [], set(stored)
        for run in plan.runs:
            if run.run_id not in seen:
                todo.append(run)
                seen.add(run.run_id)
        skipped = len({r.run_id for r in plan.runs}) - len(todo)
        if skipped:
            log(f"{skipped} run(s) already done in {out_dir}, {len(todo)} to go")
        try:
            _execute(plan, _chunks(todo, opts["batch"]), out_dir, log, stored)
        except KeyboardInterrupt:  # the table of what is stored (Ctrl-C may land mid-save)
            stored.update(_load_done(out_dir, plan.runs))
            _write_outputs(plan, out_dir, stored, len(todo), skipped,
                           time.perf_counter() - start, log, figure=False)
            raise
        return _write_outputs(plan, out_dir, stored, len(todo), skipped,
                              time.perf_counter() - start, log)


def _write_outputs(plan: Plan, out_dir: Path, stored: dict[str, dict], ran: int, skipped: int,
                   wall: float, log, figure: bool = True) -> CampaignResult:
    """The table, the summary and (``figure``) the summary figure of the runs in ``stored``."""
    from ftf_mj.sim.io import atomic_write_bytes, write_json

    opts = plan.options
    columns, rows = build_table(plan, stored)
    files = write_table(out_dir, columns, rows)
    group_by = [g for g in opts["group_by"] if g in columns] or ["controller"]
    summary = summarize(rows, group_by)
    title = (f"campaign {plan.name}: {len(rows)} runs of {opts['scenario']} "
             f"({ran} run now, {skipped} reused; {wall:.1f} s, backend "
             f"{opts['backend']})")
    text = format_summary(summary, group_by, title)
    write_json(out_dir / "summary.json", {"title": title, "group_by": group_by,
                                          "groups": summary})
    atomic_write_bytes(out_dir / "summary.txt", (text + "\n").encode())
    files += [out_dir / "summary.json", out_dir / "summary.txt"]
    fig = None
    if figure:
        try:
            fig = write_figure(out_dir, rows, group_by, f"{plan.name} ({opts['scenario']})")
        except Exception as exc:  # noqa: BLE001 - the table and summary are written; say so
            log(f"warning: no summary figure ({type(exc).__name__}: {exc})")
    if fig is not None:
        files.append(fig)
    return CampaignResult(plan.name, out_dir, columns, rows, summary, text, files, ran,
                          skipped, wall)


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


__all__ = ["COLUMNS", "CampaignResult", "Plan", "Run", "main", "parse_path", "plan_campaign",
           "run_campaign", "run_chunk", "set_fields", "summarize"]
