"""Scene composition with ``mujoco.MjSpec``: the shared world, the follower templates, the index.

Each follower is a fresh child spec loaded from ``ftf_mj/assets/mjcf`` and attached with a
prefix (``arm1/`` ... ``arm6/``, ``agent1/`` ... ``agent6/``) by its domain's scene builder
(``ftf_mj.domains``); names are looked up once after compiling and arrays are indexed by id
(``SceneIndex``), never by magic offsets.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

_INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def asset_path(name: str) -> str:
    return str(resources.files("ftf_mj.assets.mjcf").joinpath(name))


def parent_spec(model_name: str, dt: float, integrator: str) -> mujoco.MjSpec:
    """The world every scene shares: options, no auto-reset, sky, grid, light."""
    spec = mujoco.MjSpec()
    spec.modelname = model_name
    spec.compiler.degree = False
    spec.option.timestep = dt
    spec.option.integrator = _INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, -9.81]
    # A diverging law must be seen, not reset away (MuJoCo auto-resets NaN states).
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
    """A fresh two-link arm spec with one Table I row (m1, m2, I1, I2, l1, l2, lc1, lc2)."""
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


@dataclass(frozen=True)
class SceneIndex:
    """Ids and addresses looked up by name once after compiling.

    Attributes: ``qpos_adr``/``dof_adr`` (N, 2), ``actuator_ids`` (N, 2) in (agent, input)
    order, ``actuator_names`` (2N,) of the followers' inputs in ctrl order (they are the
    model's first 2N actuators), ``agent_of_actuator``/``dim_of_actuator`` (2N,),
    ``tip_site`` (N,) (arms), ``base`` (N, 3) world base positions (arms),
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


def index_scene(model: mujoco.MjModel, domain, n: int) -> SceneIndex:
    """Look the followers' joints, actuators, tips, bases and markers up by name (``domain``:
    a ``ftf_mj.domains.Domain``)."""
    joints, acts = domain.joints, domain.inputs
    qpos_adr = np.array([[model.joint(domain.element(i, j)).qposadr[0] for j in joints]
                         for i in range(n)])
    dof_adr = np.array([[model.joint(domain.element(i, j)).dofadr[0] for j in joints]
                        for i in range(n)])
    act_ids = np.array([[model.actuator(domain.element(i, a)).id for a in acts]
                        for i in range(n)])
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
    tip, base, mocap = domain.locate(model, n)
    return SceneIndex(domain.name, n, qpos_adr, dof_adr, act_ids, names, agent_of, dim_of, tip,
                      base, mocap)
