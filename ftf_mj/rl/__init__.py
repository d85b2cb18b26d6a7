"""Reinforcement-learning faces of the ladder's tasks, for Stable-Baselines3 and skrl.

Both start from the PettingZoo face of a registered id (``FtfParallelEnv(task=...)``: one
agent per follower, what it may see, the team reward):

* ``sb3_vec_env(task, n_envs, frame_stack=4)``: **parameter sharing** the library way
  (SuperSuit): ``frame_stack_v1`` stacks each agent's last k observations (zeros before the
  episode's first, oldest first), ``pettingzoo_env_to_vec_env_v1`` makes the followers of
  one env the members of a vector env, ``concat_vec_envs_v1`` joins ``n_envs`` copies: an
  SB3 ``VecEnv`` of N n_envs members whose one policy is every follower's. Member j of copy
  c is follower j of the env seeded ``seed + c``. A member whose episode reached T is marked
  ``TimeLimit.truncated`` (SB3 bootstraps it); a divergence is a true termination.
* ``skrl_env(task)``: skrl's ``wrap_env(..., wrapper="pettingzoo")`` of the PettingZoo face
  (IPPO, MAPPO; MAPPO's centralised critic reads ``state()``).
* ``StackedPolicy``: a trained shared policy on the Gymnasium env's flat observation
  (``obs.reshape(N, F)``, the same frame stack per follower), as the leaderboard plays it.

torch, Stable-Baselines3, SuperSuit and skrl are imported when a function needs them; without
them the call raises ``ImportError`` naming the ``rl`` extra (``pip install "ftf_mj[rl]"``).
"""

from ftf_mj.rl.faces import (
    RL_EXTRA,
    StackedPolicy,
    parallel_task_env,
    require,
    sb3_policy,
    sb3_vec_env,
    skrl_env,
)
from ftf_mj.rl.marl import skrl_policy

__all__ = ["RL_EXTRA", "StackedPolicy", "parallel_task_env", "require", "sb3_policy",
           "sb3_vec_env", "skrl_env", "skrl_policy"]
