"""The benchmark's faces on the one simulation core.

======================================  =====================================================
``ftf_mj/Formation-v1`` (+ variants)    Gymnasium tasks, point masses (``FormationEnv``)
``ftf_mj/Manipulators-v1`` (+ variants) Gymnasium tasks, two-link arms (``ManipulatorsEnv``)
``parallel_env(name, **kw)``            PettingZoo ParallelEnv, one agent per follower
``formation_v1``, ``manipulators_v1``   PettingZoo modules (``env``, ``raw_env``,
                                        ``parallel_env``)
``formation_l0_v2`` .. ``l4``,          PettingZoo modules of the ladder's ids
``manipulators_l0_v2`` .. ``l4``        (``ftf_mj/Formation-L<k>-v2``, ...)
``dm_environment(name, **kw)``          dm_env.Environment face
``FtfVectorEnv`` (``make_vec``)         K simulations stepped natively together
                                        (``vectorization_mode="vector_entry_point"``)
``video.write_video(scenario, path)``   a headless video of a run
======================================  =====================================================

All of them step ``ftf_mj.sim.loop.Simulation`` through one compiled step
(``ftf_mj.envs.core``); ``make_env(name, **kw)`` builds the v1 Gymnasium env of a scenario of
either kind without ``gym.make``'s wrappers. The task ids, variants and defaults:
``ftf_mj.envs.gym_env`` and ``help(FtfEnvBase)``. The rooms: ``gym_env`` (the env class),
``episodes`` (the scenario and the per-episode draws, the start of an episode),
``arguments`` (their checks), ``observation``, ``reward`` (terms, divergence charge, metrics),
``core`` (the step the env and the vector env share), ``legacy`` (v0), ``ladder_env`` (v2).
"""

from ftf_mj.envs.dm_env_face import FtfDmEnv, dm_environment
from ftf_mj.envs.gym_env import (
    ACTION_BOUND,
    OBS_BOUND,
    RANDOMIZE_PARTS,
    TASK_DEFAULTS,
    FormationEnv,
    FormationTrackingEnv,
    FtfEnvBase,
    ManipulatorsEnv,
    agent_view,
    feature_names,
    graph_from_observation,
    make_env,
)
from ftf_mj.envs.legacy import FormationEnvV0, ManipulatorsEnvV0

# The factory shadows its module's name on purpose (``ftf_mj.envs.parallel_env(...)``):
# importing it here, after the submodule, binds the name to the function.
from ftf_mj.envs.parallel_env import (
    FtfParallelEnv,
    aec_env,
    make_task_env,
    parallel_env,
    task_module,
)
from ftf_mj.envs.vector_env import FtfVectorEnv, register_vector_entry_points

register_vector_entry_points()  # make_vec(..., vectorization_mode="vector_entry_point")


def _ladder_modules() -> list[str]:
    """``ftf_mj.envs.formation_l0_v2`` .. ``manipulators_l4_v2``: one PettingZoo module per
    ladder id, derived from the registered ids (``ftf_mj.LADDER_IDS``)."""
    import sys

    import ftf_mj

    names = []
    for task in ftf_mj.LADDER_IDS:
        name = task.split("/")[-1].lower().replace("-", "_")  # formation_l2_v2
        module = task_module(task, f"{__name__}.{name}")
        sys.modules[module.__name__] = module
        globals()[name] = module
        names.append(name)
    return names


LADDER_MODULES = _ladder_modules()

__all__ = ["ACTION_BOUND", "OBS_BOUND", "RANDOMIZE_PARTS", "TASK_DEFAULTS", "FormationEnv",
           "FormationEnvV0", "FormationTrackingEnv", "FtfDmEnv", "FtfEnvBase", "FtfParallelEnv",
           "FtfVectorEnv",
           "ManipulatorsEnv", "ManipulatorsEnvV0", "aec_env", "agent_view", "dm_environment",
           "feature_names", "graph_from_observation", "make_env", "make_task_env",
           "parallel_env", *LADDER_MODULES]
