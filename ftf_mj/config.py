"""Frozen configuration dataclasses: the shared schema (Scenario and the parts every team has);
overrides by dotted key (the engine lives in ``ftf_mj.overrides`` and is re-exported here).

A team's own parts (its gains, its initial conditions) are dataclasses of its domain's file
(``ftf_mj.domains``), which registers them here (``register_team``); this module names no team.

Every default of the benchmark lives in ``ftf_mj/scenarios.py`` (the presets); the classes here
only carry *structure* and the paper's printed values where the paper gives them. Unknown keys
are errors (``override`` raises ``ConfigError`` naming the key), values are validated in
``__post_init__`` so a bad gain fails at construction with a one-line message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ftf_mj.dynamics import ArmParams
from ftf_mj.errors import ConfigError
from ftf_mj.faults import CoefficientSpec, FaultConfig, FaultSpec
from ftf_mj.overrides import (
    apply_overrides,
    from_dict,
    override,
    parse_path,
    set_fields,
    to_dict,
)
from ftf_mj.plant import AgentsPlant, ArmsPlant
from ftf_mj.reference import CircleConfig, LeaderConfig


def require_positive(obj: Any, *names: str, allow_zero: bool = False) -> None:
    """ConfigError unless each field ``names`` of ``obj`` (a number or a tuple of them) is
    finite and positive (or zero, with ``allow_zero``)."""
    for name in names:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (
                    v == 0 and not allow_zero):
                what = "non-negative" if allow_zero else "positive"
                raise ConfigError(f"{type(obj).__name__}.{name} must be a finite {what} number, "
                                  f"got {value!r}")


def require_exponent(obj: Any, *names: str) -> None:
    """ConfigError unless each field ``names`` of ``obj`` lies in (0.5, 1) (the paper's
    condition on the estimator's exponents)."""
    for name in names:
        v = getattr(obj, name)
        if not isinstance(v, (int, float)) or not 0.5 < v < 1.0:
            raise ConfigError(f"{type(obj).__name__}.{name} must lie in the open interval (0.5, 1)"
                              f" (the paper's condition on alpha, beta, gamma), got {v!r}")


@dataclass(frozen=True)
class SimConfig:
    """Time stepping and where the control law runs.

    ``law = "native"``: the paper's law is compiled into the scene's MuJoCo plugin, its states in
    MuJoCo's ``act``, so ``integrator`` integrates plant and controller together
    (``control = "continuous"``: the law is evaluated at every integrator stage, the paper's
    continuous-time closed loop; ``control = "zoh"``: ctrl is held for ``control_period`` and
    the controller states are updated once per period, a digital controller; a recorded frame
    at a sample instant shows the state after that sample's update).
    ``law = "numpy"``: the readable numpy reference of the same law (and any Python
    controller) is sampled once per ``control_period`` by the runner, ctrl held in between,
    its states integrated by explicit Euler over the period. ``control_period = 0`` means one
    physics step.
    """

    duration: float = 30.0
    dt: float = 1e-3
    integrator: str = "RK4"  # MuJoCo: Euler | RK4 | implicit | implicitfast
    seed: int = 0
    record_every: int = 10  # keep every k-th step in the Trajectory
    law: str = "native"  # native | numpy
    control: str = "continuous"  # continuous | zoh (native law only)
    control_period: float = 0.0  # seconds; 0 = dt

    def __post_init__(self) -> None:
        require_positive(self, "duration", "dt")
        if self.dt > self.duration:
            raise ConfigError(f"SimConfig.dt ({self.dt}) must not exceed duration "
                              f"({self.duration})")
        if self.integrator not in ("Euler", "RK4", "implicit", "implicitfast"):
            raise ConfigError(f"SimConfig.integrator must be Euler, RK4, implicit or implicitfast, "
                              f"got {self.integrator!r}")
        if not isinstance(self.record_every, int) or self.record_every < 1:
            raise ConfigError(f"SimConfig.record_every must be an integer >= 1, got "
                              f"{self.record_every!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"SimConfig.seed must be a non-negative integer, got "
                              f"{self.seed!r}")
        if self.law not in ("native", "numpy"):
            raise ConfigError(f"SimConfig.law must be 'native' or 'numpy', got {self.law!r}")
        if self.control not in ("continuous", "zoh"):
            raise ConfigError(f"SimConfig.control must be 'continuous' or 'zoh', got "
                              f"{self.control!r}")
        require_positive(self, "control_period", allow_zero=True)
        if self.control_period:
            ratio = self.control_period / self.dt
            if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
                raise ConfigError(f"SimConfig.control_period ({self.control_period:g} s) must "
                                  f"be a whole number of physics steps (dt = {self.dt:g} s)")

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def steps_per_control(self) -> int:
        """Physics steps per control period (1 when ``control_period`` is 0)."""
        return max(1, int(round(self.control_period / self.dt))) if self.control_period else 1


LINK_FAULT_KINDS = ("link_loss", "silent", "switch", "stale")
SWITCH_PRESETS = ("default", "chain", "star", "random")


@dataclass(frozen=True)
class LinkFault:
    """One communication fault on [start, end) (``end = inf``: for good); docs/communication.md.

    ``link_loss``: edge ``edge = (j, i)`` (i hears j; j = 0 is the leader) drops.
    ``silent``: node ``agent`` (0 = the leader) stops broadcasting: all its out-edges drop.
    ``switch``: the topology is ``edges`` ((j, i) pairs or (j, i, w) triples; weight
    ``GraphConfig.weight`` for pairs) or, if ``preset`` is set, that preset (``random``: drawn
    with ``seed`` and ``GraphConfig.extra_edges``). ``stale``: follower ``agent``'s broadcast
    (xhat_j, eta_j) is a sample-and-hold refreshed every ``period`` seconds from ``start``
    (a stand-in for a delay of up to ``period``). Node indices are checked against N when the
    graph is built (``ftf_mj.graph.build_graph``).
    """

    kind: str = "link_loss"
    start: float = 0.0
    end: float = math.inf
    edge: tuple[int, ...] = ()
    agent: int = -1
    edges: tuple[tuple[float, ...], ...] = ()
    preset: str = ""
    seed: int = 0
    period: float = 0.0

    def __post_init__(self) -> None:
        where = "GraphConfig.faults"
        if self.kind not in LINK_FAULT_KINDS:
            raise ConfigError(f"{where}: unknown kind {self.kind!r}; valid kinds: "
                              f"{', '.join(LINK_FAULT_KINDS)}")
        for name in ("start", "end", "period"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or math.isnan(v):
                raise ConfigError(f"{where}: {self.kind}.{name} must be a number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ConfigError(f"{where}: {self.kind}.start must be a finite time >= 0, got "
                              f"{self.start!r}")
        if not self.end > self.start:
            raise ConfigError(f"{where}: {self.kind}.end ({self.end:g}) must be after start "
                              f"({self.start:g})")
        for name in ("agent", "seed"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool):
                raise ConfigError(f"{where}: {self.kind}.{name} must be an integer, got {v!r}")
        if self.seed < 0:
            raise ConfigError(f"{where}: {self.kind}.seed must be a non-negative integer (it "
                              f"seeds a random graph), got {self.seed!r}")
        edge = tuple(self.edge)
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in edge):
            raise ConfigError(f"{where}: link_loss.edge must be integer nodes (from, to), got "
                              f"{self.edge!r}")
        object.__setattr__(self, "edge", edge)
        rows = []
        for e in self.edges:
            if len(e) not in (2, 3):
                raise ConfigError(f"{where}: switch.edges must be (from, to) pairs or (from, to,"
                                  f" weight) triples, got {tuple(e)!r}")
            rows.append((int(e[0]), int(e[1])) + ((float(e[2]),) if len(e) == 3 else ()))
        object.__setattr__(self, "edges", tuple(rows))
        if self.kind == "link_loss":
            if len(edge) != 2 or edge[0] < 0 or edge[1] < 1 or edge[0] == edge[1]:
                raise ConfigError(f"{where}: link_loss needs edge = [from, to] (from >= 0, "
                                  f"to >= 1, from != to), got {self.edge!r}")
        elif self.kind == "silent":
            if self.agent < 0:
                raise ConfigError(f"{where}: silent needs agent = the node that stops "
                                  f"broadcasting (0 = the leader, 1..N), got {self.agent!r}")
        elif self.kind == "stale":
            if self.agent < 1:
                raise ConfigError(f"{where}: stale needs agent = a follower 1..N, got "
                                  f"{self.agent!r}")
            if not (math.isfinite(self.period) and self.period > 0):
                raise ConfigError(f"{where}: stale needs period = the hold time tau > 0 (s), "
                                  f"got {self.period!r}")
        elif self.kind == "switch":
            if self.preset and self.preset not in SWITCH_PRESETS:
                raise ConfigError(f"{where}: switch.preset must be one of "
                                  f"{', '.join(SWITCH_PRESETS)} (or empty with edges), got "
                                  f"{self.preset!r}")
            if bool(self.preset) == bool(self.edges):
                raise ConfigError(f"{where}: switch needs either edges or a preset (one of "
                                  f"them), got edges={list(self.edges)!r}, preset="
                                  f"{self.preset!r}")


@dataclass(frozen=True)
class GraphConfig:
    """Leader-follower digraph. Node 0 is the leader, followers are 1..N.

    ``edges`` (for ``preset="custom"``) are pairs (j, i): information flows from j to i
    (a_ij > 0, i hears j). ``extra_edges`` is used by ``preset="random"``. ``faults``: the
    communication-fault schedule (``LinkFault``; empty: the paper's fixed graph).
    """

    preset: str = "default"  # default | chain | star | random | custom
    edges: tuple[tuple[int, int], ...] = ()
    weight: float = 1.0
    extra_edges: int = 3
    faults: tuple[LinkFault, ...] = ()

    def __post_init__(self) -> None:
        faults = tuple(self.faults)
        if not all(isinstance(f, LinkFault) for f in faults):
            raise ConfigError(f"GraphConfig.faults must be a list of LinkFault tables, got "
                              f"{self.faults!r}")
        object.__setattr__(self, "faults", faults)
        if self.preset not in ("default", "chain", "star", "random", "custom"):
            raise ConfigError(f"GraphConfig.preset must be default, chain, star, random or custom,"
                              f" got {self.preset!r}")
        require_positive(self, "weight")
        if not isinstance(self.extra_edges, int) or isinstance(self.extra_edges, bool) \
                or self.extra_edges < 0:
            raise ConfigError(f"GraphConfig.extra_edges must be an integer >= 0, got "
                              f"{self.extra_edges!r}")
        if self.preset == "custom" and not self.edges:
            raise ConfigError("GraphConfig.edges must list (from, to) pairs when preset='custom'")
        edges = tuple(tuple(int(v) for v in e) for e in self.edges)
        if any(len(e) != 2 for e in edges):
            raise ConfigError(f"GraphConfig.edges must be (from, to) pairs, got {self.edges!r}")
        object.__setattr__(self, "edges", edges)


@dataclass(frozen=True)
class EstimatorGains:
    """Distributed finite-time leader estimator, Eqs. (Estimator)-(filter) / (EEstimator).

    ``kappa`` holds kappa_{k i} for k = 1..m (the last one is kappa_{m i} multiplying sig^beta);
    Example A prints kappa_1 = 15, kappa_2 = 5, kappa_eta = 8, kappa_xi = 6, kappa_rho = 4;
    the exponents and Example B's gains are not printed. Every field is required: the values
    live in the presets (``ftf_mj/scenarios.py``) only.
    """

    kappa: tuple[float, ...]  # kappa_{1..m}
    kappa_eta: float
    kappa_xi: float
    kappa_rho: float
    alpha: float  # in (0.5, 1); not given by the paper (the presets choose)
    beta: float
    gamma: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "kappa", tuple(float(k) for k in self.kappa))
        require_positive(self, "kappa", "kappa_eta", "kappa_xi", "kappa_rho")
        require_exponent(self, "alpha", "beta", "gamma")


#: Scenario kind -> its team's config dataclasses ((Scenario field, class) pairs), registered
#: by the team's domain (``ftf_mj.domains.register_domain``: ``Domain.config_types``), so that
#: this schema names no team.
TEAMS: dict[str, tuple[tuple[str, type], ...]] = {}


def register_team(kind: str, config_types) -> None:
    """Declare a scenario kind and the dataclasses of its team-specific parts."""
    TEAMS[kind] = tuple(config_types)


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs. Built by a preset in ``ftf_mj/scenarios.py``.

    ``kind`` names the follower team (a registered domain, ``ftf_mj.domains``); ``plant``,
    ``reference``, ``gains`` and ``initial`` are that team's dataclasses (its
    ``Domain.config_types``), ``arms`` the Table I rows of a team with arms."""

    name: str
    kind: str  # a registered domain's name (TEAMS)
    description: str
    sim: SimConfig
    graph: GraphConfig
    faults: FaultConfig
    plant: Any
    reference: Any
    estimator: EstimatorGains
    gains: Any
    initial: Any
    arms: tuple[ArmParams, ...] = ()
    controller: str = "paper"

    def __post_init__(self) -> None:
        if self.kind not in TEAMS:
            raise ConfigError(f"Scenario.kind must be one of {', '.join(TEAMS)}, got "
                              f"{self.kind!r}")
        object.__setattr__(self, "arms", tuple(
            a if isinstance(a, ArmParams) else ArmParams(**a) for a in self.arms))
        for name, cls in TEAMS[self.kind]:  # the team's own parts; the leader may be another
            if name == "reference":  # team's (a team of parts' halves)
                continue
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ConfigError(f"Scenario.kind is {self.kind!r} but {name} is "
                                  f"{type(value).__name__}, not {cls.__name__}: a kind comes "
                                  f"with its preset (start from one of kind {self.kind!r})")
        n = self.n_followers
        if n < 1:
            raise ConfigError("the scenario has no followers (arms and plant rows are empty); "
                              "give at least one")
        p = self.faults.coefficient.p
        if p and len(p) != n:
            raise ConfigError(f"faults.coefficient.p has {len(p)} entries, the scenario "
                              f"{n} followers: give one per follower, or none (the paper's)")

    @property
    def n_followers(self) -> int:
        """The arms (Table I rows), then the followers of the plant (``plant.n``; either may
        be none)."""
        return len(self.arms) + getattr(self.plant, "n", 0)


__all__ = [
    "Scenario", "AgentsPlant", "ArmsPlant", "ArmParams", "FaultConfig", "FaultSpec",
    "CoefficientSpec", "LeaderConfig", "CircleConfig", "SimConfig", "GraphConfig", "LinkFault",
    "EstimatorGains", "TEAMS", "register_team", "require_exponent", "require_positive",
    "override", "apply_overrides", "set_fields", "parse_path", "to_dict", "from_dict", "field",
]
