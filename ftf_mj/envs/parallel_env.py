"""PettingZoo ParallelEnv face: one agent per follower, on the same core as the Gymnasium env.

``parallel_env(scenario, **kwargs)`` (a preset name) wraps the v1 Gymnasium env of that
scenario (every keyword argument of ``FtfEnvBase`` is accepted and validated there; ``max_cycles``
sets the episode length in env steps, PettingZoo's convention). Agents are ``agent_1`` ..
``agent_N`` (point masses) or ``arm_1`` .. ``arm_N`` (arms), the paper's followers 1..N; all
of them act at every step, and they share one team reward (a ladder task with
``agent_rewards=True``: each agent its own term of the team's mean, ``LadderEnv``, Reward).
The modules ``ftf_mj.envs.formation_v1`` and ``ftf_mj.envs.manipulators_v1`` follow
PettingZoo's layout (``env()``, ``raw_env()``, ``parallel_env()``).

Per agent, with the default ``observation="flat"``: ``Box(-100, 100, (F,), float32)``, the
agent's row of the Gymnasium env's flat observation (``FormationTrackingEnv``, Observation
Space). With ``observation="dict"`` a ``Dict`` of ``Box`` es of ``observation_dtype``:
``time`` (1,), ``position``/``velocity`` (2,), arms also ``q``/``qdot`` (2,), ``leader``
(2, 2) (zero unless pinned), ``leader_mask`` (1,), ``neighbour_position``/
``neighbour_velocity`` (N, 2) (row j = follower j + 1's broadcast if this agent hears it, else
0), ``adjacency`` (N,) (own row a_i.), ``pinning`` (1,) (a_i0), agents also ``offset`` (2,):
exactly row i of the Gymnasium observation (``agent_view``). Action per agent: ``Box(-b, b,
(2,), float32)`` (or [-1, 1] with ``normalize_actions``), the follower's designed input.

``state()`` is the true global state (privileged, for centralised critics): positions,
velocities, arms also q and qdot, of all followers, the leader state (2, 2) and the time, as
one float32 vector. ``infos[agent]`` holds the agent's own tracking/velocity error and true
fault state (gain, bias, sign of its two actuators) plus the team's reward terms.

Reset options are those of the Gymnasium env; unknown option keys are reported with a
``UserWarning`` and ignored (PettingZoo's ``parallel_api_test`` passes a dummy option).
``render_mode="rgb_array"`` gives frames; ``"human"`` is accepted (PettingZoo's
``render_test`` builds it) but not advertised in ``metadata``: it opens MuJoCo's viewer at
the first ``render()``, which needs a display. ``step`` after the episode's end or after
``close()`` raises ``RuntimeError``.
"""

from __future__ import annotations

import functools
import warnings
from typing import ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ftf_mj.domains.agents import AGENTS
from ftf_mj.envs.episodes import RESET_OPTIONS, real_array
from ftf_mj.envs.gym_env import FtfEnvBase, make_env
from ftf_mj.envs.observation import agent_view
from ftf_mj.errors import ConfigError

_TEAM_INFO = ("reward_tracking", "reward_effort", "reward_velocity", "reward_control",
              "reward_divergence", "divergence", "time", "metrics")


class FtfParallelEnv(ParallelEnv):
    """The followers of a scenario as PettingZoo parallel agents (see the module docstring)."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "name": "ftf_mj_v1",
                                "is_parallelizable": True}

    def __init__(self, scenario: str | None = None, *, task: str | None = None,
                 max_cycles: int | None = None, render_mode: str | None = None,
                 agent_rewards: bool = False, **kwargs):
        self._own_rewards = bool(agent_rewards)
        if task is not None:  # a registered id: its class and registered kwargs
            if scenario is not None:
                kwargs["scenario"] = scenario
            self._init_task(task, max_cycles, render_mode, kwargs)
            return
        scenario = AGENTS.name if scenario is None else scenario
        if max_cycles is not None:
            if not isinstance(max_cycles, int) or isinstance(max_cycles, bool) or max_cycles < 1:
                raise ConfigError(f"max_cycles must be an integer >= 1, got {max_cycles!r}")
            if "duration" in kwargs:
                raise ConfigError("give either max_cycles= or duration=, not both")
            dt = kwargs.get("dt", 0.001)
            probe = make_env(scenario, **kwargs) if dt is None else None
            period = probe.control_period if probe is not None else dt * kwargs.get(
                "frame_skip", 10)
            kwargs["duration"] = max_cycles * period
        if render_mode not in (None, "rgb_array", "human"):
            raise ConfigError(f"render_mode must be None, 'rgb_array' or 'human', got "
                              f"{render_mode!r}")
        self._init_env(make_env(scenario, render_mode="rgb_array" if render_mode else None,
                                **kwargs), render_mode)

    def _init_task(self, task: str, max_cycles: int | None, render_mode: str | None,
                   kwargs: dict) -> None:
        if render_mode not in (None, "rgb_array", "human"):
            raise ConfigError(f"render_mode must be None, 'rgb_array' or 'human', got "
                              f"{render_mode!r}")
        kwargs = {**kwargs, "render_mode": "rgb_array" if render_mode else None}
        env = make_task_env(task, **kwargs)
        if max_cycles is not None:
            if not isinstance(max_cycles, int) or isinstance(max_cycles, bool) or max_cycles < 1:
                raise ConfigError(f"max_cycles must be an integer >= 1, got {max_cycles!r}")
            if "duration" in kwargs:
                raise ConfigError("give either max_cycles= or duration=, not both")
            env = make_task_env(task, **{**kwargs, "duration": max_cycles * env.control_period})
        self._init_env(env, render_mode)

    def _init_env(self, env: FtfEnvBase, render_mode: str | None) -> None:
        self.env: FtfEnvBase = env
        if self._own_rewards and getattr(env, "reward_mode", None) != "ratio":
            raise ConfigError("agent_rewards=True needs a ladder task with its ratio reward "
                              "(ftf_mj/<Domain>-L<k>-v2), whose team reward is the mean of "
                              "the followers' terms")
        self.render_mode = render_mode
        self.max_cycles = self.env.episode_steps
        self._viewer = None
        self._flat = self.env.observation_mode == "flat"
        self.possible_agents = list(self.env.possible_agent_names)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        shapes = self.env.observation_shapes()
        n, dtype = self.env.n_agents, self.env.dtype
        per_agent = {}
        for key, shape in shapes.items():
            if key == "time":
                per_agent[key] = shape
            elif key in ("pinning", "leader_mask"):
                per_agent[key] = (1,)
            else:
                per_agent[key] = shape[1:]
        self._agent_shapes = per_agent
        self._dtype = dtype
        high = self.env.action_space.high.reshape(n, 2)[0]
        self._action_high = high
        joints = 4 * n if self.env.domain.joint_observation else 0  # q, qdot of the arms
        size = 4 * n + joints + 4 + 1
        self.state_space = spaces.Box(-np.inf, np.inf, (size,), np.float32)

    # PettingZoo needs the same space object per agent (parallel_api_test); one env, few agents
    @functools.lru_cache(maxsize=None)  # noqa: B019
    def observation_space(self, agent: str) -> spaces.Space:
        self._check_agent(agent)
        if self._flat:
            bound = self.env.OBS_BOUND
            return spaces.Box(-bound, bound, (self.env.n_features,), np.float32)
        return spaces.Dict({k: spaces.Box(-np.inf, np.inf, s, self._dtype)
                            for k, s in self._agent_shapes.items()})

    @functools.lru_cache(maxsize=None)  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return spaces.Box(-self._action_high, self._action_high, (2,), np.float32)

    @property
    def observation_spaces(self) -> dict[str, spaces.Space]:
        """PettingZoo's ``observation_spaces`` mapping (the cached per-agent spaces; libraries
        such as skrl read the mapping, not the method)."""
        return {a: self.observation_space(a) for a in self.possible_agents}

    @property
    def action_spaces(self) -> dict[str, spaces.Box]:
        """PettingZoo's ``action_spaces`` mapping (the cached per-agent spaces)."""
        return {a: self.action_space(a) for a in self.possible_agents}

    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise ConfigError(f"unknown agent {agent!r}; agents: {', '.join(self.possible_agents)}")

    def _split(self, obs) -> dict:
        if self._flat:
            rows = self.env.agent_rows(obs)
            return {a: rows[i].copy() for a, i in self._index.items()}
        return {a: agent_view(obs, i) for a, i in self._index.items()}

    def _infos(self, info: dict) -> dict[str, dict]:
        team = {k: info[k] for k in _TEAM_INFO if k in info}
        out = {}
        for a, i in self._index.items():
            own = dict(team)
            for key in ("tracking_error", "velocity_error"):
                if key in info:
                    own[key] = float(info[key][i])
            for key in ("fault_gain", "fault_bias", "fault_sign"):
                if key in info:
                    own[key] = info[key][i].copy()
            out[a] = own
        return out

    def reset(self, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            warnings.warn(f"ignoring unknown reset option(s) {', '.join(map(repr, unknown))}; "
                          f"valid options: {', '.join(RESET_OPTIONS)}", stacklevel=2)
            for key in unknown:
                options.pop(key)
        obs, info = self.env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        return self._split(obs), self._infos(info)

    def step(self, actions: dict):
        if not self.agents:
            self.env._check_can_step()  # RuntimeError: before reset, after the end or close
        if not isinstance(actions, dict):
            raise ConfigError(f"actions must be a dict agent -> action, got "
                              f"{type(actions).__name__}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ConfigError(f"actions missing for agent(s) {', '.join(missing)}")
        extra = [a for a in actions if a not in self._index]
        if extra:
            raise ConfigError(f"actions for unknown agent(s) {', '.join(map(str, extra))}")
        u = np.zeros((self.env.n_agents, 2))
        for a, i in self._index.items():
            if a in actions:
                u[i] = real_array(actions[a], (2,), f"actions[{a!r}]")  # exact shape, real
        obs, reward, terminated, truncated, info = self.env.step(u)
        agents = list(self.agents)
        observations = self._split(obs)
        if self._own_rewards:  # follower i's term of the team's mean
            own = info["agent_rewards"]
            rewards = {a: float(own[self._index[a]]) for a in agents}
        else:
            rewards = {a: float(reward) for a in agents}
        terminations = {a: bool(terminated) for a in agents}
        truncations = {a: bool(truncated) for a in agents}
        infos = self._infos(info)
        observations = {a: observations[a] for a in agents}
        infos = {a: infos[a] for a in agents}
        if terminated or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        sim = self.env.simulation
        o = sim.observe()
        parts = [np.ravel(o.position), np.ravel(o.velocity)]
        if o.q is not None:
            parts += [np.ravel(o.q), np.ravel(o.qdot)]
        parts += [np.ravel(sim.leader_state()), [sim.t]]
        return np.concatenate(parts).astype(np.float32)

    def render(self):
        if self.render_mode == "human":
            if self._viewer is None:
                import mujoco.viewer

                sim = self.env.simulation
                self._viewer = mujoco.viewer.launch_passive(sim.model, sim.data)
            self._viewer.sync()
            return None
        return self.env.render()

    def close(self):
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self.env.close()


def make_task_env(task: str, **kwargs) -> FtfEnvBase:
    """The env of a registered id (its entry point with the registered kwargs, then
    ``kwargs``), without ``gym.make``'s wrappers."""
    import importlib

    import ftf_mj

    if task not in ftf_mj.ENV_SPECS:
        raise ConfigError(f"unknown task {task!r}; tasks: {', '.join(ftf_mj.ENV_SPECS)}")
    entry, registered, _ = ftf_mj.ENV_SPECS[task]
    module, name = entry.split(":")
    return getattr(importlib.import_module(module), name)(**{**registered, **kwargs})


def task_module(task: str, module_name: str):
    """A PettingZoo module (``env``, ``raw_env``, ``parallel_env``) of a registered id, as
    ``ftf_mj.envs.formation_l2_v2`` of ``ftf_mj/Formation-L2-v2``."""
    import types

    module = types.ModuleType(module_name, f"PettingZoo module of ``{task}`` (PettingZoo's "
                              f"layout: ``parallel_env(**kw)``, ``raw_env(**kw)``, ``env``).")

    def parallel(**kwargs) -> FtfParallelEnv:
        return FtfParallelEnv(task=task, **kwargs)

    def raw(**kwargs):
        from pettingzoo.utils.conversions import parallel_to_aec

        return parallel_to_aec(FtfParallelEnv(task=task, **kwargs))

    module.parallel_env, module.raw_env, module.env, module.TASK = parallel, raw, raw, task
    module.__all__ = ["env", "parallel_env", "raw_env"]
    return module


def parallel_env(scenario_name: str = AGENTS.name, **kwargs) -> FtfParallelEnv:
    """The PettingZoo ParallelEnv of a scenario preset (e.g. ``"manipulators-paper"``)."""
    return FtfParallelEnv(scenario_name, **kwargs)


def aec_env(scenario_name: str = AGENTS.name, **kwargs):
    """The AEC form (``parallel_to_aec``, order enforced) of ``parallel_env``."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(FtfParallelEnv(scenario_name, **kwargs))


__all__ = ["FtfParallelEnv", "aec_env", "make_task_env", "parallel_env", "task_module"]
