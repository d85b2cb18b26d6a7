"""Compile a scenario into a native ftf_mj scene: the MJCF world plus the law as MuJoCo parts.

``compile_scene`` takes the scene spec of ``ftf_mj.sim.scene`` and adds what the engine plugin
(``ftf_mj.native.engine``) needs, as MuJoCo's own parts:

* one instance ``team`` of the (domain, law) pair's plugin (``ftf_mj.native.plugin``:
  ``<extension><plugin plugin="ftf_mj.<domain>.<law>"><instance name="team"/>``);
* the followers' inputs become actuators of that instance (force = g phi ctrl + g psi,
  evaluated at every integrator stage);
* with the native law, one actuator of the instance per follower (``actdim`` = the law's
  state size, no force) whose ``act`` holds the controller state, and one more
  (``actdim = 4``) for a leader whose state is integrated (``Domain.leader_in_act``, Example A);
* ``nuserdata`` for the per-data scratch, the parameter block as the custom numeric
  ``ftf_mj`` (the first numeric of the model; its ``H_INSTANCE`` names the instance), and the
  keyframe ``initial`` (qpos, qvel and act at t = 0, controller states included), which
  ``mj_resetData`` and a new ``MjData`` restore once it is armed (``arm_reset``), as
  ``mj_resetDataKeyframe(model, data, 0)`` does.

The block (``ftf_mj.native.block``) is written after compiling (it holds the compiled
model's addresses); its size is known before (it depends only on the scenario's sizes). A team
of parts (``Domain.parts``) is compiled the same way: one instance, its block the team's.
"""

from __future__ import annotations

import ctypes
import dataclasses

import mujoco
import numpy as np

from ftf_mj.controllers.compiled import NativeLaw, native_law_of
from ftf_mj.domains import domain_of
from ftf_mj.errors import ConfigError
from ftf_mj.faults import registered_kinds
from ftf_mj.native import layout as L
from ftf_mj.native.block import (
    MODES,
    NativeLayout,
    law_actuator,
    n_stale,
    row_fields,
    team_block,
    userdata,
)
from ftf_mj.native.estimate import ESTIMATE_SIZE
from ftf_mj.native.plugin import plugin_for
from ftf_mj.native.plugin_abi import compiling, library
from ftf_mj.sim.scene import SceneIndex, index_scene

#: The plugin instance of a scene's team.
TEAM = "team"


def compiled_law(team, law) -> NativeLaw | None:
    """The compiled law of controller ``law`` on domain ``team`` (None for None); a
    ConfigError names the controller when it has none."""
    if law is None:
        return None
    compiled = native_law_of(team, law)
    if compiled is None:
        raise ConfigError(f"controller {type(law).__name__} has no compiled law for "
                          f"{team.name} (ftf_mj.controllers.compiled.register_native_law)")
    return compiled


def fault_kinds(scenario) -> tuple:
    """The registered fault kinds the scenario's faults use (its parts' included)."""
    specs = list(scenario.faults.faults) if scenario.faults.enabled else []
    return registered_kinds(specs)


def add_team(spec: mujoco.MjSpec, team, compiled: NativeLaw | None, kinds: tuple = ()):
    """Declare the (domain, law) pair's plugin (with the registered fault ``kinds`` its scene
    uses) and its instance ``TEAM`` in ``spec``; returns the plugin's name and
    ``plug(actuator)``, which makes an actuator one of the instance's."""
    plugin = plugin_for(team, compiled, kinds)
    spec.activate_plugin(plugin)
    spec.add_plugin(name=TEAM, plugin_name=plugin, active=True)

    def plug(actuator):
        actuator.plugin.plugin_name = plugin
        actuator.plugin.name = TEAM
        actuator.plugin.active = True
        return actuator

    return plugin, plug


def add_state_actuator(spec: mujoco.MjSpec, plug, name: str, target: str, size: int):
    """An actuator of the team's instance with ``size`` act entries (a controller's or the
    leader's state) and no force."""
    return plug(spec.add_actuator(name=name, target=target, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                  actdim=size))


def arm_reset(model: mujoco.MjModel, key: int = 0) -> None:
    """From now on ``mj_resetData`` (and a new ``MjData``) restore keyframe ``key`` of the
    model: the closed loop's t = 0 (``ftf_mj.native.engine.reset``)."""
    adr = model.numeric_adr[0]
    model.numeric_data[adr + L.H_RESET_KEY] = key


def compile_scene(scenario, graph, spec: mujoco.MjSpec, mode: str, law=None,
                  estimate: bool = False) -> tuple[mujoco.MjModel, NativeLayout, SceneIndex]:
    """Turn ``spec`` (the scenario's scene) into a native ftf_mj model.

    ``mode``: "external" (ctrl written from outside; faults, plant terms and leader inside),
    "continuous" or "zoh" (``law``: a controller with a compiled law,
    ``ftf_mj.controllers.compiled``, whose gains are compiled into the block). ``estimate``:
    the env's own distributed estimator inside the physics as well (``ftf_mj.native.estimate``).
    """
    code = MODES[mode]
    team = domain_of(scenario)
    if code != L.EXTERNAL and law is None:
        raise ConfigError("the native law needs a controller with a compiled law")
    if estimate and team.parts:
        raise ConfigError("the env's estimator runs on a team of one kind")
    compiled = compiled_law(team, law if code != L.EXTERNAL else None)
    n = scenario.n_followers
    plugin, plug = add_team(spec, team, compiled, fault_kinds(scenario))
    for act in list(spec.actuators):  # force = g phi ctrl + g psi, computed by the plugin
        plug(act)
    state, signals = row_fields(scenario, compiled)
    size, nsig = (0, 0) if state is None else (state.size, signals.size)
    if compiled is not None:
        for i in range(n):
            add_state_actuator(spec, plug, law_actuator(scenario, i),
                               team.element(i, team.joints[0]), size)
    if team.leader_in_act:
        add_state_actuator(spec, plug, "leader/state", team.element(0, team.joints[0]),
                           L.LEADER_SIZE)
    if estimate:  # after every other actuator: their act addresses stay where they were
        for i in range(n):
            add_state_actuator(spec, plug, team.element(i, "estimate"),
                               team.element(i, team.joints[0]), ESTIMATE_SIZE)
    nu = len(spec.actuators)
    nuserdata = userdata(n, nu, size, nsig, n_stale(graph), estimate)[1]
    law = law if compiled is not None else None
    return compile_with_block(
        spec, team, n, nuserdata, plugin,
        lambda model, index: team_block(scenario, graph, law, compiled, model, index, code, nu,
                                        estimate=estimate))


def compile_with_block(spec: mujoco.MjSpec, team, n: int, nuserdata: int, plugin: str,
                       make_block) -> tuple[mujoco.MjModel, NativeLayout, SceneIndex]:
    """Compile ``spec`` with room for the parameter block, then write the block into it.

    ``make_block(model, index)`` returns (block, layout); called first with (None, None) for
    the block's size, then with the compiled model and its scene index for its contents.
    """
    block, _ = make_block(None, None)
    spec.nuserdata = nuserdata
    if len(spec.numerics):
        raise ConfigError("the scene already has custom numerics; ftf_mj's must be the first")
    spec.add_numeric(name="ftf_mj", data=np.zeros(block.size))
    spec.add_key(name="initial")
    with compiling():  # a user's Python mjcb_* would fail MuJoCo's compile (plugin_abi)
        model = spec.compile()
    index = index_scene(model, team, n)
    inputs = index.actuator_ids.ravel()
    if not (np.array_equal(model.actuator_ctrladr[inputs], inputs)
            and np.array_equal(model.actuator_outadr[inputs], inputs)):
        raise ConfigError("the followers' inputs must be scalar actuators (ctrl and force at "
                          "their own ids)")
    block, native = make_block(model, index)
    block[L.H_INSTANCE] = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PLUGIN, TEAM)
    model.numeric_data[model.numeric_adr[0]:model.numeric_adr[0] + block.size] = block
    return model, dataclasses.replace(native, plugin=plugin), index


def scene_xml(spec: mujoco.MjSpec, model: mujoco.MjModel) -> str:
    """The compiled scene as one MJCF: ``spec`` (as ``compile_scene`` left it: the plugin and
    its instance, the actuators, the block's numeric, the keyframe) with the model's parameter
    block and keyframe ``initial`` written back, every number with 17 significant digits so
    that the model it compiles to is this one (MuJoCo writes 6 by default, which would round
    the block). Loading it needs the plugin registered (``ftf_mj.native.plugin.plugin_for``)."""
    adr, size = model.numeric_adr[0], model.numeric_size[0]
    spec.numerics[0].data = model.numeric_data[adr:adr + size].tolist()
    key = spec.keys[0]
    key.time = float(model.key_time[0])
    key.qpos, key.qvel, key.act = model.key_qpos[0], model.key_qvel[0], model.key_act[0]
    key.ctrl = model.key_ctrl[0]
    lib = library()
    try:
        get, put = lib._mjPRIVATE__get_xml_precision, lib._mjPRIVATE__set_xml_precision
    except AttributeError:
        raise ConfigError(f"MuJoCo {mujoco.__version__} cannot write XML at full precision; "
                          f"the parameter block would be rounded") from None
    get.restype = ctypes.c_int
    put.argtypes = [ctypes.c_int]
    previous = get()
    put(17)
    try:
        return spec.to_xml()
    finally:
        put(previous)


__all__ = ["TEAM", "NativeLayout", "add_team", "arm_reset", "compile_scene", "compiled_law",
           "fault_kinds", "scene_xml"]
