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

from dataclasses import dataclass, field

from ftf_mj.config import (
    AgentsInitial,
    AgentsPlant,
    ArmsInitial,
    ArmsPlant,
    CoefficientSpec,
    FormationGains,
    TaskSpaceGains,
)
from ftf_mj.errors import ConfigError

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
        for value, cls in ((self.arms, ArmsPlant), (self.agents, AgentsPlant),
                           (self.agents_coefficient, CoefficientSpec)):
            if not isinstance(value, cls):
                raise ConfigError(f"MixedPlant needs a table of {cls.__name__} fields, got "
                                  f"{value!r}")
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


__all__ = ["N_ARMS", "MixedGains", "MixedInitial", "MixedPlant", "team_rows"]
