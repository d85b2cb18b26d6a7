"""Registered controllers as policies acting through the environments' observations only.

A ``Policy`` maps the observation dictionary of ``ftf_mj/Formation-v0`` or
``ftf_mj/Manipulators-v0`` to an action; ``reset()`` starts a new episode. ``ControllerPolicy``
wraps any registered controller (the paper's estimator + Nussbaum law, the PD baseline, the
consensus baseline): it rebuilds the ``Observation`` the controller expects from the env
observation alone (own measurements, the pinned leader rows, the clock), builds the
communication graph from the observation's static ``adjacency``/``pinning`` fields, keeps the
controller's state itself and integrates it with explicit Euler over the env's control
period, exactly as ``ftf_mj.sim.loop.rollout`` does::

    u, dstate, _ = controller(obs_k, state_k)              # act(obs_k) returns u (as action)
    state_{k+1} = state_k + control_period * dstate       # applied at the next act()

With ``observation_dtype="float64"``, ``frame_skip=1``, ``clip_actions=False`` (or inputs inside
the bounds) and ``normalize_actions=False``, running the paper's policy through the env
reproduces ``rollout``'s trajectory bit for bit (``tests/test_envs.py``).

The controllers themselves are the registry's (``make_controller``); what a policy knows
beyond the observation is design-time knowledge only: the scenario's gains, formation offsets
and nominal model (exactly what the controller builders read), never the true faults or
parameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np

from ftf_mj.config import Scenario
from ftf_mj.controllers import consensus as _consensus  # noqa: F401  (registers "consensus")
from ftf_mj.controllers import make_controller
from ftf_mj.controllers.base import Observation, State
from ftf_mj.errors import ConfigError


class Policy(Protocol):
    """``act(obs) -> action`` for one env step; ``reset()`` before each episode."""

    def reset(self) -> None: ...

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray: ...


def observation_from_env(obs: Mapping[str, np.ndarray]) -> Observation:
    """The controller's ``Observation`` from an env observation dictionary (float64 copies).

    Uses only the fields a distributed law may read: time, own position/velocity (and q, qdot),
    the leader rows (zero where unpinned) and the pinning gains.
    """
    def f64(key):
        return np.array(obs[key], dtype=float)

    return Observation(t=float(np.asarray(obs["time"]).reshape(-1)[0]), position=f64("position"),
                       velocity=f64("velocity"), leader=f64("leader"), pinning=f64("pinning"),
                       q=f64("q") if "q" in obs else None,
                       qdot=f64("qdot") if "qdot" in obs else None)


class ControllerPolicy:
    """A registered controller as a ``Policy`` (keeps and integrates its own state).

    Args:
        scenario: the env's scenario (``env.unwrapped.scenario``): gains, offsets, nominal model.
        controller: registry name ("paper", "pd", "consensus", ...).
        control_period: seconds between two ``act`` calls (``env.unwrapped.control_period``);
            the controller state is integrated with this step. None = ``scenario.sim.dt``.
        action_scale: the env's ``action_bound`` when it normalises actions (the policy then
            returns u / action_scale), else None (the policy returns u).

    ``ControllerPolicy.for_env(env, name)`` reads all of these from an env. After ``act``,
    ``state`` is the controller state at the observation's time and ``signals`` its
    diagnostics (e.g. ``state["xhat"]``, the leader estimates). ``act`` raises
    ``ftf_mj.errors.Divergence`` when the law itself fails (e.g. the Nussbaum gain overflows).
    """

    def __init__(self, scenario: Scenario, controller: str = "paper", *,
                 control_period: float | None = None, action_scale: float | None = None):
        if not isinstance(scenario, Scenario):
            raise ConfigError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        self.scenario = scenario
        self.name = controller
        self.control_period = float(scenario.sim.dt if control_period is None
                                    else control_period)
        if not (np.isfinite(self.control_period) and self.control_period > 0):
            raise ConfigError(f"control_period must be positive, got {control_period!r}")
        if action_scale is not None and not (np.isfinite(action_scale) and action_scale > 0):
            raise ConfigError(f"action_scale must be positive or None, got {action_scale!r}")
        self.action_scale = action_scale
        make_controller(scenario, _placeholder_graph(scenario), controller)  # fail early
        self.reset()

    @classmethod
    def for_env(cls, env, controller: str | None = None) -> ControllerPolicy:
        """The policy for a (possibly wrapped) ``FormationTrackingEnv``: its scenario, control
        period and action scaling."""
        base = env.unwrapped
        kwargs = {"control_period": base.control_period,
                  "action_scale": base.action_bound if base.normalize_actions else None}
        fixed = getattr(cls, "CONTROLLER", None)
        if fixed is None:
            return cls(base.scenario, controller or "paper", **kwargs)
        if controller not in (None, fixed):
            raise ConfigError(f"{cls.__name__} runs {fixed!r}, not {controller!r}")
        return cls(base.scenario, **kwargs)

    def reset(self) -> None:
        self.controller = None
        self.graph = None
        self.state: State | None = None
        self.signals: State = {}
        self._dstate: State | None = None

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        o = observation_from_env(obs)
        if self.controller is None:  # first observation of the episode
            from ftf_mj.envs.gym_env import graph_from_observation

            self.graph = graph_from_observation(obs)
            self.controller = make_controller(self.scenario, self.graph, self.name)
            self.state = self.controller.initial_state(o)
        elif self._dstate is not None:  # explicit Euler, as rollout: after the step
            dt = self.control_period
            state = self.state
            for key, dv in self._dstate.items():
                state[key] = state[key] + dt * dv
        u, dstate, signals = self.controller(o, self.state)
        self._dstate = dstate
        self.signals = signals
        u = np.asarray(u, dtype=float)
        return u / self.action_scale if self.action_scale is not None else u


def _placeholder_graph(scenario: Scenario):
    """The scenario's own graph, only to check that the controller can be built."""
    from ftf_mj.graph import build_graph

    return build_graph(scenario.graph, scenario.n_followers, scenario.sim.seed)


class PaperPolicy(ControllerPolicy):
    """Feng & Hu's distributed estimator + fault-tolerant Nussbaum law as a policy."""

    CONTROLLER = "paper"

    def __init__(self, scenario: Scenario, **kwargs):
        super().__init__(scenario, self.CONTROLLER, **kwargs)


class PDPolicy(ControllerPolicy):
    """The PD + estimator baseline (nominal control direction) as a policy."""

    CONTROLLER = "pd"

    def __init__(self, scenario: Scenario, **kwargs):
        super().__init__(scenario, self.CONTROLLER, **kwargs)


class ConsensusPolicy(ControllerPolicy):
    """The leader-following PD consensus baseline (no estimator) as a policy."""

    CONTROLLER = "consensus"

    def __init__(self, scenario: Scenario, **kwargs):
        super().__init__(scenario, self.CONTROLLER, **kwargs)


__all__ = ["ConsensusPolicy", "ControllerPolicy", "PDPolicy", "PaperPolicy", "Policy",
           "observation_from_env"]
