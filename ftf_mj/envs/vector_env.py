"""K simulations of a task stepped together: a native ``gymnasium.vector.VectorEnv``.

``gym.make_vec("ftf_mj/Formation-v1", num_envs=K, vectorization_mode="vector_entry_point")``
(or ``FtfVectorEnv(FormationEnv, K, **kwargs)``; the ladder's ids have theirs) holds K members,
each one ``FtfEnvBase`` of the task with its own MjModel / MjData, random generator and
episode, all rows of one ``ftf_mj.envs.core.EnvCore``. One ``step(actions)`` is the single
env's step for all members at once, **one native call**: per member the input, ``frame_skip``
``mj_step`` s, the divergence checks, ``mj_forward``, the observation, errors, reward terms and
log (``ftf_mj.native.envstep``), the members spread over ``nthread`` threads (no GIL), and the
members that the autoreset restarts observed in the same call. Member k is the single env of
the same seed, step for step, bit for bit (``tests/test_vector_env.py`` checks it with ``==``,
across autoresets): the same compiled step on its own rows. Observations are batched (K, D)
(flat) or a dict of (K, ...) arrays (``observation="dict"``); rewards, terminations and
truncations are (K,); infos are Gymnasium's batched dictionaries (each key with its ``_key``
mask).

**Autoreset** (``autoreset_mode``, Gymnasium's ``AutoresetMode``): ``NEXT_STEP`` (default, as
``SyncVectorEnv``): the step after a member's episode ended resets that member (its action
is ignored, reward 0, terminated and truncated False) and returns its first observation;
``SAME_STEP``: the member is reset in the step that ended it, the returned observation is
the new episode's first, and ``info["final_obs"]`` / ``info["final_info"]`` hold the last;
``DISABLED``: reset ended members with ``reset(options={"reset_mask": mask})``. Resets draw
from each member's own generator: ``reset(seed=s)`` seeds member k with ``s + k`` (a list
seeds each), later resets continue those streams. A reset's draws (the rung, faults, graph,
initial state) and a compiled law's initial state are Python; its observation is the core's.

``max_episode_steps`` (``make_vec`` passes the spec's) truncates episodes as ``TimeLimit``
does; the task's own length is the same number at the registered defaults.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import registry
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import ftf_mj
from ftf_mj.envs.core import EnvCore, member_result
from ftf_mj.envs.episodes import begin_episode, first_result, real_array
from ftf_mj.envs.gym_env import FormationEnv, FtfEnvBase, ManipulatorsEnv
from ftf_mj.envs.ladder_env import FormationLadderEnv, ManipulatorsLadderEnv
from ftf_mj.envs.reward import TERM_NAMES
from ftf_mj.errors import ConfigError

AUTORESET_MODES = tuple(AutoresetMode)


def _count(value, name: str, minimum: int, allow_none: bool) -> None:
    if value is None and allow_none:
        return
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < minimum:
        what = "None or an integer" if allow_none else "an integer"
        raise ConfigError(f"{name} must be {what} >= {minimum}, got {value!r}")


class FtfVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` members of the task ``env_class`` stepped together (module docstring).

    Arguments: ``env_class`` (``FormationEnv`` / ``ManipulatorsEnv``, a ladder class or another
    ``FtfEnvBase``), ``num_envs`` K >= 1, ``nthread`` threads of the native call (default 1:
    this thread; None: the CPU count, at most K), ``autoreset_mode`` (``AutoresetMode`` or its
    value, default NEXT_STEP), ``max_episode_steps`` (None: the task's), and every keyword
    argument of ``FtfEnvBase`` (the same for all members; ``render_mode="rgb_array"``
    renders a tuple of K frames).
    """

    def __init__(self, env_class: type[FtfEnvBase], num_envs: int = 1, *,
                 nthread: int | None = 1, autoreset_mode: AutoresetMode | str = "NextStep",
                 max_episode_steps: int | None = None, **kwargs):
        _count(num_envs, "num_envs", 1, False)
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ConfigError(f"autoreset_mode must be one of "
                              f"{', '.join(m.value for m in AutoresetMode)}, got "
                              f"{autoreset_mode!r}") from None
        _count(nthread, "nthread", 1, True)
        _count(max_episode_steps, "max_episode_steps", 1, True)
        self.num_envs = K = int(num_envs)
        self.envs: list[FtfEnvBase] = [env_class(**kwargs) for _ in range(K)]
        first = self.envs[0]
        self.max_episode_steps = int(max_episode_steps or first.episode_steps)
        self.render_mode = first.render_mode
        self.metadata = {**first.metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, K)
        self.action_space = batch_space(first.action_space, K)
        self.frame_skip = first.frame_skip
        self.nthread = max(1, min(K, nthread or os.cpu_count() or 1))
        self.core = EnvCore(self.envs, self.nthread)  # the members' rows, one native step
        self._flat = first.observation_mode == "flat"
        self._law = first.controller is not None  # a compiled law: actions ignored
        self._needs_reset = np.ones(K, dtype=bool)  # ended, not yet reset
        self._started = False
        self.closed = False

    # -- helpers ----------------------------------------------------------------------------
    def _observations(self):
        """The members' observations now, batched."""
        core = self.core
        if self._flat:
            return core.flat.copy()
        first = self.envs[0]
        return {key: np.stack([core.dictbuf[k, a:a + int(np.prod(shape))] for k in
                               range(self.num_envs)]).reshape((self.num_envs,) + shape)
                .astype(first.dtype)
                for key, (a, shape) in core.dict_layout["fields"].items()}

    def _add_info(self, vector_infos: dict, env_info: dict, env_num: int) -> dict:
        """Gymnasium's batched infos; an array whose shape differs between members (the
        edges of random graphs) is kept per member in an object array."""
        for key, value in env_info.items():
            have = vector_infos.get(key)
            if (isinstance(value, np.ndarray) and isinstance(have, np.ndarray)
                    and have.dtype != object and have.shape[1:] != value.shape):
                mask = vector_infos[f"_{key}"]
                per_member = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(mask):
                    per_member[i] = have[i]
                vector_infos[key] = per_member
        return super()._add_info(vector_infos, env_info, env_num)

    def _seeds(self, seed) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + k for k in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ConfigError(f"reset(seed=...) needs an int or {self.num_envs} seeds, got "
                              f"{len(seeds)}")
        return seeds

    def _step_infos(self, rows: np.ndarray) -> dict:
        """The batched infos of a step in which every member stepped, none diverged and none
        ended: the members' ``info`` of ``FtfEnvBase.step``, stacked key by key."""
        core, K, n = self.core, self.num_envs, self.envs[0].n_agents
        every = np.ones(K, dtype=bool)
        gain = core.gain.reshape(K, n, 2).copy()
        values: dict[str, Any] = {"time": core.time[:, 0].copy(),
                                  "leader": core.leader.reshape(K, 2, 2).copy()}
        for i, name in enumerate(TERM_NAMES[self.envs[0].reward_mode]):
            values[name] = core.terms[:, i].copy()
        values.update({"tracking_error": core.e.copy(), "velocity_error": core.ev.copy(),
                       "u": core.u.reshape(K, n, 2).copy(), "fault_gain": gain,
                       "fault_bias": core.bias.reshape(K, n, 2).copy(),
                       "fault_sign": np.sign(gain)})
        if self.envs[0].reward_mode == "ratio":
            values["agent_rewards"] = core.agent_r.copy()
        infos: dict = {}
        for key, value in values.items():
            infos[key], infos[f"_{key}"] = value, every.copy()
        return infos

    # -- Gymnasium VectorEnv API ------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict | None = None):
        if self.closed:
            raise RuntimeError("FtfVectorEnv is closed; make a new one")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ConfigError(f"options['reset_mask'] must be a bool array of shape "
                                  f"({self.num_envs},), got {mask!r}")
        else:
            mask = np.ones(self.num_envs, dtype=bool)
        if not self._started and not mask.all():
            raise ConfigError("the first reset() must reset every member (no reset_mask)")
        seeds = self._seeds(seed)
        members = [int(k) for k in np.flatnonzero(mask)]
        for k in members:  # the Python part of each reset; their observations in one call
            begin_episode(self.envs[k], seeds[k], options or None)
            self.core.observe(k, now=False)
        self.core.observe_pending()
        infos: dict = {}
        for k in members:
            self._needs_reset[k] = False
            infos = self._add_info(infos, first_result(self.envs[k])[1], k)
        self._started = True
        return self._observations(), infos

    def step(self, actions):
        if self.closed:
            raise RuntimeError("FtfVectorEnv.step() after close(); make a new one")
        if not self._started:
            raise RuntimeError("FtfVectorEnv.step() before reset(); call reset() first")
        K, core, envs = self.num_envs, self.core, self.envs
        actions = np.asarray(actions)
        if actions.shape[:1] != (K,):
            raise ConfigError(f"actions must have a leading axis of {K} members, got shape "
                              f"{actions.shape}")
        resetting = []
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            resetting = [int(k) for k in np.flatnonzero(self._needs_reset)]
        elif self._needs_reset.any():
            raise RuntimeError(f"members {np.flatnonzero(self._needs_reset).tolist()} have ended; "
                               f"with autoreset_mode DISABLED reset them with "
                               f"reset(options={{'reset_mask': mask}})")
        for k in resetting:  # NEXT_STEP: restarted now, observed in this step's call
            begin_episode(envs[k], None, None)
            core.observe(k, now=False)
            self._needs_reset[k] = False
        rows = np.array([k for k in range(K) if k not in resetting], dtype=np.int64)
        if not self._law and rows.size:  # a compiled law ignores the actions
            core.action3[rows] = real_array(actions, core.action3.shape, "actions")[rows]
        ok = core.step(rows, self.frame_skip)
        limit = min(self.max_episode_steps, envs[0].episode_steps)
        ends = bool(rows.size) and bool((core.steps[rows] >= limit).any())
        if not resetting and ok.size == K and not ends:  # the usual step
            return (self._observations(), core.terms[:, 3].copy(), np.zeros(K, dtype=bool),
                    np.zeros(K, dtype=bool), self._step_infos(rows))
        return self._finish(rows, set(ok.tolist()), resetting)

    def _finish(self, rows: np.ndarray, ok: set, resetting: list[int]):
        """A step with resets, divergences or episode ends: each member's result as the
        single env gives it, batched by ``_add_info``."""
        K, envs = self.num_envs, self.envs
        rewards = np.zeros(K, dtype=np.float64)
        terminated = np.zeros(K, dtype=bool)
        truncated = np.zeros(K, dtype=bool)
        obs_list: list[Any] = [None] * K
        infos: dict = {}
        for k in resetting:
            obs_list[k], info = first_result(envs[k])
            infos = self._add_info(infos, info, k)
        for k in rows.tolist():
            env = envs[k]
            obs, reward, term, trunc, info = member_result(env, k in ok)
            if env._steps >= self.max_episode_steps and not (term or trunc):
                trunc = True  # as TimeLimit: the vector env's own limit
                env._phase = "ended"
                info["metrics"] = env._episode_metrics(None)
            rewards[k], terminated[k], truncated[k] = reward, term, trunc
            if term or trunc:
                self._needs_reset[k] = True
                if self.autoreset_mode == AutoresetMode.SAME_STEP:
                    final_obs, final_info = obs, info
                    obs, info = env.reset()
                    self._needs_reset[k] = False
                    info = {**info, "final_obs": final_obs, "final_info": final_info}
            obs_list[k] = obs
            infos = self._add_info(infos, info, k)
        if self._flat:
            batched = np.stack(obs_list)
        else:
            batched = {key: np.stack([o[key] for o in obs_list]) for key in obs_list[0]}
        return batched, rewards, terminated, truncated, infos

    def render(self):
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs):
        for env in self.envs:
            env.close()
        self.core.close()


def formation_vector_env(num_envs: int = 1, **kwargs) -> FtfVectorEnv:
    """Vector entry point of the ``ftf_mj/Formation*-v1`` ids (``FormationEnv`` members)."""
    return FtfVectorEnv(FormationEnv, num_envs, **kwargs)


def manipulators_vector_env(num_envs: int = 1, **kwargs) -> FtfVectorEnv:
    """Vector entry point of the ``ftf_mj/Manipulators*-v1`` ids (``ManipulatorsEnv``)."""
    return FtfVectorEnv(ManipulatorsEnv, num_envs, **kwargs)


def formation_ladder_vector_env(num_envs: int = 1, **kwargs) -> FtfVectorEnv:
    """Vector entry point of the ``ftf_mj/Formation-L<k>-v2`` ids (``FormationLadderEnv``)."""
    return FtfVectorEnv(FormationLadderEnv, num_envs, **kwargs)


def manipulators_ladder_vector_env(num_envs: int = 1, **kwargs) -> FtfVectorEnv:
    """Vector entry point of the ``ftf_mj/Manipulators-L<k>-v2`` ids."""
    return FtfVectorEnv(ManipulatorsLadderEnv, num_envs, **kwargs)


#: The vector entry point of each registered entry point (``ftf_mj`` registers them with the
#: ids; ``register_vector_entry_points`` fills in specs registered before that).
VECTOR_ENTRY_POINTS = ftf_mj._VECTOR


def register_vector_entry_points() -> None:
    """Give every registered v1 spec its ``vector_entry_point`` (idempotent; done when
    ``ftf_mj.envs`` is imported)."""
    for env_id in ftf_mj.TASK_IDS + ftf_mj.LADDER_IDS:
        spec = registry.get(env_id)
        if spec is not None and spec.vector_entry_point is None:
            spec.vector_entry_point = VECTOR_ENTRY_POINTS.get(spec.entry_point)


__all__ = ["AUTORESET_MODES", "VECTOR_ENTRY_POINTS", "FtfVectorEnv",
           "formation_ladder_vector_env", "formation_vector_env",
           "manipulators_ladder_vector_env", "manipulators_vector_env",
           "register_vector_entry_points"]
