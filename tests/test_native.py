"""The compiled world against its numpy reference, and the closed loop inside any MuJoCo loop.

Kernel checks (random states, seeded): ctrl and every state derivative of the native law equal
the numpy law on the same observation to 1e-12 relative (the same formulas, compiled; only the
order of a few additions differs), for both examples, both sign conventions and every compiled
Nussbaum function; the fault gain/bias of every kind and the plant terms equal the numpy
injector / plant. Loop checks: a plain ``mj_step`` loop on ``ftf_mj.make_model`` and
``mujoco.rollout`` with two threads reproduce ``rollout``'s trajectory exactly (the engine
plugin itself, user callbacks, resets and other models: tests/test_plugin.py).
"""

import zlib

import mujoco
import mujoco.rollout
import numpy as np
import pytest
from conftest import short
from kernel_check import law_errors, scramble

import ftf_mj
from ftf_mj.config import CoefficientSpec, FaultConfig, FaultSpec, override
from ftf_mj.controllers import make_controller
from ftf_mj.controllers.nussbaum import NUSSBAUM_FUNCTIONS
from ftf_mj.faults import COEFFICIENT_KINDS, FAULT_KINDS, FaultInjector
from ftf_mj.native.layout import NUSSBAUM_CODES
from ftf_mj.sim.loop import Simulation, rollout

RTOL = 1e-12  # relative: the compiled law is the numpy law's arithmetic up to summation order


def native(sc):
    graph = Simulation(sc).graph
    return Simulation(sc, graph, law=make_controller(sc, graph))


CASES = [("agents", ()), ("agents", ("gains.feedforward=false",)),
         ("agents", ("gains.delta_decay=0",)), ("manipulators", ()),
         ("manipulators", ("gains.delta_decay=0",))]
CASES += [("agents", (f"gains.nussbaum={n}",)) for n in NUSSBAUM_FUNCTIONS]
CASES += [("manipulators", (f"gains.nussbaum={n}", "gains.nussbaum_scale=0.5"))
          for n in NUSSBAUM_FUNCTIONS]


@pytest.mark.parametrize("name, sets", CASES)
def test_compiled_law_equals_the_numpy_law(name, sets):
    """Example A's sign convention (u = N u_bar, kappa' = +k s^T u_bar) and Example B's
    (kappa' = -k s^T u) are each their own kernel; every Nussbaum function is compiled."""
    sim = native(short(name, 1.0, "sim.record_every=1", *sets))
    rng = np.random.default_rng(zlib.crc32(repr((name, sets)).encode()))  # same draw every process
    ud = sim.native.userdata
    for _ in range(25):
        scramble(sim, rng)
        errors, _ = law_errors(sim)
        assert sim.data.userdata[ud["status"]] == 0.0
        assert max(errors.values()) <= RTOL, errors


def test_every_nussbaum_function_has_a_kernel():
    assert set(NUSSBAUM_CODES) == set(NUSSBAUM_FUNCTIONS)


def _fault_configs():
    kinds = list(FAULT_KINDS)
    coefs = list(COEFFICIENT_KINDS)
    out = []
    for j, kind in enumerate(kinds):
        specs = (FaultSpec(kind=kind, actuators=(f"agent{1 + j % 6}",), start=0.5 + 0.1 * j,
                           end=2.0 + 0.1 * j, gain=0.3 + 0.05 * j, bias=0.2 - 0.07 * j,
                           amplitude=0.4, frequency=0.7 + j, phase=0.3, period=0.4, duty=0.35),
                 FaultSpec(kind=kinds[(j + 3) % len(kinds)], start=1.0, end=3.5, gain=1.5,
                           bias=-0.4, amplitude=0.2, frequency=2.0, period=0.3, duty=0.6))
        out.append(FaultConfig(coefficient=CoefficientSpec(kind=coefs[j % len(coefs)],
                                                           offset=1.0 + 0.1 * j),
                               faults=specs))
    out.append(FaultConfig(enabled=False))
    return out


@pytest.mark.parametrize("config", _fault_configs(), ids=lambda c: c.coefficient.kind)
def test_compiled_faults_equal_the_injector_for_every_kind(config):
    """gain g phi, bias g psi and g at every time of a grid and the fault switching times."""
    sc = override(short("agents", 1.0), "faults", config)
    sim = Simulation(sc)
    idx = sim.index
    injector = FaultInjector(list(idx.actuator_names), idx.agent_of_actuator,
                             idx.dim_of_actuator, config)
    rng = np.random.default_rng(5)
    for t in np.concatenate([np.linspace(0.0, 8.0, 81), [0.5, 1.0, 2.0, 3.0, 3.5, 6.0]]):
        sim.data.time = float(t)
        sim.data.qpos[:] = rng.normal(size=sim.model.nq)
        sim.data.qvel[:] = rng.normal(size=sim.model.nv)
        mujoco.mj_forward(sim.model, sim.data)
        frame = sim.frame()
        q, qd = sim.joint_state()
        gain, bias, g = injector.evaluate(float(t), q, qd)
        for got, want, label in ((frame.gain, gain, "gain"), (frame.bias, bias, "bias"),
                                 (frame.coefficient, g, "g")):
            np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-15, err_msg=f"{t} {label}")


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_compiled_plant_terms_equal_the_numpy_plant(name):
    sim = Simulation(short(name, 1.0))
    rng = np.random.default_rng(2)
    for _ in range(20):
        sim.data.time = rng.uniform(0, 30)
        sim.data.qpos[:] += rng.normal(size=sim.model.nq) * 0.2
        sim.data.qvel[:] = rng.normal(size=sim.model.nv)
        mujoco.mj_forward(sim.model, sim.data)
        q, qd = sim.joint_state()
        want = sim.scenario.plant.force(sim.t, q, qd)
        np.testing.assert_allclose(sim.frame().plant_force, want, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(sim.data.qfrc_passive[sim.index.dof_adr], want, rtol=1e-13,
                                   atol=1e-14)


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_a_plain_mj_step_loop_reproduces_rollout(name):
    """ftf_mj.make_model + a user's own loop == rollout, bit for bit (same plugin, same
    steps; rollout's extra mj_forward before each frame changes no state)."""
    sc = short(name, 0.3)
    result = rollout(sc)
    assert result.status == "completed"
    model, data = ftf_mj.make_model(sc)
    every = sc.sim.record_every
    qpos = []
    for _ in range(sc.sim.n_steps // every):
        qpos.append(data.qpos.copy())
        for _ in range(every):
            mujoco.mj_step(model, data)
    q = np.array(qpos)[:, Simulation(sc).index.qpos_adr]
    np.testing.assert_array_equal(q, result.trajectory["q"] if "q" in result.trajectory
                                  else result.trajectory["position"])


def test_mujoco_rollout_with_two_threads_reproduces_rollout():
    sc = short("manipulators", 0.3)
    result = rollout(sc)
    model, data = ftf_mj.make_model(sc)
    state0 = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    datas = [mujoco.MjData(model) for _ in range(2)]
    states, _ = mujoco.rollout.rollout(model, datas, np.stack([state0] * 4), nstep=sc.sim.n_steps)
    qpos_adr = Simulation(sc).index.qpos_adr
    every = sc.sim.record_every
    # states[b, k] is the state after step k + 1; time, then qpos
    q = states[:, every - 1::every, 1:1 + model.nq][:, :, qpos_adr]
    for b in range(4):
        np.testing.assert_array_equal(q[b, :-1], result.trajectory["q"][1:])


@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_zero_order_hold_is_the_sampled_numpy_law(name, integrator):
    """control = zoh (ctrl held for the period, one Euler update of the controller states per
    period, inside the callbacks) equals the numpy law sampled by the runner at the same
    period, to round-off, up to the same divergence time (a 5 ms sampled-data law diverges:
    the continuous-time law is the one the paper analyses)."""
    sets = ("sim.dt=1e-3", f"sim.integrator={integrator}", "sim.control_period=0.005",
            "sim.record_every=5")
    if name == "agents":  # the gains under which this 5 ms law diverges slowly enough that
        # round-off (1e-16 at a sample) is not yet amplified past the tolerance when it ends:
        # with the preset's k1 = 1.2 it diverges 0.01 s sooner and the last two samples
        # before the divergence differ by 2 % and 22 %, from 1e-11 one sample earlier
        sets += ("gains.k1=0.8",)
    zoh = rollout(short(name, 0.5, "sim.control=zoh", *sets))
    sampled = rollout(short(name, 0.5, "sim.law=numpy", *sets))
    assert zoh.status == sampled.status and zoh.diverged_at == sampled.diverged_at
    k = min(len(zoh.trajectory["t"]), len(sampled.trajectory["t"]))
    assert k >= 5
    for key in ("position", "u"):
        np.testing.assert_allclose(zoh.trajectory[key][:k], sampled.trajectory[key][:k],
                                   rtol=1e-9, atol=1e-9, err_msg=key)
    # a zoh frame at a sample instant shows the state after that sample's update
    np.testing.assert_allclose(zoh.trajectory["state/kappa"][:k - 1],
                               sampled.trajectory["state/kappa"][1:k], rtol=1e-9, atol=1e-9)
