"""What a v1 task needs of its domain beyond ``ftf_mj.domains.Domain``.

The envs ask the scenario's domain (``ftf_mj.domains.domain_of``) for everything it has:
element prefix, inputs and units, whether the output differs from the joints
(``joint_observation``: the arms' task-space tip), the metric window, the formation offsets.
The task-level numbers below (action bound, episode length, reward scale, success tolerance,
reset noise) have no Domain field yet; they live here, one row per domain, keyed on the
domain's ``name`` and looked up with ``task_defaults(domain)``. A domain without a row is a
clear ``ConfigError``, never a silent default.
"""

from __future__ import annotations

from dataclasses import dataclass

from ftf_mj.domains import Domain
from ftf_mj.domains.agents import AGENTS
from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.errors import ConfigError


@dataclass(frozen=True)
class TaskDefaults:
    """The v1 task of one domain (``FtfEnvBase``, Arguments: the ``None`` defaults)."""

    action_bound: float  # b of the action Box, input units (N, N m)
    duration: float  # episode length, s
    tracking_scale: float  # s of the bounded reward's tracking term (m, task-space units)
    success_tolerance: float  # final-window RMS error below which an episode succeeds
    position_noise: float  # +- added to each initial joint coordinate (m or rad)
    velocity_noise: float  # +- added to each initial joint velocity (m/s or rad/s)
    avoid_singular: bool  # redraw q(0) until |sin q_2| > 0.05 (a two-link arm's elbow)
    offset_field: bool  # the dict observation carries the formation offsets Delta_i


#: The paper's Nussbaum law commands thousands of units in its transients because |g_i| can
#: be as small as 0.02 (p_i = 0.1, cos t + 1.2 = 0.2), so the bounds leave it room.
_TASKS = {
    AGENTS.name: TaskDefaults(action_bound=1000.0, duration=5.0, tracking_scale=1.0,
                              success_tolerance=0.25, position_noise=0.5, velocity_noise=0.2,
                              avoid_singular=False, offset_field=True),
    MANIPULATORS.name: TaskDefaults(action_bound=5000.0, duration=3.0, tracking_scale=0.1,
                                    success_tolerance=0.05, position_noise=0.15,
                                    velocity_noise=0.1, avoid_singular=True,
                                    offset_field=False),
}


def task_defaults(domain: Domain) -> TaskDefaults:
    """The v1 task numbers of ``domain``."""
    try:
        return _TASKS[domain.name]
    except KeyError:
        raise ConfigError(f"domain {domain.name!r} has no v1 task defaults (ftf_mj.envs.tasks); "
                          f"domains with tasks: {', '.join(_TASKS)}") from None


def agent_names(domain: Domain, n: int) -> list[str]:
    """PettingZoo agent names of the N followers: ``agent_1`` .. or ``arm_1`` .. (the paper's
    followers 1..N, named by the domain's element prefix)."""
    return [f"{domain.prefix}_{i}" for i in range(1, n + 1)]


#: The per-domain dictionaries of earlier versions, derived from the rows above.
ACTION_BOUND = {name: t.action_bound for name, t in _TASKS.items()}
TASK_DEFAULTS = {name: {"duration": t.duration, "tracking_scale": t.tracking_scale,
                        "success_tolerance": t.success_tolerance} for name, t in _TASKS.items()}

__all__ = ["ACTION_BOUND", "TASK_DEFAULTS", "TaskDefaults", "agent_names", "task_defaults"]
