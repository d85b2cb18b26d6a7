"""Controllers: the paper's estimator + Nussbaum laws, and baselines, in one registry.

``make_controller(scenario, graph, name=None)`` builds the controller registered under
``name`` (default: ``scenario.controller``) for the scenario's kind. Registering a new law is
one decorated builder function (dm_control ``suite`` style)::

    @register_controller("mine", kinds=("agents",))
    def _build(scenario, graph): return MyController(...)
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ftf_mj.controllers.base import Controller, Observation, State
from ftf_mj.errors import ConfigError

_BUILDERS: dict[str, dict[str, Callable]] = {}
_DESCRIPTIONS: dict[str, str] = {}


def register_controller(name: str, kinds: tuple[str, ...], description: str = ""):
    def deco(fn: Callable) -> Callable:
        for kind in kinds:
            _BUILDERS.setdefault(name, {})[kind] = fn
        doc = (fn.__doc__ or "").strip().splitlines()
        _DESCRIPTIONS.setdefault(name, description or (doc[0] if doc else name))
        return fn

    return deco


def controller_names(kind: str | None = None) -> list[str]:
    return [n for n, b in _BUILDERS.items() if kind is None or kind in b]


def describe_controllers() -> dict[str, str]:
    return dict(_DESCRIPTIONS)


def make_controller(scenario, graph, name: str | None = None) -> Controller:
    name = name or scenario.controller
    builders = _BUILDERS.get(name)
    if builders is None or scenario.kind not in builders:
        raise ConfigError(f"unknown controller {name!r} for {scenario.kind}; available: "
                          f"{', '.join(controller_names(scenario.kind))}")
    return builders[scenario.kind](scenario, graph)


# -- the paper's laws ----------------------------------------------------------------------------


@register_controller("paper", kinds=("agents",))
def _paper_agents(scenario, graph):
    """Feng & Hu: finite-time leader estimator + Nussbaum fault-tolerant controller."""
    from ftf_mj.controllers.formation import FormationController
    from ftf_mj.plant import regressor_agents

    init = scenario.initial
    xhat0 = None
    if init.estimate == "own":
        xhat0 = np.stack([np.asarray(init.positions, float) - np.asarray(scenario.plant.offsets),
                          np.asarray(init.velocities, float)], axis=-2)
    return FormationController(graph, scenario.estimator, scenario.gains,
                               np.asarray(scenario.plant.offsets), regressor_agents,
                               theta_hat0=init.theta_hat, eps_hat0=init.eps_hat,
                               kappa0=init.kappa, xhat0=xhat0)


def nominal_arm_parameters(scenario) -> tuple[np.ndarray, np.ndarray]:
    """Initial estimates (theta_hat(0), a_hat(0)): the Table I values scaled by the scenario's
    ``theta_hat_scale`` and ``a_hat_factors`` (or ``a_hat_scale``): a deliberately wrong prior."""
    from ftf_mj.dynamics import kinematic_params, link_lengths, theta_physical

    n = scenario.n_followers
    theta = theta_physical(scenario.arms) * scenario.initial.theta_hat_scale
    v = np.broadcast_to(np.asarray(scenario.plant.scale, float), (n, 2))
    factors = scenario.initial.a_hat_factors or (scenario.initial.a_hat_scale,) * 4
    a = kinematic_params(link_lengths(scenario.arms), v) * np.asarray(factors, float)
    return theta, a


@register_controller("paper", kinds=("manipulators",))
def _paper_arms(scenario, graph):
    from ftf_mj.controllers.taskspace import TaskSpaceController

    theta0, a0 = nominal_arm_parameters(scenario)
    return TaskSpaceController(graph, scenario.estimator, scenario.gains, theta_hat0=theta0,
                               a_hat0=a0, kappa0=scenario.initial.kappa,
                               eps_hat0=scenario.initial.eps_hat,
                               estimate_from_tip=scenario.initial.chi == "tip")


# -- baselines ---------------------------------------------------------------------------------


@register_controller("pd", kinds=("agents",),
                     description="PD + estimator, assumes the nominal (positive, unit) direction")
def _pd_agents(scenario, graph):
    from ftf_mj.controllers.baselines import FormationPD

    return FormationPD(graph, scenario.estimator, np.asarray(scenario.plant.offsets))


@register_controller("pd", kinds=("manipulators",),
                     description="PD + estimator, assumes the nominal (positive, unit) direction")
def _pd_arms(scenario, graph):
    from ftf_mj.controllers.baselines import TaskSpacePD
    from ftf_mj.dynamics import kinematic_params, link_lengths, theta_physical

    n = scenario.n_followers
    v = np.broadcast_to(np.asarray(scenario.plant.scale, float), (n, 2))
    return TaskSpacePD(graph, scenario.estimator, theta_physical(scenario.arms),
                       kinematic_params(link_lengths(scenario.arms), v))


__all__ = ["Controller", "Observation", "State", "make_controller", "register_controller",
           "controller_names", "describe_controllers", "nominal_arm_parameters"]
from ftf_mj.controllers import consensus as _consensus  # noqa: E402, F401  (registers "consensus")
