"""The arm team of Example B (Section V-B): six Table I two-link arms tracking a circle."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ftf_mj.config import ArmsInitial, TaskSpaceGains, override
from ftf_mj.domains.base import Domain, Outputs, register_domain
from ftf_mj.dynamics import inverse_kinematics, link_lengths
from ftf_mj.errors import ConfigError
from ftf_mj.native import layout
from ftf_mj.plant import ArmsPlant
from ftf_mj.reference import CircleConfig
from ftf_mj.sim.scene import arm_spec, parent_spec

ARM_SPACING = 5.0  # m between the bases along world x


def base_position(i: int) -> np.ndarray:
    """World position of arm i's base (0-based)."""
    return np.array([ARM_SPACING * i, 0.0, 0.0])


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


MANIPULATORS = register_domain(Domain(
    name="manipulators", prefix="arm", joints=("shoulder", "elbow"), inputs=("tau1", "tau2"),
    input_labels=("τ1", "τ2"), input_unit="N m", error_unit=" m", law="paper-taskspace",
    native_code=layout.ARMS, native_kernels="ftf_mj.native.kernels",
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
