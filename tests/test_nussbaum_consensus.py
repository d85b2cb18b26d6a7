"""The Nussbaum-gain consensus baseline: it finds an unknown control direction by itself, and
its compiled kernel is its numpy reference."""

from __future__ import annotations

import zlib

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import short
from kernel_check import law_errors, scramble

import ftf_mj  # noqa: F401  (registers the ids)
import ftf_mj.ladder  # noqa: F401  (registers the rungs L0..L4 as families)
from ftf_mj.config import apply_overrides
from ftf_mj.controllers import make_controller
from ftf_mj.controllers.base import Observation
from ftf_mj.controllers.nussbaum_consensus import (
    GAINS,
    NussbaumConsensus,
    NussbaumConsensusGains,
    gains_for,
    preset_of,
)
from ftf_mj.controllers.policies import NativePolicy
from ftf_mj.errors import Divergence
from ftf_mj.families import make_run
from ftf_mj.graph import CommGraph, build_graph
from ftf_mj.leaderboard import registered_policies
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.loop import Simulation, rollout

GRAPH = CommGraph.from_edges([(0, 1), (1, 2)], 2)  # leader -> 1 -> 2: follower 2 never sees it
GAINS_2 = NussbaumConsensusGains(lam=2.0, k=5.0, gamma=0.05)
ESTIMATOR = get_scenario("agents").estimator  # carried by the law, never read
TARGET = np.array([1.0, -1.0])
# relative: the kernel is the numpy law's arithmetic up to summation order. Measured over 200
# random states per case: the law's own outputs (ctrl, zeta', N, s) agree bit for bit, the
# carried estimator's derivatives to 8e-15 (its power terms); a 1e-6 change of one gain reads
# 2e-8, so 1e-12 leaves a hundredfold margin over round-off and still catches any slip.
RTOL = 1e-12


def _settle(b: float, seconds: float = 30.0, dt: float = 1e-3):
    """Two double integrators y'' = b u (b unknown to the law) track a fixed leader at TARGET;
    explicit Euler at dt. Returns the final error and kappa."""
    law = NussbaumConsensus(GRAPH, GAINS_2, ESTIMATOR, offsets=np.zeros((2, 2)))
    y, v = np.array([[0.0, 0.5], [-1.0, 0.3]]), np.zeros((2, 2))
    leader = np.zeros((2, 2, 2))
    leader[0, 0] = TARGET  # row 0 is pinned: it sees the leader's position (velocity 0)
    pinning = np.asarray(GRAPH.pinning)
    state = law.initial_state(Observation(0.0, y, v, leader, pinning))
    for k in range(int(seconds / dt)):
        u, d, _ = law(Observation(k * dt, y, v, leader, pinning), state)
        y, v = y + dt * v, v + dt * b * u
        state = {key: value + dt * d[key] for key, value in state.items()}
    return np.abs(y - TARGET).max(), state["kappa"]


@pytest.mark.parametrize("b", [1.0, -1.0, -3.0, 0.5])
def test_finds_the_direction_of_either_sign(b):
    """Both followers reach the leader for a positive or a negative, large or small input gain:
    1e-2 is 1 % of the initial error, reached in 30 s by every case (about 1e-4 measured)."""
    error, kappa = _settle(b)
    assert error < 1e-2, (b, error)
    assert np.all(np.isfinite(kappa)) and np.all(kappa >= 0)  # kappa' = gamma k |s|^2 >= 0


def test_overflow_is_a_divergence_not_a_nan():
    law = NussbaumConsensus(GRAPH, GAINS_2, ESTIMATOR, offsets=np.zeros((2, 2)))
    obs = Observation(0.0, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2, 2)),
                      np.asarray(GRAPH.pinning))
    state = law.initial_state(obs)
    state["kappa"] = np.array([0.0, GAINS_2.kappa_max + 1.0])
    with pytest.raises(Divergence) as err:
        law(obs, state)
    assert err.value.quantity == "kappa" and err.value.agent == 2


# -- compiled: the kernel is the numpy reference -----------------------------------------------


def _law_sim(sc) -> Simulation:
    graph = Simulation(sc).graph
    return Simulation(sc, graph, law=make_controller(sc, graph, "nussbaum-consensus"))


def _l4(domain: str):
    """A draw of the ladder's L4 rung: switching topologies and link losses."""
    return apply_overrides(make_run("L4", domain, "medium", 0, 0, "nussbaum-consensus").scenario,
                           ["sim.duration=1", "sim.record_every=1"])


def _scramble(sim: Simulation, rng) -> None:
    """``kernel_check.scramble``, then zeta_i anywhere in [-10, 10] (three lobes of N either
    side, both signs of N; kappa_max is 60): the state's 0.3 spread alone stays in the first."""
    scramble(sim, rng)
    zeta = sim.native.state.offsets["kappa"][0]
    for a in sim.native.act_adr:
        sim.data.act[a + zeta] = rng.uniform(-10.0, 10.0)
    mujoco.mj_forward(sim.model, sim.data)


@pytest.mark.parametrize("make", [
    lambda: short("agents-ladder", 1.0, "sim.record_every=1"),
    lambda: short("manipulators-ladder", 1.0, "sim.record_every=1"),
    lambda: short("agents", 1.0, "sim.record_every=1"),
    lambda: short("manipulators", 1.0, "sim.record_every=1"),
    lambda: _l4("agents"),
    lambda: _l4("manipulators"),
], ids=["agents-ladder", "manipulators-ladder", "agents", "manipulators", "agents-L4",
        "manipulators-L4"])
def test_the_compiled_law_equals_its_numpy_reference(make):
    """ctrl, every state derivative (the carried estimator's included) and the signals, on
    random states; L4: on the graph of the interval containing t."""
    sc = make()
    sim = _law_sim(sc)
    assert sim.native.plugin.endswith(".nussbaum-consensus")
    rng = np.random.default_rng(zlib.crc32(sc.name.encode()))
    ud = sim.native.userdata
    schedule, intervals = sim.law.graph.schedule, set()
    for _ in range(20):
        _scramble(sim, rng)  # t in [0, 12): L4's draw switches graphs every 2-4 s
        if schedule is not None:
            intervals.add(schedule.index(sim.data.time))
        errors, _ = law_errors(sim)
        assert sim.data.userdata[ud["status"]] == 0.0
        assert max(errors.values()) <= RTOL, errors
    assert schedule is None or len(intervals) >= 3, intervals  # L4: several graphs checked


def test_the_compiled_overflow_is_a_divergence_of_kappa():
    """|zeta_i| past kappa_max inside the physics: the status word names kappa and the agent."""
    sc = short("agents-ladder", 0.05)
    sim = _law_sim(sc)
    zeta = sim.native.state.offsets["kappa"][0]
    sim.data.act[sim.native.act_adr[2] + zeta] = GAINS["agents-ladder"].kappa_max + 1.0
    mujoco.mj_forward(sim.model, sim.data)
    result = rollout(sc, sim.law, simulation=sim)
    assert result.status == "diverged" and result.quantity == "kappa" and result.agent == 3


# -- gains per preset ------------------------------------------------------------------------


def test_gains_per_preset():
    """The Examples keep their hand-searched gains; the ladder's presets and every rung's draw
    (renamed "L2-medium", ... but with the preset's coefficient) take the ladder's."""
    assert gains_for(get_scenario("agents")) == NussbaumConsensusGains(5.0, 400.0, 3e-5)
    assert gains_for(get_scenario("manipulators")) == NussbaumConsensusGains(20.0, 100.0, 1e-3)
    assert preset_of(get_scenario("manipulators-paper")) == "manipulators"
    for domain, preset in (("agents", "agents-ladder"), ("manipulators", "manipulators-ladder")):
        assert preset_of(get_scenario(preset)) == preset
        for rung in ("L0", "L2", "L4"):
            run = make_run(rung, domain, "medium", 0, 1, "nussbaum-consensus")
            assert preset_of(run.scenario) == preset
        assert preset_of(make_run("loss", domain, "medium", 0, 1).scenario) == domain


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_registered_and_runs_natively_on_both_examples(name):
    """One name, both domains, compiled: a short run of the preset completes."""
    sc = apply_overrides(get_scenario(name), ["sim.duration=0.4"])
    graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
    law = make_controller(sc, graph, "nussbaum-consensus")
    assert type(law) is NussbaumConsensus
    result = rollout(sc, law)
    assert result.status == "completed", result.cause
    assert np.all(np.isfinite(result.trajectory["position"]))
    assert "state/kappa" in result.trajectory and "signal/s" in result.trajectory
    assert "state/xhat" not in result.trajectory  # carried, never read: not reported


def test_the_numpy_reference_records_what_the_compiled_law_records():
    """``sim.law=numpy`` (the reference sampled at every step): the same columns."""
    sc = apply_overrides(get_scenario("agents-ladder"), [
        "sim.duration=0.05", "sim.law=numpy", "controller=nussbaum-consensus"])
    result = rollout(sc)
    assert result.controller == "nussbaum-consensus"
    assert result.status == "completed", result.cause
    assert "state/kappa" in result.trajectory and "state/xhat" not in result.trajectory


def test_runs_inside_the_ladder_env_and_is_a_native_policy():
    env = gym.make("ftf_mj/Formation-L2-v2", controller="nussbaum-consensus", duration=0.1)
    env.reset(seed=1)
    for _ in range(10):
        env.step(env.action_space.sample())  # ignored: the law runs inside the physics
    sim = env.unwrapped.simulation
    assert type(sim.law) is NussbaumConsensus
    assert sim.native.plugin == "ftf_mj.agents.nussbaum-consensus"
    assert sim.law.gains == GAINS["agents-ladder"]
    env.close()
    entry = registered_policies()["nussbaum-consensus"]
    assert entry.env_kwargs == {"controller": "nussbaum-consensus"}
    env = gym.make("ftf_mj/Manipulators-L0-v2", duration=0.02, **entry.env_kwargs)
    assert isinstance(entry.factory(env), NativePolicy)
    env.close()
