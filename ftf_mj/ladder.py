"""The ladder: five rungs of one task per domain, from the nominal plant to communication faults.

The benchmark's ranking task (``docs/ladder.md``). Each rung is a seeded scenario family of
``ftf_mj.families`` (``L0`` .. ``L4``; the suite runs them like any family) and a Gymnasium
task per domain (``ftf_mj/Formation-L<k>-v2``, ``ftf_mj/Manipulators-L<k>-v2``,
``ftf_mj.envs.ladder_env``). The rungs are cumulative:

====  ===================  ==========================================  ========================
rung  name                 what the episode adds                       what climbing it takes
====  ===================  ==========================================  ========================
L0    nominal              no actuator fault; every g_i > 0             track a moving leader
                                                                        over a digraph
L1    degraded             loss of effectiveness and float faults       robustness to a weaker,
                           from a random onset (g_i > 0)                biased actuator
L2    unknown direction    L1 + the sign of each follower's g_i drawn   find each follower's
                           per episode (fixed within it)                control direction
L3    direction flips      L2 + a sign reversal of 1-3 followers        find it again
                           mid-episode
L4    communication        L2 + switching topologies and link losses    estimate the leader
                                                                        over a faulty graph
====  ===================  ==========================================  ========================

Every episode (both domains, T = 10 s) draws, in this order (U uniform, U{a..b} integers,
+-U a magnitude with a fair sign):

===============  ========================================  ===================================
parameter        distribution                              rungs
===============  ========================================  ===================================
ic_dx, ic_dy     U(-s, s), s = the domain's medium shift    all (Example A 0.5 m, B 0.05 m)
p1 .. p6         U(0.5, 1) (L0, L1) | +-U(0.5, 1) (L2-L4)   all: g_i = p_i (cos t + 2)
loss_n, _phi,    U{1..3} followers, phi U(0.5, 0.9),        L1-L4
loss_onset       onset U(1, 4) s
float_n, _psi,   U{1..3} followers, psi = float_sign x      L1-L4 (unit: 1 N | 4 N m,
float_sign,      float_psi x unit, float_psi U(0.5, 2),     ``LadderTask.float_unit``)
float_onset      onset U(1, 4) s
flip_n, flip_t   U{1..3} followers reverse at U(3, 5) s     L3
graph_seed,      a random spanning tree rooted at the       L4
extra_edges,     leader + U{1..3} follower edges, then a
dwell_min/max,   new such graph every U(2, 4) s; in every
drop_duration    interval one of its tree edges drops for
                 drop_duration U(0.2, 1) s from its middle
===============  ========================================  ===================================

Which followers a fault targets is drawn from the same generator (``ftf_mj.families``
conventions). The task numbers every rung of a domain shares (preset, control period,
success test, reward scale, action and observation scales) are ``TASKS``; the presets
``agents-ladder`` and ``manipulators-ladder`` (``ftf_mj.scenarios``) hold the plant and the
paper's law's gains, chosen by measurement (``docs/ladder.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ftf_mj.distributions import Const, Integers, Sign, Signed, Uniform
from ftf_mj.domains import Domain
from ftf_mj.domains.agents import AGENTS
from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.errors import ConfigError
from ftf_mj.families import (
    N_FOLLOWERS,
    SEED_MAX,
    Draw,
    Family,
    _agents,
    _levels,
    _random_tree,
    register,
)
from ftf_mj.faults import FaultSpec

DURATION = 10.0  # s, every rung's episode
RUNGS = ("L0", "L1", "L2", "L3", "L4")
RUNG_NAMES = ("nominal", "degraded", "unknown direction", "direction flips",
              "communication faults")


@dataclass(frozen=True)
class LadderTask:
    """What every rung of one domain shares (the env's defaults, the suite's success test)."""

    preset: str  # the scenario preset (ftf_mj.scenarios) the rungs draw on
    control_period: float  # s between two env steps (frame_skip = control_period / dt)
    success_window: float  # s at the episode's end over which the RMS error is taken
    tolerance: float  # RMS error (every follower) below which an episode succeeds
    tracking_scale: float  # s of the reward's tracking term s / (s + e_i)
    action_bound: float  # b: the designed input u = b * action (input units)
    position_scale: float  # observation scale of positions (m)
    velocity_scale: float  # observation scale of velocities (m/s)
    joint_velocity_scale: float  # observation scale of joint velocities (rad/s; arms)
    float_unit: float  # psi of the float fault = float_sign x float_psi x float_unit


#: One row per domain (``docs/ladder.md`` justifies every number).
TASKS = {
    AGENTS.name: LadderTask(preset="agents-ladder", control_period=0.01, success_window=2.0,
                            tolerance=0.1, tracking_scale=0.5, action_bound=20.0,
                            position_scale=1.0, velocity_scale=1.0, joint_velocity_scale=1.0,
                            float_unit=1.0),
    MANIPULATORS.name: LadderTask(preset="manipulators-ladder", control_period=0.01,
                                  success_window=2.0, tolerance=0.04, tracking_scale=0.05,
                                  action_bound=200.0, position_scale=0.1, velocity_scale=0.3,
                                  joint_velocity_scale=2.0, float_unit=4.0),
}


def task_of(domain: Domain | str) -> LadderTask:
    """The ladder task of a domain (a ``ConfigError`` for a domain without one)."""
    name = domain if isinstance(domain, str) else domain.name
    try:
        return TASKS[name]
    except KeyError:
        raise ConfigError(f"domain {name!r} has no ladder task; ladder domains: "
                          f"{', '.join(TASKS)}") from None


def _coefficients(signed: bool) -> dict:
    return {f"p{i}": Signed(0.5, 1.0, signed=signed) for i in range(1, N_FOLLOWERS + 1)}


_FAULTS = {"loss_n": Integers(1, 3), "loss_phi": Uniform(0.5, 0.9), "loss_onset": Uniform(1, 4),
           "float_n": Integers(1, 3), "float_psi": Uniform(0.5, 2.0), "float_sign": Sign(),
           "float_onset": Uniform(1, 4)}
_FLIPS = {"flip_n": Integers(1, 3), "flip_t": Uniform(3, 5)}
_COMM = {"graph_seed": Integers(0, SEED_MAX), "extra_edges": Integers(1, 3),
         "dwell_min": Const(2.0), "dwell_max": Const(4.0)}
#: each interval's dropped edge is out for U(DROP) s
DROP = (0.2, 1.0)


def _coefficient_sets(params) -> dict:
    return {"faults.coefficient.p": tuple(float(params[f"p{i}"])
                                          for i in range(1, N_FOLLOWERS + 1))}


def _actuator_faults(params, rng, domain: Domain) -> tuple[list[FaultSpec], list[int]]:
    loss = _agents(rng, params["loss_n"])
    floats = _agents(rng, params["float_n"])
    psi = params["float_sign"] * params["float_psi"] * TASKS[domain.name].float_unit
    faults = [FaultSpec(kind="step", actuators=tuple(domain.follower(a - 1) for a in loss),
                        start=params["loss_onset"], gain=params["loss_phi"]),
              FaultSpec(kind="step", actuators=tuple(domain.follower(a - 1) for a in floats),
                        start=params["float_onset"], bias=psi)]
    return faults, sorted(set(loss) | set(floats))


def _build_l0(params, rng, domain) -> Draw:
    return Draw(sets=_coefficient_sets(params))


def _build_degraded(params, rng, domain) -> Draw:
    faults, faulty = _actuator_faults(params, rng, domain)
    return Draw(faults=faults, sets=_coefficient_sets(params), faulty=faulty)


def _build_flips(params, rng, domain) -> Draw:
    draw = _build_degraded(params, rng, domain)
    flipped = _agents(rng, params["flip_n"])
    draw.faults.append(FaultSpec(kind="sign_reversal", start=params["flip_t"],
                                 actuators=tuple(domain.follower(a - 1) for a in flipped)))
    draw.faulty = sorted(set(draw.faulty) | set(flipped))
    return draw


def _build_comm(params, rng, domain) -> Draw:
    """L2's faults on a random graph whose topology switches every U(dwell) s; in each
    interval one of the new graph's spanning-tree edges drops from the interval's middle."""
    draw = _build_degraded(params, rng, domain)
    lo, hi = params["dwell_min"], params["dwell_max"]
    faults = []
    t = float(rng.uniform(lo, hi))
    while t < DURATION:
        dwell = float(rng.uniform(lo, hi))
        edges = _random_tree(rng, N_FOLLOWERS, int(rng.integers(1, 4)))
        faults.append({"kind": "switch", "start": t, "end": t + dwell,
                       "edges": [list(e) for e in edges]})
        tree = edges[:N_FOLLOWERS]  # a random recursive tree's edges come first
        edge = tree[int(rng.integers(len(tree)))]
        start = t + dwell / 2
        faults.append({"kind": "link_loss", "edge": list(edge[:2]), "start": start,
                       "end": start + float(rng.uniform(*DROP))})
        t += dwell
    draw.sets.update({"graph.preset": "random", "graph.extra_edges": int(params["extra_edges"]),
                      "sim.seed": int(params["graph_seed"]), "graph.faults": tuple(faults)})
    return draw


def _rung(name: str, summary: str, levels: dict, build, faults: bool) -> Family:
    return Family(name, summary, _levels(levels), build, duration=DURATION, faults=faults,
                  presets=tuple((d, t.preset) for d, t in TASKS.items()), domains=tuple(TASKS),
                  success_window=TASKS[AGENTS.name].success_window,
                  tolerances=tuple((d, t.tolerance) for d, t in TASKS.items()))


FAMILIES = {
    "L0": _rung("L0", "ladder L0 nominal: no actuator fault, every g_i > 0",
                _coefficients(False), _build_l0, faults=False),
    "L1": _rung("L1", "ladder L1 degraded: loss of effectiveness and float faults, g_i > 0",
                {**_coefficients(False), **_FAULTS}, _build_degraded, faults=True),
    "L2": _rung("L2", "ladder L2 unknown direction: L1 + the sign of each g_i drawn",
                {**_coefficients(True), **_FAULTS}, _build_degraded, faults=True),
    "L3": _rung("L3", "ladder L3 direction flips: L2 + 1-3 sign reversals mid-episode",
                {**_coefficients(True), **_FAULTS, **_FLIPS}, _build_flips, faults=True),
    "L4": _rung("L4", "ladder L4 communication faults: L2 on switching topologies with link "
                      "losses", {**_coefficients(True), **_FAULTS, **_COMM}, _build_comm,
                faults=True),
}
for _family in FAMILIES.values():
    register(_family)


def rung_index(rung: str | int) -> int:
    """0..4 of ``"L2"``, ``2`` or ``"2"`` (a ``ConfigError`` otherwise)."""
    text = str(rung).upper().removeprefix("L")
    if not text.isdigit() or not 0 <= int(text) < len(RUNGS):
        raise ConfigError(f"unknown ladder rung {rung!r}; rungs: {', '.join(RUNGS)}")
    return int(text)


__all__ = ["DURATION", "FAMILIES", "RUNGS", "RUNG_NAMES", "TASKS", "LadderTask", "rung_index",
           "task_of"]
