"""The one runner: a scenario's world in MuJoCo, stepped by ``mj_step``, recorded, checked.

``Simulation`` holds one scenario's compiled world (``ftf_mj.native.scene``): the followers'
faults (their actuators' gain and bias), the plant terms, the leader and, with a compiled law
(the paper's, or any registered with ``ftf_mj.controllers.compiled``), the estimator and
controller, all evaluated by the scene's MuJoCo engine plugin at every integrator stage
(``ftf_mj.native.engine``), the controller states in ``act``. ``rollout`` drives it:

* **native law** (``sim.law = "native"``, a controller with a compiled law):
  ``mj_step(model, data, nstep=record_every)`` between recorded frames, nothing in Python per
  step. At each frame: ``mj_forward`` (the plugin evaluates ctrl, signals and derivatives at
  the frame's time), record, check the status word and MuJoCo's warnings.
* **a Python controller** (the numpy reference law with ``sim.law = "numpy"``, the PD and
  consensus baselines, a user's own): sampled once per control period. At a sample:
  ``obs = sim.observe()``; ``u, dstate, signals = controller(obs, state)``; ``ctrl = u``
  (held); ``mj_step(nstep=steps_per_control)``; ``state += period * dstate`` (explicit Euler).

Any ``mj_step`` loop on ``Simulation.model`` / ``.data`` (or ``ftf_mj.make_model``; a new
``MjData`` and ``mj_resetData`` restore the keyframe ``initial``) runs the same closed loop;
``rollout`` only adds the recording and the checks.

Divergence is never silent: MuJoCo's auto-reset is disabled in the scene; the compiled law
reports a non-finite or oversized input, kappa beyond its Nussbaum function's range, a singular
J_hat, a non-finite state in the status word (time, agent, quantity); MuJoCo's bad-qacc /
qvel / qpos / ctrl warnings and non-finite states are checked at every frame. ``rollout``
turns the first into the run's status and keeps the trajectory recorded up to that time.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ftf_mj.config import Scenario
from ftf_mj.controllers.base import Controller, Observation, State
from ftf_mj.controllers.compiled import native_law_of
from ftf_mj.domains import domain_of
from ftf_mj.errors import Divergence
from ftf_mj.graph import CommGraph, build_graph
from ftf_mj.native import layout as L
from ftf_mj.native.layout import MAX_CTRL
from ftf_mj.native.scene import arm_reset, compile_scene
from ftf_mj.reference import make_reference

#: Set to stop every rollout running in this process at its next frame, as Ctrl-C does (threads
#: do not receive signals: ``ftf_mj.sim.batch`` sets it when the main thread is interrupted).
STOP = threading.Event()

#: Physical ranges: a run whose state leaves them has diverged (reported with the cause), even
#: if the numbers are still finite. Far beyond anything the examples reach when they work
#: (|q'| < 50 rad/s, |x| < 100 m over 30 s), far below where floating point gives out.
MAX_SPEED = 1e4  # rad/s (arms) or m/s (point masses)
MAX_POSITION = 1e6  # rad or m
_BAD_WARNINGS = {
    int(mujoco.mjtWarning.mjWARN_BADQACC): "qacc",
    int(mujoco.mjtWarning.mjWARN_BADQVEL): "qvel",
    int(mujoco.mjtWarning.mjWARN_BADQPOS): "qpos",
    int(mujoco.mjtWarning.mjWARN_BADCTRL): "ctrl",
}


def build_model(scenario: Scenario) -> mujoco.MjModel:
    """Compile the scenario's scene (one MjModel per simulation: faults write into it)."""
    return build_spec(scenario).compile()


def build_spec(scenario: Scenario) -> mujoco.MjSpec:
    """The scenario's plain scene (its domain's builder), before the native parts."""
    return domain_of(scenario).build_spec(scenario)


# -- the checks of one step (shared with the batch runner, ftf_mj/sim/batch.py) ----------------


def all_finite(x: np.ndarray) -> bool:
    """``np.isfinite(x).all()``, cheaper on small arrays (count_nonzero is no ufunc reduction)."""
    return np.count_nonzero(np.isfinite(x)) == np.size(x)


def inputs_ok(u: np.ndarray) -> bool:
    """Whether every |u| < MAX_CTRL (False for NaN too): the check (3) of the loop."""
    return np.count_nonzero(np.abs(u) < MAX_CTRL) == np.size(u)


def input_divergence(u: np.ndarray, t: float) -> Divergence | None:
    """The check (3) of the loop on one simulation's input u (N, n): a Divergence naming the
    first follower whose input is not finite or beyond MAX_CTRL, else None."""
    bad = ~(np.abs(u) < MAX_CTRL)  # NaN compares False
    if not bad.any():
        return None
    i = int(np.argwhere(bad)[0][0])
    return Divergence(f"commanded input {np.asarray(u)[i].tolist()} is not finite or exceeds "
                      f"{MAX_CTRL:g} (MuJoCo would silently zero it)", t=t, agent=i + 1,
                      quantity="ctrl")


def warning_divergence(number, lastinfo, dof_adr: np.ndarray, t: float) -> Divergence | None:
    """A Divergence for the first MuJoCo bad-qacc / bad-qvel / bad-qpos / bad-ctrl warning of
    one simulation, else None. ``number[code]``, ``lastinfo[code]``: MuJoCo's warning counters
    (``MjData.warning``), ``dof_adr`` (N, 2) to name the follower."""
    for code, name in _BAD_WARNINGS.items():
        if number[code] > 0:
            dof = int(lastinfo[code])
            agent = None
            for i, adr in enumerate(dof_adr):
                if dof in adr:
                    agent = i + 1
            return Divergence(f"MuJoCo warning mjWARN_BAD{name.upper()} (info {dof})", t=t,
                              agent=agent, quantity=name)
    return None


def state_divergence(qpos: np.ndarray, qvel: np.ndarray, qpos_adr: np.ndarray,
                     dof_adr: np.ndarray, t: float) -> Divergence | None:
    """A Divergence naming the first follower with a non-finite joint position (then
    velocity) in one simulation's qpos / qvel, else None."""
    if all_finite(qvel) and all_finite(qpos):
        return None
    for name, arr, adr in (("qpos", qpos, qpos_adr), ("qvel", qvel, dof_adr)):
        bad = ~np.isfinite(arr[adr])
        if bad.any():
            i = int(np.argwhere(bad)[0][0])
            return Divergence("MuJoCo state became non-finite", t=t, agent=i + 1, quantity=name)
    return Divergence("MuJoCo state became non-finite", t=t, quantity="state")


def task_space(sensordata: np.ndarray, tip_pos_xz: np.ndarray, tip_vel_xz: np.ndarray,
               base_xz: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Measured task-space x_i = (v1, v2) * (tip - base) in the arm's (x, z) plane, and its
    velocity, from the tip sensors: ``sensordata`` (..., nsensordata), the (N, 2) sensor
    addresses of each tip's x and z, the bases' (N, 2) world (x, z)."""
    position = (sensordata[..., tip_pos_xz] - base_xz) * scale
    velocity = sensordata[..., tip_vel_xz] * scale
    return position, velocity


@dataclass
class StepFrame:
    """What the actuators applied at one time: per follower input gain g phi, bias g psi,
    coefficient g and ctrl, and the plant term (N, 2); ``applied`` = g phi ctrl + g psi."""

    gain: np.ndarray
    bias: np.ndarray
    coefficient: np.ndarray
    ctrl: np.ndarray
    plant_force: np.ndarray

    @property
    def applied(self) -> np.ndarray:
        """The actuator force g phi ctrl + g psi (MuJoCo's user gain and bias)."""
        return self.gain * self.ctrl + self.bias


def native_law(scenario: Scenario, controller) -> bool:
    """Whether ``controller`` runs compiled inside MuJoCo for this scenario: ``sim.law`` asks
    for it and a compiled law is registered for exactly its class (``native_law_of``)."""
    return bool(scenario.sim.law == "native" and native_law_of(domain_of(scenario), controller))


class Simulation:
    """One scenario's world. ``law``: a controller with a compiled law to run natively inside
    MuJoCo (None: ctrl is written from outside, by ``step``).

    ``reset()`` restores the keyframe ``initial`` (plant, leader and controller states at
    t = 0); ``observe()`` and ``step(u)`` serve Python controllers and the envs.
    """

    def __init__(self, scenario: Scenario, graph: CommGraph | None = None, law=None):
        self.scenario = scenario
        self.graph = graph if graph is not None else build_graph(
            scenario.graph, scenario.n_followers, scenario.sim.seed)
        mode = "external" if law is None else scenario.sim.control
        self.law = law
        self.spec = spec = build_spec(scenario)  # with the native parts, for scene_xml
        self.model, self.native, self.index = compile_scene(scenario, self.graph, spec, mode, law)
        self.data = mujoco.MjData(self.model)
        self.n = n = scenario.n_followers
        self.dt = scenario.sim.dt
        self.domain = domain_of(scenario)
        self.joint_observation = self.domain.joint_observation  # the output is not the joints
        self.reference = make_reference(scenario.reference)
        self._pinning = self.graph.pinning.copy()
        self._pinned_rows = np.flatnonzero(self._pinning > 0)
        self._schedule = self.graph.schedule  # communication faults: a_i0(t) per interval
        m, d = self.model, self.data
        sensors = getattr(self.domain, "task_sensors", None)  # a team of two kinds
        if self.joint_observation and sensors is not None:
            self._tip_pos_xz, self._tip_vel_xz, self._base_xz, self._scale = sensors(m, scenario)
        elif self.joint_observation:  # sensor addresses of each tip position / velocity, x and z
            el = self.domain.element
            self._tip_pos_xz = np.array([m.sensor(el(i, "tip_pos")).adr[0] + np.array([0, 2])
                                         for i in range(n)])
            self._tip_vel_xz = np.array([m.sensor(el(i, "tip_vel")).adr[0] + np.array([0, 2])
                                         for i in range(n)])
            self._base_xz = self.index.base[:, (0, 2)].copy()
            self._scale = np.asarray(scenario.plant.scale, dtype=float)
        self._ud = self.native.userdata
        self._inputs = self.native.inputs.ravel()  # ctrl index of u.ravel()
        self._input_ids = np.sort(self._inputs)  # actuator ids 0..2N-1 in ctrl order
        self._warnings = [d.warning[code] for code in _BAD_WARNINGS]
        # (N, S) gather index of the law's states in act
        self._act_index = self.native.act_adr[:, None] + np.arange(self.native.state_size)
        self._set_keyframe()
        self.reset()

    # -- state ------------------------------------------------------------------------------
    def _set_keyframe(self) -> None:
        """The keyframe ``initial``: the scenario's joint state, the leader's and (native
        law) the controller's initial state, computed by the law from the t = 0 observation."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q0, v0 = self.domain.initial_state(self.scenario)
        d.qpos[self.index.qpos_adr.ravel()] = np.asarray(q0, float).ravel()
        d.qvel[self.index.dof_adr.ravel()] = np.asarray(v0, float).ravel()
        if self.native.leader_act >= 0:
            a = self.native.leader_act
            d.act[a:a + L.LEADER_SIZE] = self.reference.initial_state().ravel()
        mujoco.mj_forward(m, d)
        if self.law is not None:
            state = self.law.initial_state(self.observe())
            block = self.native.pack_state(state)
            for i, adr in enumerate(self.native.act_adr):
                d.act[adr:adr + self.native.state_size] = block[i]
        m.key_qpos[0] = d.qpos
        m.key_qvel[0] = d.qvel
        m.key_act[0] = d.act
        m.key_time[0] = 0.0
        m.key_ctrl[0] = 0.0
        arm_reset(m, 0)  # mj_resetData and a new MjData now start the closed loop at t = 0

    def reset(self, qpos: np.ndarray | None = None, qvel: np.ndarray | None = None) -> None:
        """Back to the keyframe ``initial`` (t = 0), kinematics and the plugin evaluated;
        ``qpos``/``qvel`` (N, 2) replace the followers' joint state (an external controller's
        episode start; the native law's states stay the keyframe's)."""
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, 0)
        if qpos is not None:
            d.qpos[self.index.qpos_adr.ravel()] = np.asarray(qpos, float).ravel()
        if qvel is not None:
            d.qvel[self.index.dof_adr.ravel()] = np.asarray(qvel, float).ravel()
        mujoco.mj_forward(m, d)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) joint positions and velocities at t = 0 (the keyframe's)."""
        m = self.model
        return (m.key_qpos[0][self.index.qpos_adr].copy(),
                m.key_qvel[0][self.index.dof_adr].copy())

    @property
    def t(self) -> float:
        return float(self.data.time)

    @property
    def steps(self) -> int:
        """Physics steps since t = 0."""
        return int(round(self.data.time / self.dt))

    def leader_state(self) -> np.ndarray:
        """True leader / desired state (m, n) at the current time."""
        a = self.native.leader_act
        if a >= 0:
            return self.data.act[a:a + L.LEADER_SIZE].reshape(2, 2).copy()
        return self.reference.output(self.t, None)

    def leader_acceleration(self) -> np.ndarray:
        return self.reference.acceleration(self.t, self.leader_state())

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) joint positions and velocities (copies)."""
        d = self.data
        return (d.qpos[self.index.qpos_adr].copy(), d.qvel[self.index.dof_adr].copy())

    def controller_state(self) -> State:
        """The native law's state (from ``act``), as the numpy law's dict."""
        return self.native.unpack_state(self.data.act[self._act_index])

    def signals(self) -> State:
        """The native law's diagnostic signals of the last control evaluation."""
        s0 = self._ud["signal"]
        k = self.native.n_signals
        rows = self.data.userdata[s0:s0 + self.n * k].reshape(self.n, k)
        return self.native.unpack_signals(rows)

    # -- measurement ------------------------------------------------------------------------
    def observe(self) -> Observation:
        """What the followers measure at the current time (call after ``mj_forward``)."""
        q, qdot = self.joint_state()
        leader = self.leader_state()
        pinning, rows = self._pinning, self._pinned_rows
        if self._schedule is not None:  # the leader links of the interval containing t
            pinning = self._schedule.pinning[self._schedule.index(self.t)]
            rows = np.flatnonzero(pinning > 0)
        masked = np.zeros((self.n,) + leader.shape)  # exactly zero where a_i0 = 0
        masked[rows] = leader
        if not self.joint_observation:
            return Observation(self.t, q, qdot, masked, pinning)
        position, velocity = task_space(self.data.sensordata, self._tip_pos_xz,
                                        self._tip_vel_xz, self._base_xz, self._scale)
        return Observation(self.t, position, velocity, masked, pinning, q=q, qdot=qdot)

    def frame(self) -> StepFrame:
        """Gain, bias, coefficient and ctrl of the follower inputs and the plant force, as the
        plugin evaluated them at the current time (after ``mj_forward``)."""
        d, ud = self.data, self._ud
        ids = self._input_ids
        plant = d.userdata[ud["plant"]:ud["plant"] + 2 * self.n].reshape(self.n, 2).copy()
        return StepFrame(d.userdata[ud["gain"] + ids].copy(), d.userdata[ud["bias"] + ids].copy(),
                         d.userdata[ud["coef"] + ids].copy(), d.ctrl[ids].copy(), plant)

    # -- stepping ---------------------------------------------------------------------------
    def set_input(self, u: np.ndarray) -> None:
        """ctrl = u (N, 2) on the followers' inputs (checked: finite and below MAX_CTRL)."""
        u = np.asarray(u, dtype=float).reshape(self.n, 2)
        if np.count_nonzero(np.abs(u) < MAX_CTRL) != u.size:  # NaN compares False too
            raise input_divergence(u, self.t)
        self.data.ctrl[self._inputs] = u.ravel()

    def advance(self, nstep: int) -> None:
        """``nstep`` physics steps, then the checks and ``mj_forward`` (kinematics, sensors
        and the plugin at the new time)."""
        mujoco.mj_step(self.model, self.data, nstep=nstep)
        self.check()
        mujoco.mj_forward(self.model, self.data)

    def step(self, u: np.ndarray, nstep: int = 1) -> StepFrame:
        """Hold ctrl = u for ``nstep`` physics steps (external mode); the frame applied at
        the start."""
        self.set_input(u)
        mujoco.mj_forward(self.model, self.data)
        frame = self.frame()
        self.advance(nstep)
        return frame

    def check(self) -> None:
        """Raise Divergence on the status word, MuJoCo's bad-* warnings or a non-finite
        state."""
        d = self.data
        status = self._ud["status"]
        if d.userdata[status + L.U_CODE] != 0.0:
            raise self._status_divergence()
        for w in self._warnings:
            if w.number:
                self.check_warnings()
        if not (all_finite(d.qpos) and all_finite(d.qvel) and all_finite(d.act)):
            raise state_divergence(d.qpos, d.qvel, self.index.qpos_adr, self.index.dof_adr,
                                   self.t)
        self._check_range(d.qvel[self.index.dof_adr], MAX_SPEED, "qvel", "speed")
        self._check_range(d.qpos[self.index.qpos_adr], MAX_POSITION, "qpos", "position")

    def _check_range(self, x: np.ndarray, bound: float, quantity: str, what: str) -> None:
        """Divergence when some |x| (N, 2) exceeds its physical bound."""
        peak = np.abs(x)
        if peak.max() > bound:
            i = int(np.argmax(peak.max(axis=1)))
            raise Divergence(f"{what} {peak[i].max():.3g} left its physical range "
                             f"(|{quantity}| <= {bound:g})", t=self.t, agent=i + 1,
                             quantity=quantity)

    def _status_divergence(self) -> Divergence:
        s = self.data.userdata[self._ud["status"]:self._ud["status"] + L.STATUS_WIDTH]
        t, agent, quantity, value = float(s[L.U_TIME]), int(s[L.U_AGENT]), int(
            s[L.U_QUANTITY]), float(s[L.U_VALUE])
        law = self.law
        if hasattr(law, "law_of"):  # a mixed team: the law of the follower that diverged
            law = law.law_of(agent)
        if quantity == L.Q_KAPPA:
            fn = law.nussbaum
            cause = (f"|kappa| = {abs(value):.4g} is beyond kappa_max = {fn.kappa_max:g} of "
                     f"Nussbaum function {fn.name!r} (N(kappa) would overflow)")
            name = "kappa"
        elif quantity == L.Q_J_HAT:
            cause = (f"approximate Jacobian singular: |det Ĵ| = {abs(value):.3g} < "
                     f"singular_tol = {law.gains.singular_tol:g} (Ĵ^+ in (SS2) undefined)")
            name = "J_hat"
        elif quantity == L.Q_CTRL:
            cause = (f"commanded input {value:.4g} is not finite or exceeds {MAX_CTRL:g} "
                     f"(MuJoCo would silently zero it)")
            name = "ctrl"
        elif quantity == L.Q_STATE:
            cause, name = "controller state became non-finite", "state"
        else:
            cause, name = "MuJoCo state became non-finite", "qpos"
        return Divergence(cause, t=t, agent=agent, quantity=name)

    def check_warnings(self) -> None:
        """Raise on any MuJoCo bad-qacc / bad-qvel / bad-qpos / bad-ctrl warning."""
        warnings = self.data.warning
        exc = warning_divergence([w.number for w in warnings], [w.lastinfo for w in warnings],
                                 self.index.dof_adr, self.t)
        if exc is not None:
            raise exc


# ----------------------------------------------------------------------------------------------


@dataclass
class RunResult:
    """A finished run: its trajectory, status ("completed", "diverged", "interrupted"),
    divergence details, and wall-clock cost."""

    scenario: Scenario
    controller: str
    graph: CommGraph
    trajectory: dict[str, np.ndarray]
    status: str = "completed"
    diverged_at: float | None = None
    cause: str | None = None
    agent: int | None = None
    quantity: str | None = None
    wall_time: float = 0.0
    steps: int = 0
    extra: dict = field(default_factory=dict)


class Recorder:
    """Preallocated numpy columns, filled every ``every`` steps (the Trajectory)."""

    def __init__(self, n_steps: int, every: int):
        self.every = every
        self.capacity = n_steps // every + 2
        self.columns: dict[str, np.ndarray] = {}
        self.size = 0

    def record(self, values: dict[str, np.ndarray | float]) -> None:
        k = self.size
        if k >= self.capacity:
            return
        for key, v in values.items():
            col = self.columns.get(key)
            if col is None:
                v = np.asarray(v, dtype=float)
                col = self.columns[key] = np.full((self.capacity,) + v.shape, np.nan)
            col[k] = v
        self.size += 1

    def trajectory(self) -> dict[str, np.ndarray]:
        return {k: v[: self.size].copy() for k, v in self.columns.items()}


def frame_values(obs: Observation, u: np.ndarray, frame: StepFrame, leader: np.ndarray,
                 leader_acc: np.ndarray, state: State, signals: State) -> dict:
    """One recorded frame (the Trajectory's columns, docs/outputs.md)."""
    values = {"t": obs.t, "position": obs.position, "velocity": obs.velocity, "leader": leader,
              "leader_acc": leader_acc, "u": u, "gain": frame.gain, "bias": frame.bias,
              "coefficient": frame.coefficient, "applied": frame.applied,
              "plant_force": frame.plant_force}
    if obs.q is not None:
        values["q"] = obs.q
        values["qdot"] = obs.qdot
    for key, v in state.items():
        values["state/" + key] = v
    for key, v in signals.items():
        values["signal/" + key] = v
    return values


def _check_finite(name: str, arrays: State, t: float) -> None:
    for key, v in arrays.items():
        if not all_finite(v):
            bad = np.argwhere(~np.isfinite(np.asarray(v)))
            agent = int(bad[0][0]) + 1 if np.ndim(v) >= 1 else None
            raise Divergence(f"{name} {key} became non-finite", t=t, agent=agent, quantity=key)


def rollout(scenario: Scenario, controller: Controller | None = None, *, progress: bool = False,
            simulation: Simulation | None = None, callback=None,
            graph: CommGraph | None = None) -> RunResult:
    """Run ``scenario`` for its duration with ``controller`` (default: the scenario's own).

    A controller with a compiled law (``ftf_mj.controllers.compiled``) with ``sim.law =
    "native"`` runs inside MuJoCo; any other is sampled by this loop once per control period.
    Returns a RunResult; divergence and Ctrl-C end the run with that status, never a traceback.
    ``callback(k, values)`` (optional) receives every recorded frame (e.g. a live viewer).
    """
    from ftf_mj.controllers import make_controller

    if simulation is not None:
        sim = simulation
        ctrl = controller if controller is not None else (
            sim.law if sim.law is not None else make_controller(scenario, sim.graph))
        if sim.law is not ctrl and native_law(scenario, ctrl):  # compile the law into MuJoCo
            graph = sim.graph
            sim = None
    else:
        if graph is None:
            graph = build_graph(scenario.graph, scenario.n_followers, scenario.sim.seed)
        ctrl = controller if controller is not None else make_controller(scenario, graph)
        sim = None
    if sim is None:
        try:
            sim = Simulation(scenario, graph, law=ctrl if native_law(scenario, ctrl) else None)
        except Divergence as exc:  # the law's initial state is already out of range
            result = RunResult(scenario, getattr(ctrl, "name", type(ctrl).__name__), graph, {},
                               status="diverged", diverged_at=0.0, cause=exc.cause,
                               agent=exc.agent, quantity=exc.quantity)
            result.extra["final_state"] = {}
            return result
    native = sim.law is not None and ctrl is sim.law
    n_steps = scenario.sim.n_steps
    every = scenario.sim.record_every
    rec = Recorder(n_steps, every)
    result = RunResult(scenario, getattr(ctrl, "name", type(ctrl).__name__), sim.graph, {})
    bar = _progress_bar(scenario, n_steps) if progress else None
    start = time.perf_counter()
    state: State = {}
    k = 0
    try:
        if native:
            k = _run_native(sim, rec, n_steps, every, callback, bar)
            state = sim.controller_state()
        else:
            state, k = _run_sampled(sim, ctrl, rec, n_steps, every, callback, bar)
    except Divergence as exc:
        result.status = "diverged"
        result.diverged_at = exc.t if exc.t is not None else sim.t
        result.cause = exc.cause
        result.agent = exc.agent
        result.quantity = exc.quantity
        if native:
            state = sim.controller_state()
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (ftf_mj.entry.Terminated)
        result.status = "interrupted"
        result.cause = f"{exc.args[0] if exc.args else 'interrupted by the user'} at t = " \
                       f"{sim.t:.3f} s"
    finally:
        if bar is not None:
            bar.close()
    result.wall_time = time.perf_counter() - start
    result.steps = int(round(sim.t / sim.dt))
    result.trajectory = rec.trajectory()
    result.extra["final_state"] = {k2: np.asarray(v).copy() for k2, v in state.items()}
    if sim.graph.schedule is not None:  # communication faults: Assumption 4 per interval
        result.extra["assumption4"] = sim.graph.schedule.report()
    return result


_ESTIMATOR_KEYS = frozenset(key for key, _ in L.ESTIMATOR_STATE)


def _dropped_keys(sim: Simulation, ctrl) -> frozenset[str] | None:
    """The state keys a frame of ``ctrl``'s run leaves out: the estimator's of a compiled law
    that carries them unread (``NativeLaw.reads_estimate``), else none (None)."""
    law = native_law_of(sim.domain, ctrl)
    return None if law is None or law.reads_estimate else _ESTIMATOR_KEYS


def _record(sim: Simulation, rec: Recorder, state: State, signals: State, callback, k: int,
            drop: frozenset[str] | None = None) -> None:
    obs = sim.observe()
    u = sim.data.ctrl[sim.index.actuator_ids]  # (N, 2), follower-major
    if drop:
        state = {key: v for key, v in state.items() if key not in drop}
    values = frame_values(obs, u, sim.frame(), sim.leader_state(), sim.leader_acceleration(),
                          state, signals)
    rec.record(values)
    if callback is not None:
        callback(k, values)


def _run_native(sim: Simulation, rec: Recorder, n_steps: int, every: int, callback, bar) -> int:
    """The compiled closed loop: ``mj_step`` in chunks of ``every`` steps, a frame between."""
    k = 0
    sim.check()
    drop = _dropped_keys(sim, sim.law)
    while k < n_steps:
        if STOP.is_set():
            raise KeyboardInterrupt
        _record(sim, rec, sim.controller_state(), sim.signals(), callback, k, drop)
        nstep = min(every, n_steps - k)
        sim.advance(nstep)
        k += nstep
        if bar is not None:
            bar.update(nstep)
    return k


def _run_sampled(sim: Simulation, ctrl: Controller, rec: Recorder, n_steps: int, every: int,
                 callback, bar) -> tuple[State, int]:
    """A Python controller sampled once per control period, its states by explicit Euler."""
    per = sim.scenario.sim.steps_per_control
    obs = sim.observe()
    state: State = {}
    drop = _dropped_keys(sim, ctrl)
    try:
        state = ctrl.initial_state(obs)
    except Divergence as exc:
        raise exc.at(0.0) from None
    k = 0
    while k < n_steps:
        if STOP.is_set():
            raise KeyboardInterrupt
        t = sim.t
        try:
            u, dstate, signals = ctrl(obs, state)
        except Divergence as exc:
            raise exc.at(t) from None
        sim.set_input(u)
        nstep = min(per, n_steps - k)
        if k % every == 0 or (k // every) != ((k + nstep - 1) // every):
            mujoco.mj_forward(sim.model, sim.data)  # gains and plant terms at t, with this u
            _record(sim, rec, state, signals, callback, k, drop)
        sim.advance(nstep)
        for key, dv in dstate.items():
            state[key] = state[key] + (nstep * sim.dt) * dv
        _check_finite("controller state", state, sim.t)
        k += nstep
        obs = sim.observe()
        if bar is not None:
            bar.update(nstep)
    return state, k


def _progress_bar(scenario: Scenario, n_steps: int):
    if not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=n_steps, desc=f"{scenario.name} ({scenario.sim.duration:g} s sim)",
                unit="step", unit_scale=True, leave=False, file=sys.stderr)


__all__ = ["MAX_CTRL", "RunResult", "Simulation", "StepFrame", "all_finite", "build_model",
           "build_spec", "input_divergence", "inputs_ok", "native_law", "rollout",
           "state_divergence", "task_space", "warning_divergence"]
