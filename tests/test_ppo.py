"""benchmarks/train_ppo.py at a tiny budget: it runs, writes a model that loads and acts.

The full budget (``python benchmarks/train_ppo.py``, minutes per task) is not part of the test
suite; this runs 64 env steps (384 follower samples) of a 0.3 s episode. Skipped only when
stable-baselines3 is not installed (the ``rl`` extra).
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def train_ppo():
    pytest.importorskip("stable_baselines3")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import train_ppo
    finally:
        sys.path.pop(0)
    return train_ppo


def test_agent_inputs_place_each_row_in_its_followers_block(train_ppo):
    rows = np.arange(2 * 3 * 4, dtype=np.float32).reshape(2, 3, 4)  # 2 members, N 3, F 4
    onehot = train_ppo.agent_inputs(rows, "onehot")
    assert onehot.shape == (2, 3, 7) and np.array_equal(onehot[1, 2], [*rows[1, 2], 0, 0, 1])
    kron = train_ppo.agent_inputs(rows, "kron")
    assert kron.shape == (2, 3, 3 * 4 + 3)
    assert np.array_equal(kron[1, 2, 8:12], rows[1, 2]) and not kron[1, 2, :8].any()
    assert np.array_equal(kron[1, 2, 12:], [0, 0, 1])


@pytest.mark.parametrize("agent_input", ["onehot", "kron"])
def test_tiny_budget_writes_a_model_that_loads_and_acts(train_ppo, tmp_path, agent_input):
    task = "ftf_mj/Manipulators-v1"
    out = train_ppo.main(["--task", task, "--timesteps", "64", "--n-envs", "2",
                          "--n-steps", "16", "--out", str(tmp_path), "--eval-seeds", "0",
                          "--duration", "0.3", "--agent-input", agent_input])
    stem = tmp_path / task.replace("/", "_")
    for suffix in (".zip", ".norm.npz", ".json", ".curve.csv"):
        assert stem.with_suffix(suffix).exists(), suffix
    settings = json.loads(stem.with_suffix(".json").read_text())
    assert settings["per_agent"] and settings["timesteps"] == 64
    assert settings["agent_input"] == agent_input
    assert np.isfinite(out["eval_return"]) and np.isfinite(out["zero_return"])
    assert len(out["curve"]) >= 1  # 64 steps of 2 members = 4 episodes of 30 steps ended

    import gymnasium as gym

    import ftf_mj  # noqa: F401  (registers the ids)
    from ftf_mj import leaderboard

    leaderboard._builtin()
    old = leaderboard.PPO_DIR
    leaderboard.PPO_DIR = tmp_path
    try:
        env = gym.make(task, duration=0.3)
        policy = leaderboard.ppo_policy(env)
    finally:
        leaderboard.PPO_DIR = old
    obs, _ = env.reset(seed=1)
    policy.reset()
    action = policy.act(obs)
    assert action.shape == env.action_space.shape and action.dtype == np.float32
    # the stored action scale bounds what the policy can command
    assert np.all(np.abs(action) <= settings["action_scale"] + 1e-7)
    assert env.action_space.contains(action)
    env.step(action)
    env.close()
