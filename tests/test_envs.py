"""The Gymnasium, PettingZoo and dm_env faces and the policies (issue #5).

Episodes are short (a few hundred physics steps at most); the horizon of the reproduction
test is 0.5 s simulated. Seeds are passed in, never drawn.
"""

import inspect
import re
import unittest
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from dm_env import test_utils
from gymnasium.utils.env_checker import check_env, data_equivalence
from pettingzoo.test import parallel_api_test, parallel_seed_test
from pettingzoo.test.state_test import state_test
from pettingzoo.utils.conversions import parallel_to_aec

import ftf_mj
from ftf_mj.controllers import controller_names, make_controller
from ftf_mj.controllers.policies import ControllerPolicy, PaperPolicy
from ftf_mj.envs import (ACTION_BOUND, FormationTrackingEnv, agent_view, dm_environment,
                         make_env, parallel_env)
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.config import override
from ftf_mj.sim.loop import rollout

# The README's example for RL users (tests/test_envs.py runs it; the README must quote it).
README_SNIPPET = '''\
import gymnasium as gym, ftf_mj
env = gym.make("ftf_mj/Formation-v0", dt=1e-3, frame_skip=10, duration=2.0, normalize_actions=True)
obs, info = env.reset(seed=0)
for _ in range(200):
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    if terminated or truncated:
        obs, info = env.reset()
env.close()
'''

DEFAULT_EDGES = [[0, 1], [1, 2], [2, 3], [1, 4], [4, 5], [5, 6]]  # the "default" preset, N = 6


@pytest.fixture(autouse=True)
def _quiet_inf_bounds():
    # Observations are unbounded physical quantities: check_env's "-inf is probably too low"
    # warnings are expected.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
        yield


# -- Gymnasium ----------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", sorted(ftf_mj.ENV_IDS))
def test_check_env_passes(env_id):
    assert env_id in gym.registry
    env = gym.make(env_id, duration=0.002)  # 20 physics steps
    check_env(env.unwrapped)  # includes the rgb_array render check through env.spec
    env.close()


@pytest.mark.parametrize("env_id", sorted(ftf_mj.ENV_IDS))
def test_render_rgb_array_headless(env_id):
    env = gym.make(env_id, duration=0.001, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8


def test_bad_kwargs_fail_with_a_clear_message():
    with pytest.raises(TypeError, match="frameskip"):
        gym.make("ftf_mj/Formation-v0", frameskip=2)
    with pytest.raises(ConfigError, match="gains.k22"):
        gym.make("ftf_mj/Formation-v0", overrides={"gains.k22": 1.0})
    with pytest.raises(ConfigError, match="frame_skip"):
        gym.make("ftf_mj/Formation-v0", frame_skip=0)
    with pytest.raises(ConfigError, match="kind"):
        gym.make("ftf_mj/Formation-v0", scenario="manipulators")
    with pytest.raises(ConfigError, match="randomize.*'weather'"):
        gym.make("ftf_mj/Manipulators-v0", randomize=["weather"])
    with pytest.raises(ConfigError, match="human"):  # gym.make would wrap it in HumanRendering
        make_env("agents", render_mode="human")
    env = make_env("agents", duration=0.001)
    with pytest.raises(ConfigError, match="'seeds'"):
        env.reset(options={"seeds": 1})


def test_overrides_and_scenario_names_reach_the_core():
    env = gym.make("ftf_mj/Formation-v0", scenario="agents-paper",
                   overrides={"graph.preset": "custom", "graph.edges": DEFAULT_EDGES + [[0, 4]],
                              "gains.k2": "40"}, duration=0.001).unwrapped
    assert env.scenario.name == "agents-paper" and env.scenario.gains.k2 == 40.0
    assert env.simulation.graph.pinning[3] == 1.0
    assert env.episode_steps == 10


def test_docstring_documents_every_argument_with_its_default():
    doc = inspect.getdoc(FormationTrackingEnv)
    for section in ("Description", "Action Space", "Observation Space", "Reward",
                    "Starting State", "Episode End", "Arguments", "Version History"):
        assert f"## {section}" in doc
    args = doc.split("## Arguments")[1].split("## Version History")[0]
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^(\w+)\s{2,}(\S+)", args, re.MULTILINE)}
    for name, p in inspect.signature(FormationTrackingEnv.__init__).parameters.items():
        if name in ("self", "scenario"):
            continue
        assert name in rows, f"argument {name} is not documented"
        assert rows[name] == repr(p.default).replace("'", '"'), name
    for kind, bound in ACTION_BOUND.items():
        assert f"{bound!r}" in args, kind
    env = make_env("manipulators", duration=0.001)
    for key in env.observation_space.spaces:
        assert re.search(rf"^{key}\s", doc, re.MULTILINE), f"observation field {key} undocumented"


def test_spaces_are_float32_and_observation_matches():
    env = make_env("manipulators", duration=0.001)
    assert env.action_space.dtype == np.float32 and env.action_space.shape == (6, 2)
    obs, _ = env.reset(seed=0)
    for key, space in env.observation_space.spaces.items():
        assert obs[key].dtype == np.float32 == space.dtype, key
    assert env.observation_space.contains(obs)


def test_actions_normalize_and_clip():
    env = make_env("agents", duration=0.001, normalize_actions=True)
    b = ACTION_BOUND["agents"]
    assert env.action_space.high.max() == 1.0
    a = np.full((6, 2), 0.5)
    a[0, 0] = 3.0
    u = env.input_from_action(a)
    assert u[1, 1] == 0.5 * b and u[0, 0] == b  # clipped to the Box, then scaled


def test_divergence_terminates_with_cause_and_a_finite_observation():
    env = make_env("agents", duration=0.01, clip_actions=False)
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.full((6, 2), 1e11))
    assert terminated and not truncated
    assert info["divergence"]["quantity"] == "ctrl" and reward == -env.divergence_penalty
    assert env.observation_space.contains(obs)


def test_truncated_at_episode_length():
    env = make_env("agents", duration=0.001, dt=1e-4, frame_skip=2)
    env.reset(seed=0)
    ends = [env.step(np.zeros((6, 2)))[3] for _ in range(5)]
    assert ends == [False] * 4 + [True]
    assert env.simulation.steps == 10


def _episode(env, seed, actions, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, info)]
    for a in actions:
        out.append(env.step(a))
    return out


def test_same_seed_same_episode_exactly():
    actions = np.random.default_rng(7).uniform(-50, 50, (20, 6, 2))
    a = make_env("manipulators", duration=0.01, randomize=True)
    b = make_env("manipulators", duration=0.01, randomize=True)
    ea, eb = _episode(a, 3, actions), _episode(b, 3, actions)
    assert a.scenario == b.scenario
    assert data_equivalence(ea, eb)


def test_different_seeds_with_randomisation_differ():
    a = make_env("agents", duration=0.01, randomize=True)
    obs1, _ = a.reset(seed=1)
    sc1, graph1 = a.scenario, a.graph.edges
    obs2, _ = a.reset(seed=2)
    assert not np.array_equal(obs1["position"], obs2["position"])  # initial states
    assert sc1.faults != a.scenario.faults  # fault magnitudes and onset
    assert graph1 != a.graph.edges  # random graphs
    fixed = make_env("agents", duration=0.01)  # randomisation off: the seed changes nothing
    assert data_equivalence(fixed.reset(seed=1)[0], fixed.reset(seed=2)[0])


def test_non_neighbour_information_is_absent():
    # Default graph: follower 3 (row 2) hears follower 2 only. Perturbing follower 5 (not a
    # neighbour) must leave everything follower 3 sees unchanged, bit for bit; perturbing
    # follower 2 must not.
    env = make_env("agents", duration=0.01)
    q0, v0 = env.simulation.initial_state()
    actions = np.random.default_rng(0).uniform(-20, 20, (15, 6, 2))

    def views(row_moved):
        q = np.array(q0)
        if row_moved is not None:
            q[row_moved] += [0.7, -0.4]
        episode = _episode(env, 0, actions, {"qpos": q, "qvel": v0})
        return [agent_view(step[0], 2) for step in episode]

    reference = views(None)
    assert data_equivalence(reference, views(4))
    assert not data_equivalence(reference, views(1))
    obs = env.reset(seed=0)[0]
    assert np.all(obs["leader"][1:] == 0) and obs["leader_mask"].tolist() == [1, 0, 0, 0, 0, 0]


# -- policies ---------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", ["agents", "manipulators"])
def test_paper_policy_through_env_reproduces_rollout(scenario):
    # float64 observations, no clipping, one physics step per env step: the policy must see
    # exactly what rollout's controller sees, so the trajectories agree to round-off (1e-9).
    # The env samples the policy once per step, so the reference is the sampled numpy law.
    env = make_env(scenario, duration=0.5, observation_dtype="float64", clip_actions=False)
    result = rollout(override(env.scenario, "sim.law", "numpy"), simulation=None)
    policy = PaperPolicy.for_env(env)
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


def test_paper_policy_degrades_when_a_leader_link_is_removed():
    # Arms (the paper's law runs through this horizon). Graph A pins follower 4 as well as 1;
    # graph B is the default, where 4 only hears 1. Without its leader link follower 4 (and 5,
    # 6 behind it) must estimate the leader through the chain: larger estimation error, while
    # followers 1-3, whose in-neighbourhoods are the same, are unaffected bit for bit.
    def estimation_errors(edges):
        env = make_env("manipulators", duration=0.2, observation_dtype="float64",
                       clip_actions=False,
                       overrides={"graph.preset": "custom", "graph.edges": edges})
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


def test_baseline_policies_run_and_consensus_is_registered():
    for kind in ("agents", "manipulators"):
        assert {"paper", "pd", "consensus"} <= set(controller_names(kind))
    env = make_env("agents", duration=0.005, normalize_actions=True)
    for name in ("pd", "consensus"):
        policy = ControllerPolicy.for_env(env, name)
        obs, _ = env.reset(seed=0)
        policy.reset()
        for _ in range(env.episode_steps):
            action = policy.act(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            assert not terminated
        assert truncated
    sc = env.scenario
    ctrl = make_controller(sc, env.simulation.graph, "consensus")
    assert ctrl.initial_state(env.simulation.observe()) == {}


# -- PettingZoo -------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", ["agents", "manipulators"])
def test_parallel_api(scenario):
    env = parallel_env(scenario, duration=0.005, normalize_actions=True)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="ignoring unknown reset option")
        parallel_api_test(env, num_cycles=100)
    assert env.possible_agents[0] == ("agent_1" if scenario == "agents" else "arm_1")
    obs, _ = env.reset(seed=0)
    assert env.observation_space("agent_1" if scenario == "agents" else "arm_1").contains(
        obs[env.possible_agents[0]])


def test_parallel_seed_and_state():
    parallel_seed_test(lambda: parallel_env("manipulators", duration=0.003, randomize=True),
                       num_cycles=50)
    par = parallel_env("agents", duration=0.003)
    state_test(parallel_to_aec(parallel_env("agents", duration=0.003)), par, num_cycles=5)
    par.reset(seed=0)
    assert par.state().shape == par.state_space.shape and par.state().dtype == np.float32


# -- dm_env -----------------------------------------------------------------------------------


class DmEnvAgentsTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return dm_environment("agents", seed=0, duration=0.001)  # 10 steps: LAST is reached


class DmEnvManipulatorsTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return dm_environment("manipulators", seed=0, duration=0.001, normalize_actions=True)


# -- README -----------------------------------------------------------------------------------


def test_readme_snippet_runs():
    exec(compile(README_SNIPPET, "README snippet", "exec"), {})  # noqa: S102 (our own text)


def test_readme_quotes_the_snippet():
    readme = Path(__file__).resolve().parents[1] / "README.md"
    text = readme.read_text() if readme.exists() else ""
    if 'gym.make("ftf_mj/' not in text:
        pytest.skip("README has no Gymnasium example yet")
    assert README_SNIPPET in text
