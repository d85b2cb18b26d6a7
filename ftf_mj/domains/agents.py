"""The point-mass team of Example A (Section V-A): six agents in a hexagon around the leader.

Everything the team needs is here: the scene, the element names, the initial state, the
drawing, and its compiled world (the kernels at the end: plant terms (SFollower), the leader
(leaderinput), what a follower measures, the leader's marker; its rows, plant and reference
sections of the parameter block). The numpy references are ``ftf_mj.plant.AgentsPlant`` and
``ftf_mj.reference.Leader``; ``tests/test_native.py`` checks the two against each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ftf_mj.config import override, require_positive
from ftf_mj.domains.base import Domain, register_domain
from ftf_mj.errors import ConfigError
from ftf_mj.native.common import template
from ftf_mj.native.layout import (
    A_DOF0,
    A_DOF1,
    A_MOCAP,
    A_OFFSET0,
    A_OFFSET1,
    A_QPOS0,
    A_QPOS1,
    A_THETA0,
    A_THETA1,
    H_AGENT,
    H_AGENT_WIDTH,
    H_LEADER_ACT,
    H_N,
    H_PLANT,
    H_REF,
    H_UD_LEADER,
    H_UD_PLANT,
    P_ON1,
    P_ON2,
    PLANT_WIDTH,
    R_AMPLITUDE,
    R_MOCAP,
    REF_WIDTH,
)
from ftf_mj.plant import AgentsPlant
from ftf_mj.reference import LeaderConfig
from ftf_mj.sim.scene import parent_spec, point_mass_spec

# -- the team's own configuration (Scenario.gains, Scenario.initial) ----------------------------


@dataclass(frozen=True)
class FormationGains:
    """Fault-tolerant formation controller, Eq. (Controller), m = 2 (Section V-A values)."""

    k1: float = 0.8  # \bar k_{1i}
    k2: float = 80.0  # \bar k_{2i}
    k_kappa: float = 1.0  # k_{kappa i}
    gamma_eps: float = 1.0  # Gamma_{eps i} = gamma_eps * I
    gamma_theta: float = 10.0  # Gamma_{theta i} = gamma_theta * I
    delta0: float = 0.05  # delta(t) = delta0 * exp(-delta_decay * t)
    delta_decay: float = 0.0  # 0 = the paper's constant delta
    nussbaum: str = "paper"  # name in ftf_mj.controllers.nussbaum
    nussbaum_scale: float = 1.0  # parameter of the chosen Nussbaum function (if it has one)
    feedforward: bool = False  # add the local estimate's acceleration to u-bar (deviation)

    def __post_init__(self) -> None:
        require_positive(self, "k1", "k2", "k_kappa", "gamma_eps", "gamma_theta", "delta0",
                  "nussbaum_scale")
        require_positive(self, "delta_decay", allow_zero=True)


@dataclass(frozen=True)
class AgentsInitial:
    """Initial conditions of Example A (Section V-A) and of the controller's states."""

    kappa: float  # kappa_i(0) (not given: the presets choose)
    theta_hat: float  # theta_hat_i(0) = theta_hat * 1 (not given)
    eps_hat: float  # eps_hat_i(0) (not given)
    estimate: str  # x_hat_i(0): "zero" | "own" (own position/velocity) (not given)
    positions: tuple[tuple[float, float], ...] = (  # Section V-A
        (-0.3, -0.5), (-2.0, -1.6), (1.0, -3.0), (0.2, 0.8), (2.0, -1.5), (2.5, 1.8))
    velocities: tuple[tuple[float, float], ...] = ((0.0, 0.0),) * 6  # Section V-A

    def __post_init__(self) -> None:
        for name in ("positions", "velocities"):
            rows = tuple(tuple(float(v) for v in r) for r in getattr(self, name))
            if any(len(r) != 2 or not all(math.isfinite(v) for v in r) for r in rows):
                raise ConfigError(f"AgentsInitial.{name} must be finite (x, y) pairs")
            object.__setattr__(self, name, rows)
        if len(self.positions) != len(self.velocities):
            raise ConfigError("AgentsInitial.positions and velocities need one row per follower")
        if self.estimate not in ("zero", "own"):
            raise ConfigError(f"AgentsInitial.estimate must be 'zero' or 'own', got "
                              f"{self.estimate!r}")


def build_spec(scenario) -> mujoco.MjSpec:
    """Point masses in the world x-y plane (body at the origin: world position = qpos); the
    leader is the mocap body ``leader`` (never in qpos); camera ``follow`` rides along."""
    sim = scenario.sim
    spec = parent_spec("agents", sim.dt, sim.integrator)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0, 0, -0.2],
                            size=[120, 120, 0.1], material="grid", contype=0, conaffinity=0)
    for i in range(1, scenario.n_followers + 1):
        frame = spec.worldbody.add_frame(name=f"agent{i}_origin", pos=[0, 0, 0])
        spec.attach(point_mass_spec(), frame=frame, prefix=f"agent{i}/")
    leader = spec.worldbody.add_body(name="leader", mocap=True)
    leader.add_geom(name="leader_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.15, 0, 0],
                    rgba=[0.85, 0.15, 0.15, 1], contype=0, conaffinity=0)
    # rides with the leader: the hexagon (radius 1) fills the view
    leader.add_camera(name="follow", pos=[0, -3.0, 5.0], xyaxes=[1, 0, 0, 0, 0.86, 0.51], fovy=50)
    # the first ~30 s of Example A's leader path, (0, -2) -> about (45, -10)
    spec.worldbody.add_camera(name="overview", pos=[22, -38, 30], xyaxes=[1, 0, 0, 0, 0.6, 0.8],
                              fovy=55)
    return spec


def locate(model: mujoco.MjModel, n: int):
    """No tips, bases at the origin, one marker: the leader."""
    return (np.zeros(0, dtype=int), np.zeros((n, 3)),
            np.array([model.body("leader").mocapid[0]]))


def offsets(scenario) -> np.ndarray:
    return np.asarray(scenario.plant.offsets, dtype=float)


def initial_state(scenario) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) positions and velocities at t = 0 (``initial.positions`` / ``velocities``)."""
    init, n = scenario.initial, scenario.n_followers
    if len(init.positions) != n:
        raise ConfigError(f"initial.positions has {len(init.positions)} rows for {n} followers")
    return np.asarray(init.positions, float), np.asarray(init.velocities, float)


def shift_initial(scenario, dx: float, dy: float):
    """Every follower's initial position moved by (dx, dy)."""
    pos = tuple((x + dx, y + dy) for x, y in scenario.initial.positions)
    return override(scenario, "initial.positions", pos, text=False)


def task_scale(scenario) -> np.ndarray:
    """Positions are world metres."""
    return np.ones(2)


def frames(scenario) -> np.ndarray:
    """Every position is a world position: all frames at the origin."""
    return np.zeros((scenario.n_followers + 1, 3))


def viewpoint(n: int):
    """The formation travels with the leader, so the camera follows it."""
    return (0.0, -12.0, 14.0), (0.0, 0.0, 0.0), True


# -- the compiled world (ftf_mj.native.kernels composes it with a law) ----------------------


def native_row(scenario, model, index, i: int, row: np.ndarray) -> None:
    """Follower i's own fields of its block row: the offset Delta_i and theta_i (no marker)."""
    row[A_MOCAP] = -1
    row[A_OFFSET0], row[A_OFFSET1] = scenario.plant.offsets[i]
    row[A_THETA0], row[A_THETA1] = scenario.plant.theta[i]


def native_plant(scenario) -> np.ndarray:
    """The plant section: drift and disturbance on or off."""
    plant = np.zeros(PLANT_WIDTH)
    plant[P_ON1], plant[P_ON2] = float(scenario.plant.drift), float(scenario.plant.disturbance)
    return plant


def native_reference(scenario, index) -> np.ndarray:
    """The reference section: the leader's input amplitude a and its marker's mocap id."""
    ref = np.zeros(REF_WIDTH)
    ref[R_AMPLITUDE] = scenario.reference.input_amplitude
    ref[R_MOCAP] = index.mocap[0] if index is not None else 0
    return ref


@template
def plant_force(P, t, qpos, qvel, qfrc, ud):
    """Add f_i^T theta_i and d_i(x_i, t) to qfrc (``AgentsPlant.force``); keep a copy."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    pl = int(P[H_PLANT])
    out = int(P[H_UD_PLANT])
    for i in range(n):
        row = agent0 + i * width
        d0, d1 = int(P[row + A_DOF0]), int(P[row + A_DOF1])
        p0, p1 = qpos[int(P[row + A_QPOS0])], qpos[int(P[row + A_QPOS1])]
        v0, v1 = qvel[d0], qvel[d1]
        f0 = 0.0
        f1 = 0.0
        if P[pl + P_ON1] != 0.0:  # f_i^T theta_i
            th0, th1 = P[row + A_THETA0], P[row + A_THETA1]
            f0 = math.sin(p0) * -th0 + v0 * th1
            f1 = v1 * th0 - p1 * th1
        if P[pl + P_ON2] != 0.0:  # d_i(x_i, t)
            f0 = f0 + (0.1 * math.sin(p0 + p1) - 0.3 * math.cos(0.3 * t))
            f1 = f1 + (0.2 * math.cos(v0 * v1) + 0.5 * math.sin(0.5 * t))
        qfrc[d0] += f0
        qfrc[d1] += f1
        ud[out + 2 * i] = f0
        ud[out + 2 * i + 1] = f1


@template
def leader(P, t, act, lead, ud):
    """The leader's state from act into lead (3, 2): x_{0,1}, x_{0,2}, x_{0,2}' = o_0; its
    derivative (x_{0,2}, o_0) into userdata for its act block (``Leader``)."""
    ref = int(P[H_REF])
    a = int(P[H_LEADER_ACT])
    p0, p1, v0, v1 = act[a], act[a + 1], act[a + 2], act[a + 3]
    amp = P[ref + R_AMPLITUDE]
    lead[0, 0], lead[0, 1], lead[1, 0], lead[1, 1] = p0, p1, v0, v1
    # o_0 = [0.1 cos(0.1 p1 + v2) + a sin t, 0.2 sin(p2 + 0.2 v1) + a cos t]  (leaderinput)
    lead[2, 0] = 0.1 * math.cos(0.1 * p0 + v1) + amp * math.sin(t)
    lead[2, 1] = 0.2 * math.sin(p1 + 0.2 * v0) + amp * math.cos(t)
    out = int(P[H_UD_LEADER])
    ud[out], ud[out + 1] = lead[1, 0], lead[1, 1]
    ud[out + 2], ud[out + 3] = lead[2, 0], lead[2, 1]


@template
def measure(P, qpos, qvel, site_xpos, cvel, subtree_com, position, velocity, q, qd):
    """A point mass measures its own position and velocity: its joints."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    for i in range(n):
        row = agent0 + i * width
        q[i, 0], q[i, 1] = qpos[int(P[row + A_QPOS0])], qpos[int(P[row + A_QPOS1])]
        qd[i, 0], qd[i, 1] = qvel[int(P[row + A_DOF0])], qvel[int(P[row + A_DOF1])]
        position[i, 0], position[i, 1] = q[i, 0], q[i, 1]
        velocity[i, 0], velocity[i, 1] = qd[i, 0], qd[i, 1]


@template
def markers(P, lead, mocap_pos):
    """The leader's marker (mocap body ``leader``, visual only) at x_{0,1}."""
    m = int(P[int(P[H_REF]) + R_MOCAP])
    mocap_pos[3 * m], mocap_pos[3 * m + 1], mocap_pos[3 * m + 2] = lead[0, 0], lead[0, 1], 0.0


AGENTS = register_domain(Domain(
    name="agents", prefix="agent", joints=("x", "y"), inputs=("fx", "fy"),
    input_labels=("x", "y"), input_unit="N", error_unit="", law="paper-formation",
    native_kernels=__name__, leader_in_act=True, native_row=native_row,
    native_plant=native_plant, native_reference=native_reference,
    metric_window=5.0, tracking_tol=0.05, joint_observation=False,
    scene_fields=(), config_types=(("plant", AgentsPlant), ("reference", LeaderConfig),
                                   ("gains", FormationGains), ("initial", AgentsInitial)),
    build_spec=build_spec, locate=locate, offsets=offsets,
    initial_state=initial_state,
    initial_shift=(("easy", 0.25), ("medium", 0.5), ("hard", 1.0)), shift_initial=shift_initial,
    figure_set="formation", task_plane=(0, 1), task_scale=task_scale, frames=frames, links=None,
    marker_radius=0.12, graph_arcs=False, viewpoint=viewpoint,
    error_labels=("‖e_{i,1}‖ formation error (m)", "‖e_{i,2}‖ velocity error (m/s)",
                  "‖x̃_{i,1}‖ = ‖x̂_{i,1} − x_{0,1}‖ (m)", "‖x̃_{i,2}‖ = ‖x̂_{i,2} − x_{0,2}‖ (m/s)"),
    adaptive_labels=(("eps_hat", "ε̂_i"), ("theta_hat", "θ̂_i"))))
