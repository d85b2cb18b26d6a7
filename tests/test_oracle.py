"""The oracle (the paper's laws with the true fault inverted): kernel = numpy, the actuators
apply what the law designs, and it tracks at least as well as the paper's law."""

import zlib

import mujoco
import numpy as np
import pytest
from conftest import short
from kernel_check import law_errors, scramble

from ftf_mj.config import FaultSpec, override
from ftf_mj.controllers import make_controller
from ftf_mj.controllers.oracle import MIN_GAIN
from ftf_mj.sim.loop import Simulation, rollout
from ftf_mj.sim.metrics import compute_metrics

RTOL = 1e-12  # relative: the kernel is the numpy law's arithmetic up to summation order


def oracle_sim(sc):
    graph = Simulation(sc).graph
    return Simulation(sc, graph, law=make_controller(sc, graph, "oracle"))


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_the_compiled_oracle_equals_its_numpy_reference(name):
    sim = oracle_sim(short(name, 1.0, "sim.record_every=1"))
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    ud = sim.native.userdata
    for _ in range(25):
        scramble(sim, rng, hold=("kappa",))  # the oracle holds kappa at 0
        errors, (_, dstate, _) = law_errors(sim)
        assert sim.data.userdata[ud["status"]] == 0.0
        assert max(errors.values()) <= RTOL, errors
        assert not dstate["kappa"].any()


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_the_actuators_apply_what_the_law_designs(name):
    """force = g phi ctrl + g psi equals -u_bar (Example A) / u (Example B) to round-off: the
    inversion is exact, in every fault phase."""
    sim = oracle_sim(short(name, 1.0))
    law = sim.law
    paper_law = type(law).__bases__[0].control  # the paper's class, here with N = 1
    rng = np.random.default_rng(7)
    for _ in range(10):
        scramble(sim, rng, hold=("kappa",))
        obs, state = sim.observe(), sim.controller_state()
        dest = law.estimator.derivative({k: state[k] for k in ("xhat", "eta", "xi", "rho")},
                                        obs.leader, obs.t)
        designed, _, signals = paper_law(law, obs, state, dest)  # u_bar (A) or u (B)
        want = -signals["u_bar"] if "u_bar" in signals else designed
        applied = sim.frame().applied[sim.index.actuator_ids]  # ctrl order -> (N, 2)
        np.testing.assert_allclose(applied, want, rtol=1e-9, atol=1e-9)


def test_an_actuator_without_authority_gets_zero():
    """|g phi| < MIN_GAIN (a dead actuator): the oracle commands 0 there, compiled and numpy."""
    sc = short("agents", 1.0)
    dead = FaultSpec(kind="dead", actuators=("agent2/fx",), start=0.0)
    sc = override(sc, "faults.faults", tuple(sc.faults.faults) + (dead,))
    sim = oracle_sim(sc)
    mujoco.mj_forward(sim.model, sim.data)
    assert abs(sim.frame().gain[2]) < MIN_GAIN
    u, _, _ = sim.law(sim.observe(), sim.controller_state())
    assert sim.data.ctrl[sim.index.actuator_ids[1, 0]] == 0.0 == u[1, 0]
    assert np.all(sim.data.ctrl[sim.index.actuator_ids[[0, 2, 3, 4, 5]]] != 0.0)


# The paper's faults, the presets' horizons (15 s for the arms: every fault phase is past by
# then). "Converges" is the benchmark's own test: the RMS tracking error of every follower over
# the domain's final window below the domain's tolerance (0.05 for the formation, 0.02 m for
# the arms, ftf_mj.domains); knowing the fault, the oracle must also do at least as well as the
# law that has to find the control direction.
@pytest.mark.parametrize("name, duration", [("agents", 30.0), ("manipulators", 15.0)])
def test_the_oracle_converges_and_tracks_no_worse_than_the_paper(name, duration):
    results = {}
    for controller in ("paper", "oracle"):
        sc = short(name, duration, f"controller={controller}")
        results[controller] = compute_metrics(rollout(sc))
    oracle, paper = results["oracle"], results["paper"]
    assert oracle["status"] == "converged", oracle["status"]
    assert oracle["max_rms_tracking_error"] <= paper["max_rms_tracking_error"]


def test_the_oracle_runs_in_compare_and_natively_in_the_env():
    import gymnasium as gym

    import ftf_mj  # noqa: F401  (registers the ids)
    from ftf_mj.compare import compare
    from ftf_mj.controllers.oracle import OracleFormation

    rows, _ = compare(short("agents", 0.3), ["paper", "oracle"])
    assert [r["controller"] for r in rows] == ["paper", "oracle"]
    assert rows[1]["status"] != "diverged"
    env = gym.make("ftf_mj/Formation-v1", controller="oracle", duration=0.1)
    env.reset(seed=1)
    for _ in range(10):
        env.step(env.action_space.sample())  # ignored: the law runs inside the physics
    sim = env.unwrapped.simulation
    assert type(sim.law) is OracleFormation and sim.native.plugin == "ftf_mj.agents.oracle"
    env.close()
