"""Scenario families: seeded generators of benchmark scenarios (domains x tasks x levels).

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

Running them, the rows and the atlas are ``ftf_mj.suite``'s; this module only generates
(``make_run``: a run's parameters and scenario) and needs nothing that runs a simulation.
"""


from __future__ import annotations

import dataclasses
import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from ftf_mj.comm import resolve_schedule
from ftf_mj.config import GraphConfig, LinkFault, Scenario, apply_overrides, override
from ftf_mj.controllers.registry import PAPER, controller_names
from ftf_mj.distributions import Const, Dist, Integers, Sign, Uniform
from ftf_mj.domains import Domain, domain_names, domain_of
from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.errors import ConfigError
from ftf_mj.faults import FaultSpec
from ftf_mj.graph import LEADER, CommGraph, _random_edges, build_graph
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.io import config_hash, scenario_config

LEVELS = ("easy", "medium", "hard")
#: The suite's default domain (Example B, the atlas's main one); any of ``domain_names()``.
DEFAULT_DOMAIN = MANIPULATORS.name
#: The controllers the atlas reports, in its order ("paper": each domain's own law).
CONTROLLERS = (PAPER, "pd", "consensus", "nussbaum-consensus", "ppo")  # the atlas's row order
N_FOLLOWERS = 6
SEED_MAX = 2 ** 31 - 1




# -- families ----------------------------------------------------------------------------------


@dataclass
class Draw:
    """What one component of a family contributes to one run."""

    params: dict = field(default_factory=dict)
    faults: list[FaultSpec] = field(default_factory=list)
    sets: dict = field(default_factory=dict)  # dotted key -> value (override, text=False)
    faulty: list[int] = field(default_factory=list)  # 1-based followers the faults target


Builder = Callable[[dict, np.random.Generator, Domain], Draw]


@dataclass(frozen=True)
class Family:
    """A named scenario family: per-level parameter distributions and a builder.

    ``levels[level]`` maps parameter name -> distribution (documented ranges; the tests
    check every draw against them); ``build(params, rng, domain)`` turns drawn parameters into
    faults and overrides (``rng`` only for discrete choices such as which agents; ``domain``
    the ``Domain``, for its actuator names). ``faults`` False: ``faults.enabled=false``.
    """

    name: str
    summary: str
    levels: dict[str, dict[str, Dist]]
    build: Builder
    duration: float = 30.0
    faults: bool = True
    components: tuple[str, ...] = ()
    #: domain name -> the preset the runs start from (missing: the domain's own preset)
    presets: tuple[tuple[str, str], ...] = ()
    #: the domains the family draws for (empty: every registered domain)
    domains: tuple[str, ...] = ()
    #: success test: RMS over the last ``success_window`` s below the tolerance (None: the
    #: suite's ``SUCCESS_WINDOW`` and the domain's ``tracking_tol``); per domain
    success_window: float | None = None
    tolerances: tuple[tuple[str, float], ...] = ()

    def preset_of(self, domain: str) -> str:
        """The preset a run of ``domain`` starts from."""
        return dict(self.presets).get(domain, domain)

    def tolerance_of(self, domain: str) -> float:
        """The RMS error below which a run of ``domain`` succeeds."""
        return dict(self.tolerances).get(domain, domain_of(domain).tracking_tol)

    def param_names(self) -> list[str]:
        names = []
        for spec in self.levels.values():
            names += [k for k in spec if k not in names]
        return names

    def describe(self, level: str | None = None) -> str:
        lines = [f"{self.name}: {self.summary} ({self.duration:g} s runs)"]
        for lv in ([level] if level else LEVELS):
            spec = self.levels[lv]
            text = ", ".join(f"{k} {v}" for k, v in spec.items()) or "no parameters"
            lines.append(f"  {lv:6s} {text}")
        return "\n".join(lines)

    def scenarios(self, domain: str, n_runs: int, seed: int = 0, level: str = "medium", *,
                  controller: str = PAPER, overrides: Sequence[str] = (),
                  start: int = 0) -> list[SuiteRun]:
        """Runs ``start .. start + n_runs - 1`` of this family (deterministic, see module doc)."""
        return [make_run(self, domain, level, seed, i, controller, overrides)
                for i in range(start, start + n_runs)]


@dataclass(frozen=True)
class SuiteRun:
    """One generated run: its identity, drawn parameters and the scenario."""

    family: str
    domain: str
    level: str
    seed: int
    index: int
    controller: str
    params: dict
    scenario: Scenario

    @property
    def key(self) -> str:
        return (f"{self.family}/{self.domain}/{self.level}/{self.controller}/{self.seed}/"
                f"{self.index}")

    @property
    def config(self) -> str:
        """Hash of the run's resolved scenario (preset, draw and overrides): a row made under
        other presets or gains has another one, so a resumed file never mixes the two."""
        return config_hash(scenario_config(self.scenario))


def _agents(rng: np.random.Generator, k: int) -> list[int]:
    k = max(1, min(N_FOLLOWERS, int(k)))
    return sorted(int(a) for a in rng.choice(np.arange(1, N_FOLLOWERS + 1), size=k, replace=False))


def _build_none(params, rng, domain) -> Draw:
    return Draw()


def _build_paper(params, rng, domain) -> Draw:
    return Draw(faults=[FaultSpec(kind="paper")], faulty=list(range(1, N_FOLLOWERS + 1)))


def _build_loss(params, rng, domain) -> Draw:
    who = _agents(rng, params["n_agents"])
    acts = tuple(domain.follower(a - 1) for a in who)
    return Draw(faults=[FaultSpec(kind="step", actuators=acts, start=params["onset"],
                                  gain=params["phi"])], faulty=who)


def _build_float(params, rng, domain) -> Draw:
    who = _agents(rng, params["n_agents"])
    acts = tuple(domain.follower(a - 1) for a in who)
    psi = params["psi"] * params["psi_sign"]
    return Draw(faults=[FaultSpec(kind="step", actuators=acts, start=params["onset"], bias=psi)],
                faulty=who)


def _build_stuck(params, rng, domain) -> Draw:
    n_act = int(params["n_actuators"])
    picks = rng.choice(2 * N_FOLLOWERS, size=n_act, replace=False)
    faults, who = [], []
    end = params["onset"] + params["duration"] if params["duration"] > 0 else math.inf
    for k in sorted(int(p) for p in picks):
        agent, j = k // 2 + 1, k % 2
        bias = params["bias"] * float(rng.choice([-1.0, 1.0]))
        faults.append(FaultSpec(kind="stuck", actuators=(domain.element(agent - 1,
                                                                        domain.inputs[j]),),
                                start=params["onset"], end=end, bias=bias))
        who.append(agent)
    return Draw(faults=faults, faulty=sorted(set(who)))


def _build_intermittent(params, rng, domain) -> Draw:
    who = _agents(rng, params["n_agents"])
    acts = tuple(domain.follower(a - 1) for a in who)
    return Draw(faults=[FaultSpec(kind="intermittent", actuators=acts, start=params["onset"],
                                  gain=params["phi_on"], period=params["period"],
                                  duty=params["duty"])], faulty=who)


def _build_sign_flip(params, rng, domain) -> Draw:
    who = _agents(rng, params["n_agents"])
    acts = tuple(domain.follower(a - 1) for a in who)
    return Draw(faults=[FaultSpec(kind="sign_reversal", actuators=acts,
                                  start=params["t_flip"])], faulty=who)


def _build_tv_direction(params, rng, domain) -> Draw:
    who = _agents(rng, params["n_agents"])
    acts = tuple(domain.follower(a - 1) for a in who)
    c = params["center"]
    return Draw(faults=[FaultSpec(kind="sinusoid", actuators=acts, gain=c,
                                  amplitude=c * params["ratio"], frequency=params["frequency"],
                                  phase=params["phase"])], faulty=who)


def _build_random_graph(params, rng, domain) -> Draw:
    return Draw(sets={"graph.preset": "random", "graph.extra_edges": int(params["extra_edges"]),
                      "sim.seed": int(params["graph_seed"])})


def _levels(common: dict[str, Dist] | None = None, **per_level: dict[str, Dist]) -> dict:
    return {lv: {**(common or {}), **per_level.get(lv, {})} for lv in LEVELS}


ONSET = Uniform(1.0, 10.0)
AGENTS_SUBSET = {"easy": Integers(1, 2), "medium": Integers(1, 4), "hard": Integers(1, 6)}

FAMILIES: dict[str, Family] = {}


def register(family: Family) -> Family:
    FAMILIES[family.name] = family
    return family


register(Family("nominal", "faults off (phi = 1, psi = 0; the signed coefficient g stays)",
                _levels(), _build_none, faults=False))
register(Family("paper", "the paper's piecewise fault profile on every actuator",
                _levels(), _build_paper))
register(Family(
    "loss", "loss of effectiveness phi from a random onset on random agents",
    {"easy": {"phi": Uniform(0.5, 1.0), "onset": ONSET, "n_agents": AGENTS_SUBSET["easy"]},
     "medium": {"phi": Uniform(0.2, 0.5), "onset": ONSET, "n_agents": AGENTS_SUBSET["medium"]},
     "hard": {"phi": Uniform(0.05, 0.2), "onset": ONSET, "n_agents": AGENTS_SUBSET["hard"]}},
    _build_loss))
register(Family(
    "float", "float (bias) fault psi of random sign from a random onset on random agents",
    {"easy": {"psi": Uniform(0.5, 2.0), "psi_sign": Sign(), "onset": ONSET,
              "n_agents": AGENTS_SUBSET["easy"]},
     "medium": {"psi": Uniform(2.0, 5.0), "psi_sign": Sign(), "onset": ONSET,
                "n_agents": AGENTS_SUBSET["medium"]},
     "hard": {"psi": Uniform(5.0, 10.0), "psi_sign": Sign(), "onset": ONSET,
              "n_agents": AGENTS_SUBSET["hard"]}},
    _build_float))
register(Family(
    "stuck", "single actuators frozen at output +-bias on [onset, onset + duration) "
             "(duration 0 = permanent)",
    {"easy": {"duration": Uniform(0.5, 2.0), "bias": Uniform(0.0, 1.0),
              "n_actuators": Const(1), "onset": Uniform(2.0, 10.0)},
     "medium": {"duration": Uniform(2.0, 5.0), "bias": Uniform(0.0, 3.0),
                "n_actuators": Integers(1, 2), "onset": Uniform(2.0, 10.0)},
     "hard": {"duration": Const(0.0), "bias": Uniform(0.0, 5.0),
              "n_actuators": Integers(1, 3), "onset": Uniform(2.0, 10.0)}},
    _build_stuck))
register(Family(
    "intermittent", "actuators of random agents at phi_on during the first duty of every period",
    {"easy": {"phi_on": Const(0.5), "period": Uniform(0.5, 5.0), "duty": Uniform(0.1, 0.3),
              "onset": Uniform(1.0, 5.0), "n_agents": AGENTS_SUBSET["easy"]},
     "medium": {"phi_on": Const(0.2), "period": Uniform(0.5, 5.0), "duty": Uniform(0.2, 0.5),
                "onset": Uniform(1.0, 5.0), "n_agents": AGENTS_SUBSET["medium"]},
     "hard": {"phi_on": Const(0.0), "period": Uniform(0.5, 5.0), "duty": Uniform(0.4, 0.8),
              "onset": Uniform(1.0, 5.0), "n_agents": AGENTS_SUBSET["hard"]}},
    _build_intermittent))
register(Family(
    "sign-flip", "the control direction of random agents reverses at t_flip",
    {"easy": {"t_flip": Uniform(5.0, 40.0), "n_agents": Const(1)},
     "medium": {"t_flip": Uniform(5.0, 40.0), "n_agents": Integers(1, 3)},
     "hard": {"t_flip": Uniform(5.0, 40.0), "n_agents": Integers(4, 6)}},
    _build_sign_flip, duration=60.0))
register(Family(
    "time-varying-direction", "phi *= c + A sin(2 pi f t + phase) with A > c: g changes sign "
                              "repeatedly",
    {"easy": {"center": Uniform(0.3, 1.0), "ratio": Uniform(1.1, 1.5),
              "frequency": Uniform(0.01, 0.03), "phase": Uniform(0.0, 2 * math.pi),
              "n_agents": AGENTS_SUBSET["easy"]},
     "medium": {"center": Uniform(0.3, 1.0), "ratio": Uniform(1.5, 3.0),
                "frequency": Uniform(0.03, 0.1), "phase": Uniform(0.0, 2 * math.pi),
                "n_agents": AGENTS_SUBSET["medium"]},
     "hard": {"center": Uniform(0.3, 1.0), "ratio": Uniform(3.0, 6.0),
              "frequency": Uniform(0.1, 0.3), "phase": Uniform(0.0, 2 * math.pi),
              "n_agents": AGENTS_SUBSET["hard"]}},
    _build_tv_direction, duration=60.0))
register(Family(
    "random-graph", "random spanning tree rooted at the leader + extra edges (alone: faults "
                    "off)",
    {"easy": {"extra_edges": Integers(3, 6), "graph_seed": Integers(0, SEED_MAX)},
     "medium": {"extra_edges": Integers(1, 3), "graph_seed": Integers(0, SEED_MAX)},
     "hard": {"extra_edges": Const(0), "graph_seed": Integers(0, SEED_MAX)}},
    _build_random_graph, faults=False))


# -- communication-fault families (docs/communication.md; schedules: ftf_mj.comm) ------------


def _tree_edges(graph: CommGraph) -> list[tuple[int, int]]:
    """A spanning tree of ``graph`` rooted at the leader: each follower's BFS parent edge."""
    return sorted((int(j), int(i)) for j, i in nx.bfs_edges(graph.digraph, LEADER))


def _build_link_loss(params, rng, domain):
    """Drop ``n_edges`` random edges of a spanning tree of a random graph (``graph.preset =
    random``, ``extra_edges`` extra follower edges, graph seed ``graph_seed``), each at its own
    onset U(ONSET) for ``duration`` (drawn per level, one per edge, via ``rng``)."""
    config = GraphConfig(preset="random", extra_edges=int(params["extra_edges"]))
    graph = build_graph(config, N_FOLLOWERS, int(params["graph_seed"]))
    tree = _tree_edges(graph)
    k = max(1, min(len(tree), int(params["n_edges"])))
    picks = sorted(int(p) for p in rng.choice(len(tree), size=k, replace=False))
    faults = []
    for p in picks:
        onset = float(rng.uniform(*LINK_ONSET))
        faults.append({"kind": "link_loss", "edge": list(tree[p]), "start": onset,
                       "end": onset + params["duration"]})
    cut = CommGraph(graph.digraph, N_FOLLOWERS, schedule=resolve_schedule(
        graph, GraphConfig(preset="random", extra_edges=config.extra_edges,
                           faults=tuple(LinkFault(**f) for f in faults))))
    faulty = sorted({v for iv in cut.schedule.violations() for v in iv.cut_off}
                    | {tree[p][1] for p in picks})
    return Draw(sets={"graph.preset": "random", "graph.extra_edges": int(params["extra_edges"]),
                      "sim.seed": int(params["graph_seed"]), "graph.faults": tuple(faults)},
                faulty=faulty)


def _random_tree(rng, n: int, extra: int) -> list[tuple[int, int]]:
    """A random recursive spanning tree rooted at the leader plus ``extra`` follower edges."""
    return _random_edges(n, extra, rng)


def _build_switching(params, rng, domain):
    """Every U(dwell) seconds (from t = dwell_0, the nominal graph before) the topology switches
    to a new random spanning-tree graph (random recursive tree + U{extra} follower edges),
    until the run's end (``SWITCH_HORIZON``)."""

    lo, hi = params["dwell_min"], params["dwell_max"]
    faults = []
    t = float(rng.uniform(lo, hi))
    while t < SWITCH_HORIZON:
        dwell = float(rng.uniform(lo, hi))
        extra = int(rng.integers(EXTRA_SWITCH[0], EXTRA_SWITCH[1] + 1))
        edges = _random_tree(rng, N_FOLLOWERS, extra)
        faults.append({"kind": "switch", "start": t, "end": t + dwell,
                       "edges": [list(e) for e in edges]})
        t += dwell
    return Draw(sets={"graph.faults": tuple(faults)})


#: onset of every dropped edge (s), as ``ftf_mj.suite.ONSET`` but leaving time to recover
LINK_ONSET = (2.0, 15.0)
#: extra follower -> follower edges of each switched-to graph, U{lo..hi}
EXTRA_SWITCH = (0, 3)
#: switches are drawn up to this time (s): the families' run duration
SWITCH_HORIZON = 30.0


def link_loss_family():
    """``link-loss``: random spanning-tree edges of a random graph drop at random times.

    Levels (easy | medium | hard): edges dropped 1 | U{2..3} | U{3..5}; duration U(0.5, 2) |
    U(1, 4) | U(5, 15) s; extra follower edges of the random graph U{3..6} | U{1..3} | 0 (the
    graph is then a tree: every drop cuts followers off, Assumption 4 fails on those
    intervals); graph seed U{0..2^31-1}; each edge's onset U(2, 15) s. 30 s runs.
    """

    levels = _levels(
        {"graph_seed": Integers(0, SEED_MAX)},
        easy={"n_edges": Const(1), "duration": Uniform(0.5, 2.0),
              "extra_edges": Integers(3, 6)},
        medium={"n_edges": Integers(2, 3), "duration": Uniform(1.0, 4.0),
                "extra_edges": Integers(1, 3)},
        hard={"n_edges": Integers(3, 5), "duration": Uniform(5.0, 15.0),
              "extra_edges": Const(0)})
    return Family("link-loss", "spanning-tree edges of a random graph drop for a while "
                  "(communication faults; hard cuts followers off the leader)", levels,
                  _build_link_loss, duration=SWITCH_HORIZON, faults=False)


def switching_family():
    """``switching``: the topology switches among random spanning-tree graphs every
    U(dwell_min, dwell_max) s: U(5, 10) | U(2, 5) | U(0.5, 2) s (easy | medium | hard); each
    graph a random recursive tree rooted at the leader + U{0..3} follower edges (Assumption 4
    holds on every interval). 30 s runs, faults off otherwise.
    """

    levels = _levels(
        easy={"dwell_min": Const(5.0), "dwell_max": Const(10.0)},
        medium={"dwell_min": Const(2.0), "dwell_max": Const(5.0)},
        hard={"dwell_min": Const(0.5), "dwell_max": Const(2.0)})
    return Family("switching", "the topology switches among random spanning-tree graphs "
                  "(communication faults)", levels, _build_switching, duration=SWITCH_HORIZON,
                  faults=False)



def combine(*names: str) -> Family:
    """The family ``A+B+...``: every component draws its parameters (a name two components
    share is prefixed by the later one's family, e.g. ``float.onset``), fault lists
    concatenate, faults are on if any component has them, the longest duration wins."""
    parts = [FAMILIES[n] for n in names]
    rename: list[dict[str, str]] = []  # per component: own name -> merged name
    taken: set[str] = set()
    for fam in parts:
        own = {k: (k if k not in taken else f"{fam.name}.{k}") for k in fam.param_names()}
        taken.update(own.values())
        rename.append(own)
    levels = {lv: {rename[c][k]: v for c, fam in enumerate(parts)
                   for k, v in fam.levels[lv].items()} for lv in LEVELS}

    def build(params, rng, domain) -> Draw:
        out = Draw()
        for fam, own in zip(parts, rename):
            d = fam.build({k: params[m] for k, m in own.items() if m in params}, rng, domain)
            out.faults += d.faults
            for key, value in d.sets.items():
                if key in out.sets and out.sets[key] != value:
                    raise ConfigError(f"families {'+'.join(names)} both set {key}")
                out.sets[key] = value
            out.faulty = sorted(set(out.faulty) | set(d.faulty))
        return out

    return Family("+".join(names), " + ".join(f.summary for f in parts), levels, build,
                  duration=max(f.duration for f in parts), faults=any(f.faults for f in parts),
                  components=tuple(names))


for _combo in ("paper+random-graph", "loss+random-graph", "sign-flip+random-graph",
               "loss+float"):
    register(combine(*_combo.split("+")))
# the communication-fault families (beyond the paper; ftf_mj.comm resolves their schedules)
register(link_loss_family())
register(switching_family())


def get_family(name: str) -> Family:
    """A registered family, or any ``A+B`` combination of registered base families."""
    if name in FAMILIES:
        return FAMILIES[name]
    parts = name.split("+")
    if len(parts) > 1 and all(p in FAMILIES and not FAMILIES[p].components for p in parts):
        return combine(*parts)
    raise ConfigError(f"unknown family {name!r}; families: {', '.join(FAMILIES)} (or A+B)")


def list_families() -> str:
    """The text of ``suite --list``: every family with its distributions per level."""
    lines = [f"families ({len(FAMILIES)}; levels {', '.join(LEVELS)}; domains "
             f"{', '.join(domain_names())}; any A+B of base families):"]
    for fam in FAMILIES.values():
        lines.append(fam.describe())
    ic = []
    for name in domain_names():
        domain = domain_of(name)
        ranges = ", ".join(f"{lv} U(-{s:g},{s:g})" for lv, s in domain.initial_shift)
        ic.append(f"{name} {ranges}{domain.error_unit}")
    lines.append(f"every family also draws ic_dx, ic_dy (initial shift): {'; '.join(ic)}")
    return "\n".join(lines)


# -- generation --------------------------------------------------------------------------------


def run_rng(family: str, domain: str, level: str, seed: int, index: int) -> np.random.Generator:
    tag = zlib.crc32(f"{family}/{domain}/{level}".encode())
    return np.random.default_rng([int(seed), int(index), tag])


def graph_depths(scenario: Scenario) -> dict[int, int]:
    """Follower -> depth in the scenario's graph (shortest path length from the leader)."""
    g = build_graph(scenario.graph, scenario.n_followers, scenario.sim.seed)
    lengths = nx.single_source_shortest_path_length(g.digraph, 0)
    return {i: int(lengths[i]) for i in range(1, scenario.n_followers + 1)}


def draw_params(family: Family, domain: str, level: str, rng: np.random.Generator) -> dict:
    s = domain_of(domain).shift_scale(level)
    params = {"ic_dx": float(rng.uniform(-s, s)), "ic_dy": float(rng.uniform(-s, s))}
    for k, dist in family.levels[level].items():
        params[k] = dist.draw(rng)
    return params


def draw_scenario(family: Family | str, domain: str, level: str, rng: np.random.Generator,
                  controller: str = PAPER, overrides: Sequence[str] = ()
                  ) -> tuple[dict, Scenario]:
    """One draw of a family from ``rng``: (parameters, scenario). The family's base preset
    (``Family.preset_of``), its duration, the drawn initial shift, faults and overrides, then
    ``overrides`` (``key=value`` strings); the scenario's name is the family's."""
    fam = get_family(family) if isinstance(family, str) else family
    if domain not in domain_names():
        raise ConfigError(f"unknown domain {domain!r}; domains: {', '.join(domain_names())}")
    if level not in LEVELS:
        raise ConfigError(f"unknown level {level!r}; levels: {', '.join(LEVELS)}")
    if fam.domains and domain not in fam.domains:
        raise ConfigError(f"family {fam.name!r} has no runs for domain {domain!r}; its "
                          f"domains: {', '.join(fam.domains)}")
    dom = domain_of(domain)
    params = draw_params(fam, domain, level, rng)
    built = fam.build(params, rng, dom)
    sc = get_scenario(fam.preset_of(domain))
    sc = override(sc, "sim.duration", fam.duration, text=False)
    sc = dom.shift_initial(sc, params["ic_dx"], params["ic_dy"])
    if fam.faults:
        sc = dataclasses.replace(sc, faults=dataclasses.replace(
            sc.faults, enabled=True, faults=tuple(built.faults)))
    else:
        sc = override(sc, "faults.enabled", False, text=False)
    for key, value in built.sets.items():
        sc = override(sc, key, value, text=False)
    if controller in controller_names():  # a policy (not a controller) acts through the env,
        sc = override(sc, "controller", controller, text=False)  # the preset's law idle
    sc = apply_overrides(sc, list(overrides))
    sc = dataclasses.replace(sc, name=f"{fam.name}-{level}")
    depths = graph_depths(sc)
    faulty = built.faulty
    params["n_faulty"] = len(faulty) if fam.faults else 0
    params["depth"] = (max(depths[a] for a in faulty) if faulty and fam.faults
                       else max(depths.values()))
    if faulty and fam.faults:
        params["faulty"] = ";".join(str(a) for a in faulty)
    return params, sc


def make_run(family: Family | str, domain: str, level: str, seed: int, index: int,
             controller: str = PAPER, overrides: Sequence[str] = ()) -> SuiteRun:
    """Run ``index`` of a family: ``draw_scenario`` from the run's own generator
    (``run_rng``)."""
    fam = get_family(family) if isinstance(family, str) else family
    rng = run_rng(fam.name, domain, level, seed, index)
    params, sc = draw_scenario(fam, domain, level, rng, controller, overrides)
    sc = dataclasses.replace(sc, name=f"{fam.name}-{level}-{seed}-{index}")
    return SuiteRun(fam.name, domain, level, int(seed), int(index), controller, params, sc)
