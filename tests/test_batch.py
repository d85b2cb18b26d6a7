"""Batched simulation (ftf_mj.sim.batch): every member equals the serial loop bit for bit.

The oracle is ``rollout`` itself: each member of a batch with different graphs, seeds, faults,
gains, controllers and durations must give the serial trajectory with ``==`` (no tolerance:
the batch only reorganises the same floating-point operations), and a member that diverges
must stop with the serial status, time, agent, quantity and message while the others go on.
"""

import dataclasses

import numpy as np
import pytest
from conftest import short

from ftf_mj.config import CoefficientSpec, FaultSpec
from ftf_mj.errors import ConfigError
from ftf_mj.faults import COEFFICIENT_KINDS, FAULT_KINDS, BatchFaults, FaultConfig, FaultInjector
from ftf_mj.sim.batch import BatchSimulation, batch_rollout, check_batchable, controller_key
from ftf_mj.sim.loop import Simulation, rollout

DT = "sim.dt=5e-4"  # coarse step: short tests, and the paper's laws may diverge (all the better)


def with_faults(sc, *specs, coefficient=None):
    faults = dataclasses.replace(sc.faults, faults=tuple(specs))
    if coefficient is not None:
        faults = dataclasses.replace(faults, coefficient=coefficient)
    return dataclasses.replace(sc, faults=faults)


def members(kind: str) -> list:
    """Six members of one batch that differ in everything a batch lets differ."""
    base = "agents" if kind == "agents" else "manipulators"
    agent = "agent" if kind == "agents" else "arm"
    first_input = "fx" if kind == "agents" else "tau1"
    out = [
        # paper law on a random spanning tree, the paper's fault plus an early sign flip
        with_faults(short(base, 0.25, DT, "sim.record_every=5", "graph.preset=random",
                          "graph.extra_edges=0", "sim.seed=1"),
                    FaultSpec(kind="paper"), FaultSpec(kind="sign_reversal",
                                                       actuators=(f"{agent}2",), start=0.05)),
        # PD baseline on another random graph, unit coefficient, flip + ramp
        with_faults(short(base, 0.25, DT, "sim.record_every=5", "graph.preset=random",
                          "graph.extra_edges=2", "sim.seed=7", "controller=pd"),
                    FaultSpec(kind="sign_reversal", actuators=(f"{agent}2",), start=0.1),
                    FaultSpec(kind="ramp", start=0.05, end=0.2, gain=0.5, bias=0.3),
                    coefficient=CoefficientSpec(kind="none")),
        # diverges in MuJoCo: a 1e12 actuator gain from t = 0.05 s (bad qacc)
        with_faults(short(base, 0.25, DT, "sim.record_every=5", "sim.seed=3", "controller=pd"),
                    FaultSpec(kind="constant", start=0.05, gain=1e12),
                    coefficient=CoefficientSpec(kind="constant")),
        # shorter run, every other fault kind, chain graph
        with_faults(short(base, 0.15, DT, "sim.record_every=5", "graph.preset=chain",
                          "controller=pd"),
                    FaultSpec(kind="paper"),
                    FaultSpec(kind="sinusoid", amplitude=0.5, frequency=3.0, phase=0.2, bias=0.1),
                    FaultSpec(kind="intermittent", start=0.01, period=0.05, duty=0.3, gain=0.7,
                              bias=-0.2),
                    FaultSpec(kind="stuck", actuators=(f"{agent}3/{first_input}",), start=0.1,
                              bias=0.5),
                    FaultSpec(kind="dead", actuators=(f"{agent}4",), start=0.12)),
        # the controller diverges mid-run: a huge Nussbaum adaptation gain (other gains group)
        short(base, 0.25, DT, "sim.record_every=5", "graph.preset=star", "gains.k_kappa=1e6"),
        # the controller's initial state is already out of range: diverged at t = 0
        short(base, 0.25, DT, "sim.record_every=5", "initial.kappa=3e4"),
    ]
    return out


def assert_same_run(serial, batched, label=""):
    for name in ("status", "diverged_at", "cause", "agent", "quantity", "steps", "controller"):
        assert getattr(batched, name) == getattr(serial, name), f"{label}: {name}"
    assert batched.trajectory.keys() == serial.trajectory.keys(), label
    for key, value in serial.trajectory.items():
        np.testing.assert_array_equal(batched.trajectory[key], value, err_msg=f"{label} {key}")
    final_b, final_s = batched.extra["final_state"], serial.extra["final_state"]
    assert final_b.keys() == final_s.keys(), label
    for key, value in final_s.items():
        np.testing.assert_array_equal(final_b[key], value, err_msg=f"{label} state {key}")


@pytest.mark.parametrize("kind", ["agents", "manipulators"])
def test_batch_equals_serial_member_by_member(kind):
    scenarios = members(kind)
    serial = [rollout(sc) for sc in scenarios]
    batched = batch_rollout(scenarios)
    statuses = {r.status for r in serial}
    assert "diverged" in statuses and "completed" in statuses  # both paths are exercised
    assert serial[2].status == "diverged" and serial[2].quantity == "qacc"
    assert serial[5].status == "diverged" and serial[5].diverged_at == 0.0
    for b, (s, r) in enumerate(zip(serial, batched)):
        assert_same_run(s, r, f"member {b}")


def test_batch_of_one_and_thread_count_do_not_matter():
    sc = members("agents")[1]
    serial = rollout(sc)
    assert_same_run(serial, batch_rollout([sc])[0], "B = 1")
    assert_same_run(serial, batch_rollout([sc, sc, sc], nthread=2)[2], "nthread = 2")


def test_controllers_without_an_estimator_are_grouped_by_graph():
    pytest.importorskip("ftf_mj.controllers.consensus", reason="consensus baseline not present")
    scenarios = [short("agents", 0.1, DT, "controller=consensus", f"graph.preset={g}")
                 for g in ("chain", "star", "chain")]
    for b, (sc, r) in enumerate(zip(scenarios, batch_rollout(scenarios))):
        assert_same_run(rollout(sc), r, f"member {b}")


def test_members_differing_in_graph_seed_faults_duration_share_a_controller():
    a = short("agents", 0.5, "graph.preset=chain", "sim.seed=1")
    b = with_faults(short("agents", 0.2, "graph.preset=star", "sim.seed=2"),
                    FaultSpec(kind="dead"))
    assert controller_key(a) == controller_key(b)
    assert controller_key(a) != controller_key(short("agents", 0.5, "gains.k2=40"))


@pytest.mark.parametrize("key, value", [("sim.dt", "1e-3"), ("sim.integrator", "Euler"),
                                        ("sim.record_every", "7")])
def test_members_must_share_the_scene(key, value):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        check_batchable([short("agents", 0.1), short("agents", 0.1, f"{key}={value}")])
    with pytest.raises(ConfigError, match="kind"):
        check_batchable([short("agents", 0.1), short("manipulators", 0.1)])


def test_batch_faults_equal_the_injector_for_every_kind():
    """BatchFaults reimplements FaultInjector.evaluate across members: same bits, all kinds."""
    sim = Simulation(short("agents", 0.1))
    idx = sim.index
    kinds = [k for k in FAULT_KINDS]
    configs = []
    for j, kind in enumerate(kinds):
        coefficient = CoefficientSpec(kind=COEFFICIENT_KINDS[j % len(COEFFICIENT_KINDS)],
                                      offset=1.0 + 0.1 * j)
        specs = [FaultSpec(kind=kind, actuators=(f"agent{1 + j % 6}",), start=0.5 + 0.1 * j,
                           end=2.0 + 0.1 * j, gain=0.3 + 0.05 * j, bias=0.2 - 0.07 * j,
                           amplitude=0.4, frequency=0.7 + j, phase=0.3, period=0.4, duty=0.35),
                 FaultSpec(kind=kinds[(j + 3) % len(kinds)], start=1.0, end=3.5, gain=1.5,
                           bias=-0.4, amplitude=0.2, frequency=2.0, period=0.3, duty=0.6)]
        configs.append(FaultConfig(coefficient=coefficient, faults=tuple(specs)))
    configs.append(FaultConfig(enabled=False))
    injectors = [FaultInjector(list(idx.actuator_names), idx.agent_of_actuator,
                               idx.dim_of_actuator, c) for c in configs]
    batch = BatchFaults(injectors)
    rng = np.random.default_rng(5)  # seeded: the states are arbitrary test inputs
    for t in np.concatenate([np.linspace(0.0, 8.0, 161), [0.5, 1.0, 2.0, 3.0, 3.5, 6.0]]):
        pos = rng.normal(size=(len(configs), 6, 2))
        vel = rng.normal(size=(len(configs), 6, 2))
        gain, bias, g = batch.evaluate(float(t), pos, vel)
        for b, inj in enumerate(injectors):
            want = inj.evaluate(float(t), pos[b], vel[b])
            for got, exp, name in zip((gain[b], bias[b], g[b]), want, ("gain", "bias", "g")):
                np.testing.assert_array_equal(got, exp, err_msg=f"t={t} member {b} {name}")


def test_observation_of_a_batch_is_each_members_observation():
    scenarios = [short("manipulators", 0.1, "graph.preset=chain"),
                 short("manipulators", 0.1, "graph.preset=star")]
    obs = BatchSimulation(scenarios).observe()
    for b, sc in enumerate(scenarios):
        one = Simulation(sc).observe()
        for name in ("position", "velocity", "leader", "pinning", "q", "qdot"):
            np.testing.assert_array_equal(getattr(obs, name)[b], getattr(one, name), name)


def test_pd_initial_state_has_the_batch_axes():
    """FormationPD.initial_state honours leading batch axes of the observation."""
    sc = short("agents", 0.1, "controller=pd")
    obs = BatchSimulation([sc, sc, sc]).observe()
    from ftf_mj.controllers import make_controller

    state = make_controller(sc, Simulation(sc).graph).initial_state(obs)
    assert state["xhat"].shape == (3, 6, 2, 2) and state["rho"].shape == (3, 6, 2)
    assert all(not np.any(v) for v in state.values())
