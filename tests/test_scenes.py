"""Scenes: every preset compiles, is fully named, has golden sizes, simulates without warnings."""

import mujoco
import numpy as np
import pytest

from ftf_mj.scenarios import SCENARIOS, get_scenario
from ftf_mj.sim.loop import Simulation, build_model, build_spec

# Golden counts: 6 followers x 2 DOF; arms have 2 bodies each + 6 target mocaps, agents 1 body
# each + the leader mocap; nbody includes the world body.
GOLDEN = {"agents": dict(nq=12, nv=12, nu=12, nbody=8, nmocap=1),
          "manipulators": dict(nq=12, nv=12, nu=12, nbody=19, nmocap=6),
          # 3 arms (2 bodies, a target each) + 3 point masses + the leader mocap
          "mixed": dict(nq=12, nv=12, nu=12, nbody=14, nmocap=4)}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_golden_counts(name):
    sc = get_scenario(name)
    m = build_model(sc)
    for key, value in GOLDEN[sc.kind].items():
        assert getattr(m, key) == value, key


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_element_named(name):
    m = build_model(get_scenario(name))
    for objtype, count in ((mujoco.mjtObj.mjOBJ_BODY, m.nbody), (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
                           (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
                           (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu),
                           (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
                           (mujoco.mjtObj.mjOBJ_CAMERA, m.ncam)):
        for k in range(1 if objtype == mujoco.mjtObj.mjOBJ_BODY else 0, count):
            assert mujoco.mj_id2name(m, objtype, k), (objtype, k)


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_actuators_affine_unclamped(name):
    m = build_model(get_scenario(name))
    assert np.all(m.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED)
    assert np.all(m.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE)
    assert not m.actuator_ctrllimited.any() and not m.actuator_forcelimited.any()
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET  # divergence stays visible
    assert m.ncam >= 1 and m.camera("overview").id >= 0


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_one_second_no_warnings(name):
    """Zero input for 1 s (arms swing under gravity, agents drift): any MuJoCo warning fails."""
    sc = get_scenario(name)
    sim = Simulation(sc)
    u = np.zeros((sim.n, 2))
    for _ in range(int(1.0 / sc.sim.dt)):
        sim.step(u)
    assert all(w.number == 0 for w in sim.data.warning)
    assert np.isfinite(sim.data.qpos).all()


def test_leader_is_mocap_not_qpos():
    sc = get_scenario("agents")
    sim = Simulation(sc)
    for _ in range(100):
        sim.step(np.zeros((6, 2)))
    leader_pos = sim.data.mocap_pos[sim.index.mocap[0]]
    np.testing.assert_allclose(leader_pos[:2], sim.leader_state()[0], rtol=0, atol=0)
    assert sim.model.nq == 12  # the leader is not a degree of freedom


def test_exported_xml_round_trips(tmp_path):
    for name in ("agents", "manipulators"):
        xml = build_spec(get_scenario(name)).to_xml()
        m = mujoco.MjModel.from_xml_string(xml)
        assert m.nu == 12
        ref = build_model(get_scenario(name))
        np.testing.assert_array_equal(m.body_mass, ref.body_mass)


def test_arm_inertials_from_table_i():
    from ftf_mj.dynamics import TABLE_I

    m = build_model(get_scenario("manipulators"))
    for i, p in enumerate(TABLE_I, start=1):
        b1, b2 = m.body(f"arm{i}/link1"), m.body(f"arm{i}/link2")
        assert b1.mass[0] == p.m1 and b2.mass[0] == p.m2
        np.testing.assert_array_equal(b1.inertia, [p.I1] * 3)
        np.testing.assert_array_equal(b2.ipos, [p.lc2, 0, 0])
        np.testing.assert_array_equal(b2.pos, [p.l1, 0, 0])
        np.testing.assert_array_equal(m.site(f"arm{i}/tip").pos, [p.l2, 0, 0])
