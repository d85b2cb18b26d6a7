"""ftf_mj: fault-tolerant formation tracking (Feng & Hu) as a MuJoCo benchmark.

Importing the package registers the Gymnasium ids (``gymnasium.make(ENV_IDS[0])``); the entry
points are strings, so nothing heavy (MuJoCo, the envs) is imported until an env is made.

``make_model(scenario)`` gives a MuJoCo model and data with the paper's whole closed loop
inside (faults, plant terms, leader, estimator and controller in the model's own engine
plugin instance, the controller states in ``act``): any ``mujoco.mj_step`` loop,
``mujoco.rollout`` or MuJoCo's viewer then runs it::

    import mujoco, ftf_mj
    model, data = ftf_mj.make_model("manipulators")
    for _ in range(30_000):
        mujoco.mj_step(model, data)          # 6 s of Example B (its preset's dt = 2e-4)
    mujoco.mj_resetData(model, data)         # back to t = 0, controller included
"""

import re
from pathlib import Path

__version__ = "0.1.0"

#: Gymnasium ids -> (entry point, registered kwargs, max_episode_steps). The v1 tasks run at
#: dt = 1e-3 s with a 10 ms control period; ``ftf_mj.envs.gym_env.FtfEnvBase``
#: documents them (Version History: what v0 keeps).
_V1 = "ftf_mj.envs.gym_env:"
ENV_SPECS = {
    "ftf_mj/Formation-v1": (_V1 + "FormationEnv", {}, 500),
    "ftf_mj/FormationNoFaults-v1": (_V1 + "FormationEnv", {"faults": "off"}, 500),
    "ftf_mj/FormationRandomFaults-v1": (_V1 + "FormationEnv",
                                        {"randomize": ("initial", "faults")}, 500),
    "ftf_mj/FormationRandomGraph-v1": (_V1 + "FormationEnv",
                                       {"randomize": ("initial", "graph")}, 500),
    "ftf_mj/Manipulators-v1": (_V1 + "ManipulatorsEnv", {}, 300),
    "ftf_mj/ManipulatorsNoFaults-v1": (_V1 + "ManipulatorsEnv", {"faults": "off"}, 300),
    "ftf_mj/ManipulatorsRandomFaults-v1": (_V1 + "ManipulatorsEnv",
                                           {"randomize": ("initial", "faults")}, 300),
    "ftf_mj/ManipulatorsRandomGraph-v1": (_V1 + "ManipulatorsEnv",
                                          {"randomize": ("initial", "graph")}, 300),
    # legacy: the scenario's dt and 30 s, frame_skip 1, the dict observation, the cost reward
    "ftf_mj/Formation-v0": ("ftf_mj.envs.legacy:FormationEnvV0", {}, None),
    "ftf_mj/Manipulators-v0": ("ftf_mj.envs.legacy:ManipulatorsEnvV0", {}, None),
}
#: The ladder (``ftf_mj.ladder``, ``ftf_mj.envs.ladder_env``): rungs L0..L4 of each domain's
#: task, 10 s episodes of 1000 steps at the 10 ms control period.
_V2 = "ftf_mj.envs.ladder_env:"
LADDER_TASKS = {"Formation": _V2 + "FormationLadderEnv",
                "Manipulators": _V2 + "ManipulatorsLadderEnv"}
LADDER_IDS = [f"ftf_mj/{task}-L{k}-v2" for task in LADDER_TASKS for k in range(5)]
ENV_SPECS.update({f"ftf_mj/{task}-L{k}-v2": (entry, {"rung": k}, 1000)
                  for task, entry in LADDER_TASKS.items() for k in range(5)})
#: Entry point -> the vector entry point of its ids (``gym.make_vec(id, num_envs=K,
#: vectorization_mode="vector_entry_point")``: K simulations stepped natively together).
_VECTOR = {_V1 + "FormationEnv": "ftf_mj.envs.vector_env:formation_vector_env",
           _V1 + "ManipulatorsEnv": "ftf_mj.envs.vector_env:manipulators_vector_env",
           _V2 + "FormationLadderEnv": "ftf_mj.envs.vector_env:formation_ladder_vector_env",
           _V2 + "ManipulatorsLadderEnv": "ftf_mj.envs.vector_env:manipulators_ladder_vector_env"}
#: Gymnasium ids -> entry points (namespaced and versioned).
ENV_IDS = {env_id: spec[0] for env_id, spec in ENV_SPECS.items()}
#: The v1 tasks (legacy since the ladder; the leaderboard's former page).
TASK_IDS = [env_id for env_id in ENV_SPECS if env_id.endswith("-v1")]


def _register_envs() -> None:
    try:
        from gymnasium.envs.registration import register, registry  # here: the guard below
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return
    for env_id, (entry_point, kwargs, max_steps) in ENV_SPECS.items():
        if env_id not in registry:
            # v0: no max_episode_steps (the env truncates itself after ``duration``); no
            # "human" render mode (it aborts headless runs)
            register(id=env_id, entry_point=entry_point, kwargs=dict(kwargs),
                     max_episode_steps=max_steps, vector_entry_point=_VECTOR.get(entry_point))


_register_envs()


def make_model(scenario="manipulators", overrides=()):
    """(MjModel, MjData) of a scenario (a preset name or a ``Scenario``) with its controller's
    compiled law inside (the paper's by default), at the keyframe ``initial`` (t = 0).
    ``overrides``: ``key=value`` strings as the CLI's ``--set``. The closed loop is the model's
    own MuJoCo engine plugin instance (``ftf_mj.native``): nothing process-wide is installed,
    and ``mj_resetData`` or a new ``MjData(model)`` start it again at t = 0."""
    # Imported here, not at the top: ``import ftf_mj`` (which every submodule import runs
    # first) stays light, and the simulation modules import this package.
    from ftf_mj.config import Scenario, apply_overrides
    from ftf_mj.controllers import make_controller
    from ftf_mj.errors import ConfigError
    from ftf_mj.graph import build_graph
    from ftf_mj.scenarios import get_scenario
    from ftf_mj.sim.loop import Simulation, native_law

    if not isinstance(scenario, (str, Scenario)):
        raise ConfigError(f"make_model: scenario must be a preset name or a Scenario, got "
                          f"{scenario!r}")
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    sc = apply_overrides(sc, overrides)
    graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
    law = make_controller(sc, graph)
    if not native_law(sc, law):
        raise ConfigError(f"controller {sc.controller!r} with sim.law = {sc.sim.law!r} has no "
                          f"compiled kernel; make_model needs a compiled law, sim.law=native")
    sim = Simulation(sc, graph, law=law)
    return sim.model, sim.data


def load_model(path):
    """(MjModel, MjData) of an MJCF file written by ``--export-xml`` (``Simulation.to_xml``):
    the ftf_mj engine plugins it declares are registered first (a user's compiled law: import
    its module before), the data starts at the keyframe ``initial``."""
    # Imported here, as in make_model: ``import ftf_mj`` stays light.
    import mujoco

    from ftf_mj.native.plugin import register_named
    from ftf_mj.native.plugin_abi import compiling

    text = Path(path).read_text()
    for name in dict.fromkeys(re.findall(r'plugin="(ftf_mj\.[^"]+)"', text)):
        register_named(name)
    with compiling():
        model = mujoco.MjModel.from_xml_path(str(path))
    return model, mujoco.MjData(model)
