"""Registered controllers as policies of the envs (``ftf_mj/Formation-v1`` ... ).

A ``Policy`` maps an env observation to an action; ``reset()`` starts a new episode.

* ``PaperPolicy``: Feng & Hu's estimator + Nussbaum fault-tolerant law is a continuous-time
  law; as a policy it is the **model-based reference**, not a 100 Hz policy: it needs the env
  made with ``controller="paper"`` (``PaperPolicy.env_kwargs``), where the law runs compiled
  inside the physics at every integrator stage and the env ignores the action
  (``act`` returns zeros). ``PaperPolicy.make_env(env_id)`` builds that env. ``NativePolicy``
  does the same for any compiled law by its registry name (the oracle, a user's own).
* ``ControllerPolicy`` wraps any registered controller sampled once per control period (the
  PD baseline, the consensus baseline, a user's own, or the paper's law sampled, which needs
  a fine control period). It rebuilds the ``Observation`` the controller expects from the
  env's dictionary observation alone (own measurements, the pinned leader rows, the clock;
  with the default flat observation it reads ``env.dict_observation()``, the same
  distributed information in graph shape), builds the communication graph from its static
  ``adjacency``/``pinning`` fields, keeps the controller's state and integrates it with
  explicit Euler over the control period, in the loop ``ftf_mj.sim.loop.rollout`` runs
  (``ftf_mj.sim.sampled.Sampled``)::

    u, dstate, _ = controller(obs_k, state_k)              # act(obs_k) returns u (as action)
    state_{k+1} = state_k + control_period * dstate       # applied at the next act()

  With ``observation="dict"``, ``observation_dtype="float64"``, ``frame_skip=1``,
  ``clip_actions=False`` and ``normalize_actions=False``, running the paper's law this way
  reproduces ``rollout``'s sampled trajectory bit for bit (``tests/test_envs.py``).
* ``ZeroPolicy`` (u = 0) and ``RandomPolicy`` (uniform in the action Box, seeded).

What a policy knows beyond the observation is design-time knowledge only: the scenario's
gains, formation offsets and nominal model (what the controller builders read), never the
true faults or parameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import gymnasium as gym
import numpy as np

from ftf_mj.config import Scenario
from ftf_mj.controllers import make_controller
from ftf_mj.controllers.base import Observation, State
from ftf_mj.envs.observation import graph_from_observation
from ftf_mj.errors import ConfigError
from ftf_mj.graph import build_graph
from ftf_mj.sim.sampled import Sampled


class Policy(Protocol):
    """``act(obs) -> action`` for one env step; ``reset()`` before each episode."""

    def reset(self) -> None: ...

    def act(self, obs) -> np.ndarray: ...


def _dict_obs(obs, env):
    """The dictionary observation: ``obs`` itself, or the bound env's."""
    if isinstance(obs, Mapping):
        return obs
    if env is None:
        raise ConfigError("a flat observation carries no absolute states; make the policy "
                          "with Policy.for_env(env) (it then reads env.dict_observation()) or "
                          "the env with observation='dict'")
    return env.dict_observation()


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
                 control_period: float | None = None, action_scale: float | None = None,
                 env=None):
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
        self.env = env
        make_controller(scenario, _placeholder_graph(scenario), controller)  # fail early
        self.reset()

    @classmethod
    def for_env(cls, env, controller: str | None = None) -> ControllerPolicy:
        """The policy for a (possibly wrapped) ``FormationTrackingEnv``: its scenario, control
        period and action scaling."""
        base = env.unwrapped
        kwargs = {"control_period": base.control_period,
                  "action_scale": base.action_bound if base.normalize_actions else None,
                  "env": base}
        fixed = getattr(cls, "CONTROLLER", None)
        if fixed is None:
            return cls(base.scenario, controller or "paper", **kwargs)
        if controller not in (None, fixed):
            raise ConfigError(f"{cls.__name__} runs {fixed!r}, not {controller!r}")
        return cls(base.scenario, **kwargs)

    def reset(self) -> None:
        self.controller = None
        self.graph = None
        self._sampled: Sampled | None = None
        self.state: State | None = None
        self.signals: State = {}

    def act(self, obs) -> np.ndarray:
        obs = _dict_obs(obs, self.env)
        o = observation_from_env(obs)
        if self._sampled is None:  # first observation of the episode
            self.graph = graph_from_observation(obs)
            self.controller = make_controller(self.scenario, self.graph, self.name)
            self._sampled = Sampled(self.controller)
            self._sampled.start(o)
        else:  # the control period since the last act (rollout's loop: after the step)
            self._sampled.advance(self.control_period)
        u = np.asarray(self._sampled(o), dtype=float)
        self.state, self.signals = self._sampled.state, self._sampled.signals
        return u / self.action_scale if self.action_scale is not None else u


def _placeholder_graph(scenario: Scenario):
    """The scenario's own graph, only to check that the controller can be built."""
    return build_graph(scenario.graph, scenario.n_followers, scenario.sim.seed)


class NativePolicy:
    """A compiled law (``ftf_mj.controllers.compiled``) as the model-based reference: it runs
    inside the physics of an env made with ``controller=NAME`` (``env_kwargs(NAME)``); ``act``
    returns the zero action, which that env ignores. Not a 100 Hz policy (the law is
    continuous-time). ``NativePolicy.factory("oracle")`` is a leaderboard factory::

        register_policy("oracle", NativePolicy.factory("oracle"),
                        env_kwargs=NativePolicy.env_kwargs_for("oracle"))
    """

    CONTROLLER: str | None = None  # a subclass's fixed law (PaperPolicy: "paper")

    def __init__(self, env=None, controller: str | None = None):
        self.controller = controller or self.CONTROLLER
        if self.controller is None:
            raise ConfigError("NativePolicy needs the registry name of a compiled law")
        self.env = env
        if env is not None and getattr(env.unwrapped, "controller", None) != self.controller:
            raise ConfigError(f"{type(self).__name__} needs an env made with controller="
                              f"{self.controller!r} (the law runs inside the physics): "
                              f"gym.make(env_id, controller={self.controller!r}) or "
                              f"{type(self).__name__}.make_env(env_id)")
        self._shape = None if env is None else env.action_space.shape

    @staticmethod
    def env_kwargs_for(controller: str) -> dict:
        """The env kwargs that make the law run inside the physics."""
        return {"controller": controller}

    @classmethod
    def factory(cls, controller: str):
        """``env -> NativePolicy(env, controller)`` (a leaderboard factory)."""
        return lambda env: cls(env, controller)

    @classmethod
    def for_env(cls, env) -> NativePolicy:
        return cls(env)

    @classmethod
    def make_env(cls, env_id: str, controller: str | None = None, **kwargs):
        """``gym.make(env_id, controller=..., **kwargs)``."""
        return gym.make(env_id, **{**cls.env_kwargs_for(controller or cls.CONTROLLER), **kwargs})

    def reset(self) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        if self._shape is None:
            raise ConfigError(f"make {type(self).__name__} with .for_env(env)")
        return np.zeros(self._shape, dtype=np.float32)


class PaperPolicy(NativePolicy):
    """Feng & Hu's law as the model-based reference: ``NativePolicy`` of ``controller="paper"``
    (``env_kwargs``)."""

    CONTROLLER = "paper"
    env_kwargs = {"controller": "paper"}


class OraclePolicy(NativePolicy):
    """The oracle (``ftf_mj.controllers.oracle``: the paper's structure with the true fault
    known) running compiled inside the physics: the upper reference of the score."""

    CONTROLLER = "oracle"
    env_kwargs = {"controller": "oracle"}


class SampledPaperPolicy(ControllerPolicy):
    """The paper's law (the numpy reference) sampled once per control period: exact only
    for fine periods (it needs dt <= 2e-4 on the arms); at the tasks' 10 ms it may diverge."""

    CONTROLLER = "paper"

    def __init__(self, scenario: Scenario, **kwargs):
        super().__init__(scenario, self.CONTROLLER, **kwargs)


class ZeroPolicy:
    """u = 0: the floor any controller must beat."""

    def __init__(self, env):
        self._shape = env.action_space.shape

    @classmethod
    def for_env(cls, env) -> ZeroPolicy:
        return cls(env)

    def reset(self) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        return np.zeros(self._shape, dtype=np.float32)


class RandomPolicy:
    """Uniform in the action Box, from its own generator (``seed``; reseeded by
    ``reset(seed)``)."""

    def __init__(self, env, seed: int | None = 0):
        self.space = env.action_space
        self.seed = seed
        self.reset(seed)

    @classmethod
    def for_env(cls, env, seed: int | None = 0) -> RandomPolicy:
        return cls(env, seed)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(self.seed if seed is None else seed)

    def act(self, obs) -> np.ndarray:
        lo, hi = self.space.low, self.space.high
        return self.rng.uniform(lo, hi).astype(self.space.dtype)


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


__all__ = ["ConsensusPolicy", "ControllerPolicy", "NativePolicy", "OraclePolicy", "PDPolicy",
           "PaperPolicy", "Policy", "RandomPolicy", "SampledPaperPolicy", "ZeroPolicy",
           "observation_from_env"]
