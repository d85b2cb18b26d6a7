"""The native vector env (``ftf_mj.envs.vector_env.FtfVectorEnv``).

Member k must be the single env of the same seed, step for step: the vector env runs the same
arithmetic (the single env's step in phases), so every comparison here is exact (``==`` via
``data_equivalence(..., exact=True)``), including across autoresets, with threads, with the
native paper law and with per-episode random graphs. Episodes are shortened (``duration``) so
that autoresets happen within a few dozen steps.
"""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, VectorEnv

import ftf_mj
import ftf_mj.envs  # noqa: F401  (the vector entry points)
from ftf_mj.envs import FtfVectorEnv
from ftf_mj.envs.gym_env import FormationEnv
from ftf_mj.errors import ConfigError

SHORT = 0.1  # s: 10 env steps per episode


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        yield


def _vec(env_id, k, **kwargs):
    return gym.make_vec(env_id, num_envs=k, vectorization_mode="vector_entry_point", **kwargs)


def _actions(rng, k, scale=0.02):
    return rng.uniform(-scale, scale, (k, 6, 2)).astype(np.float32)


def test_every_v1_id_has_a_vector_entry_point():
    for env_id in ftf_mj.TASK_IDS:
        assert gym.spec(env_id).vector_entry_point is not None, env_id


@pytest.mark.parametrize("env_id", ["ftf_mj/Formation-v1", "ftf_mj/Manipulators-v1"])
def test_make_vec_gives_a_batched_native_vector_env(env_id):
    env = _vec(env_id, 3, duration=SHORT)
    assert isinstance(env, VectorEnv) and isinstance(env.unwrapped, FtfVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = env.unwrapped.envs[0]
    assert env.single_observation_space == single.observation_space
    assert env.observation_space.shape == (3,) + single.observation_space.shape
    assert env.action_space.shape == (3, 6, 2)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert info["tracking_error"].shape == (3, 6) and info["_tracking_error"].all()
    obs, reward, term, trunc, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    assert reward.shape == term.shape == trunc.shape == (3,) and reward.dtype == np.float64
    assert np.all(reward <= 0) and np.all(reward >= -1.1)
    assert info["fault_gain"].shape == (3, 6, 2)
    env.close()


@pytest.mark.parametrize("env_id,kwargs", [
    ("ftf_mj/Formation-v1", {}),
    ("ftf_mj/ManipulatorsRandomGraph-v1", {}),  # graphs redrawn at every reset
    ("ftf_mj/FormationRandomFaults-v1", {"observation": "dict"}),
    ("ftf_mj/Manipulators-v1", {"controller": "paper"}),  # the law inside the physics
])
def test_equals_gymnasiums_sync_vector_env_across_autoresets(env_id, kwargs):
    k, steps = 3, 25  # two autoresets per member (10-step episodes)
    ours = _vec(env_id, k, duration=SHORT, nthread=2, **kwargs)
    sync = gym.make_vec(env_id, num_envs=k, vectorization_mode="sync", duration=SHORT, **kwargs)
    a, b = ours.reset(seed=7), sync.reset(seed=7)
    assert data_equivalence(a[0], b[0], exact=True)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(steps):
        act = _actions(rng, k)
        a, b = ours.step(act), sync.step(act)
        for x, y in zip(a[:4], b[:4]):  # obs, reward, terminated, truncated
            assert data_equivalence(x, y, exact=True)
        assert data_equivalence(a[4]["tracking_error"], b[4]["tracking_error"], exact=True)
        ended += int(np.sum(a[3]))
    assert ended == 2 * k
    ours.close()
    sync.close()


def test_member_k_is_the_single_env_of_seed_plus_k():
    k = 2
    vec = FtfVectorEnv(FormationEnv, k, duration=SHORT)
    singles = [FormationEnv(duration=SHORT) for _ in range(k)]
    obs, _ = vec.reset(seed=3)
    for i, env in enumerate(singles):
        assert np.array_equal(env.reset(seed=3 + i)[0], obs[i])
    rng = np.random.default_rng(1)
    for t in range(12):
        act = _actions(rng, k)
        obs, reward, term, trunc, info = vec.step(act)
        for i, env in enumerate(singles):
            if t == 10:  # NEXT_STEP: the step after the end resets, its action ignored
                o, r, d = env.reset()[0], 0.0, False
            else:
                o, r, te, tr, _ = env.step(act[i])
                d = te or tr
            assert np.array_equal(o, obs[i]) and r == reward[i] and d == (term[i] or trunc[i])
            if t == 9:
                assert trunc[i] and info["metrics"]["return"][i] == env._log["return"]
    vec.close()


def test_same_step_autoreset_returns_the_final_observation_in_info():
    vec = FtfVectorEnv(FormationEnv, 2, duration=SHORT, autoreset_mode="SameStep")
    single = FormationEnv(duration=SHORT)
    vec.reset(seed=0)
    single.reset(seed=0)
    zero = np.zeros((2, 6, 2), np.float32)
    for _ in range(10):
        obs, _, _, trunc, info = vec.step(zero)
        last, *_ = single.step(zero[0])
    assert trunc.all() and info["_final_obs"].all()
    assert np.array_equal(info["final_obs"][0], last)
    assert info["final_info"]["metrics"]["return"][0] == single._log["return"]
    assert np.array_equal(obs[0], single.reset()[0])  # already the next episode's first
    vec.close()


def test_disabled_autoreset_needs_a_masked_reset():
    vec = FtfVectorEnv(FormationEnv, 2, duration=0.02, autoreset_mode="Disabled")
    vec.reset(seed=0)
    zero = np.zeros((2, 6, 2), np.float32)
    vec.step(zero)
    _, _, _, trunc, _ = vec.step(zero)
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        vec.step(zero)
    obs, info = vec.reset(options={"reset_mask": np.array([True, True])})
    assert info["_time"].all() and np.all(info["time"] == 0.0)
    vec.step(zero)
    vec.close()


def test_a_diverging_member_ends_alone():
    vec = FtfVectorEnv(FormationEnv, 2, duration=SHORT)
    vec.reset(seed=0)
    act = np.zeros((2, 6, 2), np.float32)
    act[0, 2, 1] = np.nan  # a non-finite input: that member diverges at once
    _, reward, term, trunc, info = vec.step(act)
    assert term.tolist() == [True, False] and not trunc.any()
    assert info["_divergence"].tolist() == [True, False]
    assert reward[0] == pytest.approx(-1.1 * 10) and -1.1 < reward[1] <= 0
    vec.close()


def test_bad_arguments_fail_with_a_clear_message():
    for kwargs, match in (({"num_envs": 0}, "num_envs"),
                          ({"autoreset_mode": "sometimes"}, "autoreset_mode"),
                          ({"nthread": 0}, "nthread"),
                          ({"max_episode_steps": -1}, "max_episode_steps")):
        with pytest.raises(ConfigError, match=match):
            FtfVectorEnv(FormationEnv, **{"num_envs": 1, **kwargs})
    vec = FtfVectorEnv(FormationEnv, 2, duration=SHORT)
    with pytest.raises(RuntimeError, match="before reset"):
        vec.step(np.zeros((2, 6, 2)))
    vec.reset(seed=0)
    with pytest.raises(ConfigError, match="leading axis"):
        vec.step(np.zeros((3, 6, 2)))
    vec.close()


def test_max_episode_steps_truncates_as_time_limit():
    vec = _vec("ftf_mj/Formation-v1", 1, max_episode_steps=3)
    vec.reset(seed=0)
    zero = np.zeros((1, 6, 2), np.float32)
    trunc = [vec.step(zero)[3][0] for _ in range(3)]
    assert trunc == [False, False, True]
    vec.close()


def test_render_gives_one_frame_per_member():
    vec = FtfVectorEnv(FormationEnv, 2, duration=SHORT, render_mode="rgb_array", width=64,
                       height=48)
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and all(f.shape == (48, 64, 3) and f.any() for f in frames)
    vec.close()
