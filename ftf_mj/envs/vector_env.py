"""K simulations of a v1 task stepped together: a native ``gymnasium.vector.VectorEnv``.

``gym.make_vec("ftf_mj/Formation-v1", num_envs=K, vectorization_mode="vector_entry_point")``
(or ``FtfVectorEnv(FormationEnv, K, **kwargs)``) holds K members, each one ``FtfEnvBase``
of the task with its own MjModel / MjData, random generator and episode. One ``step(actions)``:

1. per member, ``begin_step``: the input (checked) and the frame at the step's start;
2. the physics of all K members in **one call**: ``frame_skip`` ``mj_step`` s each, over a
   thread pool of ``nthread`` threads (``mj_step`` releases the GIL; the compiled plugin
   reads and writes only the model and data it is given), or a plain loop
   for ``nthread=1``;
3. per member, ``end_physics``: the divergence checks and ``mj_forward``;
4. the env-side distributed estimators of all K members in **one batch**
   (``LeaderEstimator`` over a (K, N, N) stack of graphs, ``frame_skip`` Euler sub-steps);
5. per member, ``finish_step``: observation, reward, info.

The phases are the single env's ``step`` taken apart (``FtfEnvBase.begin_step``), so member
k is the single env of the same seed, step for step, bit for bit (``tests/test_vector_env.py``
checks it with ``==``, across autoresets). Observations are batched (K, D) (flat) or a dict of
(K, ...) arrays (``observation="dict"``); rewards, terminations and truncations are (K,);
infos are Gymnasium's batched dictionaries (each key with its ``_key`` mask).

**Autoreset** (``autoreset_mode``, Gymnasium's ``AutoresetMode``): ``NEXT_STEP`` (default, as
``SyncVectorEnv``): the step after a member's episode ended resets that member (its action
is ignored, reward 0, terminated and truncated False) and returns its first observation;
``SAME_STEP``: the member is reset in the step that ended it, the returned observation is
the new episode's first, and ``info["final_obs"]`` / ``info["final_info"]`` hold the last;
``DISABLED``: reset ended members with ``reset(options={"reset_mask": mask})``. Resets draw
from each member's own generator: ``reset(seed=s)`` seeds member k with ``s + k`` (a list
seeds each), later resets continue those streams.

``max_episode_steps`` (``make_vec`` passes the spec's) truncates episodes as ``TimeLimit``
does; the task's own length is the same number at the registered defaults.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.envs.registration import registry
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import ftf_mj
from ftf_mj.controllers.estimator import LeaderEstimator
from ftf_mj.envs.gym_env import FormationEnv, FtfEnvBase, ManipulatorsEnv
from ftf_mj.errors import ConfigError

AUTORESET_MODES = tuple(AutoresetMode)


class FtfVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` members of the task ``env_class`` stepped together (module docstring).

    Arguments: ``env_class`` (``FormationEnv`` / ``ManipulatorsEnv`` or another
    ``FtfEnvBase``), ``num_envs`` K >= 1, ``nthread`` threads for the physics (default 1:
    a loop; None: the CPU count, at most K), ``autoreset_mode`` (``AutoresetMode`` or its
    value, default NEXT_STEP), ``max_episode_steps`` (None: the task's), and every keyword
    argument of ``FtfEnvBase`` (the same for all members; ``render_mode="rgb_array"``
    renders a tuple of K frames).
    """

    def __init__(self, env_class: type[FtfEnvBase], num_envs: int = 1, *,
                 nthread: int | None = 1, autoreset_mode: AutoresetMode | str = "NextStep",
                 max_episode_steps: int | None = None, **kwargs):
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) \
                or num_envs < 1:
            raise ConfigError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ConfigError(f"autoreset_mode must be one of "
                              f"{', '.join(m.value for m in AutoresetMode)}, got "
                              f"{autoreset_mode!r}") from None
        if nthread is not None and (not isinstance(nthread, (int, np.integer))
                                    or isinstance(nthread, bool) or nthread < 1):
            raise ConfigError(f"nthread must be None or an integer >= 1, got {nthread!r}")
        if max_episode_steps is not None and (
                not isinstance(max_episode_steps, (int, np.integer))
                or isinstance(max_episode_steps, bool) or max_episode_steps < 1):
            raise ConfigError(f"max_episode_steps must be None or an integer >= 1, got "
                              f"{max_episode_steps!r}")
        self.num_envs = int(num_envs)
        self.envs: list[FtfEnvBase] = [env_class(**kwargs) for _ in range(self.num_envs)]
        first = self.envs[0]
        self.max_episode_steps = int(max_episode_steps or first.episode_steps)
        self.render_mode = first.render_mode
        self.metadata = {**first.metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, self.num_envs)
        self.action_space = batch_space(first.action_space, self.num_envs)
        self.frame_skip = first.frame_skip
        self.nthread = max(1, min(self.num_envs, nthread or os.cpu_count() or 1))
        self._pool = ThreadPoolExecutor(self.nthread) if self.nthread > 1 else None
        chunks = np.array_split(np.arange(self.num_envs), self.nthread)
        self._chunks = [c.tolist() for c in chunks if c.size]
        self._flat = first.observation_mode == "flat"
        self._estimator = None  # the members' estimators as one batch (``_batch_estimator``)
        self._estimator_key = None
        self._steps = np.zeros(self.num_envs, dtype=int)
        self._needs_reset = np.ones(self.num_envs, dtype=bool)  # ended, not yet reset
        self._started = False
        self._obs: list[Any] = [None] * self.num_envs
        self.closed = False

    # -- helpers ----------------------------------------------------------------------------
    def _batch_obs(self, obs: Sequence[Any]):
        if self._flat:
            return np.stack(obs)
        return {k: np.stack([o[k] for o in obs]) for k in obs[0]}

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

    def _merge_infos(self, infos: dict, step_infos: dict[int, dict]) -> dict:
        """``_add_info`` of every member's step info; the usual step (every member stepped,
        the same keys, plain arrays and numbers) stacked key by key at once."""
        members = list(step_infos)
        if not infos and len(members) == self.num_envs:
            keys = step_infos[members[0]].keys()
            values = [step_infos[k] for k in range(self.num_envs)]
            if all(v.keys() == keys for v in values) and all(
                    isinstance(x, (np.ndarray, float)) for x in values[0].values()):
                out = {}
                every = np.ones(self.num_envs, dtype=bool)
                for key in keys:
                    column = [v[key] for v in values]
                    if isinstance(column[0], np.ndarray):
                        if any(c.shape != column[0].shape for c in column):
                            break  # shapes differ: the generic path
                        out[key] = np.stack(column)
                    else:
                        out[key] = np.array(column, dtype=float)
                    out[f"_{key}"] = every.copy()
                else:
                    return out
        for k in members:
            infos = self._add_info(infos, step_infos[k], k)
        return infos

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

    def _batch_estimator(self):
        """One ``LeaderEstimator`` over the members' graphs stacked (K, N, N), rebuilt when a
        member's graph changes (random graphs); None when the members' gains differ or a
        member's graph has a communication-fault schedule (then each member advances its
        own, and finishes its own step)."""
        envs = self.envs
        key = tuple(id(e.graph) for e in envs)
        if key == self._estimator_key:
            return self._estimator
        gains = envs[0].scenario.estimator
        same = all(e.scenario.estimator == gains and e.scenario.sim.dt == envs[0].scenario.sim.dt
                   and e._schedule is None for e in envs)
        estimator = None
        if same:
            graphs = SimpleNamespace(
                adjacency=np.stack([np.asarray(e.graph.adjacency, float) for e in envs]),
                pinning=np.stack([np.asarray(e.graph.pinning, float) for e in envs]),
                n_followers=envs[0].n_agents)
            estimator = LeaderEstimator(graphs, gains, order=2, dim=2)
        self._estimator, self._estimator_key = estimator, key
        return estimator

    def _advance_estimators(self, members: list[int], steps) -> None:
        """The estimators of ``members`` over one control period: ``FtfEnvBase.
        _advance_estimator`` for all of them in one batch (member rows of the others are
        computed and dropped: the batch keeps one shape, so its constants stay cached)."""
        if not members:
            return
        estimator = self._batch_estimator()
        if estimator is None or len(members) < 2:
            for k in members:
                self.envs[k]._advance_estimator(steps[k].leader)
            return
        envs = self.envs
        leader = np.stack([steps[k].leader if k in members else np.zeros_like(steps[members[0]]
                                                                              .leader)
                           for k in range(self.num_envs)])
        state = {key: np.stack([e._est_state[key] for e in envs])
                 for key in envs[members[0]]._est_state}
        h = envs[0].scenario.sim.dt
        for _ in range(self.frame_skip):
            d = estimator.derivative(state, leader)
            state = {key: state[key] + h * d[key] for key in state}
        for k in members:
            envs[k]._est_state = {key: value[k] for key, value in state.items()}

    def _physics(self, members: list[int]) -> None:
        """``frame_skip`` physics steps of every member in ``members``, in one call."""
        envs, nstep = self.envs, self.frame_skip
        if self._pool is None or len(members) < 2:
            for k in members:
                sim = envs[k].simulation
                mujoco.mj_step(sim.model, sim.data, nstep=nstep)
            return
        wanted = set(members)

        def run(chunk):
            for k in chunk:
                if k in wanted:
                    sim = envs[k].simulation
                    mujoco.mj_step(sim.model, sim.data, nstep=nstep)

        for future in [self._pool.submit(run, c) for c in self._chunks]:
            future.result()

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
        infos: dict = {}
        for k in np.flatnonzero(mask):
            obs, info = self.envs[k].reset(seed=seeds[k], options=options or None)
            self._obs[k] = obs
            self._steps[k] = 0
            self._needs_reset[k] = False
            infos = self._add_info(infos, info, int(k))
        self._started = True
        return self._batch_obs(self._obs), infos

    def step(self, actions):
        if self.closed:
            raise RuntimeError("FtfVectorEnv.step() after close(); make a new one")
        if not self._started:
            raise RuntimeError("FtfVectorEnv.step() before reset(); call reset() first")
        K = self.num_envs
        actions = np.asarray(actions)
        if actions.shape[:1] != (K,):
            raise ConfigError(f"actions must have a leading axis of {K} members, got shape "
                              f"{actions.shape}")
        rewards = np.zeros(K, dtype=np.float64)
        terminated = np.zeros(K, dtype=bool)
        truncated = np.zeros(K, dtype=bool)
        infos: dict = {}
        resetting = []
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            resetting = [int(k) for k in np.flatnonzero(self._needs_reset)]
        elif self._needs_reset.any():
            raise RuntimeError(f"members {np.flatnonzero(self._needs_reset).tolist()} have ended; "
                               f"with autoreset_mode DISABLED reset them with "
                               f"reset(options={{'reset_mask': mask}})")
        for k in resetting:
            obs, info = self.envs[k].reset()
            self._obs[k] = obs
            self._steps[k] = 0
            self._needs_reset[k] = False
            infos = self._add_info(infos, info, k)
        stepping = [k for k in range(K) if k not in resetting]
        steps: list[Any] = [None] * K
        step_infos: dict[int, dict] = {}
        for k in stepping:
            steps[k] = self.envs[k].begin_step(actions[k])
        ok = [k for k in stepping if steps[k].divergence is None]
        self._physics(ok)
        for k in ok:
            self.envs[k].end_physics(steps[k])
        self._advance_estimators([k for k in ok if steps[k].divergence is None], steps)
        if self._batchable(resetting, steps):
            return self._finish_batch(steps)
        for k in stepping:
            env = self.envs[k]
            obs, reward, term, trunc, info = env.finish_step(steps[k])
            self._steps[k] += 1
            if self._steps[k] >= self.max_episode_steps and not (term or trunc):
                trunc = True
                env._phase = "ended"
                info["metrics"] = env._episode_metrics(None)
            rewards[k], terminated[k], truncated[k] = reward, term, trunc
            if term or trunc:
                self._needs_reset[k] = True
                if self.autoreset_mode == AutoresetMode.SAME_STEP:
                    final_obs, final_info = obs, info
                    obs, info = env.reset()
                    self._steps[k] = 0
                    self._needs_reset[k] = False
                    info = {**info, "final_obs": final_obs, "final_info": final_info}
            self._obs[k] = obs
            step_infos[k] = info
        infos = self._merge_infos(infos, step_infos)
        return self._batch_obs(self._obs), rewards, terminated, truncated, infos

    # -- the usual step, finished for all members at once ----------------------------------------
    def _batchable(self, resetting: list[int], steps) -> bool:
        """Whether ``_finish_batch`` applies: the v1 defaults (flat observation, bounded
        reward, designed inputs), every member stepped without divergence, and no member
        reset within the step (SAME_STEP at an episode's end)."""
        first = self.envs[0]
        if resetting or not self._flat or first.reward_mode != "bounded" \
                or first.controller is not None or self._batch_estimator() is None:
            return False
        if any(st is None or st.divergence is not None for st in steps):
            return False
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            ends = [min(e.episode_steps - e._steps, self.max_episode_steps - self._steps[k])
                    for k, e in enumerate(self.envs)]
            return min(ends) > 1
        return True

    def _statics(self) -> SimpleNamespace:
        """The members' graph and offset arrays stacked (K, ...), rebuilt with the graphs."""
        key = (self._estimator_key, tuple(id(e._offset_arr) for e in self.envs))
        cached = getattr(self, "_static_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        envs = self.envs
        first = envs[0]
        st = SimpleNamespace(
            offset=np.stack([e._offset_arr for e in envs]),
            pinned=np.stack([e._pinned for e in envs]),
            pinning=np.stack([e._pinning for e in envs]),
            slot_weight=np.stack([e._slot_weight for e in envs]),
            slot_mask=np.stack([e._slot_mask for e in envs]),
            others=first._others, act_ids=[e._act_ids for e in envs],
            horizon=np.array([e.episode_steps * e.control_period for e in envs]))
        self._static_cache = (key, st)
        return st

    def _finish_batch(self, steps):
        """``FtfEnvBase.finish_step`` of all K members in one batch: the same operations on
        arrays with a leading member axis (elementwise, and reductions over the same short
        axes), so the same numbers; each member's own state (steps, logs, last observation)
        is updated as its ``finish_step`` would."""
        envs, K = self.envs, self.num_envs
        first = envs[0]
        st = self._statics()
        n = first.n_agents
        obs_list = [e.simulation.observe() for e in envs]
        pos = np.stack([o.position for o in obs_list])
        vel = np.stack([o.velocity for o in obs_list])
        lead = np.stack([o.leader for o in obs_list])
        t = np.array([o.t for o in obs_list])
        true_leader = np.stack([e.simulation.leader_state() for e in envs])  # (K, 2, 2)
        u = np.stack([np.asarray(steps[k].u) for k in range(K)])
        b = first.action_bound
        # the flat rows (``FtfEnvBase._flat_rows``)
        z = pos - st.offset
        xhat = np.stack([e._est_state["xhat"] for e in envs])
        est_err = np.concatenate([z - xhat[:, :, 0], vel - xhat[:, :, 1]], axis=-1)
        lead_err = np.where(st.pinned[:, :, None], np.concatenate(
            [z - lead[:, :, 0], vel - lead[:, :, 1]], axis=-1), 0.0)
        zv = np.concatenate([z, vel], axis=-1)  # (K, N, 4)
        rel = zv[:, :, None, :] - zv[:, st.others]  # (K, N, N-1, 4)
        rel = np.where(st.slot_mask, rel, 0.0)
        parts = [est_err, lead_err, st.pinning[:, :, None], rel.reshape(K, n, -1),
                 st.slot_weight, vel, xhat[:, :, 1]]
        if first.domain.joint_observation:
            q = np.stack([o.q for o in obs_list])
            qdot = np.stack([o.qdot for o in obs_list])
            parts += [np.sin(q), np.cos(q), qdot]
        phase = t / st.horizon
        parts.append(np.broadcast_to(phase[:, None, None], (K, n, 1)))
        rows = np.concatenate(parts, axis=-1)
        flat = np.clip(rows, -first.observation_space.high[0], first.observation_space.high[0]
                       ).astype(np.float32).reshape(K, -1)
        # errors and the bounded reward (``_errors``, ``finish_step``)
        e = np.linalg.norm(pos - true_leader[:, None, 0] - st.offset, axis=-1)
        ev = np.linalg.norm(vel - true_leader[:, None, 1], axis=-1)
        effort = np.minimum(np.sum((u / b) ** 2, axis=-1) / 2, 1.0)
        tracking = -np.mean(np.tanh((e / first.tracking_scale) ** 2), axis=-1)
        effort_term = -first.effort_weight * np.mean(effort, axis=-1)
        reward = tracking + effort_term
        effort_log = np.mean(np.sum((u / b) ** 2, axis=-1), axis=-1)
        umax = np.abs(u).reshape(K, -1).max(axis=-1)
        gain = np.stack([np.asarray(steps[k].frame.gain)[st.act_ids[k]] for k in range(K)])
        bias = np.stack([np.asarray(steps[k].frame.bias)[st.act_ids[k]] for k in range(K)])
        truncated = np.zeros(K, dtype=bool)
        every = np.ones(K, dtype=bool)
        infos = {"time": t, "_time": every.copy(), "leader": true_leader,
                 "_leader": every.copy(), "reward_tracking": tracking,
                 "_reward_tracking": every.copy(), "reward_effort": effort_term,
                 "_reward_effort": every.copy(), "tracking_error": e,
                 "_tracking_error": every.copy(), "velocity_error": ev,
                 "_velocity_error": every.copy(), "u": u.astype(float), "_u": every.copy(),
                 "fault_gain": gain, "_fault_gain": every.copy(), "fault_bias": bias,
                 "_fault_bias": every.copy(), "fault_sign": np.sign(gain),
                 "_fault_sign": every.copy()}
        for k, env in enumerate(envs):
            env._steps += 1
            env._last_o = obs_list[k]
            env._last_dict = None
            env._last_obs = flat[k]
            log = env._log
            log["t"].append(float(t[k]))
            log["e"].append(e[k])
            log["leader"].append(true_leader[k, 0].copy())
            log["effort"].append(float(effort_log[k]))
            log["umax"] = max(log["umax"], float(umax[k]))
            log["return"] += float(reward[k])
            self._steps[k] += 1
            self._obs[k] = flat[k]
            if env._steps >= env.episode_steps or self._steps[k] >= self.max_episode_steps:
                truncated[k] = True
                env._phase = "ended"
                self._needs_reset[k] = True
                infos = self._add_info(infos, {"metrics": env._episode_metrics(None)}, k)
        return flat, reward, np.zeros(K, dtype=bool), truncated, infos

    def render(self):
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs):
        for env in self.envs:
            env.close()
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


def formation_vector_env(num_envs: int = 1, **kwargs) -> FtfVectorEnv:
    """Vector entry point of the ``ftf_mj/Formation*-v1`` ids (``FormationEnv`` members)."""
    return FtfVectorEnv(FormationEnv, num_envs, **kwargs)


def manipulators_vector_env(num_envs: int = 1, **kwargs) -> FtfVectorEnv:
    """Vector entry point of the ``ftf_mj/Manipulators*-v1`` ids (``ManipulatorsEnv``)."""
    return FtfVectorEnv(ManipulatorsEnv, num_envs, **kwargs)


def formation_ladder_vector_env(num_envs: int = 1, **kwargs) -> FtfVectorEnv:
    """Vector entry point of the ``ftf_mj/Formation-L<k>-v2`` ids (``FormationLadderEnv``)."""
    from ftf_mj.envs.ladder_env import FormationLadderEnv

    return FtfVectorEnv(FormationLadderEnv, num_envs, **kwargs)


def manipulators_ladder_vector_env(num_envs: int = 1, **kwargs) -> FtfVectorEnv:
    """Vector entry point of the ``ftf_mj/Manipulators-L<k>-v2`` ids."""
    from ftf_mj.envs.ladder_env import ManipulatorsLadderEnv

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
