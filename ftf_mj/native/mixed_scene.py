"""Compile a mixed team into a native scene: the team's block with one sub-block per kind.

``compile_mixed_scene`` is ``compile_scene`` for a ``mixed`` scenario (it dispatches here).
The MuJoCo parts are the same (the team's plugin instance, its input actuators, one state
actuator per follower with the larger kind's state size, nuserdata, the keyframe); the
parameter block is
the team's (``ftf_mj.native.mixed_layout``): header, rows, graph, estimator gains, x_d(t),
and as its law section the team table, pointing at each kind's sub-block. A sub-block is
exactly the block ``ftf_mj.native.scene`` writes for a homogeneous scene of that kind (its
law gains, Nussbaum function, fault section, plant terms; ``team_scenarios`` gives the kind's
scenario), with the team's rows of that kind and the team's userdata addresses, so the
homogeneous kernels run on it unchanged.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import mujoco
import numpy as np

from ftf_mj.domains import domain_of
from ftf_mj.domains.mixed import team_scenarios
from ftf_mj.errors import ConfigError
from ftf_mj.mixed import team_rows
from ftf_mj.native import layout as L
from ftf_mj.native import mixed_layout as X
from ftf_mj.native.scene import (
    MODES,
    NativeLayout,
    _block,
    _fault_section,
    _n_stale,
    _userdata,
    add_state_actuator,
    add_team,
    comm_section,
    compile_with_block,
    estimator_row,
    header,
)
from ftf_mj.reference import LeaderConfig
from ftf_mj.sim.scene import SceneIndex

#: userdata slots a sub-block shares with the team's block (H_UD_PLANT: the kind's rows)
_SHARED = (L.H_UD_STATUS, L.H_UD_GAIN, L.H_UD_BIAS, L.H_UD_COEF, L.H_UD_DSTATE, L.H_UD_SIGNAL,
           L.H_UD_ZOH, L.H_UD_LEADER, L.H_UD_SCRATCH, L.H_UD_COMM, L.H_NUSERDATA)


def _sub_index(model: mujoco.MjModel, index: SceneIndex, rows: range, kind: str
               ) -> SceneIndex:
    """The scene index of the kind's rows, its inputs numbered as a scene of that kind."""
    rows = np.asarray(rows)
    ids = index.actuator_ids[rows]
    order = np.sort(ids.ravel())
    agent_of = np.empty(order.size, dtype=int)
    dim_of = np.empty(order.size, dtype=int)
    for k, a in enumerate(order):
        i, d = np.argwhere(ids == a)[0]
        agent_of[k], dim_of[k] = i, d
    names = tuple(model.actuator(int(a)).name for a in order)
    mocap = index.mocap[rows] if domain_of(kind).native_code == L.ARMS else index.mocap[-1:]
    return SceneIndex(kind, len(rows), index.qpos_adr[rows], index.dof_adr[rows], ids, names,
                      agent_of, dim_of, index.tip_site[rows], index.base[rows], mocap)


def _kind_block(sub, sub_law, model, index, team_h: np.ndarray, team_rows_: np.ndarray,
                rows: range, mode: int, nu: int) -> np.ndarray:
    """The homogeneous block of kind ``sub`` (its scenario) on the team's ``rows``."""
    c = len(rows)
    # the kind's own graph and leader are never read: the estimator and x_d(t) run on the
    # team's block (a point mass's sub-block keeps only the leader marker's mocap id)
    ghost = SimpleNamespace(adjacency=np.zeros((c, c)), pinning=np.zeros(c), schedule=None)
    point_masses = domain_of(sub).native_code == L.AGENTS
    if point_masses:
        sub = dataclasses.replace(sub, reference=LeaderConfig())
    block, _ = _block(sub, ghost, sub_law, None, None, mode, nu)  # laws, plant, reference
    if model is None:
        return block
    h = block[:L.HEADER]
    for slot in _SHARED:
        h[slot] = team_h[slot]
    h[L.H_UD_PLANT] = team_h[L.H_UD_PLANT] + 2 * rows[0]
    h[L.H_NU], h[L.H_NQ], h[L.H_NV], h[L.H_NA] = model.nu, model.nq, model.nv, model.na
    h[L.H_NSITE], h[L.H_NBODY], h[L.H_NMOCAP] = model.nsite, model.nbody, model.nmocap
    h[L.H_FIRST_LAW_ACTUATOR] = team_h[L.H_FIRST_LAW_ACTUATOR]
    agent0 = int(h[L.H_AGENT])
    block[agent0:agent0 + c * L.AGENT_WIDTH] = team_rows_[rows].ravel()
    fault = _fault_section(sub, index)
    block[int(h[L.H_FAULT]):int(h[L.H_FAULT]) + fault.size] = fault
    for k in range(c):  # the kind's p_i (its coefficient's slice)
        block[agent0 + k * L.AGENT_WIDTH + L.A_P] = sub.faults.coefficient.p[k]
    if point_masses:  # the leader marker in the point masses' plane
        block[int(h[L.H_REF]) + L.R_MOCAP] = index.mocap[0]
    return block


def row_fields(scenario, native) -> tuple[X.RowFields | None, X.RowFields | None]:
    """The team's state and signal rows: each follower laid out as its kind's part of the
    compiled law ``native`` (arms first, as the team table), or (None, None) without one."""
    if native is None:
        return None, None
    arm_rows, agent_rows = team_rows(scenario)
    counts = (len(arm_rows), len(agent_rows))
    return tuple(X.RowFields(tuple(f for part, c in zip(native.parts, counts)
                                   for f in (getattr(part, which),) * c))
                 for which in ("state", "signals"))


def _team_block(scenario, graph, law, native, model, index, mode: int, nu: int
                ) -> tuple[np.ndarray, NativeLayout]:
    n = scenario.n_followers
    arm_rows, agent_rows = team_rows(scenario)
    kinds = team_scenarios(scenario)
    codes = tuple([L.ARMS] * len(arm_rows) + [L.AGENTS] * len(agent_rows))
    state, signals = row_fields(scenario, native)
    size, nsig = (0, 0) if state is None else (state.size, signals.size)
    ud, nuserdata = _userdata(n, nu, size, nsig, _n_stale(graph))
    b = L.Block()
    h = b.header
    header(h, scenario, L.MIXED, n, mode, size, nsig, ud, nuserdata)
    act_adr = np.full(n, -1)
    rows = np.zeros((n, L.AGENT_WIDTH))
    if model is not None:
        h[L.H_NU], h[L.H_NQ], h[L.H_NV], h[L.H_NA] = model.nu, model.nq, model.nv, model.na
        h[L.H_NSITE], h[L.H_NBODY], h[L.H_NMOCAP] = model.nsite, model.nbody, model.nmocap
        if mode != L.EXTERNAL:
            first = model.actuator(domain_of(scenario).element(0, "law")).id
            h[L.H_FIRST_LAW_ACTUATOR] = first
            act_adr = np.array([model.actuator_actadr[first + i] for i in range(n)])
        offsets = np.asarray(scenario.plant.agents.offsets, float)
        theta = np.asarray(scenario.plant.agents.theta, float)
        for i in range(n):
            r = rows[i]
            r[L.A_QPOS0], r[L.A_QPOS1] = index.qpos_adr[i]
            r[L.A_DOF0], r[L.A_DOF1] = index.dof_adr[i]
            r[L.A_ACT] = act_adr[i]
            r[L.A_CTRL0], r[L.A_CTRL1] = index.actuator_ids[i]
            r[L.A_PINNING] = graph.pinning[i]
            r[L.A_MOCAP] = -1
            if codes[i] == L.ARMS:
                r[L.A_MOCAP] = index.mocap[i]
                r[L.A_SITE] = index.tip_site[i]
                r[L.A_BODY] = model.site_bodyid[index.tip_site[i]]
                r[L.A_ROOT] = model.body_rootid[int(r[L.A_BODY])]
                r[L.A_BASE_X], r[L.A_BASE_Z] = index.base[i, 0], index.base[i, 2]
            else:
                j = i - len(arm_rows)
                r[L.A_OFFSET0], r[L.A_OFFSET1] = offsets[j]
                r[L.A_THETA0], r[L.A_THETA1] = theta[j]
    b.add(L.H_AGENT, rows)
    b.add(L.H_ADJ, np.asarray(graph.adjacency, float))
    est = np.zeros(L.EST_WIDTH)
    if law is not None:
        est[:] = estimator_row(law)
    b.add(L.H_EST, est)
    table = np.zeros(X.TEAM_HEADER + 2 * X.TEAM_WIDTH)
    table[X.M_NTEAMS] = 2
    b.add(L.H_LAW, table)  # filled below, once the sub-blocks' starts are known
    b.add(L.H_FAULT, np.zeros(L.FAULT_HEADER))  # each kind's faults are in its sub-block
    b.add(L.H_PLANT, np.zeros(L.PLANT_WIDTH))  # and its plant terms
    ref = np.zeros(L.REF_WIDTH)
    c = scenario.reference
    ref[L.R_CENTER0], ref[L.R_CENTER1] = c.center
    ref[L.R_RADIUS], ref[L.R_OMEGA] = c.radius, c.omega
    b.add(L.H_REF, ref)
    if graph.schedule is not None:
        b.add(L.H_COMM, comm_section(graph.schedule, n))
    laws = (None, None) if law is None else (law.arms, law.agents)
    for t, (sub, sub_law, kind_rows, code) in enumerate(zip(
            kinds, laws, (arm_rows, agent_rows), (L.ARMS, L.AGENTS))):
        sub_index = None if model is None else _sub_index(model, index, kind_rows, sub.kind)
        block = _kind_block(sub, sub_law, model, sub_index, h, rows, kind_rows, mode, nu)
        row = X.TEAM_HEADER + t * X.TEAM_WIDTH
        table[row + X.T_START], table[row + X.T_FIRST] = b.size, kind_rows[0]
        table[row + X.T_COUNT], table[row + X.T_DOMAIN] = len(kind_rows), code
        b.parts.append(block)
        b.size += block.size
    inputs = index.actuator_ids.copy() if index is not None else np.zeros((n, 2), int)
    return b.array(), NativeLayout(codes, mode, n, size, nsig, act_adr, -1, ud, inputs, state,
                                   signals)


def compile_mixed_scene(scenario, graph, spec: mujoco.MjSpec, mode: str, law=None, native=None
                        ) -> tuple[mujoco.MjModel, NativeLayout, SceneIndex]:
    """``compile_scene`` for a mixed team (``law``: a controller whose compiled law
    ``native`` has one part per kind, or None)."""
    code = MODES[mode]
    if native is not None and len(native.parts) != 2:
        raise ConfigError(f"the compiled law of a mixed team has one part per kind (arms, "
                          f"point masses), not {native.name!r}")
    n = scenario.n_followers
    team = domain_of(scenario)
    plugin, plug = add_team(spec, team, native)
    for act in list(spec.actuators):  # force = g phi ctrl + g psi, computed by the plugin
        plug(act)
    state, signals = row_fields(scenario, native)
    size, nsig = (0, 0) if state is None else (state.size, signals.size)
    if native is not None:
        for i in range(n):
            add_state_actuator(spec, plug, team.element(i, "law"),
                               team.element(i, team.joints[0]), size)
    nu = len(spec.actuators)
    nuserdata = _userdata(n, nu, size, nsig, _n_stale(graph))[1]
    law = law if native is not None else None
    return compile_with_block(
        spec, team, n, nuserdata, plugin,
        lambda model, index: _team_block(scenario, graph, law, native, model, index, code,
                                         nu))


__all__ = ["compile_mixed_scene"]
