"""Physics checked against physics: MuJoCo's arms equal the paper's analytic two-link model.

Tolerance 1e-9 relative: both sides are exact rigid-body algebra in double precision (the
observed mismatch is ~1e-14); anything above 1e-9 would be a modelling error (wrong inertia
axis, sign of the hinge, centre of mass), not round-off.
"""

import mujoco
import numpy as np
import pytest

from ftf_mj.dynamics import (
    TABLE_I,
    coriolis,
    forward_kinematics,
    gravity,
    link_lengths,
    mass_matrix,
    theta_physical,
)
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.loop import Simulation

RTOL = 1e-9


@pytest.fixture(scope="module")
def arms_sim():
    return Simulation(get_scenario("manipulators"))


def _rel(a, b):
    return np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))


def test_mass_matrix_and_bias_forces_match_analytic(arms_sim):
    m, d, idx = arms_sim.model, arms_sim.data, arms_sim.index
    # (6, 5) physical parameters (theta4/theta5 as simulated, not as printed)
    theta = theta_physical(TABLE_I)
    rng = np.random.default_rng(12345)
    full = np.zeros((m.nv, m.nv))
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, (6, 2))
        qd = rng.uniform(-5, 5, (6, 2))
        d.qpos[idx.qpos_adr.ravel()] = q.ravel()
        d.qvel[idx.dof_adr.ravel()] = qd.ravel()
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, full)  # MuJoCo 4 argument order
        M = mass_matrix(q, theta)
        bias = np.einsum("nij,nj->ni", coriolis(q, qd, theta), qd) + gravity(q, theta)
        for i in range(6):
            dof = idx.dof_adr[i]
            assert _rel(full[np.ix_(dof, dof)], M[i]) < RTOL
            assert _rel(d.qfrc_bias[dof], bias[i]) < RTOL
        # arms are independent: no coupling between different arms' DOFs
        mask = np.zeros_like(full, dtype=bool)
        for dof in idx.dof_adr:
            mask[np.ix_(dof, dof)] = True
        assert np.all(full[~mask] == 0)


def test_tip_site_is_forward_kinematics(arms_sim):
    """MuJoCo's tip site (in each arm's base frame, x-z plane) = the paper's S(q) with v = 1."""
    m, d, idx = arms_sim.model, arms_sim.data, arms_sim.index
    rng = np.random.default_rng(7)
    lengths = link_lengths(TABLE_I)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, (6, 2))
        d.qpos[idx.qpos_adr.ravel()] = q.ravel()
        mujoco.mj_forward(m, d)
        tip = d.site_xpos[idx.tip_site] - idx.base
        np.testing.assert_allclose(tip[:, (0, 2)], forward_kinematics(q, lengths, np.ones((6, 2))),
                                   rtol=0, atol=1e-12)
        np.testing.assert_array_equal(tip[:, 1], 0.0)  # planar


def test_measured_task_velocity_is_jacobian_times_qdot():
    from ftf_mj.dynamics import jacobian

    sim = Simulation(get_scenario("manipulators"))
    rng = np.random.default_rng(3)
    q, qd = rng.uniform(-2, 2, (6, 2)), rng.uniform(-3, 3, (6, 2))
    sim.reset(q, qd)
    obs = sim.observe()
    v = np.asarray(sim.scenario.plant.scale)
    expect = np.einsum("nij,nj->ni", jacobian(q, link_lengths(TABLE_I), np.broadcast_to(v, (6, 2))),
                       qd)
    np.testing.assert_allclose(obs.velocity, expect, rtol=0, atol=1e-12)


def test_point_mass_acceleration_is_applied_force():
    """x'' = actuator force + the plant terms (qfrc_passive, from the passive callback) +
    qfrc_applied exactly (unit mass, no other forces); the plant terms are AgentsPlant's."""
    sim = Simulation(get_scenario("agents"))
    m, d = sim.model, sim.data
    rng = np.random.default_rng(0)
    for _ in range(50):
        d.ctrl[:] = rng.uniform(-10, 10, m.nu)
        d.qfrc_applied[:] = rng.uniform(-3, 3, m.nv)
        d.qvel[:] = rng.uniform(-2, 2, m.nv)
        d.time = rng.uniform(0, 10)
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qacc, d.qfrc_actuator + d.qfrc_passive + d.qfrc_applied,
                                   rtol=0, atol=1e-12)
        q, qd = sim.joint_state()
        np.testing.assert_allclose(d.qfrc_passive[sim.index.dof_adr],
                                   sim.scenario.plant.force(d.time, q, qd), rtol=1e-12,
                                   atol=1e-14)
        np.testing.assert_allclose(d.qfrc_actuator[sim.index.dof_adr.ravel()],
                                   d.actuator_force[sim.index.actuator_ids.ravel()], atol=1e-12)
