"""The heterogeneous team's configuration: arms and point masses in one scenario.

A ``mixed`` scenario (``ftf_mj.domains.mixed``, docs/mixed.md) has ``N_ARMS`` Table I arms
(followers 1..N_ARMS, ``Scenario.arms``) followed by ``plant.agents.n`` point masses (followers
N_ARMS + 1..N). Each part of the scenario that differs between the two examples is a pair of
the examples' own dataclasses, so every value keeps the meaning it has there:

=============  ===============================  ===============================
part           arms (Example B)                 point masses (Example A)
=============  ===============================  ===============================
``plant``      ``ArmsPlant`` (friction, d_i)    ``AgentsPlant`` (f^T theta, d_i, Delta_i)
``gains``      ``TaskSpaceGains``               ``FormationGains``
``initial``    ``ArmsInitial``                  ``AgentsInitial``
coefficient    ``faults.coefficient``           ``plant.agents_coefficient``
=============  ===============================  ===============================

The leader (``reference``, a ``CircleConfig``), the estimator gains, the graph and the fault
profiles (``faults.faults``) are shared by the whole team. ``faults.coefficient.p`` (empty:
the paper's p_i = (-1)^i 0.1 i over the whole team, i = 1..N) is per follower of the team.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ftf_mj.config import (
    AgentsInitial,
    AgentsPlant,
    ArmsInitial,
    ArmsPlant,
    CircleConfig,
    CoefficientSpec,
    FaultConfig,
    FormationGains,
    Scenario,
    TaskSpaceGains,
)
from ftf_mj.errors import ConfigError
from ftf_mj.faults import paper_p

#: The arms of a mixed team (followers 1..N_ARMS; the point masses follow). Fixed because the
#: domain names its elements (``arm1/``..``arm3/``, ``agent1/``..) without the scenario.
N_ARMS = 3


@dataclass(frozen=True)
class MixedPlant:
    """The arms' plant terms (``arms``), the point masses' (``agents``, with their formation
    offsets Delta_i) and the point masses' control coefficient g_i (the arms' is
    ``faults.coefficient``)."""

    arms: ArmsPlant = field(default_factory=ArmsPlant)
    agents: AgentsPlant = field(default_factory=AgentsPlant)
    agents_coefficient: CoefficientSpec = field(
        default_factory=lambda: CoefficientSpec(kind="shifted_agents", offset=1.2))

    def __post_init__(self) -> None:
        for name, cls in (("arms", ArmsPlant), ("agents", AgentsPlant),
                          ("agents_coefficient", CoefficientSpec)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"MixedPlant.{name} must be a table of {cls.__name__} "
                                  f"fields, got {getattr(self, name)!r}")
        if self.agents_coefficient.kind == "paper_arms":
            raise ConfigError("MixedPlant.agents_coefficient: paper_arms is the arms' "
                              "coefficient (faults.coefficient); the point masses take none, "
                              "constant, paper_agents or shifted_agents")
        if self.agents_coefficient.p:
            raise ConfigError("MixedPlant.agents_coefficient.p must be empty: p_i of the whole "
                              "team is faults.coefficient.p")

    @property
    def n(self) -> int:
        """The point masses (the arms are ``Scenario.arms``)."""
        return self.agents.n


@dataclass(frozen=True)
class MixedGains:
    """Each kind's own law: Example B's task-space gains, Example A's formation gains."""

    taskspace: TaskSpaceGains
    formation: FormationGains

    def __post_init__(self) -> None:
        if not isinstance(self.taskspace, TaskSpaceGains) or not isinstance(
                self.formation, FormationGains):
            raise ConfigError("MixedGains needs taskspace (TaskSpaceGains) and formation "
                              "(FormationGains) tables")


@dataclass(frozen=True)
class MixedInitial:
    """Each kind's initial conditions (``agents.positions`` are the point masses' own)."""

    arms: ArmsInitial = field(default_factory=ArmsInitial)
    agents: AgentsInitial = field(default_factory=AgentsInitial)

    def __post_init__(self) -> None:
        if not isinstance(self.arms, ArmsInitial) or not isinstance(self.agents, AgentsInitial):
            raise ConfigError("MixedInitial needs arms (ArmsInitial) and agents "
                              "(AgentsInitial) tables")


def team_rows(scenario) -> tuple[range, range]:
    """(rows of the arms, rows of the point masses), 0-based follower indices."""
    n_arms = len(scenario.arms)
    return range(0, n_arms), range(n_arms, n_arms + scenario.plant.agents.n)


def check_team(scenario) -> None:
    """ConfigError unless ``scenario`` is a mixed team this domain can build."""
    for name, cls in (("plant", MixedPlant), ("gains", MixedGains), ("initial", MixedInitial),
                      ("reference", CircleConfig)):
        if not isinstance(getattr(scenario, name), cls):
            raise ConfigError(f"a mixed scenario needs {name} = {cls.__name__}, got "
                              f"{type(getattr(scenario, name)).__name__}")
    if len(scenario.arms) != N_ARMS:
        raise ConfigError(f"a mixed team has {N_ARMS} arms (Scenario.arms), got "
                          f"{len(scenario.arms)}")
    if scenario.plant.agents.n < 1:
        raise ConfigError("a mixed team needs at least one point mass (plant.agents.theta)")


def _split_specs(specs, prefix: str, other: str) -> tuple:
    """The fault specs restricted to the followers named ``prefix``k (``all`` stays)."""
    out = []
    for spec in specs:
        chosen = []
        for sel in spec.actuators:
            head = sel.split("/")[0]
            if sel == "all" or (head.startswith(prefix) and head[len(prefix):].isdigit()):
                chosen.append(sel)
            elif not (head.startswith(other) and head[len(other):].isdigit()):
                raise ConfigError(f"fault on actuator {sel!r}: a mixed team's followers are "
                                  f"{prefix}1.. and {other}1.. (or all)")
        if chosen:
            out.append(dataclasses.replace(spec, actuators=tuple(chosen)))
    return tuple(out)


def team_scenarios(scenario):
    """The two homogeneous scenarios of the team's kinds: (arms, point masses).

    Each carries its kind's plant, gains, initial conditions, coefficient g_i (with its
    slice of p_i) and the fault specs that select its followers; the shared leader, estimator
    gains and time stepping are the team's. They build each kind's law and compiled
    parameter section (``ftf_mj.native.mixed_scene``); the team's graph is not theirs.
    """
    check_team(scenario)
    arm_rows, agent_rows = team_rows(scenario)
    n = len(arm_rows) + len(agent_rows)
    coef = scenario.faults.coefficient
    p = coef.p or paper_p(n)
    if len(p) != n:
        raise ConfigError(f"faults.coefficient.p has {len(p)} entries but the team has {n} "
                          f"followers")
    if coef.kind not in ("none", "constant", "paper_arms"):
        raise ConfigError(f"faults.coefficient is the arms' g_i in a mixed team: none, constant "
                          f"or paper_arms, got {coef.kind!r} (the point masses': "
                          f"plant.agents_coefficient)")
    faults = scenario.faults
    arms = Scenario(
        name=f"{scenario.name}/arms", kind="manipulators", description=scenario.description,
        sim=scenario.sim, graph=scenario.graph,
        faults=FaultConfig(enabled=faults.enabled, coefficient=dataclasses.replace(
            coef, p=tuple(p[i] for i in arm_rows)),
            faults=_split_specs(faults.faults, "arm", "agent")),
        plant=scenario.plant.arms, reference=scenario.reference, estimator=scenario.estimator,
        gains=scenario.gains.taskspace, initial=scenario.initial.arms, arms=scenario.arms)
    agents = Scenario(
        name=f"{scenario.name}/agents", kind="agents", description=scenario.description,
        sim=scenario.sim, graph=scenario.graph,
        faults=FaultConfig(enabled=faults.enabled, coefficient=dataclasses.replace(
            scenario.plant.agents_coefficient, p=tuple(p[i] for i in agent_rows),
            offset=scenario.plant.agents_coefficient.offset),
            faults=_split_specs(faults.faults, "agent", "arm")),
        plant=scenario.plant.agents, reference=scenario.reference,
        estimator=scenario.estimator, gains=scenario.gains.formation,
        initial=scenario.initial.agents)
    return arms, agents


__all__ = ["N_ARMS", "MixedGains", "MixedInitial", "MixedPlant", "check_team",
           "team_rows", "team_scenarios"]
