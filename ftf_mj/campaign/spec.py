"""A campaign's spec: the TOML file parsed, its options and distributions checked, and every
run planned and resolved (``plan_campaign``) before anything runs.

Keys are applied with the one override engine, ``ftf_mj.config`` (``override``, ``set_fields``,
``parse_path``): a campaign reports the same error as ``--set`` for the same bad key or value.
The file's format is the package docstring (``ftf_mj.campaign``).
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.util
import itertools
import json
import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ftf_mj import raycluster
from ftf_mj.arguments import MAX_MEMORY_GIB, check_memory
from ftf_mj.config import override, parse_path, set_fields, to_dict
from ftf_mj.controllers import controller_names
from ftf_mj.distributions import (
    Choice,
    Dist,
    Integers,
    LogUniform,
    Normal,
    SpanningTree,
    Uniform,
)
from ftf_mj.domains import domain_of
from ftf_mj.errors import ConfigError
from ftf_mj.faults import FaultInjector
from ftf_mj.graph import build_graph
from ftf_mj.outputs import check_name
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.io import config_hash as _digest

CAMPAIGN_OPTIONS = {"name", "scenario", "description", "seed", "samples", "batch", "workers",
                    "backend", "address", "group_by", "out"}

TABLES = {"campaign", "set", "grid", "random"}

DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice", "spanning_tree")

BACKENDS = ("local", "ray")

#: Most runs one campaign may plan (a grid's points times the samples), checked before
#: planning: planning alone takes milliseconds and kilobytes per run.
MAX_RUNS = 100_000
#: Bounds of the integer options: seeds fit numpy's generators, workers are processes.
MAX_SEED = 2**63 - 1
MAX_BATCH = 4096
MAX_WORKERS = 256


# -- random draws ------------------------------------------------------------------------------


def _check_distribution(key: str, spec: Any, n_followers: int) -> Dist:
    """The distribution a ``[random]`` entry names (``ftf_mj.distributions``), checked."""
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise ConfigError(f"random.{key} must be a table with one of {', '.join(DISTRIBUTIONS)}"
                          f" (e.g. {{ uniform = [0.0, 1.0] }}), got {spec!r}")
    name, arg = next(iter(spec.items()))
    if name in ("uniform", "loguniform", "normal", "integers"):
        if (not isinstance(arg, list) or len(arg) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in arg)):
            raise ConfigError(f"random.{key}: {name} needs two numbers [a, b], got {arg!r}")
        a, b = arg
        if name == "integers" and not (isinstance(a, int) and isinstance(b, int) and b > a):
            raise ConfigError(f"random.{key}: integers needs integers lo < hi, got {arg!r}")
        if name in ("uniform", "loguniform") and not b > a:
            raise ConfigError(f"random.{key}: {name} needs a < b, got {arg!r}")
        if name == "loguniform" and a <= 0:
            raise ConfigError(f"random.{key}: loguniform needs 0 < a < b, got {arg!r}")
        if name == "normal" and not b >= 0:
            raise ConfigError(f"random.{key}: normal needs [mean, std >= 0], got {arg!r}")
        return {"uniform": Uniform, "loguniform": LogUniform, "normal": Normal}[name](a, b) \
            if name != "integers" else Integers(a, b - 1)  # [a, b): b excluded
    if name == "choice":
        if not isinstance(arg, list) or not arg:
            raise ConfigError(f"random.{key}: choice needs a non-empty list, got {arg!r}")
        return Choice(tuple(arg))
    if key != "graph":  # spanning_tree
        raise ConfigError(f"random.{key}: spanning_tree draws a whole graph; use the key "
                          f"'graph'")
    if not isinstance(arg, dict) or set(arg) - {"extra_edges"}:
        raise ConfigError(f"random.graph: spanning_tree takes {{ extra_edges = k }}, got "
                          f"{arg!r}")
    k = arg.get("extra_edges", 0)
    if not isinstance(k, int) or k < 0:
        raise ConfigError(f"random.graph: extra_edges must be an integer >= 0, got {k!r}")
    return SpanningTree(k, n_followers)


def draw(key: str, dist: Dist, seed: int, sample: int) -> Any:
    """The value of ``key`` in sample ``sample``: a function of (seed, sample, key) only."""
    return dist.draw(np.random.default_rng([seed, sample, zlib.crc32(key.encode())]))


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
    if "\0" in str(path):
        raise ConfigError(f"campaign file {str(path)!r}: the path holds a NUL byte")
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
    return _digest(config)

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
    if not 0 <= opts["seed"] <= MAX_SEED:
        raise ConfigError(f"campaign.seed must be a non-negative integer below 2**63, got "
                          f"{opts['seed']}")
    for name, top in (("samples", MAX_RUNS), ("batch", MAX_BATCH), ("workers", MAX_WORKERS)):
        if opts[name] > top:
            raise ConfigError(f"campaign.{name} = {opts[name]} is above the limit of {top}")
    check_name(opts["name"], "campaign.name")  # it names the default output directory
    if opts["out"] is not None and (not isinstance(opts["out"], (str, Path))
                                    or not str(opts["out"]).strip()):
        raise ConfigError(f"campaign.out must be a non-empty path, got {opts['out']!r}")
    if opts["out"] is not None and "\0" in str(opts["out"]):
        raise ConfigError(f"campaign.out {str(opts['out'])!r}: the path holds a NUL byte")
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
    if opts["backend"] == "ray":
        raycluster.check_address(opts["address"], "campaign.address")
    return opts

def check_backend(backend: str) -> None:
    """ConfigError unless ``backend`` is known and importable."""
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; available: {', '.join(BACKENDS)}")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise ConfigError("backend 'ray' needs Ray, which is not installed: pip install "
                          "'ftf_mj[ray]' (or pip install 'ray>=2.40')")

def actuators(kind: str, n: int) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(names, follower, input) of the actuators of a scene of ``n`` followers of domain
    ``kind``, in ctrl order, named as the scene names them (``Domain.actuator_names``: e.g.
    ``agent<i>/fx``, ``agent<i>/fy``), without building it."""
    names = domain_of(kind).actuator_names(n)
    k = np.arange(len(names))
    return names, k // 2, k % 2

def check_faults(scenario) -> None:
    """ConfigError where the scenario's faults name an actuator its scene does not have, or
    give a control coefficient per follower of the wrong length (as building it would)."""
    names, follower, dim = actuators(scenario.kind, scenario.n_followers)
    FaultInjector(names, follower, dim, scenario.faults)

def _canonical(value: Any) -> Any:
    """``value`` with every number a float (40 and 40.0 are one grid value)."""
    if isinstance(value, dict):
        return {k: _canonical(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_canonical(v) for v in value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return value

def plan_campaign(path_or_dict: str | Path | dict, **overrides) -> Plan:
    """Parse, expand and validate a campaign; nothing runs. ``overrides``: campaign options
    (backend, batch, workers, address, out) from the command line."""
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
        seen: dict[str, Any] = {}
        for value in values:  # the same value twice would run (and count) its runs twice
            text = json.dumps(_canonical(value), sort_keys=True, default=str)
            if text in seen:
                raise ConfigError(f"grid.{key} lists {value!r} twice; give each value once")
            seen[text] = value
    planned = math.prod(len(v) for v in grid.values()) * opts["samples"]
    if planned > MAX_RUNS:
        raise ConfigError(f"the campaign plans {planned:,} runs (grid points x samples), above "
                          f"the limit of {MAX_RUNS:,}; split it into several campaigns")
    random_specs = {key: _check_distribution(key, s, base.n_followers)
                    for key, s in spec.get("random", {}).items()}
    for key in random_specs:
        parse_path(key)
    if opts["samples"] > 1 and not random_specs:
        raise ConfigError(f"campaign.samples = {opts['samples']} but [random] draws nothing: "
                          f"the samples would be identical runs")
    grid_points = list(itertools.product(*grid.values())) if grid else [()]
    runs: list[Run] = []
    for g, point in enumerate(grid_points):
        for s in range(opts["samples"]):
            params = dict(zip(grid.keys(), point))
            for key, dist in random_specs.items():
                params[key] = draw(key, dist, opts["seed"], s)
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


__all__ = ["BACKENDS", "CAMPAIGN_OPTIONS", "DISTRIBUTIONS", "MAX_RUNS", "TABLES", "Plan", "Run",
           "actuators", "check_backend", "check_faults", "config_hash", "draw", "load_campaign",
           "plan_campaign"]
