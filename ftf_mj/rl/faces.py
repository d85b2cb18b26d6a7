"""The adapters of ``ftf_mj.rl`` (its docstring): the extra's imports, the PettingZoo face,
SB3's shared-policy vector env, skrl's wrapper, a stacked shared policy."""

from __future__ import annotations

import importlib

import numpy as np

from ftf_mj.envs.parallel_env import FtfParallelEnv

RL_EXTRA = 'the rl extra: pip install "ftf_mj[rl]"'


def require(module: str):
    """Import ``module`` or raise a one-line ``ImportError`` naming the ``rl`` extra."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(f"{module} is not installed ({exc}); ftf_mj.rl needs "
                          f"{RL_EXTRA}") from None


def parallel_task_env(task: str, frame_stack: int = 1, **env_kwargs):
    """The PettingZoo face of ``task`` with each agent's last ``frame_stack`` observations
    stacked (SuperSuit ``frame_stack_v1``; 1: no stacking)."""
    env = FtfParallelEnv(task=task, **env_kwargs)
    if frame_stack > 1:
        env = require("supersuit").frame_stack_v1(env, frame_stack)
    return env


def sb3_vec_env(task: str, n_envs: int = 1, *, frame_stack: int = 4, **env_kwargs):
    """An SB3 ``VecEnv`` of every follower of ``n_envs`` copies of ``task`` (module
    docstring): the policy trained on it is shared by the followers. Seed it as SB3 does
    (``PPO(..., seed=s)`` or ``venv.seed(s)`` before the first ``reset``)."""
    ss = require("supersuit")
    vec = require("stable_baselines3.common.vec_env")
    markov = ss.pettingzoo_env_to_vec_env_v1(parallel_task_env(task, frame_stack, **env_kwargs))
    joined = ss.concat_vec_envs_v1(markov, n_envs, num_cpus=0, base_class="gymnasium")

    class SharedFollowersVecEnv(vec.VecEnv):
        """SuperSuit's concatenated vector env of followers as an SB3 ``VecEnv``."""

        def __init__(self):
            super().__init__(joined.num_envs, joined.observation_space, joined.action_space)
            self.venv = joined
            self._next_seed: int | None = None
            self._actions = None

        def seed(self, seed: int | None = None):
            self._next_seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def reset(self):
            obs, infos = self.venv.reset(seed=self._next_seed)
            self._next_seed = None
            self.reset_infos = list(infos) if isinstance(infos, list) else [{}] * self.num_envs
            return obs

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            obs, rewards, terms, truncs, infos = self.venv.step(self._actions)
            dones = np.logical_or(terms, truncs)
            infos = [dict(info) for info in infos]
            for done, term, info in zip(dones, terms, infos):
                if done and not term:
                    info["TimeLimit.truncated"] = True
            return obs, np.asarray(rewards, dtype=np.float32), dones, infos

        def close(self):
            self.venv.close()

        def get_attr(self, attr_name, indices=None):
            return [getattr(self, attr_name, None)] * len(self._indices(indices))

        def set_attr(self, attr_name, value, indices=None):
            raise AttributeError(f"cannot set {attr_name!r} on the followers' vector env")

        def env_method(self, method_name, *args, indices=None, **kwargs):
            raise AttributeError(f"the followers' vector env has no per-member {method_name!r}")

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._indices(indices))

        def _indices(self, indices):
            if indices is None:
                return range(self.num_envs)
            return [indices] if isinstance(indices, int) else list(indices)

    return SharedFollowersVecEnv()


def skrl_env(task: str, **env_kwargs):
    """skrl's PettingZoo wrapper of the task's PettingZoo face (``observation_spaces``,
    ``action_spaces``, ``state_space`` / ``state()`` for MAPPO's critic)."""
    wrappers = require("skrl.envs.wrappers.torch")
    return wrappers.wrap_env(parallel_task_env(task, 1, **env_kwargs), wrapper="pettingzoo")


class StackedPolicy:
    """A policy shared by the followers on the Gymnasium env's flat observation: follower i's
    row of ``obs.reshape(N, F)`` joins its stack of the last ``frame_stack`` rows (zeros
    before the episode's first, oldest first, as SuperSuit's ``frame_stack_v1``), and
    ``act_rows`` maps the (N, F k) stacks to the (N, 2) actions."""

    def __init__(self, act_rows, n_agents: int, n_features: int, frame_stack: int):
        self.act_rows = act_rows
        self.n, self.f, self.k = n_agents, n_features, frame_stack
        self.reset()

    def reset(self) -> None:
        self._stack = np.zeros((self.n, self.f * self.k), dtype=np.float32)

    def act(self, obs) -> np.ndarray:
        rows = np.asarray(obs, dtype=np.float32).reshape(self.n, self.f)
        self._stack[:, :-self.f] = self._stack[:, self.f:]
        self._stack[:, -self.f:] = rows
        action = np.asarray(self.act_rows(self._stack.copy()), dtype=np.float32)
        return np.clip(action.reshape(self.n, 2), -1.0, 1.0)


def sb3_policy(path, env, frame_stack: int) -> StackedPolicy:
    """The SB3 PPO model at ``path`` as a ``StackedPolicy`` on ``env`` (deterministic)."""
    ppo = require("stable_baselines3").PPO
    require("torch").set_num_threads(1)
    model = ppo.load(path, device="cpu")
    base = env.unwrapped

    def act_rows(stacks: np.ndarray) -> np.ndarray:
        return model.predict(stacks, deterministic=True)[0]

    return StackedPolicy(act_rows, base.n_agents, base.n_features, frame_stack)


__all__ = ["RL_EXTRA", "StackedPolicy", "parallel_task_env", "require", "sb3_policy",
           "sb3_vec_env", "skrl_env"]
