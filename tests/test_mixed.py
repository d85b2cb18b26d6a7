"""The heterogeneous team (docs/mixed.md): scene, physics per kind, compiled law vs numpy, runs.

Tolerances: the compiled law is the numpy law's arithmetic up to summation order (1e-12
relative, as tests/test_native.py); MuJoCo's physics of a follower does not depend on the other
followers in the scene (bodies are independent trees), so an arm's M(q) and bias forces and a
point mass's acceleration equal the homogeneous scenes' to round-off (1e-12).
"""

import mujoco
import numpy as np
import pytest
from conftest import short

from ftf_mj.config import override, to_dict
from ftf_mj.controllers import make_controller
from ftf_mj.domains.mixed import team_rows, team_scenarios
from ftf_mj.errors import ConfigError
from ftf_mj.faults import FaultInjector
from ftf_mj.scenarios import get_scenario, scenario_from_dict
from ftf_mj.sim.loop import Simulation, build_model, rollout
from ftf_mj.sim.trajectory import tracking_errors

RTOL = 1e-12


def native(sc):
    graph = Simulation(sc).graph
    return Simulation(sc, graph, law=make_controller(sc, graph))


def test_the_scene_has_both_kinds_in_actuator_order():
    sc = get_scenario("mixed")
    sim = native(short("mixed", 0.1))
    names = [sim.model.actuator(k).name for k in range(sim.model.nu)]
    inputs = [f"arm{i}/{a}" for i in (1, 2, 3) for a in ("tau1", "tau2")] + \
        [f"agent{j}/{a}" for j in (1, 2, 3) for a in ("fx", "fy")]
    laws = [f"arm{i}/law" for i in (1, 2, 3)] + [f"agent{j}/law" for j in (1, 2, 3)]
    assert names == inputs + laws
    m = build_model(sc)
    assert (m.nq, m.nv, m.nu, m.nmocap) == (12, 12, 12, 4)
    hinge, slide = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
    kinds = [m.jnt_type[m.joint(sim.domain.element(i, j)).id]
             for i in range(6) for j in sim.domain.joints]
    assert kinds == [hinge] * 6 + [slide] * 6
    assert sim.native.domain == ("manipulators",) * 3 + ("agents",) * 3
    assert np.all(sim.model.actuator_actnum[12:] == 24) and not sim.model.actuator_actnum[:12].any()


def _state(m, d, qpos_adr, dof_adr, q, qd):
    d.qpos[qpos_adr.ravel()] = q.ravel()
    d.qvel[dof_adr.ravel()] = qd.ravel()
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)  # MuJoCo 4 argument order
    return full, d.qfrc_bias.copy()


def test_physics_per_kind_equals_the_homogeneous_scenes():
    """Arm i of the team has arm i's M(q) and bias forces C q' + G of Example B's scene; a
    point mass's acceleration is force / 1 kg, as in Example A's scene."""
    mixed = get_scenario("mixed")
    arms, agents = team_scenarios(mixed)
    rng = np.random.default_rng(5)
    sims = {k: Simulation(sc) for k, sc in (("mixed", mixed), ("arms", get_scenario(
        "manipulators")), ("agents", get_scenario("agents")))}
    plain = {k: build_model(s.scenario) for k, s in sims.items()}
    arm_rows, agent_rows = team_rows(mixed)
    for _ in range(5):
        q, qd = rng.normal(size=(6, 2)), rng.normal(size=(6, 2))
        out = {}
        for k, sim in sims.items():
            m = plain[k]
            d = mujoco.MjData(m)
            out[k] = (_state(m, d, sim.index.qpos_adr, sim.index.dof_adr, q, qd), d, m)
        (mm, bm), dm, m_mixed = out["mixed"]
        (ma, ba), _, _ = out["arms"]
        for i in arm_rows:  # arm i of the team is arm i of Example B (Table I row i)
            dof_m = sims["mixed"].index.dof_adr[i]
            dof_a = sims["arms"].index.dof_adr[i]
            np.testing.assert_allclose(mm[np.ix_(dof_m, dof_m)], ma[np.ix_(dof_a, dof_a)],
                                       rtol=RTOL, atol=1e-12)
            np.testing.assert_allclose(bm[dof_m], ba[dof_a], rtol=RTOL, atol=1e-12)
        force = rng.normal(size=(3, 2))
        for k, rows in (("mixed", agent_rows), ("agents", range(3))):
            sim, m = sims[k], plain[k]
            d = mujoco.MjData(m)
            d.qpos[sim.index.qpos_adr.ravel()] = q.ravel()
            d.ctrl[sim.index.actuator_ids[list(rows)].ravel()] = force.ravel()
            mujoco.mj_forward(m, d)
            acc = d.qacc[sim.index.dof_adr[list(rows)]]
            np.testing.assert_allclose(acc, force, rtol=RTOL, atol=1e-12)  # x'' = F / 1 kg


def test_compiled_plant_terms_and_faults_are_each_kinds_own():
    """The plant force and the fault gain g phi, bias g psi of every follower are its kind's
    numpy reference (ArmsPlant / AgentsPlant, the kind's FaultInjector)."""
    mixed = get_scenario("mixed")
    sim = Simulation(short("mixed", 1.0))
    subs = team_scenarios(mixed)
    rng = np.random.default_rng(3)
    for _ in range(10):
        sim.data.time = rng.uniform(0, 30)
        sim.data.qpos[:] += rng.normal(size=sim.model.nq) * 0.2
        sim.data.qvel[:] = rng.normal(size=sim.model.nv)
        mujoco.mj_forward(sim.model, sim.data)
        q, qd = sim.joint_state()
        frame = sim.frame()
        for sub, rows in zip(subs, team_rows(mixed)):
            rows = list(rows)
            plant = sub.plant.force(sim.t, q[rows], qd[rows])
            np.testing.assert_allclose(frame.plant_force[rows], plant, rtol=1e-13, atol=1e-14)
            acts = [2 * i + d for i in rows for d in (0, 1)]
            names = [sim.model.actuator(int(a)).name for a in sim.index.actuator_ids[rows].ravel()]
            inj = FaultInjector(names, np.repeat(np.arange(len(rows)), 2),
                                np.tile([0, 1], len(rows)), sub.faults)
            gain, bias, g = inj.evaluate(sim.t, q[rows], qd[rows])  # a point mass: x = q
            for got, want in ((frame.gain[acts], gain), (frame.bias[acts], bias),
                              (frame.coefficient[acts], g)):
                np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-15)


def _close(got, want, label):
    scale = np.maximum(np.abs(want), 1e-9)
    assert np.all(np.abs(got - want) <= RTOL * scale), (label, np.max(np.abs(got - want) / scale))


@pytest.mark.parametrize("sets", [(), ("gains.formation.feedforward=false",
                                       "gains.taskspace.delta_decay=0")])
def test_compiled_mixed_law_equals_the_numpy_law(sets):
    """ctrl, every state derivative (estimator over the whole team, each kind's law) and the
    signals of the compiled dispatch equal MixedController on random states."""
    sim = native(short("mixed", 1.0, "sim.record_every=1", *sets))
    rng = np.random.default_rng(11)
    ud, size = sim.native.userdata, sim.native.state_size
    for _ in range(20):
        sim.reset()
        sim.data.time = rng.uniform(0, 12)
        sim.data.qpos[:] += rng.normal(size=sim.model.nq) * 0.3
        sim.data.qvel[:] = rng.normal(size=sim.model.nv)
        state = sim.controller_state()
        for key in state:
            state[key] = state[key] + rng.normal(size=state[key].shape) * 0.3
        block = sim.native.pack_state(state)  # a point mass's padding stays zero
        for i, a in enumerate(sim.native.act_adr):
            sim.data.act[a:a + size] = block[i]
        mujoco.mj_forward(sim.model, sim.data)
        u, dstate, signals = sim.law(sim.observe(), sim.controller_state())
        assert sim.data.userdata[ud["status"]] == 0.0
        _close(sim.data.ctrl[sim.index.actuator_ids], u, "ctrl")
        rows = sim.data.userdata[ud["dstate"]:ud["dstate"] + sim.n * size].reshape(sim.n, size)
        for key, value in sim.native.unpack_state(rows).items():
            _close(value, dstate[key], key)
        for key, value in sim.signals().items():
            _close(value, signals[key], key)


def test_zero_order_hold_is_the_sampled_numpy_law():
    """control = zoh inside MuJoCo equals the numpy MixedController sampled by the runner at
    the same period (plant terms, estimator and both laws), to round-off, up to the same
    divergence time (a 1 ms sampled-data law with these gains diverges at 25 ms; the last
    frame, mid-blow-up, amplifies round-off and is left out)."""
    sets = ("sim.control_period=0.001", "sim.record_every=5")
    zoh = rollout(short("mixed", 0.3, "sim.control=zoh", *sets))
    sampled = rollout(short("mixed", 0.3, "sim.law=numpy", *sets))
    assert zoh.status == sampled.status and zoh.diverged_at == sampled.diverged_at
    k = min(len(zoh.trajectory["t"]), len(sampled.trajectory["t"])) - 1
    assert k >= 10
    for key in ("position", "u"):
        np.testing.assert_allclose(zoh.trajectory[key][:k], sampled.trajectory[key][:k],
                                   rtol=1e-9, atol=1e-9, err_msg=key)


def _rms(err, t, t0, t1):
    w = (t >= t0) & (t <= t1)
    return np.sqrt(np.mean(err[w] ** 2, axis=0))


def test_a_short_run_reduces_both_kinds_errors():
    """3 s: every follower's RMS error over [2.5, 3] s is below half its RMS over [0, 0.5] s
    (the arms start 7 cm off x_d, the point masses 0.3-0.4 m off x_d + Delta_i)."""
    sc = short("mixed", 3.0)
    result = rollout(sc)
    assert result.status == "completed", result.cause
    err, _ = tracking_errors(sc, result.trajectory)
    t = result.trajectory["t"]
    early, late = _rms(err, t, 0.0, 0.5), _rms(err, t, 2.5, 3.0)
    assert np.all(late < 0.5 * early), (early, late)


@pytest.mark.slow
def test_the_mixed_preset_converges_within_both_examples_tolerances():
    """30 s: worst RMS error over the last 10 s below the arms' 0.02 m (Example B's
    tracking_tol) and the point masses' 0.05 (Example A's)."""
    from ftf_mj.domains import domain_of

    sc = get_scenario("mixed")
    result = rollout(sc)
    assert result.status == "completed", result.cause
    err, _ = tracking_errors(sc, result.trajectory)
    rms = _rms(err, result.trajectory["t"], 20.0, 30.0)
    arm_rows, agent_rows = team_rows(sc)
    assert rms[list(arm_rows)].max() < domain_of("manipulators").tracking_tol, rms
    assert rms[list(agent_rows)].max() < domain_of("agents").tracking_tol, rms


def test_config_round_trip_and_bad_input():
    sc = get_scenario("mixed")
    assert scenario_from_dict(to_dict(sc)) == sc
    with pytest.raises(ConfigError, match="3 arms"):
        team_scenarios(override(sc, "arms", sc.arms[:2], text=False))
    with pytest.raises(ConfigError, match="arm1"):
        team_scenarios(override(sc, "faults.faults[0].actuators", ("robot1",), text=False))
    with pytest.raises(ConfigError, match="arms' g_i"):
        team_scenarios(override(sc, "faults.coefficient.kind", "shifted_agents"))
    one = override(sc, "faults.faults[0].actuators", ("agent2",), text=False)
    arms, agents = team_scenarios(one)
    assert arms.faults.faults == () and agents.faults.faults[0].actuators == ("agent2",)
