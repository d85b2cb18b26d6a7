"""The one simulation loop: faults, plant terms and a controller around ``mujoco.mj_step``.

``Simulation`` holds one scenario's world (MjModel/MjData, names, fault injector, plant terms,
reference); ``rollout`` drives it with a controller. The Gymnasium/PettingZoo/dm_env faces and
the batch runner call the same ``Simulation.observe``/``Simulation.step``; nothing else steps
the plant.

Order of one control period at time t (dm_control ``Environment.step`` style):

1. ``obs = sim.observe()``: measured follower states at t, the leader/desired state at t masked
   by the pinning gains (row i is zero unless a_i0 > 0);
2. ``u, dstate, signals = controller(obs, state)`` (``rollout`` only), checked finite;
3. ``sim.step(u)``:
   a. faults: g(x, t), phi(t), psi(t) -> ``actuator_gainprm[:, 0] = g phi``,
      ``actuator_biasprm[:, 0] = g psi``;
   b. ``ctrl = u``; ``qfrc_applied`` = the paper's plant terms at (t, x) (overwritten);
   c. ``mj_step`` (MuJoCo integrator, inputs held over the step);
   d. divergence checks (non-finite state, |ctrl| too large, MuJoCo bad-* warnings);
   e. the reference advances to t + dt;
4. record (t, obs, u, applied force, state, signals) every ``record_every`` steps;
5. ``state += dt * dstate`` (explicit Euler), t += dt.

Divergence is never silent: MuJoCo's auto-reset is disabled in the scene, and any check that
fails raises ``Divergence`` naming time, agent and quantity; ``rollout`` turns it into the run's
status and keeps the trajectory up to that time.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ftf_mj.config import Scenario
from ftf_mj.controllers.base import Controller, Observation, State
from ftf_mj.errors import Divergence
from ftf_mj.faults import FaultInjector
from ftf_mj.graph import CommGraph, build_graph
from ftf_mj.reference import make_reference
from ftf_mj.sim.scene import agents_spec, index_scene, manipulators_spec

MAX_CTRL = 1e10  # MuJoCo's mjMAXVAL: larger ctrl is silently zeroed (mjWARN_BADCTRL)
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
    sim = scenario.sim
    if scenario.kind == "manipulators":
        ref = scenario.reference
        return manipulators_spec(scenario.arms, dt=sim.dt, integrator=sim.integrator,
                                 scale=scenario.plant.scale, circle_center=ref.center,
                                 circle_radius=ref.radius)
    return agents_spec(scenario.n_followers, dt=sim.dt, integrator=sim.integrator)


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


def _selector(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is one ascending run (basic indexing is cheaper)."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


@dataclass
class StepFrame:
    """What one ``Simulation.step`` applied: per-actuator gain, bias, coefficient g and ctrl,
    and the plant term (N, 2) written to qfrc_applied; ``applied`` = g phi u + g psi."""

    gain: np.ndarray
    bias: np.ndarray
    coefficient: np.ndarray
    ctrl: np.ndarray
    plant_force: np.ndarray

    @property
    def applied(self) -> np.ndarray:
        """The actuator force g phi ctrl + g psi (MuJoCo's affine actuator)."""
        return self.gain * self.ctrl + self.bias


class Simulation:
    """One scenario's world. ``reset()`` then alternate ``observe()`` and ``step(u)``."""

    def __init__(self, scenario: Scenario, graph: CommGraph | None = None):
        self.scenario = scenario
        self.graph = graph if graph is not None else build_graph(
            scenario.graph, scenario.n_followers, scenario.sim.seed)
        self.model = build_model(scenario)
        self.data = mujoco.MjData(self.model)
        n = scenario.n_followers
        self.index = index_scene(self.model, scenario.kind, n)
        self.injector = FaultInjector(list(self.index.actuator_names),
                                      self.index.agent_of_actuator, self.index.dim_of_actuator,
                                      scenario.faults)
        self.reference = make_reference(scenario.reference)
        self.n = n
        self.dt = scenario.sim.dt
        self.is_arms = scenario.kind == "manipulators"
        self._cache_views()
        self._pinning = self.graph.pinning.copy()
        self._pinned_rows = np.flatnonzero(self._pinning > 0)
        if self.is_arms:  # sensor addresses of each arm's tip position / velocity, x and z
            m = self.model
            self._tip_pos_xz = np.array([m.sensor(f"arm{i}/tip_pos").adr[0] + np.array([0, 2])
                                         for i in range(1, n + 1)])
            self._tip_vel_xz = np.array([m.sensor(f"arm{i}/tip_vel").adr[0] + np.array([0, 2])
                                         for i in range(1, n + 1)])
            self._base_xz = self.index.base[:, (0, 2)].copy()
            self._scale = np.asarray(scenario.plant.scale, dtype=float)
        self.reset()

    def _cache_views(self) -> None:
        """Views into model/data and index arrays, looked up once (platform notes §1c)."""
        m, d, idx = self.model, self.data, self.index
        self._gain = m.actuator_gainprm[:, 0]
        self._bias = m.actuator_biasprm[:, 0]
        self._nominal_gain = self._gain.copy()
        self._nominal_bias = self._bias.copy()
        self._qpos, self._qvel = d.qpos, d.qvel
        self._ctrl, self._qfrc_applied = d.ctrl, d.qfrc_applied
        self._qpos_idx = idx.qpos_adr.ravel()
        self._dof_idx = idx.dof_adr.ravel()
        self._qpos_sel, self._dof_sel = _selector(self._qpos_idx), _selector(self._dof_idx)
        # ctrl[actuator_ids[i, k]] = u[i, k]: ctrl = u.ravel()[ctrl_order]
        self._ctrl_order = np.argsort(idx.actuator_ids.ravel())
        # the followers' dofs are all of qfrc_applied: no need to zero it first
        self._all_dofs = np.array_equal(np.sort(self._dof_idx), np.arange(m.nv))
        self._warnings = [d.warning[code] for code in _BAD_WARNINGS]

    # -- state ------------------------------------------------------------------------------
    def reset(self, qpos: np.ndarray | None = None, qvel: np.ndarray | None = None) -> None:
        """Nominal model (gain 1, bias 0), initial state of the scenario, t = 0."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._gain[:] = self._nominal_gain
        self._bias[:] = self._nominal_bias
        q0, v0 = self.initial_state() if qpos is None else (qpos, qvel)
        d.qpos[self._qpos_idx] = np.asarray(q0, dtype=float).ravel()
        d.qvel[self._dof_idx] = np.asarray(v0, dtype=float).ravel()
        self.t = 0.0
        self.reference_state = self.reference.initial_state()
        self.steps = 0
        mujoco.mj_forward(m, d)
        self.update_markers()

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) joint positions and velocities at t = 0 from the scenario."""
        from ftf_mj.scenarios import initial_joint_state  # the scenario owns the IK defaults

        return initial_joint_state(self.scenario)

    def leader_state(self) -> np.ndarray:
        """True leader / desired state (m, n) at the current time."""
        return self.reference.output(self.t, self.reference_state)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) joint positions and velocities (copies)."""
        return (self._qpos[self._qpos_sel].reshape(self.n, 2).copy(),
                self._qvel[self._dof_sel].reshape(self.n, 2).copy())

    # -- measurement ------------------------------------------------------------------------
    def observe(self) -> Observation:
        q, qdot = self.joint_state()
        leader = self.leader_state()
        masked = np.zeros((self.n,) + leader.shape)  # exactly zero where a_i0 = 0
        masked[self._pinned_rows] = leader
        if not self.is_arms:
            return Observation(self.t, q, qdot, masked, self._pinning)
        position, velocity = self.task_space(q, qdot)
        return Observation(self.t, position, velocity, masked, self._pinning, q=q, qdot=qdot)

    def task_space(self, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measured task-space x_i = (v1, v2) * (tip - base) in the arm's (x, z) plane, and its
        velocity, from the tip sensors (``mj_forward`` after each step keeps them current)."""
        return task_space(self.data.sensordata, self._tip_pos_xz, self._tip_vel_xz,
                          self._base_xz, self._scale)

    # -- one step ---------------------------------------------------------------------------
    def step(self, u: np.ndarray, *, markers: bool = True) -> StepFrame:
        """Apply faults + plant terms, write ctrl = u (N, 2), advance MuJoCo by one dt.

        ``markers=False`` leaves the mocap markers of the leader / desired points (visual only)
        where they are; ``update_markers()`` brings them up to date.
        """
        m, d, t = self.model, self.data, self.t
        u = np.asarray(u, dtype=float).reshape(self.n, 2)
        if np.count_nonzero(np.abs(u) < MAX_CTRL) != u.size:  # NaN compares False too
            raise input_divergence(u, t)
        q = self._qpos[self._qpos_sel].reshape(self.n, 2)  # views, read before mj_step only
        qdot = self._qvel[self._dof_sel].reshape(self.n, 2)
        gain, bias, g = self.injector.evaluate(t, q, qdot)  # g(x, t) at the step's start
        self._gain[:] = gain
        self._bias[:] = bias
        ctrl = u.ravel()[self._ctrl_order]
        self._ctrl[:] = ctrl
        plant = self.scenario.plant.force(t, q, qdot)
        if not self._all_dofs:
            self._qfrc_applied[:] = 0.0
        self._qfrc_applied[self._dof_sel] = plant.ravel()
        mujoco.mj_step(m, d)
        self.steps += 1
        for w in self._warnings:  # cached live views: ~0.1 us each
            if w.number:
                self.check_warnings()
        qpos, qvel = self._qpos, self._qvel
        if (np.count_nonzero(np.isfinite(qvel)) != qvel.size  # all_finite(), inlined
                or np.count_nonzero(np.isfinite(qpos)) != qpos.size):
            raise state_divergence(self._qpos, self._qvel, self.index.qpos_adr,
                                   self.index.dof_adr, t + self.dt)
        self.reference_state = self.reference.step(t, self.reference_state, self.dt)
        self.t = self.steps * self.dt
        if self.is_arms:
            mujoco.mj_forward(m, d)  # site kinematics of the new state for observe()
        if markers:
            self.update_markers()
        return StepFrame(gain, bias, g, ctrl, plant)

    def check_warnings(self) -> None:
        """Raise on any MuJoCo bad-qacc / bad-qvel / bad-qpos / bad-ctrl warning."""
        warnings = self.data.warning
        exc = warning_divergence([w.number for w in warnings], [w.lastinfo for w in warnings],
                                 self.index.dof_adr, self.t)
        if exc is not None:
            raise exc

    def update_markers(self) -> None:
        """Move the mocap markers of the leader / desired points to the current time."""
        d = self.data
        leader = self.leader_state()[0]
        if self.is_arms:
            p = leader / self._scale
            d.mocap_pos[self.index.mocap] = self.index.base + np.array([p[0], 0.0, p[1]])
        else:
            d.mocap_pos[self.index.mocap[0]] = [leader[0], leader[1], 0.0]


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
            simulation: Simulation | None = None, callback=None) -> RunResult:
    """Run ``scenario`` for its duration with ``controller`` (default: the scenario's own).

    Returns a RunResult; divergence and Ctrl-C end the run with that status, never a traceback.
    ``callback(k, values)`` (optional) receives every recorded frame (e.g. a live viewer).
    """
    from ftf_mj.controllers import make_controller

    sim = simulation if simulation is not None else Simulation(scenario)
    ctrl = controller if controller is not None else make_controller(scenario, sim.graph)
    n_steps = scenario.sim.n_steps
    every = scenario.sim.record_every
    dt = scenario.sim.dt
    rec = Recorder(n_steps, every)
    result = RunResult(scenario, getattr(ctrl, "name", type(ctrl).__name__), sim.graph, {})
    bar = _progress_bar(scenario, n_steps) if progress else None
    start = time.perf_counter()
    obs = sim.observe()
    state: State = {}
    try:
        try:
            state = ctrl.initial_state(obs)
        except Divergence as exc:
            raise exc.at(0.0) from None
        for k in range(n_steps):
            t = sim.t
            try:
                u, dstate, signals = ctrl(obs, state)
            except Divergence as exc:
                raise exc.at(t) from None
            record = k % every == 0
            if record:
                leader = sim.leader_state()
                acc = sim.reference.acceleration(t, sim.reference_state)
            frame = sim.step(u, markers=record)  # markers are visual: at the recording rate
            if record:
                values = frame_values(obs, u, frame, leader, acc, state, signals)
                rec.record(values)
                if callback is not None:
                    callback(k, values)
            for key, dv in dstate.items():
                state[key] = state[key] + dt * dv
            if k % 100 == 0:
                _check_finite("controller state", state, sim.t)
            obs = sim.observe()
            if bar is not None and k % 2000 == 0:
                bar.update(min(2000, n_steps - k))
        _check_finite("controller state", state, sim.t)
        sim.check_warnings()
    except Divergence as exc:
        result.status = "diverged"
        result.diverged_at = exc.t if exc.t is not None else sim.t
        result.cause = exc.cause
        result.agent = exc.agent
        result.quantity = exc.quantity
    except KeyboardInterrupt:
        result.status = "interrupted"
        result.cause = f"interrupted by the user at t = {sim.t:.3f} s"
    finally:
        sim.update_markers()
        if bar is not None:
            bar.close()
    result.wall_time = time.perf_counter() - start
    result.steps = sim.steps
    result.trajectory = rec.trajectory()
    result.extra["final_state"] = {k2: np.asarray(v).copy() for k2, v in state.items()}
    return result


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
           "build_spec", "input_divergence", "inputs_ok", "rollout", "state_divergence",
           "task_space", "warning_divergence"]
