"""Frozen configuration dataclasses: Scenario and its parts; overrides by dotted key (the
engine lives in ``ftf_mj.overrides`` and is re-exported here).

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


def _positive(obj: Any, *names: str, allow_zero: bool = False) -> None:
    for name in names:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (
                    v == 0 and not allow_zero):
                kind = "non-negative" if allow_zero else "positive"
                raise ConfigError(f"{type(obj).__name__}.{name} must be a finite {kind} number, "
                                  f"got {value!r}")


def _exponent(obj: Any, *names: str) -> None:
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
        _positive(self, "duration", "dt")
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
        _positive(self, "control_period", allow_zero=True)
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
        _positive(self, "weight")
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
        _positive(self, "kappa", "kappa_eta", "kappa_xi", "kappa_rho")
        _exponent(self, "alpha", "beta", "gamma")


@dataclass(frozen=True)
class FormationGains:
    """Fault-tolerant formation controller, Eq. (Controller), m = 2 (Section V-A values)."""

    k1: float = 0.8  # \bar k_{1i}
    k2: float = 80.0  # \bar k_{2i}
    k_kappa: float = 1.0  # k_{kappa i}
    gamma_eps: float = 1.0  # Gamma_{eps i} = gamma_eps * I
    gamma_theta: float = 10.0  # Gamma_{theta i} = gamma_theta * I
    delta0: float = 0.05  # delta(t) = delta0 * exp(-delta_decay * t)
    delta_decay: float = 0.0  # 0 = the paper's constant delta
    nussbaum: str = "paper"  # name in ftf_mj.controllers.nussbaum
    nussbaum_scale: float = 1.0  # parameter of the chosen Nussbaum function (if it has one)
    feedforward: bool = False  # add the local estimate's acceleration to u-bar (deviation)

    def __post_init__(self) -> None:
        _positive(self, "k1", "k2", "k_kappa", "gamma_eps", "gamma_theta", "delta0",
                  "nussbaum_scale")
        _positive(self, "delta_decay", allow_zero=True)


@dataclass(frozen=True)
class TaskSpaceGains:
    """Task-space controller, Eqs. (CController)-(KDAdaptiveLaw). The paper gives none, so
    every gain is required (the presets in ``ftf_mj/scenarios.py`` choose them); kappa(0) is
    ``ArmsInitial.kappa``."""

    alpha_x: float  # > 3/4 (Theorem 4)
    alpha_r: float
    k_s: float  # K_s = k_s * I, > 1 (Theorem 4)
    gamma_theta: float  # Gamma_theta = gamma_theta * I
    lambda_a: float  # Lambda = lambda_a * I
    gamma_eps: float
    k_kappa: float
    delta0: float
    delta_decay: float
    singular_tol: float  # |det J_hat| below this stops the run (pseudo-inverse guard)
    nussbaum: str = "paper"
    nussbaum_scale: float = 1.0

    def __post_init__(self) -> None:
        _positive(self, "alpha_x", "alpha_r", "k_s", "gamma_theta", "lambda_a", "gamma_eps",
                  "k_kappa", "delta0", "nussbaum_scale", "singular_tol")
        _positive(self, "delta_decay", allow_zero=True)


@dataclass(frozen=True)
class AgentsInitial:
    """Initial conditions of Example A (Section V-A) and of the controller's states."""

    kappa: float  # kappa_i(0) (not given: the presets choose)
    theta_hat: float  # theta_hat_i(0) = theta_hat * 1 (not given)
    eps_hat: float  # eps_hat_i(0) (not given)
    estimate: str  # x_hat_i(0): "zero" | "own" (own position/velocity) (not given)
    positions: tuple[tuple[float, float], ...] = (  # Section V-A
        (-0.3, -0.5), (-2.0, -1.6), (1.0, -3.0), (0.2, 0.8), (2.0, -1.5), (2.5, 1.8))
    velocities: tuple[tuple[float, float], ...] = ((0.0, 0.0),) * 6  # Section V-A

    def __post_init__(self) -> None:
        for name in ("positions", "velocities"):
            rows = tuple(tuple(float(v) for v in r) for r in getattr(self, name))
            if any(len(r) != 2 or not all(math.isfinite(v) for v in r) for r in rows):
                raise ConfigError(f"AgentsInitial.{name} must be finite (x, y) pairs")
            object.__setattr__(self, name, rows)
        if len(self.positions) != len(self.velocities):
            raise ConfigError("AgentsInitial.positions and velocities need one row per follower")
        if self.estimate not in ("zero", "own"):
            raise ConfigError(f"AgentsInitial.estimate must be 'zero' or 'own', got "
                              f"{self.estimate!r}")


@dataclass(frozen=True)
class ArmsInitial:
    """Initial conditions of Example B (the paper gives none: every value is the presets').

    ``q`` empty = inverse kinematics of each arm to ``start_offset`` + x_d(0) (elbow sign
    ``elbow``); ``theta_hat_scale`` scales the *nominal* dynamic parameters computed from
    Table I (0: theta_hat(0) = 0, no prior); ``a_hat_factors`` multiplies the nominal kinematic
    parameters (l1 v1, l2 v1, l1 v2, l2 v2) entry by entry (empty: ``a_hat_scale`` for all
    four, which makes J_hat(0) a scalar multiple of J); ``chi`` chooses the estimator's
    chi_i(0): "tip" (the arm's own measured tip) or "zero".
    """

    start_offset: tuple[float, float]
    elbow: float
    theta_hat_scale: float
    a_hat_scale: float
    kappa: float
    eps_hat: float
    chi: str
    q: tuple[tuple[float, float], ...] = ()  # empty: inverse kinematics (above)
    qdot: tuple[tuple[float, float], ...] = ()  # empty: at rest
    a_hat_factors: tuple[float, ...] = ()  # empty: a_hat_scale for all four

    def __post_init__(self) -> None:
        for name in ("q", "qdot"):
            rows = tuple(tuple(float(v) for v in r) for r in getattr(self, name))
            if any(len(r) != 2 or not all(math.isfinite(v) for v in r) for r in rows):
                raise ConfigError(f"ArmsInitial.{name} must be finite (q1, q2) pairs")
            object.__setattr__(self, name, rows)
        if self.elbow not in (1.0, -1.0, 1, -1):
            raise ConfigError(f"ArmsInitial.elbow must be +1 or -1, got {self.elbow!r}")
        if self.chi not in ("tip", "zero"):
            raise ConfigError(f"ArmsInitial.chi must be 'tip' or 'zero', got {self.chi!r}")
        _positive(self, "theta_hat_scale", "a_hat_scale", allow_zero=True)
        object.__setattr__(self, "a_hat_factors", tuple(float(v) for v in self.a_hat_factors))
        if self.a_hat_factors:
            if len(self.a_hat_factors) != 4:
                raise ConfigError(f"ArmsInitial.a_hat_factors needs 4 entries (l1 v1, l2 v1, "
                                  f"l1 v2, l2 v2), got {len(self.a_hat_factors)}")
            _positive(self, "a_hat_factors")


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs. Built by a preset in ``ftf_mj/scenarios.py``."""

    name: str
    kind: str  # "agents" | "manipulators" | "mixed"
    description: str
    sim: SimConfig
    graph: GraphConfig
    faults: FaultConfig
    plant: AgentsPlant | ArmsPlant
    reference: LeaderConfig | CircleConfig
    estimator: EstimatorGains
    gains: FormationGains | TaskSpaceGains
    initial: AgentsInitial | ArmsInitial
    arms: tuple[ArmParams, ...] = ()
    controller: str = "paper"

    def __post_init__(self) -> None:
        from ftf_mj.domains import domain_names, domain_of  # lazy: they import this module

        if self.kind not in domain_names():
            raise ConfigError(f"Scenario.kind must be one of {', '.join(domain_names())}, got "
                              f"{self.kind!r}")
        object.__setattr__(self, "arms", tuple(
            a if isinstance(a, ArmParams) else ArmParams(**a) for a in self.arms))
        for name, cls in domain_of(self.kind).config_types:  # the team's own parts; the
            if name == "reference":  # leader may be another team's (a mixed team's halves)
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
        """The arms (Table I rows), then the point masses of the plant (either may be none)."""
        return len(self.arms) + getattr(self.plant, "n", 0)


__all__ = [
    "Scenario", "AgentsInitial", "ArmsInitial", "AgentsPlant", "ArmsPlant", "ArmParams",
    "FaultConfig", "FaultSpec", "CoefficientSpec", "LeaderConfig", "CircleConfig", "SimConfig",
    "GraphConfig", "LinkFault", "EstimatorGains", "FormationGains", "TaskSpaceGains",
    "override", "apply_overrides", "set_fields", "parse_path", "to_dict", "from_dict", "field",
]
