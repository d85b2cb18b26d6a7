"""Communication faults: the schedule (ftf_mj/comm.py), the compiled estimator on it, the
demonstrations (a link lost and regained, Assumption 4 broken and reported), the suite families.

Kernel checks call the compiled estimator directly (``estimator_kernel`` on the model's
parameter block) against ``LeaderEstimator.derivative(state, leader, t, broadcast)`` on random
states at times inside every interval and on its boundaries, to 1e-12 relative (the same
formulas; only the order of a few additions differs, as in tests/test_native.py).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import tomllib
from conftest import short

from ftf_mj import comm, families
from ftf_mj.config import GraphConfig, LinkFault, apply_overrides, override, set_fields, to_dict
from ftf_mj.controllers import make_controller
from ftf_mj.errors import ConfigError
from ftf_mj.graph import build_graph
from ftf_mj.native import layout as L
from ftf_mj.native.estimator import estimator_kernel
from ftf_mj.scenarios import get_scenario, scenario_from_dict
from ftf_mj.sim.io import _clean, _restore
from ftf_mj.sim.loop import Simulation, rollout
from ftf_mj.sim.metrics import ESTIMATION_TOL, estimation_errors

RTOL = 1e-12  # relative: the compiled estimator is the numpy one's arithmetic up to summation order

# the nominal graph: 0->1, 1->2, 2->3, 1->4, 4->5, 5->6 (ftf_mj/graph.py ``default``)
SCHEDULE = [{"kind": "link_loss", "edge": [1, 4], "start": 2.0, "end": 4.0},
            {"kind": "silent", "agent": 2, "start": 3.0, "end": 5.0},
            {"kind": "switch", "preset": "star", "start": 6.0, "end": 7.0},
            {"kind": "switch", "edges": [[0, 2], [2, 1], [1, 3], [3, 4], [4, 5], [4, 6, 2.5]],
             "start": 7.5, "end": math.inf},
            {"kind": "stale", "agent": 1, "period": 0.3, "start": 1.0, "end": 6.5},
            {"kind": "stale", "agent": 5, "period": 0.2, "start": 2.5}]


def faulty(name: str, faults, duration: float = 1.0, *sets: str):
    return override(short(name, duration, *sets), "graph.faults", tuple(faults), text=False)


def graph_of(faults, n: int = 6):
    return build_graph(GraphConfig(faults=tuple(LinkFault(**f) for f in faults)), n, 0)


# -- configuration ---------------------------------------------------------------------------


def test_the_override_engine_sets_a_schedule():
    text = json.dumps([{"kind": "link_loss", "edge": [1, 2], "start": 5, "end": 8}])
    sc = apply_overrides(get_scenario("agents"), [f"graph.faults={text}",
                                                  "graph.faults[0].end=Infinity"])
    assert sc.graph.faults == (LinkFault(edge=(1, 2), start=5.0, end=math.inf),)
    # a campaign's TOML table, with TOML's inf
    table = tomllib.loads('[graph]\nfaults = [{kind = "silent", agent = 3, start = 1.5, '
                          'end = inf}, {kind = "stale", agent = 2, period = 0.25}]\n')
    sc = set_fields(get_scenario("agents"), table)
    assert sc.graph.faults == (LinkFault(kind="silent", agent=3, start=1.5),
                               LinkFault(kind="stale", agent=2, period=0.25))
    # the run directory's JSON round trip keeps it
    back = scenario_from_dict(_restore(json.loads(json.dumps(_clean(to_dict(sc))))))
    assert back == sc


@pytest.mark.parametrize("fault, match", [
    ({"kind": "cut"}, "GraphConfig.faults: unknown kind 'cut'"),
    ({"kind": "link_loss", "edge": [2, 2]}, "link_loss needs edge"),
    ({"kind": "link_loss", "edge": [1, 2], "start": 4, "end": 3}, r"end \(3\) must be after"),
    ({"kind": "link_loss", "edge": [1, 2], "start": -1}, "start must be a finite time"),
    ({"kind": "silent"}, "silent needs agent"),
    ({"kind": "stale", "agent": 2}, "stale needs period"),
    ({"kind": "stale", "agent": 0, "period": 1}, "stale needs agent = a follower"),
    ({"kind": "switch"}, "switch needs either edges or a preset"),
    ({"kind": "switch", "preset": "ring"}, "switch.preset must be one of"),
    ({"kind": "link_loss", "edgee": [1, 2]}, "LinkFault has no field 'edgee'"),
])
def test_bad_faults_are_one_line_errors_naming_the_field(fault, match):
    with pytest.raises(ConfigError, match=match) as info:
        apply_overrides(get_scenario("agents"), [f"graph.faults={json.dumps([fault])}"])
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("fault, match", [
    ({"kind": "link_loss", "edge": [1, 9]}, r"faults\[0\]: edge node 9 is outside 1..6"),
    ({"kind": "silent", "agent": 7}, r"faults\[0\]: agent 7 is outside 0..6"),
    ({"kind": "link_loss", "edge": [3, 6]}, "is in neither the graph nor any switch"),
    ({"kind": "switch", "edges": [[0, 1], [1, 1]]}, r"faults\[0\] \(switch\).*self loop"),
])
def test_faults_are_checked_against_the_graph(fault, match):
    with pytest.raises(ConfigError, match=match):
        graph_of([fault])


# -- the schedule ----------------------------------------------------------------------------


def test_the_schedule_resolves_into_intervals():
    schedule = graph_of(SCHEDULE).schedule
    got = [(iv.start, iv.end, [(j, i) for j, i, _ in iv.graph.edges], iv.cut_off)
           for iv in schedule.intervals]
    nominal = [(0, 1), (1, 2), (1, 4), (2, 3), (4, 5), (5, 6)]
    assert got == [
        (0.0, 2.0, nominal, ()),
        (2.0, 3.0, [(0, 1), (1, 2), (2, 3), (4, 5), (5, 6)], (4, 5, 6)),  # 1 -> 4 lost
        (3.0, 4.0, [(0, 1), (1, 2), (4, 5), (5, 6)], (3, 4, 5, 6)),  # and 2 silent
        (4.0, 5.0, [(0, 1), (1, 2), (1, 4), (4, 5), (5, 6)], (3,)),
        (5.0, 6.0, nominal, ()),  # back: 5 to 6 and 7 to 7.5 are not merged across the star
        (6.0, 7.0, [(0, k) for k in range(1, 7)], ()),
        (7.0, 7.5, nominal, ()),
        (7.5, math.inf, [(0, 2), (1, 3), (2, 1), (3, 4), (4, 5), (4, 6)], ())]
    assert schedule.intervals[-1].graph.adjacency[5, 3] == 2.5  # a (j, i, w) triple
    for t, k in ((0.0, 0), (1.999, 0), (2.0, 1), (4.5, 3), (7.5, 7), (1e9, 7), (-1.0, 0)):
        assert schedule.index(t) == k
    assert [(s.agent, s.start, s.end, s.period) for s in schedule.stale] == [
        (1, 1.0, 6.5, 0.3), (5, 2.5, math.inf, 0.2)]
    assert schedule.stale_rows(3.0) == {0: 0, 4: 1} and schedule.stale_rows(7.0) == {4: 1}
    assert np.isnan(schedule.intervals[1].graph.pi).all()  # H singular without Assumption 4


def test_adjacent_equal_intervals_merge_and_a_fixed_graph_has_no_schedule():
    assert build_graph(GraphConfig(), 6, 0).schedule is None
    schedule = graph_of([{"kind": "link_loss", "edge": [0, 1], "start": 1, "end": 2},
                         {"kind": "silent", "agent": 0, "start": 1.5, "end": 2}]).schedule
    assert [(iv.start, iv.end) for iv in schedule.intervals] == [(0, 1), (1, 2), (2, math.inf)]


def test_assumption4_is_reported_per_interval():
    graph = graph_of(SCHEDULE)
    report = comm.assumption4_report(graph)
    assert report == {"holds": False, "n_intervals": 8, "violations": [
        {"start": 2.0, "end": 3.0, "cut_off": [4, 5, 6]},
        {"start": 3.0, "end": 4.0, "cut_off": [3, 4, 5, 6]},
        {"start": 4.0, "end": 5.0, "cut_off": [3]}]}
    line = comm.warning(graph)
    assert "\n" not in line and "Assumption 4 fails on 3 intervals" in line
    assert "[2, 3) s followers 4, 5, 6; [3, 4) s followers 3, 4, 5, 6; [4, 5) s follower 3" in line
    ok = graph_of([{"kind": "switch", "preset": "chain", "start": 1.0}])
    assert comm.warning(ok) is None and comm.assumption4_report(ok)["holds"]
    assert comm.warning(build_graph(GraphConfig(), 6, 0)) is None


# -- the compiled estimator --------------------------------------------------------------------


def _kernel_case(sim, rng, t):
    """Random act, leader and held broadcasts; the kernel's and the numpy estimator's
    derivatives at time t."""
    m, n, size = sim.model, sim.n, sim.native.state_size
    P = m.numeric_data[m.numeric_adr[0]:m.numeric_adr[0] + m.numeric_size[0]]
    act = rng.normal(size=m.na)
    lead = rng.normal(size=(3, 2))
    ud = sim.data.userdata.copy()
    schedule = sim.graph.schedule
    held = rng.normal(size=(len(schedule.stale), L.BROADCAST_SIZE))
    if schedule.stale:
        u = sim.native.userdata["comm"]
        ud[u + L.W_SOURCE:u + L.W_SOURCE + n] = -1.0
        for row, k in schedule.stale_rows(t).items():
            slot = u + L.W_SOURCE + n + k * L.HELD_WIDTH
            ud[slot] = t + 1.0  # sampled
            ud[slot + 1:slot + 1 + L.BROADCAST_SIZE] = held[k]
            ud[u + L.W_SOURCE + row] = slot + 1
    dstate = np.zeros((n, size))
    estimator_kernel(P, t, act, lead, dstate, ud)
    state = sim.native.unpack_state(act[sim.native.act_adr[:, None] + np.arange(size)])
    state = {k: state[k] for k in ("xhat", "eta", "xi", "rho")}
    estimator = sim.law.estimator
    leader = np.broadcast_to(lead[:2], (n, 2, 2))
    broadcast = schedule.broadcast(state, held, t) if schedule.stale else None
    want = estimator.derivative(state, leader, t, broadcast)
    got = sim.native.unpack_state(dstate)
    return got, want


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_compiled_estimator_follows_the_schedule(name):
    sc = faulty(name, SCHEDULE)
    graph = build_graph(sc.graph, 6, 0)
    sim = Simulation(sc, graph, law=make_controller(sc, graph))
    rng = np.random.default_rng(11)
    times = [0.0, 2.0, 3.0, 5.0, 6.0, 7.5]  # boundaries belong to the interval they open
    times += [float(rng.uniform(iv.start, min(iv.end, 9.0))) for iv in graph.schedule.intervals]
    for t in times:
        got, want = _kernel_case(sim, rng, t)
        for key in ("xhat", "eta", "xi", "rho"):
            scale = np.maximum(np.abs(want[key]), 1e-9)
            err = np.max(np.abs(got[key] - want[key]) / scale)
            assert err <= RTOL, (t, key, err)
    # and the graph does matter: the derivative at 2.5 (1 -> 4 lost) differs from the nominal
    nominal = make_controller(short(name, 1.0), build_graph(GraphConfig(), 6, 0)).estimator
    state = sim.native.unpack_state(rng.normal(size=(6, sim.native.state_size)))
    state = {k: state[k] for k in ("xhat", "eta", "xi", "rho")}
    leader = np.broadcast_to(rng.normal(size=(2, 2)), (6, 2, 2))
    lost = sim.law.estimator.derivative(state, leader, 2.5, state)
    assert not np.allclose(lost["xhat"][3], nominal.derivative(state, leader)["xhat"][3])


def test_the_numpy_estimator_needs_the_time_and_the_held_values():
    sc = faulty("agents", SCHEDULE)
    graph = build_graph(sc.graph, 6, 0)
    estimator = make_controller(sc, graph).estimator
    state = estimator.initial_state()
    leader = np.zeros((6, 2, 2))
    with pytest.raises(ConfigError, match="needs the time t"):
        estimator.derivative(state, leader)
    with pytest.raises(ConfigError, match="stale broadcast is active at t = 1.5"):
        estimator.derivative(state, leader, 1.5)
    estimator.derivative(state, leader, 0.5)  # no hold active yet


def test_a_schedule_that_changes_nothing_leaves_the_run_bit_identical():
    """A switch to the nominal graph itself: the comm section is used, the arithmetic is the
    same, so is every recorded number."""
    plain = rollout(short("agents", 0.5))
    same = rollout(faulty("agents", [{"kind": "switch", "preset": "default", "start": 0.2}],
                          0.5))
    assert same.extra["assumption4"]["holds"]
    for key in ("position", "u", "state/xhat", "state/eta"):
        np.testing.assert_array_equal(same.trajectory[key], plain.trajectory[key], key)


def test_a_fixed_graph_block_has_no_comm_section():
    sim = Simulation(short("agents", 0.5))
    m = sim.model
    P = m.numeric_data[m.numeric_adr[0]:]
    assert P[L.H_COMM] == 0.0 and P[L.H_UD_COMM] == 0.0 and "comm" not in sim.native.userdata


def test_stale_broadcasts_are_a_sample_and_hold():
    """Follower 1's broadcast held from t = 0.1, refreshed every 0.05 s: at each refresh the
    held value is follower 1's (xhat, eta) at that step, and it stays so in between."""
    sc = faulty("agents", [{"kind": "stale", "agent": 1, "period": 0.05, "start": 0.1,
                            "end": 0.3}], 0.4, "sim.record_every=1")
    graph = build_graph(sc.graph, 6, 0)
    sim = Simulation(sc, graph, law=make_controller(sc, graph))
    u = sim.native.userdata["comm"]
    slot = u + L.W_SOURCE + sim.n
    base = sim.native.act_adr[0]
    steps = int(round(0.05 / sim.dt))
    sim.advance(int(round(0.1 / sim.dt)))
    for _ in range(4):  # refreshes at 0.1, 0.15, 0.2, 0.25
        sample = sim.data.act[base:base + L.BROADCAST_SIZE].copy()
        np.testing.assert_array_equal(sim.data.userdata[slot + 1:slot + 7], sample)
        assert sim.data.userdata[u + L.W_SOURCE] == slot + 1  # follower 1 is held
        sim.advance(steps // 2)
        np.testing.assert_array_equal(sim.data.userdata[slot + 1:slot + 7], sample)
        assert not np.array_equal(sim.data.act[base:base + 6], sample)  # it moved on
        sim.advance(steps - steps // 2)
    assert sim.t == pytest.approx(0.3)
    assert sim.data.userdata[u + L.W_SOURCE] == -1.0  # live again after end


def test_a_stale_run_completes_and_differs():
    faults = [{"kind": "stale", "agent": 1, "period": 0.2, "start": 0.0}]
    stale = rollout(faulty("agents", faults, 1.0))
    plain = rollout(short("agents", 1.0))
    assert stale.status == "completed"
    assert not np.array_equal(stale.trajectory["state/xhat"][:, 1],
                              plain.trajectory["state/xhat"][:, 1])  # follower 2 hears 1
    np.testing.assert_array_equal(stale.trajectory["state/xhat"][:, 0],
                                  plain.trajectory["state/xhat"][:, 0])  # 1 hears the leader


# -- demonstrations: a link lost and regained ------------------------------------------------


def recovery(name: str, duration: float, start: float, end: float):
    """Run ``name`` at its preset dt with edge 1 -> 4 lost on [start, end) (followers 4, 5, 6
    cut off from the leader); per follower the peak estimation error while cut off and the
    time after ``end`` from which it stays below ESTIMATION_TOL (inf: never)."""
    sc = faulty(name, [{"kind": "link_loss", "edge": [1, 4], "start": start, "end": end}],
                duration)
    result = rollout(sc)
    assert result.status == "completed", result.cause
    assert result.extra["assumption4"]["violations"] == [
        {"start": start, "end": end, "cut_off": [4, 5, 6]}]
    t, e = result.trajectory["t"], estimation_errors(result)
    before = e[(t > start - 0.5) & (t < start)].max(axis=0)
    peak = e[(t >= start) & (t < end)].max(axis=0)
    back = []
    for i in range(e.shape[1]):
        above = np.flatnonzero((t >= end) & (e[:, i] >= ESTIMATION_TOL))
        back.append(0.0 if not len(above) else (
            math.inf if above[-1] + 1 >= len(t) else t[above[-1] + 1] - end))
    return before, peak, np.array(back)


def _check_recovery(before, peak, back, bound):
    assert np.all(before < ESTIMATION_TOL)  # converged before the loss
    assert np.all(peak[3:] > 30 * ESTIMATION_TOL)  # cut off: the estimates drift away
    assert np.all(peak[:3] < ESTIMATION_TOL)  # the others do not notice
    assert np.all(back[3:] <= bound), back  # finite-time recovery after the link returns
    assert np.all(back[3:] > 0) and np.all(back[:3] == 0)


def test_link_loss_and_recovery_agents():
    """Example A: 2 s without 1 -> 4 (from 3 s): the errors of 4, 5, 6 grow to 1.41 m, and are
    back below 1e-3 for good within 1.5 s (measured: 0.63, 0.82, 0.99 s, down the branch)."""
    _check_recovery(*recovery("agents", 7.0, 3.0, 5.0), bound=1.5)


def test_link_loss_and_recovery_manipulators():
    """Example B: 1 s without 1 -> 4 (from 2 s): errors to 0.054, back below 1e-3 within 1 s
    (measured: 0.13, 0.17, 0.21 s)."""
    _check_recovery(*recovery("manipulators", 4.0, 2.0, 3.0), bound=1.0)


@pytest.mark.slow
@pytest.mark.parametrize("name, bound", [("agents", 2.0), ("manipulators", 1.0)])
def test_link_loss_and_recovery_full_length(name, bound):
    """The presets' 30 s runs with a 5 s loss from 10 s (measured: A peak 10.9 m, back after
    0.95, 1.23, 1.47 s; B peak 1.91, back after 0.43, 0.57, 0.68 s; docs/communication.md)."""
    before, peak, back = recovery(name, 30.0, 10.0, 15.0)
    _check_recovery(before, peak, back, bound=bound)


# -- suite families ---------------------------------------------------------------------------


def _runs(family, level, seed=0, n=6):
    from ftf_mj.suite import make_run

    return [make_run(family, "agents", level, seed, i) for i in range(n)]


@pytest.mark.parametrize("level", ["easy", "medium", "hard"])
def test_link_loss_family_is_seeded_and_in_range(level):
    family = families.link_loss_family()
    runs = _runs(family, level)
    again = _runs(family, level)
    assert [r.scenario for r in runs] == [r.scenario for r in again]
    assert len({r.scenario.graph for r in runs}) == len(runs)  # different draws
    spec = family.levels[level]
    broken = 0
    for r in runs:
        for k, dist in spec.items():
            assert dist.contains(r.params[k]), (k, r.params[k], dist)
        g = r.scenario.graph
        assert g.preset == "random" and g.extra_edges == r.params["extra_edges"]
        assert len(g.faults) == min(r.params["n_edges"], 6)
        graph = build_graph(g, 6, r.scenario.sim.seed)
        tree = set(families._tree_edges(graph))
        for f in g.faults:
            assert f.kind == "link_loss" and f.edge in tree
            assert families.LINK_ONSET[0] <= f.start <= families.LINK_ONSET[1]
            assert f.end - f.start == pytest.approx(r.params["duration"])
        broken += not graph.schedule.report()["holds"]
    if level == "hard":  # a tree: every drop cuts followers off
        assert broken == len(runs)


@pytest.mark.parametrize("level", ["easy", "medium", "hard"])
def test_switching_family_is_seeded_and_in_range(level):
    family = families.switching_family()
    runs = _runs(family, level)
    assert [r.scenario for r in runs] == [r.scenario for r in _runs(family, level)]
    lo, hi = family.levels[level]["dwell_min"].value, family.levels[level]["dwell_max"].value
    for r in runs:
        faults = r.scenario.graph.faults
        assert faults and all(f.kind == "switch" for f in faults)
        assert lo <= faults[0].start <= hi
        for a, b in zip(faults, faults[1:]):
            assert b.start == a.end  # back to back
        for f in faults:
            assert lo <= f.end - f.start <= hi
        assert faults[-1].start < families.SWITCH_HORIZON
        graph = build_graph(r.scenario.graph, 6, r.scenario.sim.seed)
        assert graph.schedule.report()["holds"]  # spanning trees only
        for f in faults:
            extra = len(f.edges) - 6
            assert families.EXTRA_SWITCH[0] <= extra <= families.EXTRA_SWITCH[1]


def test_a_switching_run_completes():
    from ftf_mj.suite import make_run

    run = make_run(families.switching_family(), "agents", "hard", 0, 0)
    sc = override(run.scenario, "sim.duration", 3.0, text=False)
    result = rollout(sc)
    assert result.status == "completed" and result.extra["assumption4"]["holds"]
    assert result.extra["assumption4"]["n_intervals"] >= 2


# -- the Gymnasium env on a schedule ---------------------------------------------------------


def _env_estimates(faults, steps: int):
    from ftf_mj.envs import FormationEnv

    sc = override(get_scenario("agents"), "graph.faults", tuple(faults), text=False)
    env = FormationEnv(sc, duration=1.0, randomize=False, observation="dict")
    env.reset(seed=0)
    fields = []
    for _ in range(steps):
        obs, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
        fields.append((obs["time"][0], obs["adjacency"].copy(), obs["pinning"].copy(),
                       obs["neighbour_position"].copy()))
    return env._est_state, fields


def test_the_env_follows_the_communication_schedule():
    """A link lost 50..100 ms: follower 4 stops hearing follower 1 in the observation (a_41 = 0
    and no neighbour row) and in the env's estimator, exactly on that interval; followers 1-3,
    upstream of the lost link, keep the fault-free estimates bit for bit."""
    lost, fields = _env_estimates([{"kind": "link_loss", "edge": [1, 4], "start": 0.05,
                                    "end": 0.1}], 12)
    nominal, _ = _env_estimates([], 12)
    for t, adjacency, pinning, neighbour in fields:
        inside = 0.05 <= t < 0.1 - 1e-9
        assert (adjacency[3, 0] == 0) == inside, t
        assert np.all(neighbour[3, 0] == 0) == inside, t
        assert pinning[0] == 1.0
    np.testing.assert_array_equal(lost["xhat"][:3], nominal["xhat"][:3])
    assert not np.allclose(lost["xhat"][3], nominal["xhat"][3])


def test_the_env_refuses_stale_broadcasts_in_one_line():
    from ftf_mj.envs import FormationEnv

    sc = override(get_scenario("agents"), "graph.faults",
                  ({"kind": "stale", "agent": 2, "period": 0.1, "start": 0.5},), text=False)
    with pytest.raises(ConfigError, match="does not model stale broadcasts"):
        FormationEnv(sc, duration=1.0, randomize=False)


def test_the_vector_env_on_a_schedule_equals_the_single_env():
    """Members with a schedule leave the batched path (one estimator over static graphs) and
    step as the single env does, bit for bit."""
    import gymnasium as gym

    import ftf_mj  # noqa: F401  (registers the ids)

    sc = override(get_scenario("agents"), "graph.faults",
                  ({"kind": "link_loss", "edge": [1, 4], "start": 0.05, "end": 0.1},), text=False)
    venv = gym.make_vec("ftf_mj/Formation-v1", num_envs=2, vectorization_mode="vector_entry_point",
                        scenario=sc, randomize=False)
    single = gym.make("ftf_mj/Formation-v1", scenario=sc, randomize=False)
    batch, _ = venv.reset(seed=0)
    obs, _ = single.reset(seed=0)
    for _ in range(12):  # across the drop and the return
        batch, *_ = venv.step(np.zeros(venv.action_space.shape, np.float32))
        obs, *_ = single.step(np.zeros(single.action_space.shape, np.float32))
        np.testing.assert_array_equal(batch[0], obs)
    venv.close()
    single.close()
