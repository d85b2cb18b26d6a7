"""Campaigns: ``python -m ftf_mj.run sweep CAMPAIGN.toml``, a grid and/or seeded random draws
over scenario fields, run batched, one results table, a summary and a figure (issue #7).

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

Everything is resolved and validated before anything runs: an unknown table, option or
scenario field, an empty grid, a bad distribution or value, or a backend that is not
installed is a ``ConfigError`` (exit code 2). A run that fails (diverged, or an error while
building or stepping it) is a row with its status, never a crashed campaign.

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
"""

from __future__ import annotations

import argparse
import copy
import csv
import dataclasses
import hashlib
import importlib.util
import io
import itertools
import json
import math
import re
import sys
import time
import typing
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ftf_mj.errors import ConfigError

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


# -- setting fields by dotted path -------------------------------------------------------------

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def parse_path(key: str) -> list[str | int]:
    """``"faults.faults[1].start"`` -> ["faults", "faults", 1, "start"]."""
    out: list[str | int] = []
    for part in key.split("."):
        m = _SEGMENT.match(part)
        if not m:
            raise ConfigError(f"campaign key {key!r}: cannot read {part!r} (use dotted field "
                              f"names and [i] indices, e.g. faults.faults[0].start)")
        out.append(m.group(1))
        out.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return out


def _convert(value: Any, hint: Any, current: Any, key: str) -> Any:
    """A TOML value for a field annotated ``hint`` whose current value is ``current``."""
    from ftf_mj.config import from_dict

    if dataclasses.is_dataclass(current) and isinstance(value, dict):
        return set_fields(current, value, key + ".")
    origin = typing.get_origin(hint)
    if origin is tuple and isinstance(value, (list, tuple)):
        args = typing.get_args(hint)
        elem = args[0] if args else None
        if elem is not None and dataclasses.is_dataclass(elem):
            specs = []
            for i, item in enumerate(value):
                if not isinstance(item, dict):
                    raise ConfigError(f"campaign key {key}[{i}]: expected a table of "
                                      f"{elem.__name__} fields, got {item!r}")
                specs.append(from_dict(elem, item))
            return tuple(specs)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            hint = args[0]
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)  # TOML 5 and 5.0 are the same run (and the same hash)
    return _tuplify(value)


def _tuplify(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    return value


def set_fields(obj: Any, values: dict, prefix: str = "") -> Any:
    """``obj`` with the fields named in ``values`` set together (one validation), nested
    tables updating nested fields; dotted or indexed names are set one by one."""
    plain = {k: v for k, v in values.items() if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", k)}
    if dataclasses.is_dataclass(obj) and plain:
        fields = {f.name for f in dataclasses.fields(obj)}
        unknown = sorted(set(plain) - fields)
        if unknown:
            raise ConfigError(f"unknown field {unknown[0]!r} in campaign key "
                              f"{prefix}{unknown[0]}; valid fields of {type(obj).__name__}: "
                              f"{', '.join(sorted(fields))}")
        hints = typing.get_type_hints(type(obj))
        new = {k: _convert(v, hints[k], getattr(obj, k), f"{prefix}{k}")
               for k, v in plain.items()}
        try:
            obj = dataclasses.replace(obj, **new)
        except TypeError as exc:
            raise ConfigError(f"campaign key {prefix.rstrip('.')}: {exc}") from None
    for name, value in values.items():
        if name not in plain:
            obj = set_path(obj, parse_path(name), value, f"{prefix}{name}")
    return obj


def set_path(obj: Any, path: list[str | int], value: Any, key: str) -> Any:
    """Return a copy of the frozen dataclass tree ``obj`` with ``path`` set to ``value``."""
    head, rest = path[0], path[1:]
    if isinstance(head, int):
        if not isinstance(obj, tuple):
            raise ConfigError(f"campaign key {key}: [{head}] indexes a {type(obj).__name__}, "
                              f"not a list")
        if not 0 <= head < len(obj):
            raise ConfigError(f"campaign key {key}: index [{head}] is out of range (the list "
                              f"has {len(obj)} entries; set the whole list in [set] first)")
        if not rest:
            raise ConfigError(f"campaign key {key}: set a field of entry [{head}], or the "
                              f"whole list")
        items = list(obj)
        items[head] = set_path(items[head], rest, value, key)
        return tuple(items)
    if not dataclasses.is_dataclass(obj):
        raise ConfigError(f"campaign key {key}: {type(obj).__name__} has no field {head!r}")
    fields = {f.name for f in dataclasses.fields(obj)}
    if head not in fields:
        raise ConfigError(f"unknown field {head!r} in campaign key {key!r}; valid fields of "
                          f"{type(obj).__name__}: {', '.join(sorted(fields))}")
    current = getattr(obj, head)
    if rest:
        new = set_path(current, rest, value, key)
    else:
        hint = typing.get_type_hints(type(obj))[head]
        new = _convert(value, hint, current, key)
    try:
        return dataclasses.replace(obj, **{head: new})
    except TypeError as exc:
        raise ConfigError(f"campaign key {key}: {exc}") from None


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
    """The campaign as a dict: a parsed TOML file, or a dict of the same shape (copied)."""
    if isinstance(path_or_dict, dict):
        return copy.deepcopy(path_or_dict)
    path = Path(path_or_dict)
    if not path.is_file():
        raise ConfigError(f"campaign file {str(path)!r} does not exist")
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        with path.open("rb") as fh:
            spec = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"campaign file {str(path)!r}: {exc}") from None
    spec.setdefault("campaign", {}).setdefault("name", path.stem)
    return spec


def config_hash(config: dict) -> str:
    from ftf_mj.sim.io import _clean

    text = json.dumps(_clean(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _options(spec: dict, overrides: dict) -> dict:
    camp = spec.get("campaign", {})
    opts = {"name": camp.get("name", "campaign"), "scenario": camp.get("scenario"),
            "description": camp.get("description", ""), "seed": camp.get("seed", 0),
            "samples": camp.get("samples", 1), "batch": camp.get("batch", 16),
            "workers": camp.get("workers", 1), "backend": camp.get("backend", "local"),
            "address": camp.get("address"), "group_by": camp.get("group_by", ["controller"]),
            "out": camp.get("out")}
    opts.update({k: v for k, v in overrides.items() if v is not None})
    for name in ("seed", "samples", "batch", "workers"):
        v = opts[name]
        if not isinstance(v, int) or isinstance(v, bool):
            raise ConfigError(f"campaign.{name} must be an integer, got {v!r}")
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


def plan_campaign(path_or_dict: str | Path | dict, **overrides) -> Plan:
    """Parse, expand and validate a campaign; nothing runs. ``overrides``: campaign options
    (backend, batch, workers, address, out) from the command line."""
    from ftf_mj.config import to_dict
    from ftf_mj.controllers import controller_names
    from ftf_mj.graph import build_graph
    from ftf_mj.scenarios import get_scenario

    _import_controllers()
    spec = load_campaign(path_or_dict)
    unknown = set(spec) - TABLES
    if unknown:
        raise ConfigError(f"unknown table(s) in the campaign: {', '.join(sorted(unknown))}; "
                          f"valid: {', '.join(sorted(TABLES))}")
    for table in TABLES:
        if table in spec and not isinstance(spec[table], dict):
            raise ConfigError(f"[{table}] must be a table")
    bad = set(spec.get("campaign", {})) - CAMPAIGN_OPTIONS
    if bad:
        raise ConfigError(f"unknown campaign option(s) {', '.join(sorted(bad))}; valid: "
                          f"{', '.join(sorted(CAMPAIGN_OPTIONS))}")
    opts = _options(spec, overrides)
    base = get_scenario(opts["scenario"])
    base = set_fields(base, spec.get("set", {}), "set.")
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
                    sc = set_path(sc, parse_path(key), value, key)
                if sc.controller not in controller_names(sc.kind):
                    raise ConfigError(f"unknown controller {sc.controller!r} for {sc.kind}; "
                                      f"available: {', '.join(controller_names(sc.kind))}")
                graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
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


def _error_record(config: dict, exc: BaseException) -> dict:
    row = {name: None for name in COLUMNS}
    row.update({"scenario": config.get("name"), "controller": config.get("controller"),
                "status": "error", "cause": f"{type(exc).__name__}: {exc}"})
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
    from ftf_mj.sim.io import _clean, write_json

    stored = {"run_id": run.run_id, "campaign": plan.name, "params": run.params,
              "config": run.config, **record}
    write_json(_run_path(out, run.run_id), stored)
    return read_json_like(_clean(stored))  # as a restarted campaign reads it back


def _execute(plan: Plan, chunks: list[list[Run]], out: Path, log) -> dict[str, dict]:
    """Run the chunks on the chosen backend; save each run as its chunk finishes."""
    opts = plan.options
    results: dict[str, dict] = {}
    total = sum(len(c) for c in chunks)
    finished = 0
    start = time.perf_counter()

    def collect(chunk: list[Run], records: list[dict]) -> bool:
        nonlocal finished
        interrupted = False
        for run, record in zip(chunk, records):
            if record["row"]["status"] == "interrupted":
                interrupted = True
                continue  # not done: a restart runs it again
            results[run.run_id] = _save(out, plan, run, record)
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
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=opts["workers"], mp_context=ctx) as pool:
            futures = {pool.submit(run_chunk, p, batch): chunk
                       for p, chunk in zip(payloads, chunks)}
            for fut in as_completed(futures):
                collect(futures[fut], fut.result())
    else:
        for payload, chunk in zip(payloads, chunks):
            if collect(chunk, run_chunk(payload, batch)):
                raise KeyboardInterrupt
    return results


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
                 log=None) -> CampaignResult:
    """Plan, run (skipping runs already in ``out/runs``) and summarise a campaign.

    ``backend``/``address``/``workers``/``batch`` override the file's ``[campaign]`` options;
    ``log`` (default: print to stderr) receives one line per finished batch. Raises
    ConfigError before anything runs if the campaign is invalid; KeyboardInterrupt after
    saving the finished runs.
    """
    from ftf_mj.sim.io import write_json

    if log is None:
        def log(msg):
            print(msg, file=sys.stderr, flush=True)

    plan = plan_campaign(path_or_dict, backend=backend, address=address, workers=workers,
                         batch=batch)
    opts = plan.options
    out_dir = Path(out if out is not None else opts["out"] or Path("runs/campaigns") / plan.name)
    out_dir.mkdir(parents=True, exist_ok=True)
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
    stored.update(_execute(plan, _chunks(todo, opts["batch"]), out_dir, log))
    columns, rows = build_table(plan, stored)
    files = write_table(out_dir, columns, rows)
    group_by = [g for g in opts["group_by"] if g in columns] or ["controller"]
    summary = summarize(rows, group_by)
    wall = time.perf_counter() - start
    title = (f"campaign {plan.name}: {len(rows)} runs of {opts['scenario']} "
             f"({len(todo)} run now, {skipped} reused; {wall:.1f} s, backend "
             f"{opts['backend']})")
    text = format_summary(summary, group_by, title)
    write_json(out_dir / "summary.json", {"title": title, "group_by": group_by,
                                          "groups": summary})
    from ftf_mj.sim.io import atomic_write_bytes

    atomic_write_bytes(out_dir / "summary.txt", (text + "\n").encode())
    files += [out_dir / "summary.json", out_dir / "summary.txt"]
    try:
        fig = write_figure(out_dir, rows, group_by, f"{plan.name} ({opts['scenario']})")
    except Exception as exc:  # noqa: BLE001 - the table and summary are written; say so
        log(f"warning: no summary figure ({type(exc).__name__}: {exc})")
        fig = None
    if fig is not None:
        files.append(fig)
    return CampaignResult(plan.name, out_dir, columns, rows, summary, text, files, len(todo),
                          skipped, wall)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m ftf_mj.run sweep",
                                description="Run a campaign (grid / random draws over scenario "
                                            "fields) and summarise it.")
    p.add_argument("campaign", type=Path, help="campaign file (TOML), e.g. campaigns/"
                                               "agents_sweep.toml")
    p.add_argument("--backend", choices=BACKENDS, help="local (default) or ray")
    p.add_argument("--address", help="Ray cluster address (backend ray; default: start a "
                                     "local Ray)")
    p.add_argument("--workers", type=int, help="local backend: processes (default 1)")
    p.add_argument("--batch", type=int, help="runs per batched simulation (1 = serial)")
    p.add_argument("--out", type=Path, help="output directory (default runs/campaigns/<name>)")
    p.add_argument("--dry-run", action="store_true", help="list the planned runs and exit")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if args.dry_run:
            plan = plan_campaign(args.campaign, backend=args.backend, address=args.address,
                                 workers=args.workers, batch=args.batch)
            for run in plan.runs:
                print(run.index, run.run_id, json.dumps(run.params, default=str))
            print(f"{len(plan.runs)} runs", file=sys.stderr)
            return 0
        result = run_campaign(args.campaign, backend=args.backend, out=args.out,
                              address=args.address, workers=args.workers, batch=args.batch)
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
           "run_campaign", "run_chunk", "set_path", "summarize"]
