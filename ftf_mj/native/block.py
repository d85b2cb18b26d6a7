"""The parameter block of a scene: the scenario as numbers, written after compiling.

``team_block`` writes what the engine plugin reads (``ftf_mj.native.layout``): the header
(identity, time step, mode, sizes, the userdata sections), one row per follower (its joints,
inputs, act block, pinning a_i0, p_i, and the domain's own fields, ``Domain.native_row``), the
graph, the estimator's gains, the law's own section (``NativeLaw.gains``), the fault schedule,
the plant and reference sections (``Domain.native_plant``, ``native_reference``) and, with
communication faults, the comm section. A team of parts (``Domain.parts``) has one block for
the whole team whose law section is the team table (``ftf_mj.native.team``), pointing at one
block per part, written by the same function from the part's scenario, that shares the
team's rows and userdata. The block's size depends only on the scenario's sizes, so it is
written once with ``model`` None (its size) and once after compiling (its contents).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from types import SimpleNamespace

import mujoco
import numpy as np

from ftf_mj.controllers.compiled import NativeLaw
from ftf_mj.domains import domain_of
from ftf_mj.errors import ConfigError
from ftf_mj.faults import FaultInjector, fault_code, paper_p
from ftf_mj.native import estimate as E
from ftf_mj.native import layout as L
from ftf_mj.native import team as T
from ftf_mj.sim.scene import SceneIndex

MODES = {"external": L.EXTERNAL, "continuous": L.CONTINUOUS, "zoh": L.ZOH}
#: userdata slots a part's block shares with its team's (H_UD_PLANT: the part's rows)
_SHARED = (L.H_UD_STATUS, L.H_UD_GAIN, L.H_UD_BIAS, L.H_UD_COEF, L.H_UD_DSTATE, L.H_UD_SIGNAL,
           L.H_UD_ZOH, L.H_UD_LEADER, L.H_UD_SCRATCH, L.H_UD_COMM, L.H_NUSERDATA)


@dataclass(frozen=True)
class NativeLayout:
    """Where a compiled scene keeps things (for the Python side: runner, recorder, tests)."""

    domain: str | tuple[str, ...]  # the domain's name, or each follower row's part's
    mode: int
    n: int
    state_size: int
    n_signals: int
    act_adr: np.ndarray  # (N,) first act entry of each follower's law state (-1: no law)
    leader_act: int  # first act entry of the leader (-1: analytic reference)
    userdata: dict[str, int]  # section -> start in userdata
    inputs: np.ndarray  # (N, 2) actuator ids of the followers' inputs
    state: L.Fields | T.RowFields | None = None  # a follower's act block (None: no law)
    signals: L.Fields | T.RowFields | None = None  # a follower's signal row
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


def row_fields(scenario, compiled: NativeLaw | None) -> tuple[L.Fields | T.RowFields | None,
                                                              L.Fields | T.RowFields | None]:
    """A follower's act block and signal row of the compiled law (None, None without one): the
    law's own ``Fields``, or for a team of parts each row laid out as its part's law."""
    if compiled is None:
        return None, None
    team = domain_of(scenario)
    if not team.parts:
        return compiled.state, compiled.signals
    if len(compiled.parts) != len(team.parts):
        raise ConfigError(f"the compiled law of a {team.name} team has one part per part of the "
                          f"team ({', '.join(p.name for p in team.parts)}), not "
                          f"{compiled.name!r}")
    counts = [len(rows) for rows in team.part_rows(scenario)]
    return tuple(T.RowFields(tuple(f for law, c in zip(compiled.parts, counts)
                                   for f in (getattr(law, which),) * c))
                 for which in ("state", "signals"))


def userdata(n: int, nu: int, size: int, nsig: int, n_stale: int = 0, estimate: bool = False
             ) -> tuple[dict[str, int], int]:
    """The userdata sections (name -> start) and their total size (``estimate``: the env's
    estimator's, ``ftf_mj.native.estimate``)."""
    sections = (("status", L.STATUS_WIDTH), ("gain", nu), ("bias", nu), ("coef", nu),
                ("dstate", n * size), ("signal", n * nsig), ("plant", 2 * n),
                ("zoh", L.ZOH_WIDTH), ("leader", L.LEADER_SIZE),
                ("scratch", L.LAW_SCRATCH * n + 6))  # the kernels' working arrays (no allocation)
    if n_stale:  # held broadcasts of stale followers (only then: no change to other scenes)
        sections += (("comm", L.W_SOURCE + n + n_stale * L.HELD_WIDTH),)
    if estimate:  # the env's estimator (only then: no change to other scenes)
        sections += (("estimate", E.userdata_size(n)),)
    out, start = {}, 0
    for name, width in sections:
        out[name] = start
        start += width
    return out, start


def n_stale(graph) -> int:
    return len(graph.schedule.stale) if graph.schedule is not None else 0


def fault_section(scenario, index: SceneIndex | None) -> np.ndarray:
    """The fault section: [enabled, coefficient kind, offset, n specs, row width], then one row
    per spec (its kind's code, window, parameters, one 0/1 mask entry per follower input)."""
    config = scenario.faults
    specs = config.faults
    n_inputs = 2 * scenario.n_followers
    if index is None:
        return np.zeros(L.FAULT_HEADER + len(specs) * (L.SPEC_FIELDS + n_inputs))
    names = list(index.actuator_names[:n_inputs])
    injector = FaultInjector(names, index.agent_of_actuator[:n_inputs],
                             index.dim_of_actuator[:n_inputs], config)
    width = L.SPEC_FIELDS + n_inputs
    head = [float(config.enabled), L.COEFFICIENT_KINDS[config.coefficient.kind],
            config.coefficient.offset, len(specs), width]
    rows = []
    for spec in specs:
        row = np.zeros(width)
        row[L.S_KIND] = fault_code(spec.kind)
        row[L.S_START], row[L.S_END] = spec.start, L.finite_or(spec.end, 1e300)
        row[L.S_GAIN], row[L.S_BIAS], row[L.S_AMPLITUDE] = spec.gain, spec.bias, spec.amplitude
        row[L.S_FREQUENCY], row[L.S_PHASE] = spec.frequency, spec.phase
        row[L.S_PERIOD], row[L.S_DUTY] = spec.period, spec.duty
        for a in injector.select(spec):
            k = 2 * index.agent_of_actuator[a] + index.dim_of_actuator[a]
            row[L.SPEC_FIELDS + k] = 1.0
        rows.append(row)
    return np.concatenate([np.asarray(head, float)] + rows)


def comm_section(schedule, n: int) -> np.ndarray:
    """The schedule's intervals and stale broadcasts as the block's comm section (layout.py)."""
    head = [len(schedule.intervals), len(schedule.stale)]
    rows = []
    for iv, A, b in zip(schedule.intervals, schedule.adjacency, schedule.pinning):
        rows.append(np.concatenate([[iv.start, L.finite_or(iv.end, 1e300)], b, A.ravel()]))
    for s in schedule.stale:
        rows.append(np.array([s.agent - 1, s.start, L.finite_or(s.end, 1e300), s.period]))
    return np.concatenate([np.asarray(head, float)] + rows)


def header(h: np.ndarray, scenario, n: int, mode: int, size: int, nsig: int, ud: dict,
           nuserdata: int) -> None:
    """Write the header fields every block shares: identity, time step and mode, state sizes,
    the userdata sections' offsets (``userdata``); no law or leader actuator yet (-1)."""
    h[L.H_MAGIC], h[L.H_VERSION], h[L.H_N] = L.MAGIC, L.VERSION, n
    h[L.H_MODE] = mode
    h[L.H_DT] = scenario.sim.dt
    h[L.H_PERIOD] = scenario.sim.control_period or scenario.sim.dt
    h[L.H_RK4] = float(scenario.sim.integrator == "RK4")
    h[L.H_STATE], h[L.H_NSIGNAL], h[L.H_AGENT_WIDTH] = size, nsig, L.AGENT_WIDTH
    h[L.H_MAX_CTRL] = L.MAX_CTRL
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


def _model_sizes(h: np.ndarray, model: mujoco.MjModel) -> None:
    h[L.H_NU], h[L.H_NQ], h[L.H_NV], h[L.H_NA] = model.nu, model.nq, model.nv, model.na
    h[L.H_NSITE], h[L.H_NBODY], h[L.H_NMOCAP] = model.nsite, model.nbody, model.nmocap


def estimator_row(law) -> tuple[float, ...]:
    """The estimator section: the gains of the law's ``LeaderEstimator`` (E0)-(Fb)."""
    eg = law.estimator.gains
    return (*eg.kappa, eg.kappa_eta, eg.kappa_xi, eg.kappa_rho, eg.alpha, eg.beta, eg.gamma)


def law_actuator(scenario, i: int) -> str:
    """The name of follower i's state actuator (its controller state in act)."""
    return domain_of(scenario).element(i, "law")


def _rows(scenario, model, index, graph, act_adr, p) -> np.ndarray:
    """One row per follower: the fields every domain has, then the domain's own (for a team
    of parts, each part's on its rows, from the part's scenario)."""
    n = scenario.n_followers
    rows = np.zeros((n, L.AGENT_WIDTH))
    if model is None:
        return rows
    for i in range(n):
        r = rows[i]
        r[L.A_QPOS0], r[L.A_QPOS1] = index.qpos_adr[i]
        r[L.A_DOF0], r[L.A_DOF1] = index.dof_adr[i]
        r[L.A_ACT] = act_adr[i]
        r[L.A_CTRL0], r[L.A_CTRL1] = index.actuator_ids[i]
        r[L.A_PINNING] = graph.pinning[i]
        if p is not None:
            r[L.A_P] = p[i]
    team = domain_of(scenario)
    if not team.parts:
        for i in range(n):
            team.native_row(scenario, model, index, i, rows[i])
        return rows
    for k, (part, sub, part_rows) in enumerate(zip(team.parts, team.part_scenarios(scenario),
                                                   team.part_rows(scenario))):
        sub_index = part_index(team, model, index, part_rows, k)
        for j, i in enumerate(part_rows):
            part.native_row(sub, model, sub_index, j, rows[i])
    return rows


def part_index(team, model: mujoco.MjModel, index: SceneIndex, rows: range, k: int
               ) -> SceneIndex:
    """The scene index of part k's rows, its inputs numbered as a scene of that part alone."""
    rows = np.asarray(rows)
    ids = index.actuator_ids[rows]
    order = np.sort(ids.ravel())
    agent_of = np.empty(order.size, dtype=int)
    dim_of = np.empty(order.size, dtype=int)
    for m, a in enumerate(order):
        i, d = np.argwhere(ids == a)[0]
        agent_of[m], dim_of[m] = i, d
    names = tuple(model.actuator(int(a)).name for a in order)
    return SceneIndex(team.parts[k].name, len(rows), index.qpos_adr[rows], index.dof_adr[rows],
                      ids, names, agent_of, dim_of, index.tip_site[rows], index.base[rows],
                      np.asarray(team.part_mocap(model, k)))


def team_block(scenario, graph, law, compiled: NativeLaw | None, model, index, mode: int,
               nu: int, part_of: tuple | None = None, estimate: bool = False
               ) -> tuple[np.ndarray, NativeLayout]:
    """The parameter block of ``scenario``'s team (addresses 0 when ``model`` is None: only
    its size matters) and its layout. ``part_of`` (team header, team rows, rows): the block of
    a part of a team, which shares the team's userdata and rows (``ftf_mj.native.team``).
    ``estimate``: with the env's estimator's sub-block (``ftf_mj.native.estimate``), after
    everything else."""
    domain = domain_of(scenario)
    n = scenario.n_followers
    state, signals = row_fields(scenario, compiled)
    size, nsig = (0, 0) if state is None else (state.size, signals.size)
    ud, nuserdata = userdata(n, nu, size, nsig, n_stale(graph), estimate)
    b = L.Block()
    h = b.header
    header(h, scenario, n, mode, size, nsig, ud, nuserdata)
    act_adr = np.full(n, -1)
    leader_act = -1
    p = None if domain.parts else np.asarray(scenario.faults.coefficient.p
                                             or paper_p(n), float)
    if model is not None:
        _model_sizes(h, model)
        if part_of is not None:
            team_h, team_rows, rows = part_of
            for slot in _SHARED:
                h[slot] = team_h[slot]
            h[L.H_UD_PLANT] = team_h[L.H_UD_PLANT] + 2 * rows[0]
            h[L.H_FIRST_LAW_ACTUATOR] = team_h[L.H_FIRST_LAW_ACTUATOR]
        elif mode != L.EXTERNAL:
            first = model.actuator(law_actuator(scenario, 0)).id
            h[L.H_FIRST_LAW_ACTUATOR] = first
            act_adr = np.array([model.actuator_actadr[first + i] for i in range(n)])
        if domain.leader_in_act and part_of is None:
            leader_id = model.actuator("leader/state").id
            h[L.H_LEADER_ACTUATOR] = leader_id
            h[L.H_LEADER_ACT] = leader_act = model.actuator_actadr[leader_id]
    rows = (_rows(scenario, model, index, graph, act_adr, p) if part_of is None
            else part_of[1][part_of[2]].copy())
    if part_of is not None and model is not None:
        rows[:, L.A_P] = p_of(scenario)
    b.add(L.H_AGENT, rows)
    b.add(L.H_ADJ, np.asarray(graph.adjacency, float))
    est = np.zeros(L.EST_WIDTH)
    law_row = np.zeros(0)
    if law is not None:
        est[:] = estimator_row(law)
    if law is not None and not domain.parts:
        law_row = np.asarray(compiled.gains(law), dtype=float).ravel()
    b.add(L.H_EST, est)
    parts = domain.part_scenarios(scenario) if domain.parts else ()
    table = np.zeros(T.TEAM_HEADER + len(parts) * T.TEAM_WIDTH)
    if domain.parts:
        table[T.T_NPARTS] = len(parts)
        b.add(L.H_LAW, table)  # filled below, once the parts' blocks' starts are known
        b.add(L.H_FAULT, np.zeros(L.FAULT_HEADER))  # each part's faults are in its block
        b.add(L.H_PLANT, np.zeros(L.PLANT_WIDTH))  # and its plant terms
    else:
        b.add(L.H_LAW, law_row)  # the law's own section (its file lays it out)
        b.add(L.H_FAULT, fault_section(scenario, index))
        b.add(L.H_PLANT, domain.native_plant(scenario))
    b.add(L.H_REF, domain.native_reference(scenario, index))
    comm = None
    if graph.schedule is not None:  # last, and only then: a fixed graph's block is unchanged
        comm = comm_section(graph.schedule, n)
        b.add(L.H_COMM, comm)
    estimate_adr = None
    if estimate:  # the env's estimator's sub-block, after everything else
        if domain.parts:
            raise ConfigError("the env's estimator runs on a team of one kind")
        estimate_adr = np.zeros(n, dtype=int)
        if model is not None:
            estimate_adr = np.array([model.actuator_actadr[model.actuator(
                domain.element(i, "estimate")).id] for i in range(n)])
        b.add(L.H_ESTIMATE, E.section(scenario, graph, estimate_adr, ud["estimate"], comm))
    if domain.parts:
        laws = (None,) * len(parts) if law is None else law.parts
        compiled_parts = (None,) * len(parts) if compiled is None else compiled.parts
        for k, (sub, part_rows) in enumerate(zip(parts, domain.part_rows(scenario))):
            block = _part_block(domain, k, sub, laws[k], compiled_parts[k], model, index, h,
                                rows, part_rows, mode, nu)
            row = T.TEAM_HEADER + k * T.TEAM_WIDTH
            table[row + T.T_START], table[row + T.T_FIRST] = b.size, part_rows[0]
            table[row + T.T_COUNT] = len(part_rows)
            b.parts.append(block)
            b.size += block.size
    inputs = index.actuator_ids.copy() if index is not None else np.zeros((n, 2), int)
    names = (tuple(part.name for part, r in zip(domain.parts, domain.part_rows(scenario))
                   for _ in r) if domain.parts else domain.name)
    return b.array(), NativeLayout(names, mode, n, size, nsig, act_adr, int(leader_act), ud,
                                   inputs, state, signals, estimate_adr=estimate_adr)


def p_of(scenario) -> np.ndarray:
    """p_i of the scenario's followers (the coefficient's, or the paper's)."""
    p = scenario.faults.coefficient.p
    return np.asarray(p if p else paper_p(scenario.n_followers), float)


def _part_block(team, k: int, sub, sub_law, sub_compiled, model, index, team_h: np.ndarray,
                team_rows: np.ndarray, rows: range, mode: int, nu: int) -> np.ndarray:
    """The block of part k (its scenario ``sub``, its controller ``sub_law`` and compiled law
    ``sub_compiled``) on the team's ``rows``.

    The part's own graph and leader are never read (the estimator and the leader run on the
    team's block): its graph is empty, and a part whose scenario carries the team's leader of
    another domain's type gets its own domain's default reference section (its markers' ids
    are read from it)."""
    c = len(rows)
    ghost = SimpleNamespace(adjacency=np.zeros((c, c)), pinning=np.zeros(c), schedule=None)
    reference = dict(team.parts[k].config_types)["reference"]
    if not isinstance(sub.reference, reference):
        sub = dataclasses.replace(sub, reference=reference())
    sub_index = None if model is None else part_index(team, model, index, rows, k)
    block, _ = team_block(sub, ghost, sub_law, sub_compiled, model, sub_index, mode, nu,
                          part_of=(team_h, team_rows, rows))
    return block


__all__ = ["MODES", "NativeLayout", "comm_section", "estimator_row", "fault_section", "header",
           "law_actuator", "n_stale", "p_of", "part_index", "row_fields", "team_block",
           "userdata"]
