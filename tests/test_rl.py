"""ftf_mj.rl and benchmarks/train_rl.py at tiny budgets: the adapters, and each algorithm
trains a few hundred steps and writes a model the leaderboard plays.

The full budgets (docs/learning.md) are not part of the test suite. Skipped only when the
``rl`` extra (stable-baselines3, SuperSuit, skrl, torch) is not installed.
"""

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TASK = "ftf_mj/Formation-L0-v2"
SHORT = {"duration": 0.3}  # 30 steps


def _extra():
    for module in ("stable_baselines3", "supersuit", "skrl", "torch"):
        pytest.importorskip(module, reason=f"{module} missing: needs the rl extra "
                                           f'(pip install "ftf_mj[rl]")')


@pytest.fixture
def train_rl():
    _extra()
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import train_rl
    finally:
        sys.path.pop(0)
    return train_rl


def test_parallel_face_has_the_space_mappings_and_own_rewards():
    from ftf_mj.envs.parallel_env import FtfParallelEnv
    from ftf_mj.errors import ConfigError

    env = FtfParallelEnv(task=TASK, agent_rewards=True, **SHORT)
    assert set(env.observation_spaces) == set(env.possible_agents)
    for a in env.possible_agents:
        assert env.observation_spaces[a] is env.observation_space(a)
        assert env.action_spaces[a] is env.action_space(a)
    team = FtfParallelEnv(task=TASK, **SHORT)
    env.reset(seed=3)
    team.reset(seed=3)
    action = {a: np.full(2, 0.1, np.float32) for a in env.possible_agents}
    _, own, *_ = env.step(action)
    _, shared, *_ = team.step(action)
    values = [own[a] for a in env.possible_agents]
    assert len(set(values)) > 1  # the followers' own terms differ
    assert np.mean(values) == pytest.approx(shared[env.possible_agents[0]], rel=1e-12)
    with pytest.raises(ConfigError, match="ratio reward"):
        FtfParallelEnv(task="ftf_mj/Formation-v1", agent_rewards=True)


def test_require_names_the_rl_extra(monkeypatch):
    from ftf_mj import rl

    def missing(name):
        raise ImportError(f"No module named {name!r}")

    monkeypatch.setattr(importlib, "import_module", missing)
    with pytest.raises(ImportError, match=r"rl extra: pip install \"ftf_mj\[rl\]\""):
        rl.require("supersuit")


def test_sb3_vec_env_shares_the_followers_and_stacks_as_the_policy_does():
    _extra()
    from ftf_mj.envs.parallel_env import make_task_env
    from ftf_mj.rl import StackedPolicy, sb3_vec_env

    venv = sb3_vec_env(TASK, 2, frame_stack=3, **SHORT)
    assert venv.num_envs == 12 and venv.observation_space.shape == (45,)
    venv.seed(5)
    obs = venv.reset()
    venv.seed(5)
    assert np.array_equal(obs, venv.reset())
    # copy 0 is the env seeded 5: the policy's stack of its flat observation is the same
    env = make_task_env(TASK, **SHORT)
    flat, _ = env.reset(seed=5)
    seen = []
    policy = StackedPolicy(lambda x: (seen.append(x), np.zeros((6, 2)))[1], 6, 15, 3)
    policy.act(flat)
    assert np.array_equal(seen[0], obs[:6])
    for step in range(30):
        action = np.full((12, 2), 0.05, np.float32)
        obs, rewards, dones, infos = venv.step(action)
        flat, *_ = env.step(np.full((6, 2), 0.05, np.float32))
        if step < 29:
            policy.act(flat)
            assert np.array_equal(seen[-1], obs[:6])
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    venv.close()


@pytest.mark.parametrize("algo", ["ppo-history", "ippo", "mappo"])
def test_tiny_budget_trains_a_model_the_leaderboard_plays(train_rl, tmp_path, algo,
                                                          monkeypatch):
    out = train_rl.main(["--algo", algo, "--task", TASK, "--timesteps", "300",
                         "--n-envs", "2", "--n-steps", "32", "--duration", "0.3",
                         "--out", str(tmp_path)])
    stem = out["path"]
    settings = json.loads(stem.with_suffix(".json").read_text())
    assert settings["timesteps"] == 300 and settings["algo"] == algo
    assert len(out["curve"]) >= 1 and all(np.isfinite(r) for _, r, _ in out["curve"])
    # the curve file is streamed as episodes end; at the end it holds exactly the curve,
    # and no partial model is left behind
    rows = stem.with_suffix(".curve.csv").read_text().splitlines()
    assert rows[0] == "env_steps,return,success"
    assert [tuple(map(float, r.split(","))) for r in rows[1:]] == [
        tuple(map(float, row)) for row in out["curve"]]
    assert not stem.with_suffix(".partial.zip").exists()
    if algo != "ppo-history":  # skrl: the full checkpoint, and the policies alone that ship
        import torch

        full = torch.load(stem.with_suffix(".full.pt"), weights_only=False)
        shipped = torch.load(stem.with_suffix(".pt"), weights_only=False)
        assert {"policy", "value", "optimizer"} <= set(next(iter(full.values())))
        assert shipped.keys() == full.keys()
        assert all(set(m) == {"policy"} for m in shipped.values())

    import gymnasium as gym

    import ftf_mj  # noqa: F401  (registers the ids)
    from ftf_mj.leaderboard import registry

    monkeypatch.setattr(registry, "PPO_DIR", tmp_path)
    entry = registry.registered_policies()[algo]
    env = gym.make(TASK, **SHORT)
    policy = entry.factory(env)
    obs, _ = env.reset(seed=1)
    policy.reset()
    for _ in range(3):
        action = policy.act(obs)
        assert action.shape == env.action_space.shape and action.dtype == np.float32
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)
    with pytest.raises(LookupError, match="no .* model"):
        entry.factory(gym.make("ftf_mj/Formation-L3-v2", **SHORT))
    env.close()


def test_fine_tuning_starts_from_the_given_model(train_rl, tmp_path):
    common = ["--task", TASK, "--timesteps", "200", "--n-envs", "2", "--n-steps", "32",
              "--duration", "0.3"]
    first = train_rl.main([*common, "--out", str(tmp_path / "a")])
    from stable_baselines3 import PPO

    start = PPO.load(first["path"].with_suffix(".zip"), device="cpu")
    tuned = train_rl.main([*common, "--seed", "3", "--out", str(tmp_path / "b"),
                           "--init", str(first["path"].with_suffix(".zip"))])
    settings = json.loads(tuned["path"].with_suffix(".json").read_text())
    assert settings["init"] == first["path"].with_suffix(".zip").name
    end = PPO.load(tuned["path"].with_suffix(".zip"), device="cpu")
    fresh = train_rl.main([*common, "--seed", "3", "--out", str(tmp_path / "c")])
    other = PPO.load(fresh["path"].with_suffix(".zip"), device="cpu").policy.state_dict()
    a, b = start.policy.state_dict(), end.policy.state_dict()

    def distance(x, y):
        return sum(float(((x[k] - y[k]) ** 2).sum()) for k in x) ** 0.5

    # moved by the fine-tuning's updates, yet far nearer the first model than a fresh
    # initialisation with the same seed is (a few hundred samples at lr 3e-4)
    assert 0 < distance(a, b) < 0.1 * distance(a, other)
    with pytest.raises(SystemExit, match="--init: ippo goes on from a .full.pt"):
        train_rl.main([*common, "--algo", "ippo", "--init", str(tmp_path / "x.zip")])
    with pytest.raises(SystemExit, match="--init: no model at"):
        train_rl.main([*common, "--init", str(tmp_path / "x.zip")])


@pytest.mark.parametrize("algo", ["ippo", "mappo"])
def test_a_skrl_run_goes_on_from_its_full_checkpoint(train_rl, tmp_path, algo):
    import torch

    common = ["--algo", algo, "--task", TASK, "--timesteps", "120", "--duration", "0.3"]
    first = train_rl.main([*common, "--out", str(tmp_path / "a")])
    full = first["path"].with_suffix(".full.pt")
    more = train_rl.main([*common, "--out", str(tmp_path / "b"), "--init", str(full)])
    again = train_rl.main([*common, "--out", str(tmp_path / "c")])
    other = train_rl.main([*common, "--seed", "5", "--out", str(tmp_path / "d")])
    assert json.loads(more["path"].with_suffix(".json").read_text())["init"] == full.name

    def policy(out):
        m = torch.load(out["path"].with_suffix(".pt"), weights_only=False)
        return torch.cat([t.flatten() for uid in m for t in m[uid]["policy"].values()])

    a, b = policy(first), policy(more)
    assert torch.equal(a, policy(again))  # same seed, same settings: the same network
    # went on from the first run's networks (moved by its updates), far nearer them than
    # another seed's start is
    assert 0 < float((b - a).norm()) < 0.1 * float((policy(other) - a).norm())
