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
  consensus baselines, a user's own): sampled once per control period (``Sampled``, the loop
  the envs' ``ControllerPolicy`` shares). At a sample: ``obs = sim.observe()``;
  ``u, dstate, signals = controller(obs, state)``; ``ctrl = u`` (held);
  ``mj_step(nstep=steps_per_control)``; ``state = integrate(state, dstate, period)``
  (explicit Euler, the one copy of it).

``Simulation`` owns input (``set_input``), advance (``advance``: ``nstep`` ``mj_step`` s, the
checks, ``mj_forward``, compiled: ``ftf_mj.native.envstep``) and the checks; the envs step K
simulations with the same compiled advance, followed by their task's readouts, in one native
call (``ftf_mj.envs.core``).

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
from ftf_mj.native import envstep as S
from ftf_mj.native import layout as L
from ftf_mj.native.layout import MAX_CTRL
from ftf_mj.native.scene import arm_reset, compile_scene
from ftf_mj.reference import make_reference
from ftf_mj.sim.checks import (
    BAD_WARNINGS,
    MAX_POSITION,
    MAX_SPEED,
    all_finite,
    input_divergence,
    inputs_ok,
    state_divergence,
    warning_divergence,
)
from ftf_mj.sim.sampled import Sampled, integrate

#: Set to stop every rollout running in this process at its next frame, as Ctrl-C does (threads
#: do not receive signals: ``ftf_mj.sim.batch`` sets it when the main thread is interrupted).
STOP = threading.Event()


def build_model(scenario: Scenario) -> mujoco.MjModel:
    """Compile the scenario's scene (one MjModel per simulation: faults write into it)."""
    return build_spec(scenario).compile()


def build_spec(scenario: Scenario) -> mujoco.MjSpec:
    """The scenario's plain scene (its domain's builder), before the native parts."""
    return domain_of(scenario).build_spec(scenario)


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
    MuJoCo (None: ctrl is written from outside, by ``step``); ``estimate``: the env's own
    distributed estimator integrated inside the physics too (``ftf_mj.native.estimate``).

    ``reset()`` restores the keyframe ``initial`` (plant, leader and controller states at
    t = 0); ``observe()`` and ``step(u)`` serve Python controllers and the envs.
    """

    def __init__(self, scenario: Scenario, graph: CommGraph | None = None, law=None,
                 estimate: bool = False):
        self.scenario = scenario
        self.graph = graph if graph is not None else build_graph(
            scenario.graph, scenario.n_followers, scenario.sim.seed)
        mode = "external" if law is None else scenario.sim.control
        self.law = law
        self.spec = spec = build_spec(scenario)  # with the native parts, for scene_xml
        self.model, self.native, self.index = compile_scene(scenario, self.graph, spec, mode, law,
                                                            estimate)
        self.data = mujoco.MjData(self.model)
        self.n = scenario.n_followers
        self.dt = scenario.sim.dt
        self.domain = domain_of(scenario)
        self.reference = make_reference(scenario.reference)
        self._pinning = self.graph.pinning.copy()
        self._pinned_rows = np.flatnonzero(self._pinning > 0)
        self._schedule = self.graph.schedule  # communication faults: a_i0(t) per interval
        m, d = self.model, self.data
        # where the followers' outputs are read (the domain says: joints, or tip sensors)
        self.outputs = self.domain.output_map(m, scenario, self.index)
        self._position_from = getattr(d, self.outputs.position)
        self._velocity_from = getattr(d, self.outputs.velocity)
        self._ud = self.native.userdata
        self._inputs = self.native.inputs.ravel()  # ctrl index of u.ravel()
        self._input_ids = np.sort(self._inputs)  # actuator ids 0..2N-1 in ctrl order
        self._warnings = [d.warning[code] for code in BAD_WARNINGS]
        # (N, S) gather index of the law's states in act
        self._act_index = self.native.act_adr[:, None] + np.arange(self.native.state_size)
        self._fns = S.functions()
        self._tables = self.step_tables()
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
        out = self.outputs  # y = (x - origin) scale, y' = x' scale (``Domain.outputs``)
        position = (self._position_from[out.position_adr] - out.origin) * out.scale
        velocity = self._velocity_from[out.velocity_adr] * out.scale
        if not self.domain.joint_observation:  # the output is the joints: no separate q
            return Observation(self.t, position, velocity, masked, pinning)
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
        and the plugin at the new time): one native call (``ftf_mj.native.envstep.advance``,
        what the envs run for K simulations); a failed check is named by ``check``."""
        I, F = self._tables
        if S.advance(I, F, nstep, self._fns) != S.OK:
            self.check()
            raise Divergence("the simulation diverged", t=self.t)  # pragma: no cover

    def step_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """The simulation's rows of the compiled step (``ftf_mj.native.envstep.tables``)."""
        return S.tables(self.model, self.data, self.native, self.index, self.outputs,
                        self.graph, self.scenario, self.law is not None,
                        (MAX_SPEED, MAX_POSITION), self.domain.offsets(self.scenario))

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
    """A Python controller sampled once per control period (``Sampled``)."""
    per = sim.scenario.sim.steps_per_control
    obs = sim.observe()
    sampled = Sampled(ctrl)
    drop = _dropped_keys(sim, ctrl)
    try:
        sampled.start(obs)
    except Divergence as exc:
        raise exc.at(0.0) from None
    k = 0
    while k < n_steps:
        if STOP.is_set():
            raise KeyboardInterrupt
        t = sim.t
        try:
            u = sampled(obs)
        except Divergence as exc:
            raise exc.at(t) from None
        sim.set_input(u)
        nstep = min(per, n_steps - k)
        if k % every == 0 or (k // every) != ((k + nstep - 1) // every):
            mujoco.mj_forward(sim.model, sim.data)  # gains and plant terms at t, with this u
            _record(sim, rec, sampled.state, sampled.signals, callback, k, drop)
        sim.advance(nstep)
        sampled.advance(nstep * sim.dt)
        _check_finite("controller state", sampled.state, sim.t)
        k += nstep
        obs = sim.observe()
        if bar is not None:
            bar.update(nstep)
    return sampled.state, k


def _progress_bar(scenario: Scenario, n_steps: int):
    if not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=n_steps, desc=f"{scenario.name} ({scenario.sim.duration:g} s sim)",
                unit="step", unit_scale=True, leave=False, file=sys.stderr)


__all__ = ["MAX_CTRL", "MAX_POSITION", "MAX_SPEED", "RunResult", "Sampled", "Simulation",
           "StepFrame", "all_finite", "build_model", "build_spec", "input_divergence",
           "inputs_ok", "integrate", "native_law", "rollout", "state_divergence",
           "warning_divergence"]
