"""Actuator faults inside MuJoCo: force = g phi ctrl + g psi, every kind, bad specs rejected."""

import math

import mujoco
import numpy as np
import pytest

from ftf_mj.config import override
from ftf_mj.errors import ConfigError
from ftf_mj.faults import CoefficientSpec, FaultConfig, FaultInjector, FaultSpec, paper_p
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.loop import Simulation


def test_paper_p():
    assert paper_p(6) == pytest.approx((-0.1, 0.2, -0.3, 0.4, -0.5, 0.6), abs=1e-15)


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_actuator_force_is_gain_ctrl_plus_bias(name):
    """With the user gain/bias callbacks, MuJoCo's actuator_force equals g phi ctrl + g psi of
    the numpy FaultInjector at the same time and state to 1e-12 (the same arithmetic, compiled),
    including negative and near-zero gains (t = 3.5 and 7.5 with the paper's coefficients:
    p_i < 0 for odd i)."""
    sim = Simulation(get_scenario(name))
    idx = sim.index
    injector = FaultInjector(list(idx.actuator_names), idx.agent_of_actuator,
                             idx.dim_of_actuator, sim.scenario.faults)
    rng = np.random.default_rng(1)
    seen_negative = seen_small = False
    ids = np.arange(12)
    for t in (0.5, 3.5, 4.9, 7.5, 12.0):
        sim.data.time = t
        u = rng.uniform(-50, 50, (6, 2))
        sim.set_input(u)
        mujoco.mj_forward(sim.model, sim.data)
        frame = sim.frame()
        ctrl = sim.data.ctrl[ids]
        q, qd = sim.joint_state()
        gain, bias, g = injector.evaluate(t, q, qd)
        np.testing.assert_allclose(frame.gain, gain, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(frame.bias, bias, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(frame.coefficient, g, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(sim.data.actuator_force[ids], gain * ctrl + bias,
                                   rtol=0, atol=1e-12)
        np.testing.assert_array_equal(frame.applied, frame.gain * ctrl + frame.bias)
        seen_negative |= bool((frame.gain < 0).any())
        seen_small |= bool((np.abs(frame.gain) < 0.05).any())
    assert seen_negative and seen_small


def test_reset_restores_the_initial_keyframe():
    """The fault schedule is data of the model: after running into the faulty phase, reset
    gives t = 0, the initial state and the healthy t = 0 gains again, bit for bit."""
    sim = Simulation(get_scenario("manipulators"))
    start = sim.frame()
    qpos0 = sim.data.qpos.copy()
    sim.step(np.ones((6, 2)), nstep=int(4.0 / sim.dt))
    assert not np.array_equal(sim.frame().gain, start.gain)
    sim.reset()
    assert sim.t == 0.0
    np.testing.assert_array_equal(sim.data.qpos, qpos0)
    np.testing.assert_array_equal(sim.frame().gain, start.gain)
    np.testing.assert_array_equal(sim.frame().bias, 0.0)


def _injector(*specs, coefficient=CoefficientSpec(kind="none")):
    names = [f"agent{i}/{a}" for i in range(1, 4) for a in ("fx", "fy")]
    return FaultInjector(names, np.repeat(np.arange(3), 2), np.tile([0, 1], 3),
                         FaultConfig(coefficient=coefficient, faults=tuple(specs)))


ZERO = np.zeros((3, 2))


def test_paper_profile_values():
    inj = _injector(FaultSpec(kind="paper"))
    g, b, _ = inj.evaluate(1.0, ZERO, ZERO)
    assert np.all(g == 1) and np.all(b == 0)  # healthy before 3 s (not given by the paper)
    t = 4.0
    g, b, _ = inj.evaluate(t, ZERO, ZERO)
    np.testing.assert_allclose(g, 0.2 * math.sin(t) + 0.4)
    np.testing.assert_allclose(b, np.tile([2.0, 2 * math.cos(t)], 3))
    t = 8.0
    g, b, _ = inj.evaluate(t, ZERO, ZERO)
    np.testing.assert_allclose(g, 0.3 * math.cos(t) + 0.6)
    np.testing.assert_allclose(b, np.tile([math.sin(0.1 * t), 3.0], 3))


@pytest.mark.parametrize("spec, t, gain, bias", [
    (FaultSpec(kind="constant", gain=0.5, bias=0.2), 1.0, 0.5, 0.2),
    (FaultSpec(kind="step", start=2.0, gain=0.3), 1.9, 1.0, 0.0),
    (FaultSpec(kind="step", start=2.0, gain=0.3), 2.0, 0.3, 0.0),
    (FaultSpec(kind="ramp", start=1.0, end=3.0, gain=0.0, bias=1.0), 2.0, 0.5, 0.5),
    (FaultSpec(kind="ramp", start=1.0, end=3.0, gain=0.0, bias=1.0), 9.0, 0.0, 1.0),
    (FaultSpec(kind="sinusoid", gain=1.0, amplitude=0.5, frequency=0.25), 1.0, 1.5, 0.0),
    (FaultSpec(kind="sign_reversal", start=5.0), 5.0, -1.0, 0.0),
    (FaultSpec(kind="stuck", start=1.0, bias=0.7), 1.5, 0.0, 0.7),
    (FaultSpec(kind="dead", start=1.0), 1.5, 0.0, 0.0),
    (FaultSpec(kind="intermittent", start=0.0, period=2.0, duty=0.25, gain=0.1), 0.4, 0.1, 0.0),
    (FaultSpec(kind="intermittent", start=0.0, period=2.0, duty=0.25, gain=0.1), 0.6, 1.0, 0.0),
    (FaultSpec(kind="constant", gain=0.5, end=2.0), 2.0, 1.0, 0.0),
])
def test_fault_kinds(spec, t, gain, bias):
    g, b, _ = _injector(spec).evaluate(t, ZERO, ZERO)
    np.testing.assert_allclose(g, gain, atol=1e-15)
    np.testing.assert_allclose(b, bias, atol=1e-15)


def test_faults_compose_and_target_actuators():
    inj = _injector(FaultSpec(kind="constant", gain=0.5, actuators=("agent2",)),
                    FaultSpec(kind="sign_reversal", start=1.0,
                              actuators=("agent2/fy", "agent3/fx")))
    g, _, _ = inj.evaluate(2.0, ZERO, ZERO)
    np.testing.assert_allclose(g, [1, 1, 0.5, -0.5, -1, 1])
    assert inj.is_faulty(2.0).tolist() == [False, False, True, True, True, False]


def test_coefficients():
    p = (-0.1, 0.2, -0.3)
    x = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
    v = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 0.5]])
    r2 = (x ** 2).sum(1) + (v ** 2).sum(1)
    _, _, g = _injector(coefficient=CoefficientSpec(kind="paper_agents", p=p)).evaluate(0.0, x, v)
    np.testing.assert_allclose(g, np.repeat(np.array(p) * np.cos(r2), 2))
    _, _, g = _injector(coefficient=CoefficientSpec(kind="shifted_agents", p=p)).evaluate(0.0, x, v)
    np.testing.assert_allclose(g, np.repeat(np.array(p) * (np.cos(r2) + 1.2), 2))
    _, _, g = _injector(coefficient=CoefficientSpec(kind="paper_arms", p=p)).evaluate(2.0, x, v)
    np.testing.assert_allclose(g, np.repeat(np.array(p) * (math.cos(2.0) + 1.2), 2))


def test_disabled_faults_keep_coefficient():
    sc = override(get_scenario("manipulators"), "faults.enabled", "false")
    sim = Simulation(sc)
    sim.data.time = 4.0
    mujoco.mj_forward(sim.model, sim.data)
    frame = sim.frame()
    np.testing.assert_allclose(frame.gain, np.repeat(paper_p(6), 2) * (math.cos(4.0) + 1.2))
    np.testing.assert_array_equal(frame.bias, 0.0)


def test_bad_fault_specs_name_the_field():
    with pytest.raises(ConfigError, match="unknown fault kind 'melt'"):
        FaultSpec(kind="melt")
    with pytest.raises(ConfigError, match="does not exist"):
        _injector(FaultSpec(kind="dead", actuators=("agent9/fx",)))
    with pytest.raises(ConfigError, match="end"):
        FaultSpec(kind="constant", start=2.0, end=1.0)
    with pytest.raises(ConfigError, match="gain"):
        FaultSpec(kind="constant", gain=float("nan"))
    with pytest.raises(ConfigError, match="unknown coefficient kind"):
        CoefficientSpec(kind="magic")
