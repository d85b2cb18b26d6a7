"""The arm team of Example B (Section V-B): six Table I two-link arms tracking a circle.

Everything the team needs is here: the scene, the element names, the initial state (inverse
kinematics), the drawing, and its compiled world (the kernels at the end: joint friction and
disturbances, the circle x_d(t), the tips' task-space measurement, the desired-point markers;
its rows, plant and reference sections of the parameter block). The numpy references are
``ftf_mj.plant.ArmsPlant``, ``ftf_mj.reference.Circle`` and ``ftf_mj.sim.loop.task_space``;
``tests/test_native.py`` checks them against each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ftf_mj.config import override, require_positive
from ftf_mj.domains.base import Domain, Outputs, register_domain
from ftf_mj.dynamics import inverse_kinematics, link_lengths
from ftf_mj.errors import ConfigError
from ftf_mj.native.common import sign, template
from ftf_mj.native.layout import (
    A_BASE_X,
    A_BASE_Z,
    A_BODY,
    A_DOF0,
    A_DOF1,
    A_MOCAP,
    A_QPOS0,
    A_QPOS1,
    A_ROOT,
    A_SITE,
    H_AGENT,
    H_AGENT_WIDTH,
    H_N,
    H_PLANT,
    H_REF,
    H_UD_PLANT,
    P_FC,
    P_FV,
    P_ON1,
    P_ON2,
    P_SCALE,
    PLANT_WIDTH,
    R_CENTER0,
    R_CENTER1,
    R_OMEGA,
    R_RADIUS,
    REF_WIDTH,
)
from ftf_mj.plant import ArmsPlant
from ftf_mj.reference import CircleConfig
from ftf_mj.sim.scene import arm_spec, parent_spec

ARM_SPACING = 5.0  # m between the bases along world x


def base_position(i: int) -> np.ndarray:
    """World position of arm i's base (0-based)."""
    return np.array([ARM_SPACING * i, 0.0, 0.0])



# -- the team's own configuration (Scenario.gains, Scenario.initial) ----------------------------


@dataclass(frozen=True)
class TaskSpaceGains:
    """Task-space controller, Eqs. (CController)-(KDAdaptiveLaw). The paper gives none, so
    every gain is required (the presets in ``ftf_mj/scenarios.py`` choose them); kappa(0) is
    ``ArmsInitial.kappa``."""

    alpha_x: float  # > 3/4 (Theorem 4)
    alpha_r: float
    k_s: float  # K_s = k_s * I, > 1 (Theorem 4)
    gamma_theta: float  # Gamma_theta = gamma_theta * I
    lambda_a: float  # Lambda = lambda_a * I
    gamma_eps: float
    k_kappa: float
    delta0: float
    delta_decay: float
    singular_tol: float  # |det J_hat| below this stops the run (pseudo-inverse guard)
    nussbaum: str = "paper"
    nussbaum_scale: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self, "alpha_x", "alpha_r", "k_s", "gamma_theta", "lambda_a", "gamma_eps",
                  "k_kappa", "delta0", "nussbaum_scale", "singular_tol")
        require_positive(self, "delta_decay", allow_zero=True)


@dataclass(frozen=True)
class ArmsInitial:
    """Initial conditions of Example B (the paper gives none: every value is the presets').

    ``q`` empty = inverse kinematics of each arm to ``start_offset`` + x_d(0) (elbow sign
    ``elbow``); ``theta_hat_scale`` scales the *nominal* dynamic parameters computed from
    Table I (0: theta_hat(0) = 0, no prior); ``a_hat_factors`` multiplies the nominal kinematic
    parameters (l1 v1, l2 v1, l1 v2, l2 v2) entry by entry (empty: ``a_hat_scale`` for all
    four, which makes J_hat(0) a scalar multiple of J); ``chi`` chooses the estimator's
    chi_i(0): "tip" (the arm's own measured tip) or "zero".
    """

    start_offset: tuple[float, float]
    elbow: float
    theta_hat_scale: float
    a_hat_scale: float
    kappa: float
    eps_hat: float
    chi: str
    q: tuple[tuple[float, float], ...] = ()  # empty: inverse kinematics (above)
    qdot: tuple[tuple[float, float], ...] = ()  # empty: at rest
    a_hat_factors: tuple[float, ...] = ()  # empty: a_hat_scale for all four

    def __post_init__(self) -> None:
        for name in ("q", "qdot"):
            rows = tuple(tuple(float(v) for v in r) for r in getattr(self, name))
            if any(len(r) != 2 or not all(math.isfinite(v) for v in r) for r in rows):
                raise ConfigError(f"ArmsInitial.{name} must be finite (q1, q2) pairs")
            object.__setattr__(self, name, rows)
        if self.elbow not in (1.0, -1.0, 1, -1):
            raise ConfigError(f"ArmsInitial.elbow must be +1 or -1, got {self.elbow!r}")
        if self.chi not in ("tip", "zero"):
            raise ConfigError(f"ArmsInitial.chi must be 'tip' or 'zero', got {self.chi!r}")
        require_positive(self, "theta_hat_scale", "a_hat_scale", allow_zero=True)
        object.__setattr__(self, "a_hat_factors", tuple(float(v) for v in self.a_hat_factors))
        if self.a_hat_factors:
            if len(self.a_hat_factors) != 4:
                raise ConfigError(f"ArmsInitial.a_hat_factors needs 4 entries (l1 v1, l2 v1, "
                                  f"l1 v2, l2 v2), got {len(self.a_hat_factors)}")
            require_positive(self, "a_hat_factors")


def build_spec(scenario) -> mujoco.MjSpec:
    """Arm i has its base at world (ARM_SPACING (i - 1), 0, 0) and moves in the world x-z
    plane (task x = world x, task y = world z, up). Each arm's desired point x_d(t) is a mocap
    marker ``target{i}`` in that arm's frame; the circle is drawn with visual-only sites."""
    sim, scale = scenario.sim, scenario.plant.scale
    center_xy, radius = scenario.reference.center, scenario.reference.radius
    spec = parent_spec("manipulators", sim.dt, sim.integrator)
    n = len(scenario.arms)
    center = ARM_SPACING * (n - 1) / 2
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            pos=[center, 0, -4.5], size=[center + 8, 6, 0.1], material="grid",
                            contype=0, conaffinity=0)
    # a backdrop in the arms' plane of motion (world x-z), 1 m squares
    spec.worldbody.add_geom(name="backdrop", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            pos=[center, 3.0, 0.0], size=[center + 8, 5, 0.1], material="grid",
                            euler=[math.pi / 2, 0, 0], contype=0, conaffinity=0)
    for i, params in enumerate(scenario.arms, start=1):
        base = base_position(i - 1)
        frame = spec.worldbody.add_frame(name=f"arm{i}_base", pos=base)
        spec.attach(arm_spec(params), frame=frame, prefix=f"arm{i}/")
        target = spec.worldbody.add_body(name=f"target{i}", mocap=True, pos=base)
        target.add_geom(name=f"target{i}_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                        size=[0.1, 0, 0], rgba=[0.1, 0.75, 0.25, 0.8], contype=0,
                        conaffinity=0)
        for k in range(36):  # the circle x_d, visual only, in this arm's frame (task -> world)
            a = 2 * math.pi * k / 36
            p = [(center_xy[0] + radius * math.sin(a)) / scale[0], 0.0,
                 (center_xy[1] + radius * math.cos(a)) / scale[1]]
            spec.worldbody.add_site(name=f"circle{i}_{k}", pos=base + p, size=[0.025, 0, 0],
                                    rgba=[0.1, 0.6, 0.2, 0.5], group=2)
    # sees x in [-4.5, width + 4.5] at 4:3 (horizontal field of view about 58 degrees)
    width = ARM_SPACING * (n - 1) + 9.0
    distance = 0.5 * width / math.tan(math.radians(29.0)) + 1.0
    spec.worldbody.add_camera(name="overview", pos=[center, -distance, 0.5],
                              xyaxes=[1, 0, 0, 0, 0, 1], fovy=45)
    return spec


def locate(model: mujoco.MjModel, n: int):
    """Tip sites, base positions and the desired-point markers of the N arms."""
    tip = np.array([model.site(f"arm{i}/tip").id for i in range(1, n + 1)])
    base = np.array([base_position(i) for i in range(n)])
    mocap = np.array([model.body(f"target{i}").mocapid[0] for i in range(1, n + 1)])
    return tip, base, mocap


def outputs(model: mujoco.MjModel, scenario, index) -> Outputs:
    """The tip sensors' world (x, z), in the arm's base frame scaled by (v1, v2): x_i =
    (v1, v2) (tip - base), x_i' = (v1, v2) tip' (the task space of Section IV)."""
    n = scenario.n_followers
    xz = np.array([0, 2])
    pos = np.array([model.sensor(f"arm{i}/tip_pos").adr[0] + xz for i in range(1, n + 1)])
    vel = np.array([model.sensor(f"arm{i}/tip_vel").adr[0] + xz for i in range(1, n + 1)])
    scale = np.broadcast_to(np.asarray(scenario.plant.scale, dtype=float), (n, 2)).copy()
    return Outputs("sensordata", pos, "sensordata", vel, index.base[:, (0, 2)].copy(), scale)


def offsets(scenario) -> np.ndarray:
    return np.zeros((len(scenario.arms), 2))


def initial_state(scenario) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) q(0), q'(0): ``initial.q`` or the inverse kinematics of each arm to x_d(0) +
    ``initial.start_offset`` (elbow sign ``initial.elbow``); checked reachable, non-singular."""
    n = scenario.n_followers
    init = scenario.initial
    check_reachable(scenario)
    if init.q:
        q = np.asarray(init.q, float)
        if q.shape != (n, 2):
            raise ConfigError(f"initial.q must have {n} rows (q1, q2), got shape {q.shape}")
    else:
        ref = scenario.reference
        x0 = np.array([ref.center[0], ref.center[1] + ref.radius]) + np.asarray(init.start_offset)
        lengths = link_lengths(scenario.arms)
        v = np.broadcast_to(np.asarray(scenario.plant.scale, float), (n, 2))
        try:
            q = inverse_kinematics(np.broadcast_to(x0, (n, 2)), lengths, v, elbow=init.elbow)
        except ValueError:
            raise ConfigError(f"initial tip point {x0.tolist()} is out of reach of an arm "
                              f"(initial.start_offset / reference)") from None
    sin_q2 = np.abs(np.sin(q[:, 1]))
    if np.any(sin_q2 < 1e-2):
        i = int(np.argmin(sin_q2))
        raise ConfigError(f"initial configuration of arm {i + 1} is singular (q2 = "
                          f"{q[i, 1]:.4f} rad: the links are aligned, J(q) has no inverse)")
    qdot = np.asarray(init.qdot, float) if init.qdot else np.zeros((n, 2))
    return q, qdot


def check_reachable(scenario, margin: float = 0.05) -> None:
    """ConfigError if the circle leaves some arm's annulus |l1 - l2| + margin <= r <= l1 + l2
    - margin (tip distance from the base, physical units)."""
    ref = scenario.reference
    v = np.asarray(scenario.plant.scale, float)
    a = np.linspace(0, 2 * math.pi, 181)
    pts = (np.asarray(ref.center)[None] + ref.radius * np.stack([np.sin(a), np.cos(a)], -1)) / v
    r = np.linalg.norm(pts, axis=-1)
    for i, arm in enumerate(scenario.arms, start=1):
        lo, hi = abs(arm.l1 - arm.l2) + margin, arm.l1 + arm.l2 - margin
        if r.min() < lo or r.max() > hi:
            raise ConfigError(f"the circle (task-space radius range {r.min():.3f}..{r.max():.3f} "
                              f"m from the base) is out of reach of arm {i} (reach "
                              f"{lo:.3f}..{hi:.3f} m)")


def shift_initial(scenario, dx: float, dy: float):
    """The tip's start point (``initial.start_offset``) moved by (dx, dy) in task space."""
    x0 = scenario.initial.start_offset
    return override(scenario, "initial.start_offset", (x0[0] + dx, x0[1] + dy), text=False)


def task_scale(scenario) -> np.ndarray:
    """Task coordinates are the tip's base-frame position scaled by (v1, v2)."""
    return np.asarray(scenario.plant.scale, dtype=float)


def frames(scenario) -> np.ndarray:
    """The virtual leader's frame one spacing left of arm 1, then each arm's base."""
    n = scenario.n_followers
    bases = np.stack([ARM_SPACING * np.arange(n), np.zeros(n), np.zeros(n)], -1)
    return np.concatenate([[[-ARM_SPACING, 0.0, 0.0]], bases])


def link_points(scenario, q: np.ndarray) -> np.ndarray:
    """World (base, elbow, tip) points (..., N, 3, 3) of the arms from q (..., N, 2) and Table
    I: arm i (0-based) has its base at (ARM_SPACING i, 0, 0) and moves in the world x-z plane
    (the forward kinematics of ``ftf_mj.dynamics``, in world coordinates)."""
    base = frames(scenario)[1:]
    lengths = link_lengths(scenario.arms)  # (N, 2)
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    zero = np.zeros_like(q1)
    elbow = base + lengths[:, 0, None] * np.stack([np.cos(q1), zero, np.sin(q1)], -1)
    tip = elbow + lengths[:, 1, None] * np.stack([np.cos(q12), zero, np.sin(q12)], -1)
    return np.stack([np.broadcast_to(base, tip.shape), elbow, tip], -2)


def viewpoint(n: int):
    """In front of the row of arms, looking at its middle."""
    cx = ARM_SPACING * (n - 2) / 2
    return (cx, -3.0 * ARM_SPACING * n / 2, 6.0), (cx, 0.0, 0.5), False


# -- the compiled world (ftf_mj.native.kernels composes it with a law) ----------------------


def native_row(scenario, model, index, i: int, row: np.ndarray) -> None:
    """Arm i's own fields of its block row: its desired-point marker, tip site (its body and
    root body, for the tip's velocity) and base (world x, z)."""
    row[A_MOCAP] = index.mocap[i]
    row[A_SITE] = index.tip_site[i]
    row[A_BODY] = model.site_bodyid[index.tip_site[i]]
    row[A_ROOT] = model.body_rootid[int(row[A_BODY])]
    row[A_BASE_X], row[A_BASE_Z] = index.base[i, 0], index.base[i, 2]


def native_plant(scenario) -> np.ndarray:
    """The plant section: friction and disturbance on or off, F_v, F_c, the scale (v1, v2)."""
    pl = scenario.plant
    plant = np.zeros(PLANT_WIDTH)
    plant[P_ON1], plant[P_ON2] = float(pl.friction), float(pl.disturbance)
    plant[P_FV:P_FV + 4] = np.asarray(pl.friction_viscous, float).ravel()
    plant[P_FC:P_FC + 4] = np.asarray(pl.friction_coulomb, float).ravel()
    plant[P_SCALE:P_SCALE + 2] = pl.scale
    return plant


def native_reference(scenario, index) -> np.ndarray:
    """The reference section: the circle x_d(t) (centre, radius, angular rate)."""
    ref = np.zeros(REF_WIDTH)
    c = scenario.reference
    ref[R_CENTER0], ref[R_CENTER1] = c.center
    ref[R_RADIUS], ref[R_OMEGA] = c.radius, c.omega
    return ref


@template
def plant_force(P, t, qpos, qvel, qfrc, ud):
    """Add -F_i(q') + d_i(t) to qfrc (``ArmsPlant.force``); keep a copy."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    pl = int(P[H_PLANT])
    out = int(P[H_UD_PLANT])
    for i in range(n):
        row = agent0 + i * width
        d0, d1 = int(P[row + A_DOF0]), int(P[row + A_DOF1])
        v0, v1 = qvel[d0], qvel[d1]
        f0 = 0.0
        f1 = 0.0
        if P[pl + P_ON1] != 0.0:  # -F(q') = -(F_v tanh q' + F_c sgn q')
            t0, t1 = math.tanh(v0), math.tanh(v1)
            s0, s1 = sign(v0), sign(v1)
            f0 = -((t0 * P[pl + P_FV] + t1 * P[pl + P_FV + 1])
                   + (s0 * P[pl + P_FC] + s1 * P[pl + P_FC + 1]))
            f1 = -((t0 * P[pl + P_FV + 2] + t1 * P[pl + P_FV + 3])
                   + (s0 * P[pl + P_FC + 2] + s1 * P[pl + P_FC + 3]))
        if P[pl + P_ON2] != 0.0:  # d_i(t), i = 1..N
            w1 = math.pi * t / (10.0 * (i + 1))
            w2 = math.pi * t / (20.0 * (i + 1))
            f0 += 0.2 * math.sin(w1) + 0.4 * math.sin(w2)
            f1 += 0.4 * math.cos(w1) + 0.8 * math.cos(w2)
        qfrc[d0] += f0
        qfrc[d1] += f1
        ud[out + 2 * i] = f0
        ud[out + 2 * i + 1] = f1


@template
def leader(P, t, act, lead, ud):
    """The desired point x_d(t), its velocity and acceleration into lead (3, 2) (``Circle``)."""
    ref = int(P[H_REF])
    c0, c1 = P[ref + R_CENTER0], P[ref + R_CENTER1]
    r, w = P[ref + R_RADIUS], P[ref + R_OMEGA]
    s, c = math.sin(w * t), math.cos(w * t)
    lead[0, 0], lead[0, 1] = c0 + r * s, c1 + r * c
    lead[1, 0], lead[1, 1] = r * w * c, -r * w * s
    lead[2, 0], lead[2, 1] = -r * w * w * s, -r * w * w * c


@template
def measure(P, qpos, qvel, site_xpos, cvel, subtree_com, position, velocity, q, qd):
    """What each arm measures: its task-space tip x = (v1, v2) (tip - base) in the (x, z)
    plane and its velocity, from MuJoCo's site kinematics, and its joints."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    pl = int(P[H_PLANT])
    for i in range(n):
        row = agent0 + i * width
        q[i, 0], q[i, 1] = qpos[int(P[row + A_QPOS0])], qpos[int(P[row + A_QPOS1])]
        qd[i, 0], qd[i, 1] = qvel[int(P[row + A_DOF0])], qvel[int(P[row + A_DOF1])]
        site, body, root = int(P[row + A_SITE]), int(P[row + A_BODY]), int(P[row + A_ROOT])
        px, py, pz = site_xpos[3 * site], site_xpos[3 * site + 1], site_xpos[3 * site + 2]
        # linear velocity of the tip: lin + ang x (p - subtree_com[root])  (mj_objectVelocity)
        wx, wy, wz = cvel[6 * body], cvel[6 * body + 1], cvel[6 * body + 2]
        lx, lz = cvel[6 * body + 3], cvel[6 * body + 5]
        rx = px - subtree_com[3 * root]
        ry = py - subtree_com[3 * root + 1]
        rz = pz - subtree_com[3 * root + 2]
        vx = lx + (wy * rz - wz * ry)
        vz = lz + (wx * ry - wy * rx)
        scale0, scale1 = P[pl + P_SCALE], P[pl + P_SCALE + 1]
        position[i, 0] = (px - P[row + A_BASE_X]) * scale0
        position[i, 1] = (pz - P[row + A_BASE_Z]) * scale1
        velocity[i, 0] = vx * scale0
        velocity[i, 1] = vz * scale1


@template
def markers(P, lead, mocap_pos):
    """Each arm's desired-point marker (mocap ``target{i}``, visual only) at x_d in its frame."""
    n = int(P[H_N])
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    pl = int(P[H_PLANT])
    for i in range(n):
        row = agent0 + i * width
        m = int(P[row + A_MOCAP])
        mocap_pos[3 * m] = P[row + A_BASE_X] + lead[0, 0] / P[pl + P_SCALE]
        mocap_pos[3 * m + 1] = 0.0
        mocap_pos[3 * m + 2] = P[row + A_BASE_Z] + lead[0, 1] / P[pl + P_SCALE + 1]


MANIPULATORS = register_domain(Domain(
    name="manipulators", prefix="arm", joints=("shoulder", "elbow"), inputs=("tau1", "tau2"),
    input_labels=("τ1", "τ2"), input_unit="N m", error_unit=" m", law="paper-taskspace",
    native_kernels=__name__, leader_in_act=False, native_row=native_row,
    native_plant=native_plant, native_reference=native_reference,
    metric_window=10.0, tracking_tol=0.02, joint_observation=True,
    scene_fields=("arms", "plant.scale", "reference"),
    config_types=(("plant", ArmsPlant), ("reference", CircleConfig), ("gains", TaskSpaceGains),
                  ("initial", ArmsInitial)),
    build_spec=build_spec, locate=locate, outputs=outputs,
    offsets=offsets, initial_state=initial_state,
    initial_shift=(("easy", 0.02), ("medium", 0.05), ("hard", 0.1)), shift_initial=shift_initial,
    figure_set="taskspace", task_plane=(0, 2), task_scale=task_scale, frames=frames,
    links=link_points, marker_radius=0.1, graph_arcs=True, viewpoint=viewpoint,
    error_labels=("‖x̃_i‖ = ‖x_i − x_d‖ (m)", "‖ẋ_i − ẋ_d‖ (m/s)", "‖χ̃_i‖ = ‖χ_i − x_d‖ (m)",
                  "velocity estimate error ‖x̂_{i,2} − ẋ_d‖ (m/s)"),
    adaptive_labels=(("eps_hat", "ε̂_i"), ("theta_hat", "θ̂_i"), ("a_hat", "â_i (m)"))))
