"""The design-time nominal arm model: what the builders start the laws' estimates from.

The task-space law (``ftf_mj.controllers.taskspace``) never sees the arms' true parameters;
its builder gives it a deliberately wrong prior, the Table I values scaled by the scenario's
``initial`` factors (``nominal_arm_parameters``), and the baselines the unscaled nominal model
(``nominal_arm_model``). ``paper_taskspace`` is the registry's builder of ``paper-taskspace``
(whose compiled twin ``taskspace.PAPER_TASKSPACE`` declares).
"""

from __future__ import annotations

import numpy as np

from ftf_mj.controllers.registry import register_controller
from ftf_mj.controllers.taskspace import PAPER_TASKSPACE, TaskSpaceController
from ftf_mj.dynamics import kinematic_params, link_lengths, theta_physical


def nominal_arm_parameters(scenario) -> tuple[np.ndarray, np.ndarray]:
    """Initial estimates (theta_hat(0), a_hat(0)): the Table I values scaled by the scenario's
    ``theta_hat_scale`` and ``a_hat_factors`` (or ``a_hat_scale``): a deliberately wrong prior."""
    n = scenario.n_followers
    theta = theta_physical(scenario.arms) * scenario.initial.theta_hat_scale
    v = np.broadcast_to(np.asarray(scenario.plant.scale, float), (n, 2))
    factors = scenario.initial.a_hat_factors or (scenario.initial.a_hat_scale,) * 4
    a = kinematic_params(link_lengths(scenario.arms), v) * np.asarray(factors, float)
    return theta, a


def nominal_arm_model(scenario) -> tuple[np.ndarray, np.ndarray]:
    """(theta, a): the Table I gravity and kinematic parameters, unscaled (the baselines'
    model-based prior)."""
    n = scenario.n_followers
    v = np.broadcast_to(np.asarray(scenario.plant.scale, float), (n, 2))
    return theta_physical(scenario.arms), kinematic_params(link_lengths(scenario.arms), v)


@register_controller(PAPER_TASKSPACE.name, domains=(PAPER_TASKSPACE.domain,))
def paper_taskspace(scenario, graph) -> TaskSpaceController:
    """Feng & Hu, Example B: task-space estimator + adaptive Nussbaum fault-tolerant law."""
    theta0, a0 = nominal_arm_parameters(scenario)
    return TaskSpaceController(graph, scenario.estimator, scenario.gains, theta_hat0=theta0,
                               a_hat0=a0, kappa0=scenario.initial.kappa,
                               eps_hat0=scenario.initial.eps_hat,
                               estimate_from_tip=scenario.initial.chi == "tip")


__all__ = ["nominal_arm_model", "nominal_arm_parameters", "paper_taskspace"]
