"""The compiled env step (``ftf_mj.envs.core``, ``ftf_mj.native.envstep`` / ``envtask``)
against its references.

* **Golden episodes**: ``tests/data/golden_episodes.json`` was recorded from main's env before
  the step was compiled (``tests/golden_episodes.py``: the observation, errors and reward in
  numpy, the env's estimator in numpy, explicit Euler between steps). Today's episodes must
  give the same bits: rewards, terminations, every ``info`` field, the dictionary and the flat
  observation. The one difference by design is the ladder's (v2) estimator, now integrated
  with the plant by MuJoCo's RK4: its flat columns ``est_*`` are checked against a numpy RK4
  instead (below), every other number still against the recording.
* **The numpy formulas** (the readable reference of ``envtask``): the flat rows of both
  layouts, the errors and the reward terms, written here from the documented formulas and
  compared with the compiled ones bit for bit.
* **The integrated estimator**: ``LeaderEstimator.derivative`` (numpy) integrated with the
  leader by classical RK4 at the physics step equals the estimate MuJoCo's RK4 integrates in
  ``act`` to 1e-12 (relative): the same scheme, its sums taken in another order.
* **The vector env**: member k is the single env of seed + k bit for bit, on the ladder's
  tasks, with two threads and across autoresets (the v1 ids: ``tests/test_vector_env.py``).
"""

import json
import math
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ftf_mj  # noqa: F401  (registers the ids)
import ftf_mj.envs  # noqa: F401  (the vector entry points)
from ftf_mj.config import override
from ftf_mj.envs.core import estimate_state
from ftf_mj.envs.gym_env import FormationEnv
from ftf_mj.reference import make_reference
from ftf_mj.scenarios import get_scenario

sys.path.insert(0, str(Path(__file__).parent))
import golden_episodes  # noqa: E402

GOLDEN = {(r["task"], r["policy"], r["seed"]): r
          for r in json.loads((Path(__file__).parent / "data" / "golden_episodes.json")
                              .read_text())}


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        yield


# -- golden episodes ------------------------------------------------------------------------

#: the prefixes checked by default (every task's layout, reward, domain and estimator mode,
#: every policy kind); ``-m slow`` plays every recorded episode to its end
PREFIX_CASES = [
    ("ftf_mj/Formation-v1", "random", 0), ("ftf_mj/Formation-v1", "paper", 1),
    ("ftf_mj/Manipulators-v1", "pd", 0), ("ftf_mj/Manipulators-v1", "consensus", 1),
    ("ftf_mj/FormationRandomGraph-v1", "random", 0),
    ("ftf_mj/ManipulatorsRandomFaults-v1", "random", 0),
    ("ftf_mj/Formation-L0-v2", "zero", 0), ("ftf_mj/Formation-L2-v2", "random", 1),
    ("ftf_mj/Formation-L4-v2", "nussbaum-consensus", 0),
    ("ftf_mj/Manipulators-L1-v2", "oracle", 1), ("ftf_mj/Manipulators-L3-v2", "pd", 0),
    ("ftf_mj/Manipulators-L4-v2", "paper", 1),
]


def _check_golden(case, got, part):
    want = GOLDEN[case][part]
    v2 = case[0].endswith("-v2")
    for key in ("core", "dict", "flat") + (() if v2 else ("est",)):
        assert got[part][key] == want[key], (case, part, key)


@pytest.mark.parametrize("case", PREFIX_CASES, ids=lambda c: f"{c[0][7:]}-{c[1]}-{c[2]}")
def test_episode_prefixes_equal_the_recorded_numpy_env(case):
    got = golden_episodes.play(*case, steps=golden_episodes.CHECKPOINT)
    if "prefix" not in GOLDEN[case]:  # the episode ended before the checkpoint
        _check_golden(case, got, "end")
        assert got["steps"] == GOLDEN[case]["steps"]
    else:
        _check_golden(case, got, "prefix")


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(GOLDEN), ids=lambda c: f"{c[0][7:]}-{c[1]}-{c[2]}")
def test_whole_episodes_equal_the_recorded_numpy_env(case):
    got = golden_episodes.play(*case)
    _check_golden(case, got, "end")
    want = GOLDEN[case]
    assert got["steps"] == want["steps"] and got["return"] == want["return"]
    assert got.get("policy_raised") == want.get("policy_raised")


@pytest.mark.parametrize("case", [("ftf_mj/Formation-L4-v2", "random", 1),
                                  ("ftf_mj/Manipulators-L2-v2", "pd", 0)],
                         ids=lambda c: f"{c[0][7:]}-{c[1]}-{c[2]}")
def test_v2_with_the_sampled_estimator_is_the_first_v2_bit_for_bit(case):
    """``estimator="sampled"`` on a ladder task: the recorded episode, estimator columns
    included."""
    got = golden_episodes.play(*case, steps=golden_episodes.CHECKPOINT, estimator="sampled")
    assert got["prefix"] == GOLDEN[case]["prefix"]


def test_the_golden_check_can_fail():
    """A recorded digest that today's episode does not give is caught."""
    case = ("ftf_mj/Formation-v1", "random", 0)
    got = golden_episodes.play(*case, steps=golden_episodes.CHECKPOINT)
    got["prefix"]["flat"] = got["prefix"]["flat"][::-1]
    with pytest.raises(AssertionError):
        _check_golden(case, got, "prefix")


# -- the numpy formulas ---------------------------------------------------------------------


def _others(n):
    return np.array([[j for j in range(n) if j != i] for i in range(n)])


def legacy_rows(env, d, xhat):
    """The v1 flat rows (N, F) before clipping, as the numpy env built them."""
    n = env.n_agents
    z = d["position"] - env._offset_arr
    v = d["velocity"]
    lead = d["leader"]
    pin, A = d["pinning"], d["adjacency"]
    others = _others(n)
    est_err = np.concatenate([z - xhat[:, 0], v - xhat[:, 1]], axis=1)
    lead_err = np.where((pin > 0)[:, None],
                        np.concatenate([z - lead[:, 0], v - lead[:, 1]], axis=1), 0.0)
    zv = np.concatenate([z, v], axis=1)
    slot_weight = A[np.arange(n)[:, None], others]
    rel = np.where((slot_weight > 0)[:, :, None], zv[:, None, :] - zv[others], 0.0)
    parts = [est_err, lead_err, pin[:, None], rel.reshape(n, -1), slot_weight, v, xhat[:, 1]]
    if env.domain.joint_observation:
        parts += [np.sin(d["q"]), np.cos(d["q"]), d["qdot"]]
    parts.append(np.full((n, 1), d["time"][0] / (env.episode_steps * env.control_period)))
    return np.concatenate(parts, axis=1)


def ladder_rows(env, d, xhat, last_u):
    """The v2 flat rows (N, F) before clipping, as the numpy ladder env built them."""
    n, task = env.n_agents, env.ladder
    z = d["position"] - env._offset_arr
    v = d["velocity"]
    pin, A = d["pinning"], d["adjacency"]
    lp, lv = task.position_scale, task.velocity_scale
    weight = A.sum(axis=1) + pin
    scale = np.where(weight > 0, 1.0 / np.maximum(weight, 1e-300), 0.0)[:, None]
    zv = np.concatenate([z, v], axis=1)
    nb = (A.sum(axis=1)[:, None] * zv - A @ zv + pin[:, None] * (zv - d["leader"].reshape(n, 4)))
    nb = nb * scale
    parts = [(z - xhat[:, 0]) / lp, (v - xhat[:, 1]) / lv, nb[:, :2] / lp, nb[:, 2:] / lv,
             v / lv, xhat[:, 1] / lv, last_u / env.action_bound]
    if env.domain.joint_observation:
        parts += [np.sin(d["q"]), np.cos(d["q"]), d["qdot"] / task.joint_velocity_scale]
    parts.append(np.full((n, 1), d["time"][0] / (env.episode_steps * env.control_period)))
    return np.concatenate(parts, axis=1)


def reference_observation(env, last_u):
    d = env._core.dict_row(env._k, np.float64)
    xhat = estimate_state(env)["xhat"]
    rows = ladder_rows(env, d, xhat, last_u) if hasattr(env, "ladder") else \
        legacy_rows(env, d, xhat)
    return np.clip(rows, -env.OBS_BOUND, env.OBS_BOUND).astype(np.float32).ravel()


def reference_terms(env, info):
    """The reward terms of a step from its errors, input and the task's numbers."""
    e, ev, u = info["tracking_error"], info["velocity_error"], info["u"]
    b, s, w = env.action_bound, env.tracking_scale, env.effort_weight
    effort = np.minimum(np.sum((u / b) ** 2, axis=-1) / 2, 1.0)
    if env.reward_mode == "ratio":
        tracking = s / (s + e)
        reward = float(np.mean(tracking * (1.0 - w * effort)))
        return {"reward_tracking": float(np.mean(tracking)),
                "reward_effort": reward - float(np.mean(tracking))}
    if env.reward_mode == "bounded":
        return {"reward_tracking": -float(np.mean(np.tanh((e / s) ** 2))),
                "reward_effort": -w * float(np.mean(effort))}
    h, wt = env.control_period, env.weights
    return {"reward_tracking": -wt["tracking"] * float(np.mean(e ** 2)) * h,
            "reward_velocity": -wt["velocity"] * float(np.mean(ev ** 2)) * h,
            "reward_control": -wt["control"] * float(np.mean(np.sum((u / b) ** 2, -1))) * h}


def reference_errors(env, d, leader):
    e = np.linalg.norm(d["position"] - leader[0] - env._offset_arr, axis=-1)
    ev = np.linalg.norm(d["velocity"] - leader[1], axis=-1)
    return e, ev


def _comm_faults(sc):
    return override(sc, "graph.faults", ({"kind": "link_loss", "edge": [1, 4], "start": 0.05,
                                          "end": 0.15},), text=False)


@pytest.mark.parametrize("make", [
    lambda: gym.make("ftf_mj/Formation-v1"),
    lambda: gym.make("ftf_mj/Manipulators-v1", reward="cost"),
    lambda: gym.make("ftf_mj/Formation-L3-v2"),
    lambda: gym.make("ftf_mj/Manipulators-L2-v2"),
    lambda: gym.make("ftf_mj/Manipulators-L4-v2", reward="bounded"),
    lambda: FormationEnv(_comm_faults(get_scenario("agents")), estimator="integrated"),
], ids=["formation-v1", "manipulators-v1-cost", "formation-l3", "manipulators-l2",
        "manipulators-l4-bounded", "formation-v1-link-loss"])
def test_observation_errors_and_reward_equal_the_numpy_formulas(make):
    env = make()
    base = env.unwrapped
    obs, _ = env.reset(seed=4)
    last_u = np.zeros((base.n_agents, 2))
    assert np.array_equal(obs, reference_observation(base, last_u))
    rng = np.random.default_rng(2)
    for _ in range(30):
        obs, reward, terminated, truncated, info = env.step(
            rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32))
        assert not terminated
        d = base._core.dict_row(base._k, np.float64)
        e, ev = reference_errors(base, d, info["leader"])
        assert np.array_equal(e, info["tracking_error"])
        assert np.array_equal(ev, info["velocity_error"])
        terms = reference_terms(base, info)
        assert {k: info[k] for k in terms} == terms
        assert reward == sum(terms.values())
        if base.reward_mode == "ratio":  # follower i's term of the mean
            s, w = base.tracking_scale, base.effort_weight
            effort = np.minimum(np.sum((info["u"] / base.action_bound) ** 2, axis=-1) / 2, 1.0)
            own = s / (s + info["tracking_error"]) * (1.0 - w * effort)
            assert np.array_equal(info["agent_rewards"], own)
        else:
            assert "agent_rewards" not in info
        last_u = info["u"]
        assert np.array_equal(obs, reference_observation(base, last_u))
    env.close()


def test_the_numpy_formulas_can_fail():
    """The reference sees a changed estimate (what the observation comparison relies on)."""
    env = gym.make("ftf_mj/Formation-L1-v2")
    base = env.unwrapped
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
    want = reference_observation(base, base._core.last_u[0].reshape(-1, 2))
    assert np.array_equal(obs, want)
    base._core.flat[0, 0] += 1.0
    assert not np.array_equal(base._observation(), want)
    env.close()


# -- the integrated estimator against a numpy RK4 ------------------------------------------


def _leader_derivative(reference, sc):
    if sc.kind == "agents":  # Example A's leader is a state: (position, velocity)' = (v, o_0)
        return lambda t, s: np.stack([s[1], reference.acceleration(t, s)])
    return None


def rk4_reference(env, steps):
    """The estimate after each of ``steps`` env steps: (leader, estimate) integrated by
    classical RK4 at dt from the env's state after its reset, in numpy."""
    sc = env.scenario
    est, h, n = env._estimator, sc.sim.dt, env.n_agents
    reference = make_reference(sc.reference)
    dlead = _leader_derivative(reference, sc)
    state = {k: np.array(v) for k, v in estimate_state(env).items()}
    s = env.simulation.leader_state().copy()
    t = env.simulation.t

    def leader_at(t, s):
        return s if dlead is not None else reference.output(t, s)

    def f(t, s, x):
        lead = np.broadcast_to(leader_at(t, s), (n, 2, 2))
        dx = est.derivative(x, lead, t)
        return (dlead(t, s) if dlead is not None else np.zeros_like(s)), dx

    def add(x, dx, c):
        return {k: x[k] + c * dx[k] for k in x}

    out = []
    for _ in range(steps):
        for _ in range(env.frame_skip):
            s1, x1 = f(t, s, state)
            s2, x2 = f(t + h / 2, s + h / 2 * s1, add(state, x1, h / 2))
            s3, x3 = f(t + h / 2, s + h / 2 * s2, add(state, x2, h / 2))
            s4, x4 = f(t + h, s + h * s3, add(state, x3, h))
            s = s + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
            state = {k: state[k] + h / 6 * (x1[k] + 2 * x2[k] + 2 * x3[k] + x4[k])
                     for k in state}
            t = t + h
        out.append((t, {k: v.copy() for k, v in state.items()}))
    return out


@pytest.mark.parametrize("make", [
    lambda: gym.make("ftf_mj/Formation-L2-v2"),
    lambda: gym.make("ftf_mj/Manipulators-L3-v2"),
    lambda: FormationEnv(_comm_faults(get_scenario("agents")), estimator="integrated"),
], ids=["formation-l2", "manipulators-l3", "formation-v1-link-loss"])
def test_the_integrated_estimator_is_rk4_of_the_numpy_estimator(make):
    env = make()
    base = env.unwrapped
    env.reset(seed=3)
    steps = 40
    want = rk4_reference(base, steps)
    rng = np.random.default_rng(0)
    worst = 0.0
    for t, ref in want:
        env.step(rng.uniform(-0.2, 0.2, env.action_space.shape).astype(np.float32))
        assert math.isclose(base.simulation.t, t, rel_tol=0, abs_tol=1e-12)
        got = estimate_state(base)
        for key, value in ref.items():
            scale = max(1.0, float(np.max(np.abs(value))))
            worst = max(worst, float(np.max(np.abs(got[key] - value))) / scale)
    assert worst < 1e-12
    # the estimate moved (the comparison is not of two constants)
    assert not np.allclose(want[0][1]["xhat"], want[-1][1]["xhat"])
    env.close()


def test_v2_estimator_columns_are_the_integrated_estimate():
    """The ladder's ``est_*`` columns read the RK4 estimate, not v1's explicit Euler one: they
    differ from the "sampled" estimator's by the integration's difference (small, nonzero;
    about 0.013 in the scaled units after 20 steps of this episode)."""
    a = gym.make("ftf_mj/Formation-L2-v2")
    b = gym.make("ftf_mj/Formation-L2-v2", estimator="sampled")
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    assert np.array_equal(oa, ob)
    names = np.array(a.unwrapped.feature_names)
    est = np.array([name.startswith("est_") for name in names])
    for _ in range(20):
        zero = np.zeros(a.action_space.shape, np.float32)
        oa, ra, *_ = a.step(zero)
        ob, rb, *_ = b.step(zero)
        assert ra == rb
    ra_rows, rb_rows = a.unwrapped.agent_rows(oa), b.unwrapped.agent_rows(ob)
    assert np.array_equal(ra_rows[:, ~est], rb_rows[:, ~est])
    gap = np.abs(ra_rows[:, est] - rb_rows[:, est]).max()
    assert 0 < gap < 5e-2
    a.close()
    b.close()


# -- the vector env on the ladder -----------------------------------------------------------


@pytest.mark.parametrize("task", ["ftf_mj/Formation-L4-v2", "ftf_mj/Manipulators-L2-v2"])
def test_ladder_vector_members_equal_single_envs_with_threads_and_autoresets(task):
    k, duration = 3, 0.1  # 10-step episodes: two autoresets in 25 steps
    venv = gym.make_vec(task, num_envs=k, vectorization_mode="vector_entry_point",
                        duration=duration, nthread=2)
    singles = [gym.make(task, duration=duration) for _ in range(k)]
    obs, _ = venv.reset(seed=5)
    for i, env in enumerate(singles):
        assert np.array_equal(obs[i], env.reset(seed=5 + i)[0])
    rng = np.random.default_rng(3)
    done = np.zeros(k, bool)
    for _ in range(25):
        a = rng.uniform(-0.5, 0.5, (k, 6, 2)).astype(np.float32)
        o, r, te, tr, info = venv.step(a)
        for i, env in enumerate(singles):
            if done[i]:  # NEXT_STEP autoreset: this step resets, its action ignored
                o1, r1, d1 = env.reset()[0], 0.0, False
            else:
                o1, r1, te1, tr1, info1 = env.step(a[i])
                d1 = te1 or tr1
                assert np.array_equal(info["tracking_error"][i], info1["tracking_error"])
            assert np.array_equal(o[i], o1) and r[i] == r1 and (te[i] or tr[i]) == d1
            for key, value in estimate_state(env.unwrapped).items():
                assert np.array_equal(estimate_state(venv.unwrapped.envs[i])[key], value)
        done = te | tr
    venv.close()
