"""The simulation loop: determinism, divergence is never silent, information pattern, bad input."""

import numpy as np
import pytest
from conftest import short

from ftf_mj.config import SimConfig, apply_overrides
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.loop import Simulation, rollout
from ftf_mj.sim.metrics import compute_metrics


@pytest.mark.parametrize("name, controller", [("agents", "paper"), ("manipulators", "paper"),
                                              ("manipulators", "pd")])
def test_same_config_same_numbers_bit_for_bit(name, controller):
    sc = short(name, 0.3, f"controller={controller}")
    a, b = rollout(sc), rollout(sc)
    assert a.status == b.status
    assert a.trajectory.keys() == b.trajectory.keys()
    for key in a.trajectory:
        np.testing.assert_array_equal(a.trajectory[key], b.trajectory[key], err_msg=key)


class _Exploding:
    """A controller that returns NaN for follower 3 from t = 0.05 s on."""

    name = "exploding"

    def initial_state(self, obs):
        return {"c": np.zeros(6)}

    def __call__(self, obs, state):
        u = np.zeros((6, 2))
        if obs.t >= 0.05:
            u[2, 1] = np.nan
        return u, {"c": np.ones(6)}, {}


def test_nan_control_stops_the_run_with_time_agent_quantity():
    result = rollout(short("agents", 0.2), _Exploding())
    assert result.status == "diverged"
    assert result.agent == 3 and result.quantity == "ctrl"
    assert result.diverged_at == pytest.approx(0.05, abs=2e-4)
    m = compute_metrics(result)
    assert m["status"] == "diverged" and m["cause"] and m["per_agent"]


def test_pd_on_negative_coefficients_is_reported_not_raised():
    """The PD baseline assumes a positive direction; with p_i < 0 for odd i it must fail,
    plainly: diverged, on an arm whose coefficient is negative, with the cause."""
    result = rollout(short("manipulators", 1.0, "controller=pd"))
    metrics = compute_metrics(result)
    assert metrics["status"] == "diverged" and metrics["cause"]
    assert result.agent in (1, 3, 5)  # the arms whose coefficient p_i is negative


def test_observation_masks_the_leader_for_unpinned_followers():
    sim = Simulation(get_scenario("agents"))
    obs = sim.observe()
    pinned = sim.graph.pinning > 0
    assert pinned.any() and not pinned.all()
    np.testing.assert_array_equal(obs.leader[~pinned], 0.0)
    np.testing.assert_array_equal(obs.leader[pinned], np.broadcast_to(
        sim.leader_state(), obs.leader[pinned].shape))


@pytest.mark.parametrize("key, value, match", [
    ("sim.dt", "nan", "dt"), ("sim.dt", "-1e-3", "dt"), ("sim.duration", "inf", "duration"),
    ("sim.duration", "-5", "duration"), ("sim.integrator", "leapfrog", "integrator"),
    ("estimator.alpha", "1.2", r"\(0.5, 1\)"), ("gains.k2", "-80", "k2"),
    ("graph.preset", "ring", "preset"), ("gains.nonsense", "1", "unknown override key"),
])
def test_bad_input_names_the_field(key, value, match):
    with pytest.raises(ConfigError, match=match):
        apply_overrides(get_scenario("agents"), [f"{key}={value}"])


def test_dt_larger_than_duration():
    with pytest.raises(ConfigError, match="dt"):
        SimConfig(duration=0.01, dt=0.1)


def test_unknown_scenario():
    with pytest.raises(ConfigError, match="unknown scenario"):
        get_scenario("nope")


def test_unreachable_circle_is_rejected():
    sc = apply_overrides(get_scenario("manipulators"), ["reference.radius=3.0"])
    with pytest.raises(ConfigError, match="out of reach"):
        Simulation(sc)


def test_singular_initial_configuration_is_rejected():
    sc = apply_overrides(get_scenario("manipulators"),
                         ['initial.q=[[0.1,0.0],[0.1,0.5],[0.1,0.5],[0.1,0.5],[0.1,0.5],[0.1,0.5]]'])
    with pytest.raises(ConfigError, match="arm 1 is singular"):
        Simulation(sc)


class _CtrlC(_Exploding):
    """Simulates the user pressing Ctrl-C at t = 0.03 s."""

    def __call__(self, obs, state):
        if obs.t >= 0.03:
            raise KeyboardInterrupt
        return np.zeros((6, 2)), {"c": np.ones(6)}, {}


def test_ctrl_c_keeps_what_was_recorded(tmp_path):
    from ftf_mj.sim.io import load_run, save_run

    sc = short("agents", 0.2, "sim.record_every=1")
    result = rollout(sc, _CtrlC())
    assert result.status == "interrupted"
    # every step is recorded until the interrupt: the last frame is one step before 0.03 s
    assert result.trajectory["t"][-1] == pytest.approx(0.03 - sc.sim.dt, abs=1e-9)
    m = compute_metrics(result)
    m["partial"] = True
    save_run(tmp_path, result, m)
    _, metrics, traj = load_run(tmp_path)
    assert metrics["status"] == "interrupted" and metrics["partial"]
    assert traj["t"].shape == result.trajectory["t"].shape


def test_markers_follow_the_leader_inside_the_physics():
    """The mocap markers are moved by the control callback: after any mj_step they show the
    leader (agents) / desired points (arms) of the last evaluated time."""
    sim = Simulation(get_scenario("agents"))
    marker = sim.index.mocap[0]
    sim.step(np.zeros((6, 2)), nstep=50)
    np.testing.assert_array_equal(sim.data.mocap_pos[marker][:2], sim.leader_state()[0])
    sim = Simulation(get_scenario("manipulators"))
    sim.step(np.zeros((6, 2)), nstep=50)
    x_d = sim.leader_state()[0]
    np.testing.assert_allclose(sim.data.mocap_pos[sim.index.mocap][:, [0, 2]],
                               sim.index.base[:, [0, 2]] + x_d, rtol=0, atol=1e-12)


def test_step_checks_name_the_follower():
    from ftf_mj.sim.loop import input_divergence, state_divergence

    u = np.zeros((6, 2))
    assert input_divergence(u, 0.0) is None
    u[3, 1] = 2e10
    exc = input_divergence(u, 0.5)
    assert exc.agent == 4 and exc.quantity == "ctrl" and exc.t == 0.5
    sim = Simulation(get_scenario("agents"))
    qpos, qvel = sim.data.qpos.copy(), sim.data.qvel.copy()
    assert state_divergence(qpos, qvel, sim.index.qpos_adr, sim.index.dof_adr, 0.0) is None
    qvel[sim.index.dof_adr[2, 0]] = np.nan
    exc = state_divergence(qpos, qvel, sim.index.qpos_adr, sim.index.dof_adr, 0.1)
    assert exc.agent == 3 and exc.quantity == "qvel"


def test_leaving_the_physical_range_is_a_divergence():
    """A finite but absurd state (|q'| beyond MAX_SPEED) ends the run as diverged, naming the
    follower and the quantity, instead of counting as merely not converged."""
    from ftf_mj.sim.loop import MAX_SPEED

    sim = Simulation(get_scenario("agents"))
    sim.data.qvel[sim.index.dof_adr[3, 1]] = 2 * MAX_SPEED
    with pytest.raises(Divergence) as info:
        sim.check()
    assert info.value.agent == 4 and info.value.quantity == "qvel"
    assert "physical range" in info.value.cause
