"""The Gymnasium tasks, PettingZoo and dm_env faces, policies, leaderboard and pictures.

Episodes here are short (a few to a few hundred env steps); seeds are passed in, never drawn.
Equality checks are exact (``data_equivalence``: same seed, same state -> the same bits) unless
a tolerance is stated with its reason.
"""

import copy
import inspect
import pickle
import re
import sys
import unittest
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from dm_env import test_utils
from gymnasium.utils.env_checker import check_env, data_equivalence
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
)
from pettingzoo.test.state_test import state_test
from pettingzoo.utils.conversions import parallel_to_aec

import ftf_mj
from ftf_mj.config import override
from ftf_mj.controllers import controller_names, make_controller
from ftf_mj.controllers.policies import ControllerPolicy, PaperPolicy
from ftf_mj.envs import (
    ACTION_BOUND,
    FormationTrackingEnv,
    FtfEnvBase,
    agent_view,
    dm_environment,
    formation_v1,
    make_env,
    manipulators_v1,
    parallel_env,
)
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.sim.loop import rollout

ROOT = Path(__file__).resolve().parents[1]

# The README's example for RL users (tests/test_envs.py runs it; the README must quote it).
README_SNIPPET = '''\
import gymnasium as gym, ftf_mj
env = gym.make("ftf_mj/Manipulators-L2-v2")   # actions in [-1, 1] (u = 200 N m x action)
obs, info = env.reset(seed=0)                   # flat per-follower rows, scaled, in [-10, 10]
for _ in range(1000):
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    if terminated or truncated:                 # reward in [0, 1]; a divergence terminates
        obs, info = env.reset()
env.close()
'''

DEFAULT_EDGES = [[0, 1], [1, 2], [2, 3], [1, 4], [4, 5], [5, 6]]  # the "default" preset, N = 6
V1 = sorted(ftf_mj.TASK_IDS)
#: v0's behaviour through the v1 class (the dictionary face, the scenario's dt, one physics
#: step per env step, raw inputs, no randomisation)
V0_KW = {"observation": "dict", "reward": "cost", "dt": None, "frame_skip": 1,
         "normalize_actions": False, "randomize": False}


@pytest.fixture(autouse=True)
def _quiet_checker_warnings():
    # The dict observation is unbounded physical quantities (check_env's "-inf" warning); v0
    # ids are deprecated by v1 (gym.make's "out of date" warning).
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
        warnings.filterwarnings("ignore", message=".*out of date.*")
        yield


def _zero(env):
    return np.zeros(env.action_space.shape, env.action_space.dtype)


# -- Gymnasium: registration and the checker ----------------------------------------------------


def test_v1_tasks_are_registered_with_their_defaults():
    assert len(V1) == 8 and "ftf_mj/Formation-v0" in gym.registry
    for env_id in V1:
        spec = gym.spec(env_id)
        agents = "Formation" in env_id
        assert spec.max_episode_steps == (500 if agents else 300)
        env = gym.make(env_id)
        base = env.unwrapped
        assert base.control_period == pytest.approx(0.01) and base.scenario.sim.dt == 1e-3
        assert base.frame_skip == 10 and base.episode_steps == spec.max_episode_steps
        assert env.action_space.low.min() == -1.0 and env.action_space.high.max() == 1.0
        assert isinstance(env.observation_space, gym.spaces.Box)
        assert env.observation_space.dtype == np.float32
        assert np.all(np.isfinite(env.observation_space.low))
        assert env.observation_space.shape == (6 * (39 if agents else 45),)
        if "NoFaults" in env_id:
            assert base.scenario.faults.coefficient.kind == "none"
        env.close()


@pytest.mark.parametrize("env_id", sorted(ftf_mj.ENV_IDS))
def test_check_env_passes(env_id):
    kw = {"duration": 0.05} if env_id in V1 + ftf_mj.LADDER_IDS else {"duration": 0.002}
    env = gym.make(env_id, **kw)
    check_env(env.unwrapped)  # includes the rgb_array render check through env.spec
    env.close()


@pytest.mark.parametrize("scenario", ["agents", "manipulators"])
def test_render_rgb_array_headless_720p(scenario):
    env = make_env(scenario, duration=0.02, render_mode="rgb_array", width=1280, height=720)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (720, 1280, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # not a blank picture


def test_importing_the_envs_leaves_mujoco_gl_alone():
    # MUJOCO_GL is chosen at the first renderer (render.headless_gl), never at import
    import os
    import subprocess

    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = "import os, ftf_mj.envs, ftf_mj.envs.video; print(os.environ.get('MUJOCO_GL'))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "None"


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("ftf_mj/Formation-v1", num_envs=2, vectorization_mode=mode,
                        duration=0.03)
    obs, _ = envs.reset(seed=[0, 1])
    assert obs.shape == (2,) + envs.single_observation_space.shape
    assert not np.array_equal(obs[0], obs[1])  # different seeds, different initial states
    for _ in range(4):  # past the 3-step episode: autoreset
        obs, reward, terminated, truncated, _ = envs.step(
            np.zeros((2,) + envs.single_action_space.shape, np.float32))
        assert np.all(reward <= 0) and np.all(reward >= -1.1)
    envs.close()


def test_sb3_check_env():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    for scenario in ("agents", "manipulators"):
        env = make_env(scenario, duration=0.05)
        sb3.check_env(env, warn=True)
        env.close()


def test_bad_kwargs_fail_with_a_clear_message():
    with pytest.raises(TypeError, match="frameskip"):
        gym.make("ftf_mj/Formation-v1", frameskip=2)
    with pytest.raises(ConfigError, match="gains.k22"):
        gym.make("ftf_mj/Formation-v1", overrides={"gains.k22": 1.0})
    with pytest.raises(ConfigError, match="frame_skip"):
        gym.make("ftf_mj/Formation-v1", frame_skip=0)
    with pytest.raises(ConfigError, match="kind"):
        gym.make("ftf_mj/Formation-v1", scenario="manipulators")
    with pytest.raises(ConfigError, match="randomize.*'weather'"):
        gym.make("ftf_mj/Manipulators-v1", randomize=["weather"])
    with pytest.raises(ConfigError, match="human"):  # gym.make would wrap it in HumanRendering
        make_env("agents", render_mode="human")
    with pytest.raises(ConfigError, match="controller"):
        make_env("agents", controller="pd")
    with pytest.raises(ConfigError, match="faults"):
        make_env("agents", faults="random")
    env = make_env("agents", duration=0.01)
    with pytest.raises(ConfigError, match="'seeds'"):
        env.reset(options={"seeds": 1})


def test_overrides_and_scenario_names_reach_the_core():
    env = gym.make("ftf_mj/Formation-v1", scenario="agents-paper",
                   overrides={"graph.preset": "custom", "graph.edges": DEFAULT_EDGES + [[0, 4]],
                              "gains.k2": "40"}, duration=0.1).unwrapped
    assert env.scenario.name == "agents-paper" and env.scenario.gains.k2 == 40.0
    assert env.simulation.graph.pinning[3] == 1.0
    assert env.episode_steps == 10


def test_the_base_and_the_tasks_are_named_for_what_they_are():
    from ftf_mj.envs import FormationEnv, ManipulatorsEnv

    assert FormationTrackingEnv is FtfEnvBase  # the former name of the shared base
    assert issubclass(FormationEnv, FtfEnvBase) and issubclass(ManipulatorsEnv, FtfEnvBase)
    assert make_env("agents", duration=0.01).domain == FormationEnv.DOMAIN
    with pytest.raises(ConfigError, match="needs kind"):
        FormationEnv("manipulators", duration=0.01)


def test_docstring_documents_every_argument_with_its_default():
    doc = inspect.getdoc(FtfEnvBase)
    for section in ("Description", "Action Space", "Observation Space", "Reward",
                    "Starting State", "Episode End", "Arguments", "Version History"):
        assert f"## {section}" in doc
    args = doc.split("## Arguments")[1].split("## Version History")[0]
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^(\w+)\s{2,}(\S+)", args, re.MULTILINE)}
    for name, p in inspect.signature(FtfEnvBase.__init__).parameters.items():
        if name in ("self", "scenario"):
            continue
        assert name in rows, f"argument {name} is not documented"
        assert rows[name] == repr(p.default).replace("'", '"'), name
    for kind, bound in ACTION_BOUND.items():
        assert f"{bound!r}" in args, kind
    env = make_env("manipulators", duration=0.01, observation="dict")
    for key in env.observation_space.spaces:
        assert re.search(rf"^{key}\s", doc, re.MULTILINE), f"observation field {key} undocumented"
    for group in ("est_err", "leader_err", "nb_rel", "nb_weight", "phase"):
        assert re.search(rf"^{group}\s", doc, re.MULTILINE), group


def test_dict_observation_is_float32_and_matches_its_space():
    env = make_env("manipulators", duration=0.01, observation="dict")
    assert env.action_space.dtype == np.float32 and env.action_space.shape == (6, 2)
    obs, _ = env.reset(seed=0)
    for key, space in env.observation_space.spaces.items():
        assert obs[key].dtype == np.float32 == space.dtype, key
    assert env.observation_space.contains(obs)


def test_actions_normalize_and_clip():
    env = make_env("agents", duration=0.01)
    b = ACTION_BOUND["agents"]
    assert env.action_space.high.max() == 1.0
    a = np.full((6, 2), 0.5)
    a[0, 0] = 3.0
    u = env.input_from_action(a)
    assert u[1, 1] == 0.5 * b and u[0, 0] == b  # clipped to the Box, then scaled


# -- seeds, episodes, rewards, metrics ----------------------------------------------------------


def _episode(env, seed, actions, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, info)]
    for a in actions:
        out.append(env.step(a))
    return out


@pytest.mark.parametrize("env_id", ["ftf_mj/Formation-v1", "ftf_mj/ManipulatorsRandomFaults-v1",
                                    "ftf_mj/FormationRandomGraph-v1"])
def test_reset_seed_draws_the_episode(env_id):
    actions = np.random.default_rng(7).uniform(-0.05, 0.05, (8, 6, 2))
    a, b = gym.make(env_id, duration=0.1), gym.make(env_id, duration=0.1)
    assert data_equivalence(_episode(a, 3, actions), _episode(b, 3, actions))
    obs1, _ = a.reset(seed=1)
    sc1, graph1 = a.unwrapped.scenario, a.unwrapped.graph.edges
    obs2, _ = a.reset(seed=2)
    assert not np.array_equal(obs1, obs2)  # the initial state is drawn from the seed
    if "RandomFaults" in env_id:
        assert sc1.faults != a.unwrapped.scenario.faults
    if "RandomGraph" in env_id:
        assert graph1 != a.unwrapped.graph.edges
    fixed = make_env("agents", duration=0.01, randomize=False)  # nothing drawn: seeds equal
    assert data_equivalence(fixed.reset(seed=1)[0], fixed.reset(seed=2)[0])


def test_bounded_reward_terms_and_episode_metrics():
    env = gym.make("ftf_mj/Manipulators-v1", duration=0.2)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for k in range(20):
        _, reward, terminated, truncated, info = env.step(rng.uniform(-0.02, 0.02, (6, 2)))
        assert -1.1 <= reward <= 0.0 and not terminated
        assert reward == pytest.approx(info["reward_tracking"] + info["reward_effort"], abs=1e-12)
        assert -1.0 <= info["reward_tracking"] <= 0 and -0.1 <= info["reward_effort"] <= 0
        assert ("metrics" in info) == (k == 19)
    m = info["metrics"]
    assert truncated and m["steps"] == 20 and not m["diverged"]
    for key in ("return", "rms_tracking_error", "mean_rms_tracking_error", "settling_time",
                "effort", "max_abs_input", "success"):
        assert key in m


def test_divergence_is_charged_the_worst_reward_for_every_remaining_step():
    env = make_env("agents", duration=0.1, clip_actions=False)
    env.reset(seed=0)
    env.step(_zero(env))
    obs, reward, terminated, truncated, info = env.step(np.full((6, 2), 1e8))
    assert terminated and not truncated
    assert info["divergence"]["quantity"] == "ctrl"
    assert reward == pytest.approx(env.worst_reward * (env.episode_steps - 1), rel=1e-12)
    assert info["metrics"]["diverged"] and not info["metrics"]["success"]
    assert env.observation_space.contains(obs)
    # the diverged return is no better than any finite episode's (each step >= worst)
    assert info["metrics"]["return"] <= env.worst_reward * (env.episode_steps - 1)


def test_legacy_v0_divergence_and_truncation():
    env = make_env("agents", duration=0.01, clip_actions=False, **V0_KW)
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.full((6, 2), 1e11))
    assert terminated and reward == -env.divergence_penalty
    env = make_env("agents", duration=0.001, **{**V0_KW, "dt": 1e-4, "frame_skip": 2})
    env.reset(seed=0)
    ends = [env.step(_zero(env))[3] for _ in range(5)]
    assert ends == [False] * 4 + [True]
    assert env.simulation.steps == 10


def test_stepping_after_the_end_before_reset_or_after_close_raises():
    env = gym.make("ftf_mj/Formation-v1", duration=0.02)
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(_zero(env))
    env.reset(seed=0)
    env.step(_zero(env))
    assert env.step(_zero(env))[3]
    with pytest.raises(RuntimeError, match="ended"):
        env.unwrapped.step(_zero(env))
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match="close"):
        env.unwrapped.step(_zero(env))


# -- pickling -----------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id,kwargs", [
    ("ftf_mj/Formation-v1", {}),
    ("ftf_mj/ManipulatorsRandomFaults-v1", {}),
    ("ftf_mj/FormationRandomGraph-v1", {"observation": "dict"}),
    ("ftf_mj/Manipulators-v1", {"controller": "paper"}),
])
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_pickle_and_deepcopy_continue_exactly(env_id, kwargs, how):
    env = gym.make(env_id, duration=0.2, **kwargs)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(6):
        env.step(rng.uniform(-0.05, 0.05, (6, 2)))
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    actions = rng.uniform(-0.05, 0.05, (16, 6, 2))  # past the end: 20 steps in all
    a = [env.step(x) for x in actions[:14]]
    b = [twin.step(x) for x in actions[:14]]
    assert data_equivalence(a, b)  # bit for bit, metrics at the end included
    assert a[-1][3] and "metrics" in a[-1][4]
    assert data_equivalence(env.reset(seed=9), twin.reset(seed=9))  # the seeded draws too
    env.close()
    twin.close()


# -- information pattern ------------------------------------------------------------------------


def test_non_neighbour_information_is_absent():
    # Default graph: follower 3 (row 2) hears follower 2 only. Perturbing follower 5 (not a
    # neighbour) must leave follower 3's flat row and dict view unchanged, bit for bit;
    # perturbing follower 2 must not.
    env = make_env("agents", duration=0.15, randomize=False)
    q0, v0 = env.simulation.initial_state()
    actions = np.random.default_rng(0).uniform(-0.02, 0.02, (15, 6, 2))

    def views(row_moved):
        q = np.array(q0)
        if row_moved is not None:
            q[row_moved] += [0.7, -0.4]
        env.reset(seed=0, options={"qpos": q, "qvel": v0})
        out = [(env.agent_rows(env._last_obs)[2], agent_view(env.dict_observation(), 2))]
        for a in actions:
            obs = env.step(a)[0]
            out.append((env.agent_rows(obs)[2], agent_view(env.dict_observation(), 2)))
        return out

    reference = views(None)
    assert data_equivalence(reference, views(4))
    assert not data_equivalence(reference, views(1))
    d = env.dict_observation()
    assert np.all(d["leader"][1:] == 0) and d["leader_mask"].tolist() == [1, 0, 0, 0, 0, 0]
    rows = env.agent_rows(env._last_obs)
    names = env.feature_names
    assert np.all(rows[1:, names.index("leader_err_x")] == 0)


# -- policies -----------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", ["agents", "manipulators"])
def test_sampled_paper_law_through_env_reproduces_rollout(scenario):
    # float64 dict observations, no clipping, one physics step per env step: the policy must
    # see exactly what rollout's controller sees, so the trajectories agree to round-off
    # (1e-9: the same operations in the same order; the margin covers libm differences).
    env = make_env(scenario, duration=0.5, observation_dtype="float64", clip_actions=False,
                   **V0_KW)
    result = rollout(override(env.scenario, "sim.law", "numpy"), simulation=None)
    policy = ControllerPolicy.for_env(env, "paper")
    obs, _ = env.reset(seed=0)
    policy.reset()
    positions, inputs, status = [], [], "completed"
    while True:
        try:
            u = policy.act(obs)
        except Divergence:
            status = "diverged"
            break
        positions.append(obs["position"])
        inputs.append(u)
        obs, _, terminated, truncated, _ = env.step(u)
        if terminated:  # rollout records a step only once sim.step has succeeded
            positions.pop()
            inputs.pop()
            status = "diverged"
            break
        if truncated:
            break
    assert status == result.status
    every = env.scenario.sim.record_every
    traj = result.trajectory
    k = len(traj["t"])
    assert len(positions[::every]) == k
    np.testing.assert_allclose(np.array(positions[::every]), traj["position"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(inputs[::every]), traj["u"], rtol=0, atol=1e-9)


def test_native_paper_env_equals_the_compiled_rollout():
    # controller="paper", no randomisation: the env steps the same compiled closed loop as
    # rollout's native law, so positions agree exactly at the recorded frames.
    env = make_env("manipulators-v1", duration=0.3, randomize=False, controller="paper",
                   observation="dict", observation_dtype="float64")
    sc = override(env.scenario, "sim.record_every", 10)
    result = rollout(sc)
    obs, _ = env.reset(seed=0)
    positions = [obs["position"]]
    for _ in range(env.episode_steps - 1):
        obs = env.step(None)[0]
        positions.append(obs["position"])
    np.testing.assert_array_equal(np.array(positions), result.trajectory["position"])


@pytest.mark.parametrize("env_id", ["ftf_mj/Formation-v1", "ftf_mj/Manipulators-v1"])
def test_paper_law_beats_the_zero_action_at_the_defaults(env_id):
    def ret(name, **kw):
        env = gym.make(env_id, **kw)
        policy = (PaperPolicy.for_env(env) if name == "paper" else None)
        obs, _ = env.reset(seed=0)
        total = 0.0
        while True:
            action = policy.act(obs) if policy else _zero(env)
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            if terminated or truncated:
                return total, info["metrics"]

    paper, metrics = ret("paper", controller="paper")
    zero, _ = ret("zero")
    assert not metrics["diverged"] and paper > zero + 50  # measured margins: > 100


def test_paper_policy_needs_the_native_env():
    env = gym.make("ftf_mj/Formation-v1", duration=0.02)
    with pytest.raises(ConfigError, match="controller='paper'"):
        PaperPolicy.for_env(env)
    native = PaperPolicy.make_env("ftf_mj/Formation-v1", duration=0.02)
    assert PaperPolicy.for_env(native).act(None).shape == (6, 2)


def test_paper_policy_degrades_when_a_leader_link_is_removed():
    # Arms. Graph A pins follower 4 as well as 1; graph B is the default, where 4 only hears
    # 1. Without its leader link follower 4 (and 5, 6 behind it) must estimate the leader
    # through the chain: larger estimation error, while followers 1-3, whose
    # in-neighbourhoods are the same, are unaffected bit for bit.
    def estimation_errors(edges):
        env = make_env("manipulators", duration=0.2, observation_dtype="float64",
                       clip_actions=False,
                       overrides={"graph.preset": "custom", "graph.edges": edges},
                       **{**V0_KW, "dt": None})
        policy = ControllerPolicy.for_env(env, "paper")
        obs, info = env.reset(seed=0)
        policy.reset()
        errors, estimates = [], []
        for _ in range(env.episode_steps):
            u = policy.act(obs)
            errors.append(np.linalg.norm(policy.state["xhat"] - info["leader"], axis=-1).max(-1))
            estimates.append(policy.state["xhat"].copy())
            obs, _, terminated, _, info = env.step(u)
            assert not terminated
        return np.array(errors), np.array(estimates), obs

    err_a, est_a, _ = estimation_errors(DEFAULT_EDGES + [[0, 4]])
    err_b, est_b, obs_b = estimation_errors(DEFAULT_EDGES)
    assert obs_b["leader_mask"][3] == 0 and np.all(obs_b["leader"][3] == 0)
    np.testing.assert_array_equal(est_a[:, :3], est_b[:, :3])
    mean_a, mean_b = err_a.mean(axis=0), err_b.mean(axis=0)
    assert mean_b[3] > 1.2 * mean_a[3]  # follower 4 without its leader link
    assert np.all(mean_b[3:] > mean_a[3:])
    assert mean_a[3] == pytest.approx(mean_a[0], rel=1e-9)  # pinned 4 behaves as pinned 1


def test_baseline_policies_run_on_the_flat_tasks():
    for kind in ("agents", "manipulators"):
        assert {"paper", "pd", "consensus"} <= set(controller_names(kind))
    env = gym.make("ftf_mj/FormationNoFaults-v1", duration=0.1)
    for name in ("pd", "consensus"):
        policy = ControllerPolicy.for_env(env, name)
        obs, _ = env.reset(seed=0)
        policy.reset()
        while True:
            obs, _, terminated, truncated, _ = env.step(policy.act(obs))
            assert not terminated
            if truncated:
                break
    sc = env.unwrapped.scenario
    ctrl = make_controller(sc, env.unwrapped.simulation.graph, "consensus")
    assert ctrl.initial_state(env.unwrapped.simulation.observe()) == {}


# -- PettingZoo ---------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", ["agents", "manipulators"])
@pytest.mark.parametrize("observation", ["flat", "dict"])
def test_parallel_api(scenario, observation):
    env = parallel_env(scenario, duration=0.05, observation=observation)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="ignoring unknown reset option")
        parallel_api_test(env, num_cycles=20)
    first = env.possible_agents[0]
    assert first == ("agent_1" if scenario == "agents" else "arm_1")
    obs, _ = env.reset(seed=0)
    assert env.observation_space(first).contains(obs[first])


def test_parallel_seed_state_and_max_cycles():
    parallel_seed_test(lambda: parallel_env("manipulators", duration=0.03,
                                            randomize=("initial", "faults")), num_cycles=10)
    par = parallel_env("agents", duration=0.03)
    state_test(parallel_to_aec(parallel_env("agents", duration=0.03)), par, num_cycles=5)
    par.reset(seed=0)
    assert par.state().shape == par.state_space.shape and par.state().dtype == np.float32
    max_cycles_test(formation_v1)
    max_cycles_test(manipulators_v1)
    assert formation_v1.parallel_env(max_cycles=7).max_cycles == 7


def test_aec_api_and_render():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="ignoring unknown reset option")
        api_test(formation_v1.env(duration=0.05), num_cycles=20)
    render_test(lambda render_mode=None: manipulators_v1.env(
        render_mode=render_mode, duration=0.05, width=96, height=64))


def test_parallel_step_after_the_end_raises():
    par = formation_v1.parallel_env(max_cycles=2)
    with pytest.raises(RuntimeError, match="reset"):
        par.step({})
    par.reset(seed=0)
    for _ in range(2):
        par.step({a: np.zeros(2, np.float32) for a in par.agents})
    assert par.agents == []
    with pytest.raises(RuntimeError, match="ended"):
        par.step({})


def test_supersuit_route_to_sb3_vec_env():
    ss = pytest.importorskip("supersuit")
    par = formation_v1.parallel_env(max_cycles=5)
    vec = ss.pettingzoo_env_to_vec_env_v1(par)
    vec = ss.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="stable_baselines3")
    obs = vec.reset()
    assert obs.shape == (6, 39)
    for _ in range(6):
        obs, rewards, dones, _ = vec.step(np.zeros((6, 2), np.float32))
    assert rewards.shape == (6,)
    vec.close()


# -- dm_env -------------------------------------------------------------------------------------


class DmEnvAgentsTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return dm_environment("agents", seed=0, duration=0.05)  # 5 steps: LAST is reached


class DmEnvManipulatorsDictTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return dm_environment("manipulators", seed=0, duration=0.05, observation="dict")


# -- leaderboard, examples, training, pictures ----------------------------------------------------


def test_leaderboard_evaluates_and_writes(tmp_path):
    from ftf_mj import leaderboard
    from ftf_mj.leaderboard import page
    from ftf_mj.scores import records

    rows = leaderboard.evaluate(["ftf_mj/Manipulators-L0-v2"], ["zero", "random", "paper"],
                                seeds=[0, 1], env_kwargs={"duration": 1.0})
    assert {(r["policy"], r["seed"]) for r in rows} == {
        (p, s) for p in ("zero", "random", "paper") for s in (0, 1)}
    text = page.markdown(rows, "test")
    assert "Example B" in text and "| paper |" in text
    recs = {r["policy"]: r for r in records(rows)}
    assert recs["paper"]["return"] > recs["zero"]["return"]
    page.figure(rows, tmp_path / "lb.png")
    assert (tmp_path / "lb.png").stat().st_size > 0


def test_example_custom_controller_registers_and_runs():
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import custom_controller
    finally:
        sys.path.pop(0)
    rows = custom_controller.main(["--seeds", "0", "--duration", "0.2", "--no-write"])
    assert {"mine", "pd", "zero"} <= {r["policy"] for r in rows}


def test_write_video_and_frames(tmp_path):
    from ftf_mj.envs.video import write_frames, write_video

    path = write_video("agents", tmp_path / "run.gif", duration=0.08, fps=25, width=64,
                       height=48)
    assert path.stat().st_size > 0
    frames = write_frames("manipulators", times=(0.0, 0.05), prefix=str(tmp_path / "f"),
                          width=64, height=48)
    assert [p.name for p in frames] == ["f_0.00s.png", "f_0.05s.png"]


# -- README -------------------------------------------------------------------------------------


def test_readme_snippet_runs():
    exec(compile(README_SNIPPET, "README snippet", "exec"), {})  # noqa: S102 (our own text)


def test_readme_quotes_the_snippet():
    """The README shows exactly the snippet that test_readme_snippet_runs executes (fails if
    the example is gone or drifted)."""
    assert README_SNIPPET in (ROOT / "README.md").read_text()
