"""Batched closed loop: B scenarios stepped together with ``mujoco.batch.Batch`` (issue #7).

``batch_rollout(scenarios)`` returns one ``RunResult`` per scenario, equal member by member to
``rollout(scenario)`` (``tests/test_batch.py`` checks the trajectories with ``==``, divergent
members included). The Python cost of the faults, the plant terms, the estimator and the
controller is paid once per batched step on (B, N, ...) arrays instead of once per simulation;
MuJoCo's closed-loop ``Batch`` steps the B plants (platform notes §5), each with its own fault
gain/bias through ``batch.expand("actuator_gainprm")`` / ``expand("actuator_biasprm")``.

One batched control period runs the order of ``ftf_mj/sim/loop.py`` (its docstring) for every
active member: observe -> controller -> input check -> faults -> ctrl and plant terms ->
``mj_step`` -> warnings and state checks -> reference -> record -> Euler update -> state check
(every 100 steps). A member that diverges is stopped and masked (``batch.step(ids=...)`` no
longer steps it) with the status, time, agent, quantity and message the serial loop reports;
the others go on. The initial controller states are computed member by member by each
member's own controller (as ``rollout`` does), then stacked.

What may differ between members
-------------------------------
=====================  ===================================================================
must be equal          ``kind``, number of followers, ``sim.dt``, ``sim.integrator``,
(one MjModel)          ``sim.record_every``; for arms also ``arms``, ``plant.scale`` and the
                       circle (``reference``), which are compiled into the scene
per member             ``sim.seed``, ``sim.duration`` (a member stops at its own end),
                       ``graph``, ``faults`` (any FaultSpec list and coefficient),
                       ``initial`` (initial state), ``plant`` and ``reference`` (agents)
per controller group   ``controller``, ``estimator``, ``gains``, ``initial``, ``plant``,
                       ``reference``: members equal in everything but the per-member fields
                       (seed, duration, graph, faults) share one vectorised controller;
                       different values make separate groups inside the same physics batch
=====================  ===================================================================

Graphs: ``LeaderEstimator`` takes graph arrays with leading axes. A controller group whose
members have different graphs is built with a ``GraphStack`` of them ((G, N, N) adjacency,
(G, N) pinning), which the estimator's ``A @ x`` and broadcasting then handle per member; a
controller without a ``LeaderEstimator`` is split into one group per graph instead.

Exactness: elementwise numpy arithmetic gives the same bits on (N, ...) and (B, N, ...)
arrays, and ``Batch`` is bit-identical to ``mj_step`` per simulation. The fault profiles are
``ftf_mj.faults.BatchFaults``, of which the serial ``FaultInjector.evaluate`` is the B = 1
case; the input, warning and state checks, and the arm tips' task space, are the functions of
``ftf_mj.sim.loop`` that ``Simulation.step`` / ``observe`` use.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco.batch import Batch, SimulationError

from ftf_mj.config import Scenario, to_dict
from ftf_mj.controllers.base import Observation, State
from ftf_mj.controllers.estimator import LeaderEstimator
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.faults import BatchFaults, FaultInjector
from ftf_mj.graph import CommGraph, build_graph
from ftf_mj.reference import make_reference
from ftf_mj.sim.loop import (
    _BAD_WARNINGS,
    RunResult,
    StepFrame,
    _check_finite,
    build_model,
    input_divergence,
    inputs_ok,
    state_divergence,
    task_space,
    warning_divergence,
)
from ftf_mj.sim.scene import index_scene

#: Fields every member of one batch shares (they are compiled into the one MjModel).
SCENE_FIELDS = ("kind", "n_followers", "sim.dt", "sim.integrator", "sim.record_every")
SCENE_FIELDS_ARMS = ("arms", "plant.scale", "reference")
#: Fields the batch handles per member; everything else must match within a controller group.
PER_MEMBER_FIELDS = ("name", "description", "graph", "sim.seed", "sim.duration", "faults")


def _get(scenario: Scenario, dotted: str):
    obj = scenario
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def scene_key(scenario: Scenario) -> tuple:
    """What must be equal for two scenarios to share one ``mujoco.batch.Batch``."""
    fields = SCENE_FIELDS + (SCENE_FIELDS_ARMS if scenario.kind == "manipulators" else ())
    return tuple((name, _get(scenario, name)) for name in fields)


def controller_key(scenario: Scenario) -> str:
    """Members with equal keys share one vectorised controller (all fields but the
    per-member ones)."""
    cfg = to_dict(scenario)
    for dotted in PER_MEMBER_FIELDS:
        head, _, rest = dotted.partition(".")
        if rest:
            cfg[head] = {k: v for k, v in cfg[head].items() if k != rest}
        else:
            cfg.pop(head, None)
    return json.dumps(cfg, sort_keys=True, default=str)


def check_batchable(scenarios: Sequence[Scenario]) -> None:
    """ConfigError naming the first field in which a member differs from member 0."""
    if not scenarios:
        raise ConfigError("a batch needs at least one scenario")
    ref = scene_key(scenarios[0])
    for b, sc in enumerate(scenarios[1:], start=1):
        if sc.kind != scenarios[0].kind:
            raise ConfigError(f"batch member {b} differs from member 0 in kind ({sc.kind!r} "
                              f"vs {scenarios[0].kind!r}): a batch shares one scene")
        for (name, v0), (_, vb) in zip(ref, scene_key(sc)):
            if v0 != vb:
                raise ConfigError(f"batch member {b} differs from member 0 in {name} ({vb!r} vs "
                                  f"{v0!r}): members of a batch share one MjModel; run them "
                                  f"in separate batches (ftf_mj.campaign groups them for you)")


# -- graphs ------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class GraphStack:
    """G graphs of N followers stacked on a leading axis (what ``LeaderEstimator`` reads)."""

    graphs: tuple[CommGraph, ...]

    @property
    def n_followers(self) -> int:
        return self.graphs[0].n_followers

    @property
    def adjacency(self) -> np.ndarray:
        return np.stack([g.adjacency for g in self.graphs])

    @property
    def pinning(self) -> np.ndarray:
        return np.stack([g.pinning for g in self.graphs])


def _same_graph(a: CommGraph, b: CommGraph) -> bool:
    return a is b or (np.array_equal(a.adjacency, b.adjacency)
                      and np.array_equal(a.pinning, b.pinning))


def _estimators(controller) -> list[LeaderEstimator]:
    return [v for v in vars(controller).values() if isinstance(v, LeaderEstimator)]


def graph_stackable(controller) -> bool:
    """Whether ``controller``'s law can be built with a ``GraphStack`` (per-member graphs):
    its graph enters through ``LeaderEstimator``s, which take stacked graph arrays (true of
    the registered laws; ``tests/test_batch.py`` checks the result against the serial loop)."""
    return bool(_estimators(controller))


# -- the batched world -------------------------------------------------------------------------


#: What one batched step applied: ``StepFrame`` with (B, ...) arrays.
BatchStepFrame = StepFrame


class _Reference:
    """One reference (leader / circle) shared by the members listed in ``members``."""

    def __init__(self, config, members: np.ndarray):
        self.reference = make_reference(config)
        self.members = members
        self.state = self.reference.initial_state()


class BatchSimulation:
    """B scenarios in one ``mujoco.batch.Batch``; ``observe()`` / ``step(u, ids)`` as
    ``Simulation``'s, with a leading member axis. Members stopped by the caller are simply
    left out of ``ids``."""

    def __init__(self, scenarios: Sequence[Scenario], graphs: Sequence[CommGraph] | None = None,
                 *, nthread: int = 1):
        scenarios = list(scenarios)
        check_batchable(scenarios)
        first = scenarios[0]
        self.scenarios = scenarios
        self.nsim = len(scenarios)
        self.n = first.n_followers
        self.dt = first.sim.dt
        self.is_arms = first.kind == "manipulators"
        self.graphs = list(graphs) if graphs is not None else [
            build_graph(sc.graph, sc.n_followers, sc.sim.seed) for sc in scenarios]
        if len(self.graphs) != self.nsim:
            raise ConfigError(f"{len(self.graphs)} graphs for {self.nsim} scenarios")
        self.model = build_model(first)
        self.index = index_scene(self.model, first.kind, self.n)
        self.batch = Batch(self.model, self.nsim, nthread=nthread)
        bt = self.batch
        idx = self.index
        self.faults = BatchFaults([
            FaultInjector(list(idx.actuator_names), idx.agent_of_actuator, idx.dim_of_actuator,
                          sc.faults) for sc in scenarios])
        self.pinning = np.stack([g.pinning for g in self.graphs])
        self._pinned = (self.pinning > 0)[:, :, None, None]
        # plant terms and references, one call per distinct config (vectorised over members)
        self._plants = self._groups(lambda sc: sc.plant)
        self._references = [_Reference(cfg, m) for cfg, m in
                            self._groups(lambda sc: sc.reference)]
        self._one_plant = len(self._plants) == 1
        self._one_reference = len(self._references) == 1
        # live views (state fields) and expanded model fields, bound once (platform notes §5)
        self.qpos = bt.bind("qpos")
        self.qvel = bt.bind("qvel")
        self.ctrl = bt.bind("ctrl")
        self.qfrc_applied = bt.bind("qfrc_applied")
        self.mocap_pos = bt.bind("mocap_pos")
        self.gainprm = bt.expand("actuator_gainprm")
        self.biasprm = bt.expand("actuator_biasprm")
        self._nominal_gain = self.model.actuator_gainprm[:, 0].copy()
        self._nominal_bias = self.model.actuator_biasprm[:, 0].copy()
        self._qpos_idx = idx.qpos_adr.ravel()
        self._dof_idx = idx.dof_adr.ravel()
        self._act_idx = idx.actuator_ids.ravel()
        self._bad_codes = np.array(list(_BAD_WARNINGS))
        self._leader = None
        self._stage = int(mujoco.mjtStage.mjSTAGE_NONE)
        if self.is_arms:
            # tip sensors of the new state for observe(), as the serial mj_forward after
            # mj_step (framepos / framelinvel: the velocity stage suffices)
            self._stage = int(mujoco.mjtStage.mjSTAGE_VEL)
            self.sensordata = bt.bind("sensordata")
            self._scale = np.asarray(first.plant.scale, dtype=float)
            m = self.model
            self._tip_pos_xz = np.array([m.sensor(f"arm{i}/tip_pos").adr[0] + np.array([0, 2])
                                         for i in range(1, self.n + 1)])
            self._tip_vel_xz = np.array([m.sensor(f"arm{i}/tip_vel").adr[0] + np.array([0, 2])
                                         for i in range(1, self.n + 1)])
            self._base_xz = idx.base[:, (0, 2)].copy()
        self.reset()

    def _groups(self, key_of) -> list[tuple[object, np.ndarray]]:
        groups: dict[str, tuple[object, list[int]]] = {}
        for b, sc in enumerate(self.scenarios):
            value = key_of(sc)
            key = json.dumps(to_dict(value), sort_keys=True, default=str)
            groups.setdefault(key, (value, []))[1].append(b)
        return [(value, np.asarray(m)) for value, m in groups.values()]

    # -- state ------------------------------------------------------------------------------
    def reset(self) -> None:
        """Nominal model, every member's initial state, t = 0 (``Simulation.reset``)."""
        from ftf_mj.scenarios import initial_joint_state

        bt = self.batch
        bt.reset(stage=int(mujoco.mjtStage.mjSTAGE_NONE))
        self.gainprm[:, :, 0] = self._nominal_gain
        self.biasprm[:, :, 0] = self._nominal_bias
        for b, sc in enumerate(self.scenarios):
            q0, v0 = initial_joint_state(sc)
            self.qpos[b, self._qpos_idx] = np.asarray(q0, dtype=float).ravel()
            self.qvel[b, self._dof_idx] = np.asarray(v0, dtype=float).ravel()
        self.t = 0.0
        self.steps = np.zeros(self.nsim, dtype=int)
        for ref in self._references:
            ref.state = ref.reference.initial_state()
        self._leader = None
        self.update_markers()
        bt.forward()

    def leader_state(self) -> np.ndarray:
        """(B, m, n) true leader / desired state of every member at the current time."""
        if self._leader is None:
            self._leader = self._leader_state()
        return self._leader

    def _leader_state(self) -> np.ndarray:
        if self._one_reference:
            ref = self._references[0]
            out = ref.reference.output(self.t, ref.state)
            return np.broadcast_to(out, (self.nsim,) + out.shape)
        outs = [(r.members, r.reference.output(self.t, r.state)) for r in self._references]
        leader = np.empty((self.nsim,) + outs[0][1].shape)
        for members, out in outs:
            leader[members] = out
        return leader

    def leader_acceleration(self) -> np.ndarray:
        """(B, n) the reference's acceleration at the current time (recorded as leader_acc)."""
        outs = [(r.members, r.reference.acceleration(self.t, r.state)) for r in self._references]
        if self._one_reference:
            return np.broadcast_to(outs[0][1], (self.nsim,) + outs[0][1].shape)
        acc = np.empty((self.nsim,) + outs[0][1].shape)
        for members, out in outs:
            acc[members] = out
        return acc

    # -- measurement ------------------------------------------------------------------------
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        q = self.qpos[:, self._qpos_idx].reshape(self.nsim, self.n, 2)
        qdot = self.qvel[:, self._dof_idx].reshape(self.nsim, self.n, 2)
        return q, qdot

    def observe(self) -> Observation:
        """(B, N, ...) observation of every member (``Simulation.observe``)."""
        q, qdot = self.joint_state()
        leader = self.leader_state()
        masked = np.where(self._pinned, leader[:, None], 0.0)
        if not self.is_arms:
            return Observation(self.t, q, qdot, masked, self.pinning)
        position, velocity = self.task_space()
        return Observation(self.t, position, velocity, masked, self.pinning, q=q, qdot=qdot)

    def task_space(self) -> tuple[np.ndarray, np.ndarray]:
        """(B, N, 2) task-space position and velocity from the tip sensors
        (``ftf_mj.sim.loop.task_space``, as ``Simulation.task_space``)."""
        return task_space(self.sensordata, self._tip_pos_xz, self._tip_vel_xz, self._base_xz,
                          self._scale)

    # -- one step ---------------------------------------------------------------------------
    def step(self, u: np.ndarray, ids: np.ndarray | None = None, *, markers: bool = True
             ) -> tuple[StepFrame, dict[int, Exception]]:
        """Advance members ``ids`` (all if None) by one dt with inputs ``u`` (B, N, 2).

        Returns the frame (B, ...) and the members that failed this step with the exception
        the serial ``Simulation.step`` raises (``Divergence``), or a ``SimulationError``.
        ``markers`` as ``Simulation.step``'s.
        """
        t = self.t
        ids = np.arange(self.nsim) if ids is None else np.asarray(ids, dtype=int)
        failures: dict[int, Exception] = {}
        # (a) the input check of Simulation.step, per member
        if not inputs_ok(u[ids]):
            for b in ids:
                exc = input_divergence(u[b], t)
                if exc is not None:
                    failures[int(b)] = exc
            ids = np.array([b for b in ids if b not in failures], dtype=int)
        # faults at the step's start, ctrl = u, plant terms (a, b)
        q, qdot = self.joint_state()
        gain, bias, g = self.faults.evaluate(t, q, qdot)
        self.gainprm[:, :, 0] = gain
        self.biasprm[:, :, 0] = bias
        ctrl = np.empty((self.nsim, self.model.nu))
        ctrl[:, self._act_idx] = u.reshape(self.nsim, -1)
        self.ctrl[:] = ctrl
        if self._one_plant:
            plant = self._plants[0][0].force(t, q, qdot)
        else:
            plant = np.empty_like(q)
            for cfg, members in self._plants:
                plant[members] = cfg.force(t, q[members], qdot[members])
        self.qfrc_applied[:] = 0.0
        self.qfrc_applied[:, self._dof_idx] = plant.reshape(self.nsim, -1)
        # (c) mj_step for the members still running
        step_ids = None if len(ids) == self.nsim else ids.astype(np.int32)
        if len(ids):
            try:
                self.batch.step(ids=step_ids, stage=self._stage)
            except SimulationError as exc:
                for b in exc.ids:
                    failures[int(b)] = exc.__class__(np.array([b]), self.batch.error(int(b)))
                ids = np.array([b for b in ids if b not in failures], dtype=int)
            self.steps[ids] += 1
            failures.update(self._check_after_step(ids, t))
        for ref in self._references:
            ref.state = ref.reference.step(t, ref.state, self.dt)
        self._leader = None
        self.t = int(self.steps[ids[0]]) * self.dt if len(ids) else (self.t + self.dt)
        if markers:
            self.update_markers()
        return StepFrame(gain, bias, g, ctrl, plant), failures

    def _check_after_step(self, ids: np.ndarray, t: float) -> dict[int, Divergence]:
        """(d) MuJoCo bad-* warnings, then non-finite state, as ``Simulation.step``."""
        failures: dict[int, Divergence] = {}
        counts = self.batch.warning[:, self._bad_codes, 1]  # (B, 4) number of each bad-*
        if len(ids) < self.nsim:
            counts = counts[ids]
        if counts.any():
            warnings = self.batch.warning[ids]  # (k, mjNWARNING, (lastinfo, number))
            for row in np.flatnonzero(counts.any(axis=1)):
                failures[int(ids[row])] = warning_divergence(
                    warnings[row, :, 1], warnings[row, :, 0], self.index.dof_adr, t)
        qpos, qvel = ((self.qpos, self.qvel) if len(ids) == self.nsim
                      else (self.qpos[ids], self.qvel[ids]))
        finite = np.isfinite(qvel).all(axis=1) & np.isfinite(qpos).all(axis=1)
        if finite.all():
            return failures
        for row in np.flatnonzero(~finite):
            b = int(ids[row])
            if b not in failures:
                failures[b] = state_divergence(self.qpos[b], self.qvel[b], self.index.qpos_adr,
                                               self.index.dof_adr, t + self.dt)
        return failures

    def park(self, members: Sequence[int]) -> None:
        """Give stopped members a finite state so that later vectorised evaluations over all
        B rows stay finite (they are never stepped again)."""
        members = list(members)
        if members:
            self.qpos[members] = 0.0
            self.qvel[members] = 0.0

    def update_markers(self) -> None:
        """Mocap markers of the leader / desired points (visual only, as the serial loop)."""
        leader = self.leader_state()[:, 0]  # (B, n)
        if self.is_arms:
            p = leader / self._scale
            self.mocap_pos[:, self.index.mocap, 0] = self.index.base[:, 0] + p[:, None, 0]
            self.mocap_pos[:, self.index.mocap, 1] = self.index.base[:, 1]
            self.mocap_pos[:, self.index.mocap, 2] = self.index.base[:, 2] + p[:, None, 1]
        else:
            marker = self.index.mocap[0]
            self.mocap_pos[:, marker, :2] = leader
            self.mocap_pos[:, marker, 2] = 0.0


# -- the batched rollout -----------------------------------------------------------------------


class _Group:
    """Members (rows of the batch) driven by one vectorised controller."""

    def __init__(self, members: Sequence[int]):
        self.members = np.asarray(members, dtype=int)
        self.controller = None
        self.state: State = {}
        self.rows = None  # None: members are all B rows in order (no fancy indexing)


class _Recorder:
    """``Recorder`` with a member axis: columns (capacity, B, ...); member b's trajectory is
    its first ``size[b]`` rows (every member records on the same steps while it runs)."""

    def __init__(self, n_steps: int, every: int, nsim: int):
        self.capacity = n_steps // every + 2
        self.nsim = nsim
        self.columns: dict[str, np.ndarray] = {}
        self.keys: list[set[str]] = [set() for _ in range(nsim)]
        self.size = np.zeros(nsim, dtype=int)
        self.row = 0

    def write(self, values: dict, members: np.ndarray | None) -> None:
        """Row ``self.row`` of each column for ``members`` (None: all B rows); ``values``
        are (len(members), ...) arrays, or (B, ...) when members is None."""
        r = self.row
        for key, v in values.items():
            col = self.columns.get(key)
            if col is None:
                v = np.asarray(v, dtype=float)
                col = self.columns[key] = np.full((self.capacity, self.nsim) + v.shape[1:],
                                                  np.nan)
            if members is None:
                col[r] = v
            else:
                col[r, members] = v
            for b in (range(self.nsim) if members is None else members):
                self.keys[b].add(key)

    def advance(self, members: np.ndarray) -> None:
        self.size[members] += 1
        self.row += 1

    def trajectory(self, b: int) -> dict[str, np.ndarray]:
        k = self.size[b]
        if k == 0:
            return {}
        return {key: col[:k, b].copy() for key, col in self.columns.items()
                if key in self.keys[b]}


def _pick(obs: Observation, rows) -> Observation:
    """The observation of some rows (an index array, or an int for one member unbatched)."""
    if rows is None:
        return obs
    q = None if obs.q is None else obs.q[rows]
    qdot = None if obs.qdot is None else obs.qdot[rows]
    return Observation(obs.t, obs.position[rows], obs.velocity[rows], obs.leader[rows],
                       obs.pinning[rows], q, qdot)


class _Runner:
    """One ``batch_rollout``: the loop of ``rollout`` with a member axis."""

    def __init__(self, sim: BatchSimulation):
        from ftf_mj.controllers import make_controller

        self.make_controller = make_controller
        self.sim = sim
        self.scs = sim.scenarios
        self.nsim = sim.nsim
        self.active = np.ones(self.nsim, dtype=bool)
        self.results = [RunResult(sc, sc.controller, g, {}) for sc, g in
                        zip(self.scs, sim.graphs)]
        self.final_state: list[State] = [{} for _ in range(self.nsim)]
        self._serial: dict[int, object] = {}
        self.groups: list[_Group] = []
        self._dirty = False

    # -- controllers ------------------------------------------------------------------------
    def serial_controller(self, b: int):
        """Member b's own controller, as ``rollout`` builds it (for its initial state and to
        find which member a batched exception belongs to)."""
        if b not in self._serial:
            self._serial[b] = self.make_controller(self.scs[b], self.sim.graphs[b])
        return self._serial[b]

    def build(self, group: _Group) -> None:
        members = group.members
        whole = len(members) == self.nsim and bool(np.all(members == np.arange(self.nsim)))
        group.rows = None if whole else members
        graphs = [self.sim.graphs[b] for b in members]
        graph = graphs[0] if all(_same_graph(graphs[0], g) for g in graphs[1:]) else GraphStack(
            tuple(graphs))
        ctrl = self.make_controller(self.scs[members[0]], graph)
        group.controller = ctrl
        name = getattr(ctrl, "name", type(ctrl).__name__)
        for b in members:
            self.results[b].controller = name

    def make_groups(self) -> None:
        """One group per controller key; split by graph if the law has no estimator to stack."""
        keys: dict[str, list[int]] = {}
        for b, sc in enumerate(self.scs):
            keys.setdefault(controller_key(sc), []).append(b)
        for members in keys.values():
            if graph_stackable(self.serial_controller(members[0])):
                self.groups.append(_Group(members))
                continue
            buckets: list[list[int]] = []
            for b in members:
                for bucket in buckets:
                    if _same_graph(self.sim.graphs[bucket[0]], self.sim.graphs[b]):
                        bucket.append(b)
                        break
                else:
                    buckets.append([b])
            self.groups.extend(_Group(bucket) for bucket in buckets)

    # -- stopping members -------------------------------------------------------------------
    def row_of(self, group: _Group, b: int) -> int:
        return int(np.flatnonzero(group.members == b)[0])

    def state_row(self, group: _Group, b: int) -> State:
        r = self.row_of(group, b)
        return {k: v[r] for k, v in group.state.items()}

    def stop(self, b: int, status: str, exc: BaseException | None, state: State) -> None:
        self.active[b] = False
        self._dirty = True
        res = self.results[b]
        res.status = status
        if isinstance(exc, Divergence):
            res.diverged_at = exc.t if exc.t is not None else self.sim.t
            res.cause, res.agent, res.quantity = exc.cause, exc.agent, exc.quantity
        elif exc is not None:
            res.cause = f"{type(exc).__name__}: {exc}"
        self.final_state[b] = {k: np.asarray(v).copy() for k, v in state.items()}

    def prune(self) -> None:
        """Remove stopped members from their groups (slice the state, rebuild the
        controller with the remaining graphs) and give them a finite parked state."""
        if not self._dirty:
            return
        self._dirty = False
        for group in self.groups:
            alive = self.active[group.members]
            if alive.all():
                continue
            self.sim.park(group.members[~alive])
            group.state = {k: v[alive] for k, v in group.state.items()}
            group.members = group.members[alive]
            if len(group.members):
                self.build(group)
        self.groups = [g for g in self.groups if len(g.members)]

    def fail_members(self, group: _Group, obs: Observation, call, t: float) -> None:
        """A batched call raised: run it member by member, unbatched (the serial shapes),
        and stop the members whose own call raises; re-raise if none does (a batching bug)."""
        failed = 0
        for r, b in enumerate(group.members):
            try:
                call(self.serial_controller(b), _pick(obs, r),
                     {k: v[r] for k, v in group.state.items()})
            except Divergence as exc:
                self.stop(b, "diverged", exc.at(t), self.state_row(group, b))
                failed += 1
            except Exception as exc:  # noqa: BLE001 - the serial loop would raise it
                self.stop(b, "error", exc, self.state_row(group, b))
                failed += 1
        if not failed:
            raise RuntimeError("a batched controller call raised but no member does alone")

    def check_states(self, t: float, only: np.ndarray | None = None) -> None:
        """``rollout``'s ``_check_finite("controller state", state, t)``, per member."""
        for group in self.groups:
            n = len(group.members)
            finite = np.ones(n, dtype=bool)
            for v in group.state.values():
                finite &= np.isfinite(v).reshape(n, -1).all(axis=1)
            for r in np.flatnonzero(~finite):
                b = int(group.members[r])
                if only is not None and b not in only:
                    continue
                row = {k: v[r] for k, v in group.state.items()}
                try:
                    _check_finite("controller state", row, t)
                except Divergence as exc:
                    self.stop(b, "diverged", exc, row)

    # -- the loop ---------------------------------------------------------------------------
    def initial_states(self, obs: Observation) -> None:
        """Member by member with the serial controllers, then stacked: exactly the serial
        initial state, whatever batch axes a law's ``initial_state`` handles."""
        for group in self.groups:
            states = {}
            for b in group.members:
                try:
                    states[b] = self.serial_controller(b).initial_state(_pick(obs, int(b)))
                except Divergence as exc:  # rollout: at t = 0, status diverged
                    self.stop(b, "diverged", exc.at(0.0), {})
                except Exception as exc:  # noqa: BLE001 - the serial loop would raise it
                    self.stop(b, "error", exc, {})
            group.members = np.array([b for b in group.members if b in states], dtype=int)
            if len(group.members):
                first = states[group.members[0]]
                group.state = {k: np.stack([states[b][k] for b in group.members])
                               for k in first}
                self.build(group)
        self.groups = [g for g in self.groups if len(g.members)]

    def run(self, progress: bool = False) -> list[RunResult]:
        sim = self.sim
        dt = sim.dt
        every = self.scs[0].sim.record_every
        n_steps = np.array([sc.sim.n_steps for sc in self.scs])
        ends = {int(n) for n in n_steps}
        max_steps = int(n_steps.max())
        rec = _Recorder(max_steps, every, self.nsim)
        start = time.perf_counter()
        self.make_groups()
        obs = sim.observe()
        self.initial_states(obs)
        u_all = np.zeros((self.nsim, sim.n, 2))
        bar = None
        if progress:
            from ftf_mj.sim.loop import _progress_bar

            bar = _progress_bar(self.scs[0], max_steps)
        try:
            for k in range(max_steps):
                if not self.active.any():
                    break
                t = sim.t
                outputs = []
                for group in self.groups:  # 2. the controllers
                    while len(group.members):
                        obs_g = _pick(obs, group.rows)
                        try:
                            u, dstate, signals = group.controller(obs_g, group.state)
                        except Exception:  # noqa: BLE001 - find the members, run the rest
                            self.fail_members(group, obs_g, lambda c, o, s: c(o, s), t)
                            self.prune()
                            continue
                        outputs.append((group, dstate, signals))
                        if group.rows is None:
                            u_all[:] = u
                        else:
                            u_all[group.members] = u
                        break
                self.prune()
                running = None if self.active.all() else np.flatnonzero(self.active)
                leader = sim.leader_state()
                acc = sim.leader_acceleration()
                record = k % every == 0
                frame, failures = sim.step(u_all, running, markers=record)  # 3. faults, plant
                if failures:
                    for b, exc in failures.items():
                        group = next(g for g in self.groups if b in g.members)
                        status = "diverged" if isinstance(exc, Divergence) else "error"
                        self.stop(b, status, exc, self.state_row(group, b))
                    running = np.flatnonzero(self.active)
                if record:  # 4. record the members that stepped
                    common = {"t": np.full(self.nsim, t), "position": obs.position,
                              "velocity": obs.velocity, "leader": leader, "leader_acc": acc,
                              "u": u_all, "gain": frame.gain, "bias": frame.bias,
                              "coefficient": frame.coefficient, "applied": frame.applied,
                              "plant_force": frame.plant_force}
                    if obs.q is not None:
                        common["q"], common["qdot"] = obs.q, obs.qdot
                    if running is None:
                        rec.write(common, None)
                    elif len(running):
                        rec.write({key: np.asarray(v)[running] for key, v in common.items()},
                                  running)
                    for group, dstate, signals in outputs:
                        values = {"state/" + key: v for key, v in group.state.items()}
                        values.update({"signal/" + key: v for key, v in signals.items()})
                        alive = self.active[group.members]
                        if alive.all():
                            rec.write(values, group.rows)
                        elif alive.any():
                            rec.write({key: v[alive] for key, v in values.items()},
                                      group.members[alive])
                    rec.advance(np.flatnonzero(self.active))
                for group, dstate, signals in outputs:  # 5. explicit Euler
                    state = group.state
                    for key, dv in dstate.items():
                        state[key] = state[key] + dt * dv
                self.prune()
                if k % 100 == 0:
                    self.check_states(sim.t)
                    self.prune()
                obs = sim.observe()  # 1. (next period)
                if k + 1 in ends:  # rollout's final checks for the members that end here
                    done = np.flatnonzero(self.active & (n_steps == k + 1))
                    self.check_states(sim.t, only=done)
                    for group in self.groups:
                        for b in group.members:
                            if b in done and self.active[b]:
                                self.stop(int(b), "completed", None, self.state_row(group, b))
                    self.prune()
                if bar is not None and k % 2000 == 0:
                    bar.update(min(2000, max_steps - k))
        except KeyboardInterrupt:
            for group in self.groups:
                for b in group.members:
                    if self.active[b]:
                        self.stop(int(b), "interrupted", None, self.state_row(group, b))
                        self.results[b].cause = (f"interrupted by the user at t = {sim.t:.3f}"
                                                 f" s")
        finally:
            sim.update_markers()
            if bar is not None:
                bar.close()
        wall = time.perf_counter() - start
        for b, res in enumerate(self.results):
            res.steps = int(sim.steps[b])
            res.wall_time = wall / self.nsim
            res.trajectory = rec.trajectory(b)
            res.extra["final_state"] = self.final_state[b]
            res.extra["batch"] = {"size": self.nsim, "wall_time": wall}
        return self.results


def batch_rollout(scenarios: Sequence[Scenario], *, graphs: Sequence[CommGraph] | None = None,
                  nthread: int = 1, progress: bool = False) -> list[RunResult]:
    """Run B scenarios together; result b equals ``rollout(scenarios[b])`` exactly.

    Divergence of a member stops that member only (its RunResult has the serial status, time,
    agent, quantity and cause); Ctrl-C marks every running member "interrupted". An exception
    other than Divergence raised for one member (a controller bug, a MuJoCo error) makes that
    member's status "error" with the message as its cause, where ``rollout`` would raise it.
    ``wall_time`` of each result is the batch's wall time divided by B.
    """
    sim = BatchSimulation(scenarios, graphs, nthread=nthread)
    return _Runner(sim).run(progress=progress)


__all__ = ["BatchFaults", "BatchSimulation", "BatchStepFrame", "GraphStack", "batch_rollout",
           "check_batchable", "controller_key", "graph_stackable", "scene_key"]
