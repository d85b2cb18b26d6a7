"""The point-mass team of Example A (Section V-A): six agents in a hexagon around the leader."""

from __future__ import annotations

import mujoco
import numpy as np

from ftf_mj.config import AgentsInitial, FormationGains, override
from ftf_mj.domains.base import Domain, Outputs, register_domain
from ftf_mj.errors import ConfigError
from ftf_mj.native import layout
from ftf_mj.plant import AgentsPlant
from ftf_mj.reference import LeaderConfig
from ftf_mj.sim.scene import parent_spec, point_mass_spec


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


def outputs(model: mujoco.MjModel, scenario, index) -> Outputs:
    """A point mass's output is its joints: y_i = qpos, y_i' = qvel (origin 0, scale 1)."""
    n = scenario.n_followers
    return Outputs("qpos", index.qpos_adr, "qvel", index.dof_adr, np.zeros((n, 2)),
                   np.ones((n, 2)))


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


AGENTS = register_domain(Domain(
    name="agents", prefix="agent", joints=("x", "y"), inputs=("fx", "fy"),
    input_labels=("x", "y"), input_unit="N", error_unit="", law="paper-formation",
    native_code=layout.AGENTS, native_kernels="ftf_mj.native.kernels",
    metric_window=5.0, tracking_tol=0.05, joint_observation=False,
    scene_fields=(), config_types=(("plant", AgentsPlant), ("reference", LeaderConfig),
                                   ("gains", FormationGains), ("initial", AgentsInitial)),
    build_spec=build_spec, locate=locate, outputs=outputs, offsets=offsets,
    initial_state=initial_state,
    initial_shift=(("easy", 0.25), ("medium", 0.5), ("hard", 1.0)), shift_initial=shift_initial,
    figure_set="formation", task_plane=(0, 1), task_scale=task_scale, frames=frames, links=None,
    marker_radius=0.12, graph_arcs=False, viewpoint=viewpoint,
    error_labels=("‖e_{i,1}‖ formation error (m)", "‖e_{i,2}‖ velocity error (m/s)",
                  "‖x̃_{i,1}‖ = ‖x̂_{i,1} − x_{0,1}‖ (m)", "‖x̃_{i,2}‖ = ‖x̂_{i,2} − x_{0,2}‖ (m/s)"),
    adaptive_labels=(("eps_hat", "ε̂_i"), ("theta_hat", "θ̂_i"))))
