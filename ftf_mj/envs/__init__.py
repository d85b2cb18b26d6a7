"""The benchmark's faces on the one simulation core (issue #5).

=================================  ===========================================================
``ftf_mj/Formation-v0``            Gymnasium env, point masses (``FormationEnv``, "agents")
``ftf_mj/Manipulators-v0``         Gymnasium env, two-link arms (``ManipulatorsEnv``)
``parallel_env(name, **kw)``       PettingZoo ParallelEnv, one agent per follower
``dm_environment(name, **kw)``     dm_env.Environment face
=================================  ===========================================================

All of them step ``ftf_mj.sim.loop.Simulation``; ``make_env(name, **kw)`` builds the Gymnasium
env of a scenario of either kind without ``gym.make``'s wrappers.
"""

from ftf_mj.controllers import consensus as _consensus  # noqa: F401  (registers "consensus")
from ftf_mj.envs.dm_env_face import FtfDmEnv, dm_environment
from ftf_mj.envs.gym_env import (ACTION_BOUND, RANDOMIZE_PARTS, FormationEnv,
                                 FormationTrackingEnv, ManipulatorsEnv, agent_view,
                                 graph_from_observation, make_env)

# The factory shadows its module's name on purpose (``ftf_mj.envs.parallel_env(...)``, issue
# #5): importing it here, after the submodule, binds the name to the function.
from ftf_mj.envs.parallel_env import FtfParallelEnv, parallel_env

__all__ = ["ACTION_BOUND", "RANDOMIZE_PARTS", "FormationEnv", "FormationTrackingEnv",
           "FtfDmEnv", "FtfParallelEnv", "ManipulatorsEnv", "agent_view", "dm_environment",
           "graph_from_observation", "make_env", "parallel_env"]
