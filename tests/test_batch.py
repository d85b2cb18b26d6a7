"""Batched simulation (ftf_mj.sim.batch): every member equals the serial loop bit for bit.

The oracle is ``rollout`` itself: each member of a batch with different graphs, seeds, faults,
gains, controllers and durations must give the serial trajectory with ``==`` (no tolerance:
threads change no arithmetic), and a member that diverges must stop with the serial status,
time, agent, quantity and message while the others go on.
"""

import dataclasses

import numpy as np
import pytest
from conftest import short

from ftf_mj.config import CoefficientSpec, FaultSpec
from ftf_mj.sim.batch import batch_rollout, scene_key
from ftf_mj.sim.loop import rollout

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
    assert serial[2].status == "diverged" and serial[2].quantity in ("qacc", "ctrl", "qvel")
    assert serial[5].status == "diverged" and serial[5].diverged_at == 0.0
    for b, (s, r) in enumerate(zip(serial, batched)):
        assert_same_run(s, r, f"member {b}")


def test_batch_of_one_and_thread_count_do_not_matter():
    sc = members("agents")[1]
    serial = rollout(sc)
    assert_same_run(serial, batch_rollout([sc])[0], "B = 1")
    assert_same_run(serial, batch_rollout([sc, sc, sc], nthread=2)[2], "nthread = 2")


def test_a_failing_member_is_an_error_row_and_the_others_go_on():
    good = members("agents")[1]
    bad = with_faults(good, FaultSpec(kind="dead", actuators=("agent9",)))  # no such actuator
    results = batch_rollout([good, bad, good], nthread=2)
    assert results[1].status == "error" and "agent9" in results[1].cause
    assert_same_run(rollout(good), results[2], "after the error")


def test_scene_key_separates_what_the_scene_compiles():
    a = short("agents", 0.5, "graph.preset=chain", "sim.seed=1")
    b = with_faults(short("agents", 0.2, "graph.preset=star", "sim.seed=2"),
                    FaultSpec(kind="dead"))
    assert scene_key(a) == scene_key(b)
    assert scene_key(a) != scene_key(short("agents", 0.5, "sim.dt=2e-3"))
    assert scene_key(a) != scene_key(short("manipulators", 0.5))


def test_stop_ends_running_members_at_their_next_frame():
    """loop.STOP (what Ctrl-C sets for threads) ends a running rollout as interrupted, with
    what was recorded; batch_rollout clears it before the next batch."""
    import threading

    from ftf_mj.sim import loop

    sc = short("agents", 30.0)
    timer = threading.Timer(0.3, loop.STOP.set)
    timer.start()
    try:
        result = rollout(sc)
    finally:
        timer.cancel()
        loop.STOP.clear()
    assert result.status == "interrupted" and 0 < result.trajectory["t"][-1] < 30.0
    assert batch_rollout([short("agents", 0.05)])[0].status == "completed"
