"""Scene composition with ``mujoco.MjSpec``: the six Table I arms or six point masses + leader.

Each follower is a fresh child spec loaded from ``ftf_mj/assets/mjcf`` and attached with a
prefix (``arm1/`` ... ``arm6/``, ``agent1/`` ... ``agent6/``); names are looked up once after
compiling and arrays are indexed by id (``SceneIndex``), never by magic offsets.

Layout
------
manipulators  arm i has its base at world (ARM_SPACING (i - 1), 0, 0); the arm moves in the
              world x-z plane (task x = world x, task y = world z, up). Each arm's desired point
              x_d(t) is a mocap marker ``target{i}`` in that arm's frame, and the circle is drawn
              with visual-only sites.
agents        point masses in the world x-y plane, body at the origin so world position = qpos;
              the leader is the mocap body ``leader`` (never in qpos); camera ``follow`` rides
              along with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from typing import Sequence

import mujoco
import numpy as np

from ftf_mj.errors import ConfigError

ARM_SPACING = 5.0
_INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def asset_path(name: str) -> str:
    return str(resources.files("ftf_mj.assets.mjcf").joinpath(name))


def _parent_spec(model_name: str, dt: float, integrator: str) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = model_name
    spec.compiler.degree = False
    spec.option.timestep = dt
    spec.option.integrator = _INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, -9.81]
    # A diverging law must be seen, not reset away (platform notes §5).
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.45, 0.6, 0.8],
                     rgb2=[0.05, 0.08, 0.12], width=256, height=256)
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.22, 0.25, 0.3],
                     rgb2=[0.3, 0.33, 0.38], width=300, height=300, mark=mujoco.mjtMark.mjMARK_EDGE,
                     markrgb=[0.5, 0.55, 0.6])
    grid = spec.add_material(name="grid", texrepeat=[1, 1], texuniform=True, reflectance=0.0)
    grid.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    light = spec.worldbody.add_light(name="sun", pos=[0, -5, 20], dir=[0, 0.3, -1])
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    light.castshadow = False
    return spec


def arm_spec(params) -> mujoco.MjSpec:
    """A fresh two-link arm spec with one Table I row (attributes m1, m2, I1, I2, l1, l2, lc1, lc2)."""
    spec = mujoco.MjSpec.from_file(asset_path("arm.xml"))
    link1, link2 = spec.body("link1"), spec.body("link2")
    link1.mass, link1.ipos, link1.inertia = params.m1, [params.lc1, 0, 0], [params.I1] * 3
    link2.mass, link2.ipos, link2.inertia = params.m2, [params.lc2, 0, 0], [params.I2] * 3
    link2.pos = [params.l1, 0, 0]
    spec.geom("link1_geom").fromto = [0, 0, 0, params.l1, 0, 0]
    spec.geom("link2_geom").fromto = [0, 0, 0, params.l2, 0, 0]
    spec.site("tip").pos = [params.l2, 0, 0]
    return spec


def point_mass_spec() -> mujoco.MjSpec:
    return mujoco.MjSpec.from_file(asset_path("point_mass.xml"))


def manipulators_spec(arms: Sequence, *, dt: float, integrator: str, scale: Sequence[float],
                      circle_center: Sequence[float], circle_radius: float) -> mujoco.MjSpec:
    spec = _parent_spec("manipulators", dt, integrator)
    n = len(arms)
    center = ARM_SPACING * (n - 1) / 2
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            pos=[center, 0, -4.5], size=[center + 8, 6, 0.1], material="grid",
                            contype=0, conaffinity=0)
    # a backdrop in the arms' plane of motion (world x-z), 1 m squares
    spec.worldbody.add_geom(name="backdrop", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            pos=[center, 3.0, 0.0], size=[center + 8, 5, 0.1], material="grid",
                            euler=[math.pi / 2, 0, 0], contype=0, conaffinity=0)
    for i, params in enumerate(arms, start=1):
        base = np.array([ARM_SPACING * (i - 1), 0.0, 0.0])
        frame = spec.worldbody.add_frame(name=f"arm{i}_base", pos=base)
        spec.attach(arm_spec(params), frame=frame, prefix=f"arm{i}/")
        target = spec.worldbody.add_body(name=f"target{i}", mocap=True, pos=base)
        target.add_geom(name=f"target{i}_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.1, 0, 0],
                        rgba=[0.1, 0.75, 0.25, 0.8], contype=0, conaffinity=0)
        for k in range(36):  # the circle x_d, visual only, in this arm's frame (task -> world)
            a = 2 * math.pi * k / 36
            p = [(circle_center[0] + circle_radius * math.sin(a)) / scale[0], 0.0,
                 (circle_center[1] + circle_radius * math.cos(a)) / scale[1]]
            spec.worldbody.add_site(name=f"circle{i}_{k}", pos=base + p, size=[0.025, 0, 0],
                                    rgba=[0.1, 0.6, 0.2, 0.5], group=2)
    # sees x in [-4.5, width + 4.5] at 4:3 (horizontal field of view about 58 degrees)
    width = ARM_SPACING * (n - 1) + 9.0
    distance = 0.5 * width / math.tan(math.radians(29.0)) + 1.0
    spec.worldbody.add_camera(name="overview", pos=[center, -distance, 0.5],
                              xyaxes=[1, 0, 0, 0, 0, 1], fovy=45)
    return spec


def agents_spec(n_agents: int, *, dt: float, integrator: str) -> mujoco.MjSpec:
    spec = _parent_spec("agents", dt, integrator)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0, 0, -0.2],
                            size=[120, 120, 0.1], material="grid", contype=0, conaffinity=0)
    for i in range(1, n_agents + 1):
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


@dataclass(frozen=True)
class SceneIndex:
    """Ids and addresses looked up by name once after compiling.

    Attributes: ``qpos_adr``/``dof_adr`` (N, 2), ``actuator_ids`` (N, 2) in (agent, input)
    order, ``actuator_names`` (2N,) of the followers' inputs in ctrl order (they are the
    model's first 2N actuators), ``agent_of_actuator``/``dim_of_actuator`` (2N,), ``tip_site`` (N,) (arms), ``base`` (N, 3) world base positions (arms),
    ``mocap`` (N_markers,) mocap ids of the leader / targets.
    """

    kind: str
    n: int
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    actuator_names: tuple[str, ...]
    agent_of_actuator: np.ndarray
    dim_of_actuator: np.ndarray
    tip_site: np.ndarray
    base: np.ndarray
    mocap: np.ndarray


def index_scene(model: mujoco.MjModel, kind: str, n: int) -> SceneIndex:
    if kind == "manipulators":
        prefix, joints, acts = "arm", ("shoulder", "elbow"), ("tau1", "tau2")
    elif kind == "agents":
        prefix, joints, acts = "agent", ("x", "y"), ("fx", "fy")
    else:
        raise ConfigError(f"unknown scene kind {kind!r}")
    qpos_adr = np.array([[model.joint(f"{prefix}{i}/{j}").qposadr[0] for j in joints]
                         for i in range(1, n + 1)])
    dof_adr = np.array([[model.joint(f"{prefix}{i}/{j}").dofadr[0] for j in joints]
                        for i in range(1, n + 1)])
    act_ids = np.array([[model.actuator(f"{prefix}{i}/{a}").id for a in acts]
                        for i in range(1, n + 1)])
    order = np.argsort(act_ids.ravel())
    n_inputs = 2 * n  # the followers' inputs come first; the native law's state actuators after
    if not np.array_equal(act_ids.ravel()[order], np.arange(n_inputs)):
        raise RuntimeError("the scene's first actuators are not exactly the followers' inputs")
    names = tuple(model.actuator(k).name for k in range(n_inputs))
    agent_of = np.empty(n_inputs, dtype=int)
    dim_of = np.empty(n_inputs, dtype=int)
    for i in range(n):
        for d in range(2):
            agent_of[act_ids[i, d]] = i
            dim_of[act_ids[i, d]] = d
    if kind == "manipulators":
        tip = np.array([model.site(f"arm{i}/tip").id for i in range(1, n + 1)])
        base = np.array([[ARM_SPACING * (i - 1), 0.0, 0.0] for i in range(1, n + 1)])
        mocap = np.array([model.body(f"target{i}").mocapid[0] for i in range(1, n + 1)])
    else:
        tip = np.zeros(0, dtype=int)
        base = np.zeros((n, 3))
        mocap = np.array([model.body("leader").mocapid[0]])
    return SceneIndex(kind, n, qpos_adr, dof_adr, act_ids, names, agent_of, dim_of, tip, base,
                      mocap)
