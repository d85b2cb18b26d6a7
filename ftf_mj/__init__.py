"""ftf_mj: fault-tolerant formation tracking (Feng & Hu) as a MuJoCo benchmark.

Importing the package registers the Gymnasium ids (``gymnasium.make(ENV_IDS[0])``); the entry
points are strings, so nothing heavy (MuJoCo, the envs) is imported until an env is made.
"""

__version__ = "0.1.0"

#: Gymnasium ids -> entry points (namespaced and versioned, issue #5).
ENV_IDS = {
    "ftf_mj/Formation-v0": "ftf_mj.envs.gym_env:FormationEnv",
    "ftf_mj/Manipulators-v0": "ftf_mj.envs.gym_env:ManipulatorsEnv",
}


def _register_envs() -> None:
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in registry:
            # no max_episode_steps: the env truncates itself after ``duration`` (it depends
            # on dt and frame_skip); no "human" render mode (aborts headless)
            register(id=env_id, entry_point=entry_point)


_register_envs()
