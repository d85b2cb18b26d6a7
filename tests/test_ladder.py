"""The ladder: every rung's generator seeded and in range, the v2 tasks' spaces, reward and
observation as documented, the faces (vector env, PettingZoo), and the normalised score's
definition (zero scores 0, oracle 1, by construction and on a run)."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import ftf_mj
from ftf_mj import ladder
from ftf_mj.comm import resolve_schedule
from ftf_mj.domains import domain_of
from ftf_mj.families import make_run
from ftf_mj.graph import build_graph
from ftf_mj.scores import mean_interval, records, wilson_interval

DOMAINS = ("agents", "manipulators")
TASK = {"agents": "Formation", "manipulators": "Manipulators"}


@pytest.mark.parametrize("rung", ladder.RUNGS)
@pytest.mark.parametrize("domain", DOMAINS)
def test_rung_generator_seeded_and_in_range(rung, domain):
    fam = ladder.FAMILIES[rung]
    k = ladder.rung_index(rung)
    runs = [make_run(fam, domain, "medium", 3, i) for i in range(6)]
    again = [make_run(fam, domain, "medium", 3, i) for i in range(6)]
    other = [make_run(fam, domain, "medium", 4, i) for i in range(6)]
    assert [r.scenario for r in runs] == [r.scenario for r in again]  # seeded
    assert [r.params for r in runs] != [r.params for r in other]
    task = ladder.TASKS[domain]
    for run in runs:
        sc, p = run.scenario, run.params
        for name, dist in fam.levels["medium"].items():
            assert dist.contains(p[name]), (name, p[name], str(dist))
        s = domain_of(domain).shift_scale("medium")
        assert abs(p["ic_dx"]) <= s and abs(p["ic_dy"]) <= s
        assert sc.sim.duration == ladder.DURATION and sc.sim.dt == \
            ftf_mj.scenarios.get_scenario(task.preset).sim.dt
        coef = np.array(sc.faults.coefficient.p)
        assert np.array_equal(coef, [p[f"p{i}"] for i in range(1, 7)])
        assert np.all((np.abs(coef) >= 0.5) & (np.abs(coef) <= 1.0))
        if k <= 1:
            assert np.all(coef > 0)  # the direction is positive (and known) on L0, L1
        kinds = [f.kind for f in sc.faults.faults]
        if k == 0:
            assert not sc.faults.enabled and kinds == []
        else:
            assert sc.faults.enabled and kinds[:2] == ["step", "step"]
            loss, flt = sc.faults.faults[:2]
            assert loss.gain == p["loss_phi"] and len(loss.actuators) == p["loss_n"]
            assert flt.bias == p["float_sign"] * p["float_psi"] * task.float_unit
        if k == 3:
            assert kinds[2] == "sign_reversal" and sc.faults.faults[2].start == p["flip_t"]
            assert len(sc.faults.faults[2].actuators) == p["flip_n"]
        else:
            assert "sign_reversal" not in kinds
        if k == 4:  # switching topologies and a dropped edge in each interval, all valid
            faults = sc.graph.faults
            switches = [f for f in faults if f.kind == "switch"]
            drops = [f for f in faults if f.kind == "link_loss"]
            assert switches and len(drops) == len(switches)
            for sw, drop in zip(switches, drops):
                assert 2.0 <= sw.end - sw.start <= 4.0
                assert sw.start < drop.start < sw.end
                assert ladder.DROP[0] <= drop.end - drop.start <= ladder.DROP[1]
            graph = build_graph(sc.graph, 6, sc.sim.seed)
            assert len(resolve_schedule(graph, sc.graph).intervals) > 2
        else:
            assert sc.graph.faults == ()


def test_rung_names_and_ids():
    assert ladder.rung_index("L3") == ladder.rung_index(3) == ladder.rung_index("3") == 3
    with pytest.raises(ftf_mj.errors.ConfigError):
        ladder.rung_index("L9")
    assert len(ftf_mj.LADDER_IDS) == 10
    for task in ftf_mj.LADDER_IDS:
        assert gym.spec(task).max_episode_steps == 1000
        assert gym.spec(task).vector_entry_point is not None


@pytest.mark.parametrize("domain", DOMAINS)
def test_task_spaces_observation_and_reward(domain):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(f"ftf_mj/{TASK[domain]}-L2-v2")
    base = env.unwrapped
    check_env(base, skip_render_check=True)
    features = 21 if domain == "manipulators" else 15
    assert env.observation_space.shape == (6 * features,)
    assert base.control_period == pytest.approx(0.01)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    seen = np.zeros(obs.shape, dtype=bool)
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, (6, 2)))
        seen |= obs != 0
        assert 0.0 <= reward <= 1.0  # the documented per-step bound
        terms = info["reward_tracking"] + info["reward_effort"]
        assert reward == pytest.approx(terms, abs=1e-12)
        assert not terminated
    assert seen.all(), np.flatnonzero(~seen)  # no always-zero entry


def test_divergence_ends_the_episode_at_the_worst_reward():
    # the point masses with Example A's drift and no input run away: terminated, reward 0
    env = gym.make("ftf_mj/Formation-L0-v2", overrides={"plant.drift": True})
    env.reset(seed=0)
    for steps in range(1, 1001):
        _, reward, terminated, truncated, info = env.step(np.zeros((6, 2)))
        if terminated or truncated:
            break
    assert terminated and not truncated and steps < 1000
    assert reward == 0.0 and "divergence" in info
    assert info["metrics"]["diverged"] and not info["metrics"]["success"]
    assert 0.0 <= info["metrics"]["obs_clipped"] <= 1.0


def test_vector_env_members_equal_single_envs():
    k = 2
    venv = gym.make_vec("ftf_mj/Manipulators-L3-v2", num_envs=k,
                        vectorization_mode="vector_entry_point")
    singles = [gym.make("ftf_mj/Manipulators-L3-v2") for _ in range(k)]
    obs, _ = venv.reset(seed=11)
    for i, env in enumerate(singles):
        assert np.array_equal(obs[i], env.reset(seed=11 + i)[0])
    rng = np.random.default_rng(1)
    for _ in range(5):
        a = rng.uniform(-1, 1, (k, 6, 2)).astype(np.float32)
        o, r, *_ = venv.step(a)
        for i, env in enumerate(singles):
            o1, r1, *_ = env.step(a[i])
            assert np.array_equal(o[i], o1) and r[i] == r1


def test_pettingzoo_modules_pass_the_api_test():
    from pettingzoo.test import parallel_api_test

    import ftf_mj.envs as envs

    assert len(envs.LADDER_MODULES) == 10
    from ftf_mj.envs import manipulators_l1_v2

    par = manipulators_l1_v2.parallel_env(max_cycles=30)
    parallel_api_test(par, num_cycles=30)
    assert par.observation_space("arm_1").shape == (21,)


def test_score_definition_zero_is_0_oracle_is_1():
    rows = []
    for seed, (zero, oracle, other) in enumerate([(10.0, 800.0, 400.0), (30.0, 700.0, 500.0),
                                                  (20.0, 900.0, 100.0)]):
        for name, ret in (("zero", zero), ("oracle", oracle), ("pd", other)):
            rows.append({"task": "t", "policy": name, "seed": seed, "return": ret,
                         "success": ret > 300, "diverged": False, "rms_tracking_error": 0.1})
    rec = {r["policy"]: r for r in records(rows)}
    assert rec["zero"]["score"] == 0.0 and rec["oracle"]["score"] == 1.0
    expected = (np.mean([400, 500, 100]) - 20.0) / (800.0 - 20.0)
    assert rec["pd"]["score"] == pytest.approx(expected, rel=1e-12)
    assert rec["pd"]["success"] == pytest.approx(2 / 3)
    assert rec["pd"]["success_ci95"] == wilson_interval(2, 3)
    lo, hi = rec["pd"]["score_ci95"]
    assert lo < rec["pd"]["score"] < hi
    # the Student-t interval: mean +- t(0.975, n - 1) s / sqrt(n)
    from scipy import stats

    v = [1.0, 2.0, 4.0]
    m, (a, b) = mean_interval(v)
    half = stats.t.ppf(0.975, 2) * np.std(v, ddof=1) / math.sqrt(3)
    assert (a, b) == pytest.approx((m - half, m + half), rel=1e-12)


def test_leaderboard_json_on_a_run_zero_scores_0_oracle_1(tmp_path):
    from ftf_mj.leaderboard.cli import main

    out = tmp_path / "records.json"
    store = tmp_path / "episodes.jsonl"
    args = ["--tasks", "ftf_mj/Formation-L0-v2", "--policies", "paper,zero,oracle",
            "--seeds", "2", "--json", str(out), "--store", str(store)]
    assert main(args) == 0
    recs = {r["policy"]: r for r in json.loads(out.read_text())}
    assert set(recs) == {"paper", "zero", "oracle"}
    for r in recs.values():
        assert set(r) >= {"task", "policy", "episodes", "success", "success_ci95", "score",
                          "score_ci95"} and r["episodes"] == 2
    assert recs["zero"]["score"] == 0.0 and recs["oracle"]["score"] == 1.0
    assert len(store.read_text().splitlines()) == 6
    first = out.read_text()
    assert main(args) == 0  # resumed from the store: the same records, nothing played again
    assert json.loads(out.read_text()) == json.loads(first)


def test_a_learned_rows_stamp_follows_its_model_file(tmp_path, monkeypatch):
    """A retrained model must not reuse the store's episodes of the old one: the stamp of a
    learned row hashes its model files; a built-in policy's stamp does not move."""
    from ftf_mj.leaderboard import registry
    from ftf_mj.leaderboard.evaluate import stamp

    task = "ftf_mj/Formation-L0-v2"
    entries = registry.registered_policies()
    builtin = stamp(task, entries["pd"])
    monkeypatch.setattr(registry, "PPO_DIR", tmp_path)
    stem = registry.learned_model_stem("ppo-history", task)
    stem.with_suffix(".json").write_text("{}")
    stem.with_suffix(".zip").write_bytes(b"model one")
    first = stamp(task, entries["ppo-history"])
    assert stamp(task, entries["ppo-history"]) == first  # same files, same stamp
    stem.with_suffix(".zip").write_bytes(b"model two")
    assert stamp(task, entries["ppo-history"]) != first
    assert stamp(task, entries["pd"]) == builtin
