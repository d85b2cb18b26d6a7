"""PettingZoo module of the ``agents`` task (PettingZoo's layout, as ``pistonball_v6``)::

    from ftf_mj.envs import formation_v1
    par = formation_v1.parallel_env(max_cycles=300)   # ParallelEnv, one agent per follower
    aec = formation_v1.env()                          # AEC (order enforced)

Every keyword argument of ``ftf_mj.envs.gym_env.FtfEnvBase`` is accepted, plus
``max_cycles`` (episode length in env steps) and ``render_mode`` (see
``ftf_mj.envs.parallel_env``).
"""

from __future__ import annotations

from ftf_mj.envs.parallel_env import FtfParallelEnv, aec_env

SCENARIO = "agents-v1"  # the legacy v1 preset (ftf_mj.scenarios)


def parallel_env(**kwargs) -> FtfParallelEnv:
    """The ParallelEnv of the task."""
    return FtfParallelEnv(SCENARIO, **kwargs)


def raw_env(**kwargs):
    """The AEC env of the task (``parallel_to_aec`` of ``parallel_env``)."""
    return aec_env(SCENARIO, **kwargs)


env = raw_env  # parallel_to_aec already enforces the call order

__all__ = ["env", "parallel_env", "raw_env"]
