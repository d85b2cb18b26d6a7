"""Controllers: the paper's estimator + Nussbaum laws, and baselines, in one registry.

``make_controller(scenario, graph, name=None)`` builds the controller registered under
``name`` (default: ``scenario.controller``) for the scenario's domain
(``ftf_mj.controllers.registry``). The registered names:

======================  =======================================================================
``paper``               alias: the law the scenario's domain declares (``Domain.law``)
``paper-formation``     Example A's finite-time estimator + Nussbaum formation law (agents)
``paper-taskspace``     Example B's task-space estimator + adaptive Nussbaum law (manipulators)
``paper-mixed``         one estimator over a team of both; each follower its kind's law (mixed)
``oracle``              the paper's estimator and law with the true fault inverted instead of
                        N(kappa) (agents, manipulators; privileged, ``controllers.oracle``)
``pd``                  PD + the leader estimator, nominal direction (agents, manipulators)
``consensus``           leader-following PD consensus, no estimator (agents, manipulators)
``nussbaum-consensus``  Nussbaum-gain consensus, no estimator, unknown direction (agents,
                        manipulators; compiled, ``controllers.nussbaum_consensus``)
======================  =======================================================================

The paper's laws register themselves, each with its compiled twin, in their own modules
(``formation``, ``taskspace`` with its builder in ``nominal``, ``mixed``;
``ftf_mj.controllers.compiled``), as do the ``oracle`` and the compiled baseline
``nussbaum-consensus``; the other baselines are registered here.
A new controller is one decorated builder (here, or in the user's own module)::

    from ftf_mj.controllers import register_controller
    from ftf_mj.domains.agents import AGENTS

    @register_controller("mine", domains=(AGENTS,))
    def _build(scenario, graph): return MyController(...)
"""

from __future__ import annotations

import numpy as np

from ftf_mj.controllers import formation, mixed, nominal, oracle  # noqa: F401 (registered)
from ftf_mj.controllers.base import Controller, Observation, State
from ftf_mj.controllers.baselines import FormationPD, TaskSpacePD
from ftf_mj.controllers.compiled import native_law_names, native_law_of, register_native_law
from ftf_mj.controllers.consensus import FormationConsensus, TaskSpaceConsensus
from ftf_mj.controllers.nominal import nominal_arm_model, nominal_arm_parameters
from ftf_mj.controllers.registry import (
    CONTROLLERS,
    PAPER,
    controller_names,
    describe_controllers,
    distinct_controllers,
    make_controller,
    register_controller,
    resolve_controller,
)
from ftf_mj.domains.agents import AGENTS
from ftf_mj.domains.manipulators import MANIPULATORS

# -- the paper's laws: registered, with their compiled twins, by their own modules ------------
# (formation, taskspace + nominal, mixed) and the oracle's (oracle)


# -- baselines ---------------------------------------------------------------------------------

_PD = "PD + estimator, assumes the nominal (positive, unit) direction"
_CONSENSUS = ("leader-following PD consensus on neighbours' measured states (no estimator, "
              "nominal control direction)")


@register_controller("pd", domains=(AGENTS,), description=_PD)
def _pd_formation(scenario, graph):
    return FormationPD(graph, scenario.estimator, np.asarray(scenario.plant.offsets))


@register_controller("pd", domains=(MANIPULATORS,), description=_PD)
def _pd_taskspace(scenario, graph):
    return TaskSpacePD(graph, scenario.estimator, *nominal_arm_model(scenario))


@register_controller("consensus", domains=(AGENTS,), description=_CONSENSUS)
def _consensus_formation(scenario, graph):
    return FormationConsensus(graph, np.asarray(scenario.plant.offsets))


@register_controller("consensus", domains=(MANIPULATORS,), description=_CONSENSUS)
def _consensus_taskspace(scenario, graph):
    return TaskSpaceConsensus(graph, *nominal_arm_model(scenario))


# nussbaum-consensus, a compiled baseline, registers itself in its own module (its gains per
# preset there); imported after the baselines above so that the registry lists it after them
from ftf_mj.controllers import nussbaum_consensus  # noqa: E402, F401 (registered)

__all__ = ["CONTROLLERS", "PAPER", "Controller", "Observation", "State", "controller_names",
           "describe_controllers", "distinct_controllers", "make_controller",
           "native_law_names", "native_law_of", "nominal_arm_model", "nominal_arm_parameters",
           "register_controller", "register_native_law", "resolve_controller"]
