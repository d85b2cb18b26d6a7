"""Compile a scenario into a native ftf_mj scene: the MJCF world plus the law as MuJoCo parts.

``compile_scene`` takes the scene spec of ``ftf_mj.sim.scene`` and adds what the engine plugin
(``ftf_mj.native.engine``) needs, as MuJoCo's own parts:

* one instance ``team`` of the (domain, law) pair's plugin (``ftf_mj.native.plugin``:
  ``<extension><plugin plugin="ftf_mj.<domain>.<law>"><instance name="team"/>``);
* the followers' inputs become actuators of that instance (force = g phi ctrl + g psi,
  evaluated at every integrator stage);
* with the native law, one actuator of the instance per follower (``actdim`` = the law's
  state size, no force) whose ``act`` holds the controller state, and for Example A one more
  (``actdim = 4``) for the leader;
* ``nuserdata`` for the per-data scratch, the parameter block as the custom numeric
  ``ftf_mj`` (the first numeric of the model; its ``H_INSTANCE`` names the instance), and the
  keyframe ``initial`` (qpos, qvel and act at t = 0, controller states included), which
  ``mj_resetData`` and a new ``MjData`` restore once it is armed (``arm_reset``), as
  ``mj_resetDataKeyframe(model, data, 0)`` does.

The block is written after compiling (it holds the compiled model's addresses); its size is
known before (it depends only on the scenario's sizes).
"""

from __future__ import annotations

import ctypes
import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np

from ftf_mj.controllers.compiled import NativeLaw, native_law_of
from ftf_mj.domains import domain_of
from ftf_mj.errors import ConfigError
from ftf_mj.faults import FaultInjector, paper_p
from ftf_mj.native import estimate as E
from ftf_mj.native import layout as L
from ftf_mj.native.layout import MAX_CTRL
from ftf_mj.native.mixed_layout import RowFields
from ftf_mj.native.plugin import plugin_for
from ftf_mj.native.plugin_abi import compiling, library
from ftf_mj.sim.scene import SceneIndex, index_scene

MODES = {"external": L.EXTERNAL, "continuous": L.CONTINUOUS, "zoh": L.ZOH}
#: The plugin instance of a scene's team.
TEAM = "team"


@dataclass(frozen=True)
class NativeLayout:
    """Where a compiled scene keeps things (for the Python side: runner, recorder, tests)."""

    domain: int | tuple[int, ...]  # a domain code, or one per follower row (a mixed team)
    mode: int
    n: int
    state_size: int
    n_signals: int
    act_adr: np.ndarray  # (N,) first act entry of each follower's law state (-1: no law)
    leader_act: int  # first act entry of the leader (-1: analytic reference)
    userdata: dict[str, int]  # section -> start in userdata
    inputs: np.ndarray  # (N, 2) actuator ids of the followers' inputs
    state: L.Fields | RowFields | None = None  # a follower's act block (None: no law)
    signals: L.Fields | RowFields | None = None  # a follower's signal row
    plugin: str = ""  # the engine plugin the scene instantiates
    estimate_adr: np.ndarray | None = None  # (N,) act of the env's estimator (None: none)

    def unpack_state(self, block: np.ndarray) -> dict[str, np.ndarray]:
        """(..., N, state_size) act blocks -> the law's state dict (copies)."""
        return {} if self.state is None else self.state.unpack(block)

    def pack_state(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """The inverse of ``unpack_state``."""
        return self.state.pack(state)

    def unpack_signals(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """(..., N, n_signals) signal rows -> dict of (..., N, *shape) arrays."""
        return {} if self.signals is None else self.signals.unpack(rows)


def compiled_law(team, law) -> NativeLaw | None:
    """The compiled law of controller ``law`` on domain ``team`` (None for None); a
    ConfigError names the controller when it has none."""
    if law is None:
        return None
    native = native_law_of(team, law)
    if native is None:
        raise ConfigError(f"controller {type(law).__name__} has no compiled law for "
                          f"{team.name} (ftf_mj.controllers.compiled.register_native_law)")
    return native


def add_team(spec: mujoco.MjSpec, team, native: NativeLaw | None):
    """Declare the (domain, law) pair's plugin and its instance ``TEAM`` in ``spec``; returns
    ``plug(actuator)``, which makes an actuator one of the instance's."""
    plugin = plugin_for(team, native)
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


def _userdata(n: int, nu: int, size: int, nsig: int, n_stale: int = 0, estimate: bool = False
              ) -> tuple[dict[str, int], int]:
    sections = (("status", L.STATUS_WIDTH), ("gain", nu), ("bias", nu), ("coef", nu),
                ("dstate", n * size), ("signal", n * nsig), ("plant", 2 * n),
                ("zoh", L.ZOH_WIDTH), ("leader", L.LEADER_SIZE),
                ("scratch", 10 * n + 6))  # the kernels' working arrays (no allocation)
    if n_stale:  # held broadcasts of stale followers (only then: no change to other scenes)
        sections += (("comm", L.W_SOURCE + n + n_stale * L.HELD_WIDTH),)
    if estimate:  # the env's estimator (only then: no change to other scenes)
        sections += (("estimate", E.userdata_size(n)),)
    out, start = {}, 0
    for name, width in sections:
        out[name] = start
        start += width
    return out, start


def _fault_section(scenario, index: SceneIndex) -> np.ndarray:
    n_inputs = 2 * index.n
    names = list(index.actuator_names[:n_inputs])
    injector = FaultInjector(names, index.agent_of_actuator[:n_inputs],
                             index.dim_of_actuator[:n_inputs], scenario.faults)
    config = scenario.faults
    specs = config.faults
    width = L.SPEC_FIELDS + n_inputs
    head = [float(config.enabled), L.COEFFICIENT_KINDS[config.coefficient.kind],
            config.coefficient.offset, len(specs), width]
    rows = []
    for spec in specs:
        row = np.zeros(width)
        row[L.S_KIND] = L.FAULT_KINDS[spec.kind]
        row[L.S_START], row[L.S_END] = spec.start, L.finite_or(spec.end, 1e300)
        row[L.S_GAIN], row[L.S_BIAS], row[L.S_AMPLITUDE] = spec.gain, spec.bias, spec.amplitude
        row[L.S_FREQUENCY], row[L.S_PHASE] = spec.frequency, spec.phase
        row[L.S_PERIOD], row[L.S_DUTY] = spec.period, spec.duty
        for a in injector._select(spec):
            k = 2 * index.agent_of_actuator[a] + index.dim_of_actuator[a]
            row[L.SPEC_FIELDS + k] = 1.0
        rows.append(row)
    return np.concatenate([np.asarray(head, float)] + rows)


def _n_stale(graph) -> int:
    return len(graph.schedule.stale) if graph.schedule is not None else 0


def comm_section(schedule, n: int) -> np.ndarray:
    """The schedule's intervals and stale broadcasts as the block's comm section (layout.py)."""
    head = [len(schedule.intervals), len(schedule.stale)]
    rows = []
    for iv, A, b in zip(schedule.intervals, schedule.adjacency, schedule.pinning):
        rows.append(np.concatenate([[iv.start, L.finite_or(iv.end, 1e300)], b, A.ravel()]))
    for s in schedule.stale:
        rows.append(np.array([s.agent - 1, s.start, L.finite_or(s.end, 1e300), s.period]))
    return np.concatenate([np.asarray(head, float)] + rows)


def _p(scenario, n: int) -> np.ndarray:
    p = scenario.faults.coefficient.p
    return np.asarray(p if p else paper_p(n), float)


def header(h: np.ndarray, scenario, domain: int, n: int, mode: int, size: int, nsig: int,
           ud: dict, nuserdata: int) -> None:
    """Write the header fields every block shares: identity, time step and mode, state sizes,
    the userdata sections' offsets (``_userdata``); no law or leader actuator yet (-1)."""
    h[L.H_MAGIC], h[L.H_VERSION], h[L.H_DOMAIN], h[L.H_N] = L.MAGIC, L.VERSION, domain, n
    h[L.H_MODE] = mode
    h[L.H_DT] = scenario.sim.dt
    h[L.H_PERIOD] = scenario.sim.control_period or scenario.sim.dt
    h[L.H_RK4] = float(scenario.sim.integrator == "RK4")
    h[L.H_STATE], h[L.H_NSIGNAL], h[L.H_AGENT_WIDTH] = size, nsig, L.AGENT_WIDTH
    h[L.H_MAX_CTRL] = MAX_CTRL
    for key, slot in (("status", L.H_UD_STATUS), ("gain", L.H_UD_GAIN), ("bias", L.H_UD_BIAS),
                      ("coef", L.H_UD_COEF), ("dstate", L.H_UD_DSTATE),
                      ("signal", L.H_UD_SIGNAL), ("plant", L.H_UD_PLANT), ("zoh", L.H_UD_ZOH),
                      ("leader", L.H_UD_LEADER), ("scratch", L.H_UD_SCRATCH),
                      ("comm", L.H_UD_COMM)):
        if key in ud:
            h[slot] = ud[key]
    h[L.H_NUSERDATA] = nuserdata
    h[L.H_LEADER_ACT] = h[L.H_LEADER_ACTUATOR] = h[L.H_FIRST_LAW_ACTUATOR] = -1
    h[L.H_INSTANCE] = h[L.H_RESET_KEY] = -1


def _block(scenario, graph, law, model: mujoco.MjModel | None, index: SceneIndex | None,
           mode: int, nu: int, estimate: bool = False) -> tuple[np.ndarray, NativeLayout]:
    """The parameter block (addresses 0 when ``model`` is None: only its size matters)."""
    team = domain_of(scenario)
    domain = team.native_code
    arms = domain == L.ARMS
    n = scenario.n_followers
    native = compiled_law(team, law)
    size, nsig = _sizes(native)
    ud, nuserdata = _userdata(n, nu, size, nsig, _n_stale(graph), estimate)
    b = L.Block()
    h = b.header
    header(h, scenario, domain, n, mode, size, nsig, ud, nuserdata)
    act_adr = np.full(n, -1)
    leader_act = -1
    rows = np.zeros((n, L.AGENT_WIDTH))
    if model is not None:
        h[L.H_NU], h[L.H_NQ], h[L.H_NV], h[L.H_NA] = model.nu, model.nq, model.nv, model.na
        h[L.H_NSITE], h[L.H_NBODY], h[L.H_NMOCAP] = model.nsite, model.nbody, model.nmocap
        if mode != L.EXTERNAL:
            first = model.actuator(_law_name(scenario, 0)).id
            h[L.H_FIRST_LAW_ACTUATOR] = first
            act_adr = np.array([model.actuator_actadr[first + i] for i in range(n)])
        if not arms:
            leader_id = model.actuator("leader/state").id
            h[L.H_LEADER_ACTUATOR] = leader_id
            h[L.H_LEADER_ACT] = leader_act = model.actuator_actadr[leader_id]
        p = _p(scenario, n)
        for i in range(n):
            r = rows[i]
            r[L.A_QPOS0], r[L.A_QPOS1] = index.qpos_adr[i]
            r[L.A_DOF0], r[L.A_DOF1] = index.dof_adr[i]
            r[L.A_ACT] = act_adr[i]
            r[L.A_CTRL0], r[L.A_CTRL1] = index.actuator_ids[i]
            r[L.A_PINNING] = graph.pinning[i]
            r[L.A_P] = p[i]
            r[L.A_MOCAP] = index.mocap[i] if arms else -1
            if arms:
                r[L.A_SITE] = index.tip_site[i]
                r[L.A_BODY] = model.site_bodyid[index.tip_site[i]]
                r[L.A_ROOT] = model.body_rootid[int(r[L.A_BODY])]
                r[L.A_BASE_X], r[L.A_BASE_Z] = index.base[i, 0], index.base[i, 2]
            else:
                r[L.A_OFFSET0], r[L.A_OFFSET1] = scenario.plant.offsets[i]
                r[L.A_THETA0], r[L.A_THETA1] = scenario.plant.theta[i]
    b.add(L.H_AGENT, rows)
    b.add(L.H_ADJ, np.asarray(graph.adjacency, float))
    est = np.zeros(L.EST_WIDTH)
    law_row = np.zeros(0)
    if law is not None:
        est[:] = estimator_row(law)
        law_row = np.asarray(native.gains(law), dtype=float).ravel()
    b.add(L.H_EST, est)
    b.add(L.H_LAW, law_row)  # the law's own section (its file lays it out)
    b.add(L.H_FAULT, _fault_section(scenario, index) if index is not None
          else np.zeros(L.FAULT_HEADER + len(scenario.faults.faults)
                        * (L.SPEC_FIELDS + 2 * n)))
    plant = np.zeros(L.PLANT_WIDTH)
    ref = np.zeros(L.REF_WIDTH)
    if arms:
        pl = scenario.plant
        plant[L.P_ON1], plant[L.P_ON2] = float(pl.friction), float(pl.disturbance)
        plant[L.P_FV:L.P_FV + 4] = np.asarray(pl.friction_viscous, float).ravel()
        plant[L.P_FC:L.P_FC + 4] = np.asarray(pl.friction_coulomb, float).ravel()
        plant[L.P_SCALE:L.P_SCALE + 2] = pl.scale
        c = scenario.reference
        ref[L.R_CENTER0], ref[L.R_CENTER1] = c.center
        ref[L.R_RADIUS], ref[L.R_OMEGA] = c.radius, c.omega
    else:
        plant[L.P_ON1], plant[L.P_ON2] = float(scenario.plant.drift), float(
            scenario.plant.disturbance)
        ref[L.R_AMPLITUDE] = scenario.reference.input_amplitude
        ref[L.R_MOCAP] = index.mocap[0] if index is not None else 0
    b.add(L.H_PLANT, plant)
    b.add(L.H_REF, ref)
    comm = None
    if graph.schedule is not None:  # last, and only then: a fixed graph's block is unchanged
        comm = comm_section(graph.schedule, n)
        b.add(L.H_COMM, comm)
    estimate_adr = None
    if estimate:  # the env's estimator's sub-block, after everything else
        estimate_adr = np.zeros(n, dtype=int)
        if model is not None:
            estimate_adr = np.array([model.actuator_actadr[model.actuator(
                team.element(i, "estimate")).id] for i in range(n)])
        b.add(L.H_ESTIMATE, E.section(scenario, graph, estimate_adr, ud["estimate"], comm))
    inputs = index.actuator_ids.copy() if index is not None else np.zeros((n, 2), int)
    return b.array(), NativeLayout(domain, mode, n, size, nsig, act_adr, int(leader_act), ud,
                                   inputs, None if native is None else native.state,
                                   None if native is None else native.signals,
                                   estimate_adr=estimate_adr)


def estimator_row(law) -> tuple[float, ...]:
    """The estimator section: the gains of the law's ``LeaderEstimator`` (E0)-(Fb)."""
    eg = law.estimator.gains
    return (*eg.kappa, eg.kappa_eta, eg.kappa_xi, eg.kappa_rho, eg.alpha, eg.beta, eg.gamma)


def _sizes(native: NativeLaw | None) -> tuple[int, int]:
    """(state size, signal size) per follower of a homogeneous law (0, 0 without one)."""
    return (0, 0) if native is None else (native.state.size, native.signals.size)


def _law_name(scenario, i: int) -> str:
    return domain_of(scenario).element(i, "law")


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
    native = compiled_law(team, law if code != L.EXTERNAL else None)
    if team.native_code == L.MIXED:  # one team of two kinds
        if estimate:
            raise ConfigError("the env's estimator runs on a team of one kind")
        from ftf_mj.native.mixed_scene import compile_mixed_scene
        return compile_mixed_scene(scenario, graph, spec, mode, law, native)
    n = scenario.n_followers
    arms = team.native_code == L.ARMS
    plugin, plug = add_team(spec, team, native)
    for act in list(spec.actuators):  # force = g phi ctrl + g psi, computed by the plugin
        plug(act)
    size, nsig = _sizes(native)
    if native is not None:
        for i in range(n):
            add_state_actuator(spec, plug, _law_name(scenario, i),
                               team.element(i, team.joints[0]), size)
    if not arms:
        add_state_actuator(spec, plug, "leader/state", team.element(0, team.joints[0]),
                           L.LEADER_SIZE)
    if estimate:  # after every other actuator: their act addresses stay where they were
        for i in range(n):
            add_state_actuator(spec, plug, team.element(i, "estimate"),
                               team.element(i, team.joints[0]), E.ESTIMATE_SIZE)
    nu = len(spec.actuators)
    nuserdata = _userdata(n, nu, size, nsig, _n_stale(graph), estimate)[1]
    return compile_with_block(
        spec, team, n, nuserdata, plugin,
        lambda model, index: _block(scenario, graph, law if native else None, model, index,
                                    code, nu, estimate))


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
           "scene_xml"]
