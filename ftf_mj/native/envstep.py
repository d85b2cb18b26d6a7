"""One env step of K members compiled: input, physics, checks, then the task's readouts.

``step`` runs, for every member k of a range with ``ops[k]`` (several threads call it on
disjoint ranges: it holds no GIL, ``ftf_mj.envs.core``):

* ``STEP``: the designed input u (the action clipped and scaled, or the compiled law's ctrl)
  checked and written to ``ctrl``; the fault gain g phi and bias g psi the plugin evaluated at
  the step's start read (``Simulation.frame``); ``nstep`` calls of MuJoCo's ``mj_step``; the
  divergence checks of ``Simulation.check`` (the status word, MuJoCo's bad-state warnings,
  non-finite ``qpos`` / ``qvel`` / ``act``, the physical ranges); ``mj_forward``; then the
  task's observation, reward and log (``ftf_mj.native.envtask.observe``);
* ``OBSERVE``: the task's readouts only (the first observation of an episode, after a reset);
* ``SKIP``: nothing.

``mj_step`` and ``mj_forward`` are called through their addresses in the ``libmujoco`` the
bindings load (``functions``), with no GIL: the members' physics run in parallel threads. A
divergence leaves its code in ``status`` (``INPUT``: the input; ``DIVERGED``: a check after
the physics) and the member as it was at that point; ``Simulation.check`` then names it in
Python (the same state, so the same verdict), as ``input_divergence`` does an input.

What a member is, is three rows (``Simulation.step_tables`` fills the simulation's parts,
the env the task's): ``I`` (int64: the data's array addresses and sizes, the userdata
sections, the followers' ctrl, joint and output addresses, the env estimator's act
addresses, where the plugin's stage leaves the leader), ``F`` (float64: the outputs' origin
and scale, the formation offsets, the physical ranges, the graph's intervals), and the shared
task vector ``T``
(``ftf_mj.native.envtask``). ``Simulation.advance`` runs the same physics and checks
(``advance``) for one simulation.
"""

from __future__ import annotations

import ctypes
import math

import mujoco
import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from ftf_mj.native import envtask
from ftf_mj.native.envtask import (
    F_MAX_POSITION,
    F_MAX_SPEED,
    F_ROWS,
    G_OFFSET,
    G_ORIGIN,
    G_SCALE,
    GROW,
)
from ftf_mj.native.layout import LAW_SCRATCH, MAX_CTRL, O_TIME, U_CODE
from ftf_mj.native.plugin import offsets as plugin_offsets
from ftf_mj.native.plugin_abi import library
from ftf_mj.native.pointers import f64, i32, load_f64

jit = numba.njit(cache=True, nogil=True, error_model="numpy")

# -- ops and status ------------------------------------------------------------------------------
SKIP, STEP, OBSERVE = 0, 1, 2
OK, INPUT, DIVERGED = 0, 1, 2

# -- the int row I of a member ---------------------------------------------------------------
(S_MODEL, S_DATA, S_TIME, S_QPOS, S_QVEL, S_ACT, S_CTRL, S_USERDATA, S_SENSORDATA,
 S_WARNING) = range(10)  # addresses (the data's arrays are fixed for its lifetime)
S_NQ, S_NV, S_NA, S_NU, S_NSENSORDATA, S_NUSERDATA = range(10, 16)
S_N = 16  # followers
S_UD_STATUS, S_UD_GAIN, S_UD_BIAS = 17, 18, 19  # userdata sections (``NativeLayout``)
S_LAW = 20  # 1: a compiled law writes ctrl (the action is ignored)
S_LEADER = 21  # userdata index of the leader (3, 2) the plugin's stage last evaluated
#               (``ftf_mj.native.kernels.stage_leader``: the domain's leader kernel, any one)
S_POSITION, S_VELOCITY = 22, 23  # the mjData arrays the outputs are read from: SOURCES
S_ESTIMATE = 24  # 1: the env's estimate is in act (R_ESTIMATE), 0: handed in (X_XHAT)
S_WARN = 25  # 4 codes: MuJoCo's bad-qacc, -qvel, -qpos, -ctrl warnings
S_ROWS = 30  # then one row per follower:
R_CTRL, R_QPOS, R_DOF, R_POSITION, R_VELOCITY = 0, 2, 4, 6, 8  # two entries each
R_ESTIMATE = 10  # act address of the follower's estimate (-1: none)
ROW = 12
#: where an output is read (``ftf_mj.domains.Outputs``): the mjData array's code
SOURCES = {"qpos": 0, "qvel": 1, "sensordata": 2}


def int_row_width(n: int) -> int:
    return S_ROWS + n * ROW


def float_row_width(n: int) -> int:
    """Without the graph's table (``envtask.links_width``), which follows (``T_LINKS``)."""
    return F_ROWS + n * GROW


# -- MuJoCo's functions by address ------------------------------------------------------------

def functions() -> np.ndarray:
    """The addresses of ``mj_step`` and ``mj_forward`` in the library the bindings load."""
    lib = library()
    return np.array([ctypes.cast(lib.mj_step, ctypes.c_void_p).value,
                     ctypes.cast(lib.mj_forward, ctypes.c_void_p).value], dtype=np.int64)


@intrinsic
def _call(typingctx, fn, model, data):
    """Call ``void fn(const mjModel*, mjData*)`` at address ``fn``."""
    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)])
        return context.get_dummy_value()

    return types.void(types.intp, types.intp, types.intp), codegen


# -- the simulation's part ------------------------------------------------------------------------

@jit
def source(I, k, code):
    """The mjData array an output is read from (``SOURCES``)."""
    if code == 0:
        return f64(I[k, S_QPOS], I[k, S_NQ])
    if code == 1:
        return f64(I[k, S_QVEL], I[k, S_NV])
    return f64(I[k, S_SENSORDATA], I[k, S_NSENSORDATA])


@jit
def set_input(I, k, n, u):
    """ctrl = u (n, 2) on the followers' inputs; False (nothing written) if some |u| is not
    below MuJoCo's bound (NaN included): ``Simulation.set_input``'s check."""
    for i in range(n):
        for d in range(2):
            if not abs(u[i, d]) < MAX_CTRL:
                return False
    ctrl = f64(I[k, S_CTRL], I[k, S_NU])
    for i in range(n):
        row = S_ROWS + i * ROW
        ctrl[I[k, row + R_CTRL]] = u[i, 0]
        ctrl[I[k, row + R_CTRL + 1]] = u[i, 1]
    return True


@jit
def checks_pass(I, F, k):
    """``Simulation.check`` as one verdict: the status word clear, none of MuJoCo's bad
    qacc / qvel / qpos / ctrl warnings, finite qpos, qvel, act, every follower joint within
    the physical ranges."""
    ud = f64(I[k, S_USERDATA], I[k, S_NUSERDATA])
    if ud[I[k, S_UD_STATUS] + U_CODE] != 0.0:
        return False
    warn = i32(I[k, S_WARNING], 16)  # (lastinfo, number) per warning
    for w in range(4):
        if warn[2 * I[k, S_WARN + w] + 1] > 0:
            return False
    qpos = f64(I[k, S_QPOS], I[k, S_NQ])
    qvel = f64(I[k, S_QVEL], I[k, S_NV])
    act = f64(I[k, S_ACT], I[k, S_NA])
    for x in qpos:
        if not math.isfinite(x):
            return False
    for x in qvel:
        if not math.isfinite(x):
            return False
    for x in act:
        if not math.isfinite(x):
            return False
    speed, position = F[k, F_MAX_SPEED], F[k, F_MAX_POSITION]
    for i in range(I[k, S_N]):
        row = S_ROWS + i * ROW
        for d in range(2):
            if abs(qvel[I[k, row + R_DOF + d]]) > speed:
                return False
            if abs(qpos[I[k, row + R_QPOS + d]]) > position:
                return False
    return True


@jit
def advance_member(I, F, k, nstep, fns):
    """``nstep`` physics steps, the checks, then ``mj_forward`` (kinematics, sensors and the
    plugin at the new time): OK, or DIVERGED (no ``mj_forward``)."""
    model, data = I[k, S_MODEL], I[k, S_DATA]
    for _ in range(nstep):
        _call(fns[0], model, data)
    if not checks_pass(I, F, k):
        return DIVERGED
    _call(fns[1], model, data)
    return OK


@jit
def advance(I, F, nstep, fns):
    """``advance_member`` of member 0 (``Simulation.advance``)."""
    return advance_member(I, F, 0, nstep, fns)


@jit
def frame(I, k, n, gain, bias):
    """The followers' input gain g phi and bias g psi the plugin evaluated at the last
    ``mj_forward`` (``Simulation.frame``), (n, 2) each."""
    ud = f64(I[k, S_USERDATA], I[k, S_NUSERDATA])
    for i in range(n):
        row = S_ROWS + i * ROW
        for d in range(2):
            a = I[k, row + R_CTRL + d]
            gain[i, d] = ud[I[k, S_UD_GAIN] + a]
            bias[i, d] = ud[I[k, S_UD_BIAS] + a]


@jit
def outputs(I, F, k, n, position, velocity, q, qd, leader):
    """What the followers measure (``Simulation.observe``, Domain.outputs: y = (x - origin)
    scale, y' = x' scale), their joints, and the true leader / x_d (2, 2) at the data's time."""
    qpos = f64(I[k, S_QPOS], I[k, S_NQ])
    qvel = f64(I[k, S_QVEL], I[k, S_NV])
    src_p = source(I, k, I[k, S_POSITION])
    src_v = source(I, k, I[k, S_VELOCITY])
    for i in range(n):
        row = S_ROWS + i * ROW
        g = F_ROWS + i * GROW
        for d in range(2):
            q[i, d] = qpos[I[k, row + R_QPOS + d]]
            qd[i, d] = qvel[I[k, row + R_DOF + d]]
            position[i, d] = (src_p[I[k, row + R_POSITION + d]] - F[k, g + G_ORIGIN + d]) \
                * F[k, g + G_SCALE + d]
            velocity[i, d] = src_v[I[k, row + R_VELOCITY + d]] * F[k, g + G_SCALE + d]
    t = load_f64(I[k, S_TIME])
    # the leader at the data's time: what the domain's leader kernel wrote at the last
    # evaluation (mj_forward), from act (Example A) or an analytic reference
    ud = f64(I[k, S_USERDATA], I[k, S_NUSERDATA])
    b = I[k, S_LEADER]
    leader[0, 0], leader[0, 1] = ud[b], ud[b + 1]
    leader[1, 0], leader[1, 1] = ud[b + 2], ud[b + 3]
    return t


@jit
def estimate(I, k, n, xhat):
    """The env's estimate (n, 2, 2) from act, where the scene integrates it."""
    act = f64(I[k, S_ACT], I[k, S_NA])
    for i in range(n):
        a = I[k, S_ROWS + i * ROW + R_ESTIMATE]
        for j in range(2):
            for d in range(2):
                xhat[i, j, d] = act[a + 2 * j + d]


# -- the loop --------------------------------------------------------------------------------


@jit
def step_member(k, op, nstep, I, F, T, fns, status, X, flat, dictbuf):
    """Member k's op (module docstring); its readouts into its rows of X, flat, dictbuf."""
    n = I[k, S_N]
    if op == SKIP:
        return
    x = X[k]
    if op == STEP:
        u = envtask.inputs(I[k, S_LAW] != 0, x, T, n)
        if I[k, S_LAW] != 0:  # the law's ctrl of the last mj_forward
            ctrl = f64(I[k, S_CTRL], I[k, S_NU])
            for i in range(n):
                row = S_ROWS + i * ROW
                u[i, 0] = ctrl[I[k, row + R_CTRL]]
                u[i, 1] = ctrl[I[k, row + R_CTRL + 1]]
        elif not set_input(I, k, n, u):
            status[k] = INPUT
            envtask.keep_input(x, T, n)
            return
        gain, bias = envtask.frame_views(x, T, n)
        frame(I, k, n, gain, bias)
        envtask.keep_input(x, T, n)
        status[k] = advance_member(I, F, k, nstep, fns)
        if status[k] != OK:
            return
    else:
        status[k] = OK
    position, velocity, q, qd, leader, xhat = envtask.output_views(x, T, n)
    t = outputs(I, F, k, n, position, velocity, q, qd, leader)
    if I[k, S_ESTIMATE] != 0:
        estimate(I, k, n, xhat)
    envtask.observe(op == STEP, t, F[k], T, x, flat[k], dictbuf[k], n)


@jit
def step(ops, nstep, I, F, T, fns, status, X, flat, dictbuf, lo, hi):
    """The ops of members lo .. hi - 1, in this thread (no GIL: the members' physics run in
    parallel when several threads call this on disjoint ranges)."""
    for k in range(lo, hi):
        step_member(k, ops[k], nstep, I, F, T, fns, status, X, flat, dictbuf)


def tables(model, data, native, index, outputs, graph, scenario, law: bool,
           ranges: tuple[float, float], offsets) -> tuple[np.ndarray, np.ndarray]:
    """A simulation's rows of the compiled step: (1, W) int64 (the data's array addresses and
    sizes, the userdata sections, per follower its ctrl, joint, output and estimate addresses)
    and (1, W') float64 (the physical ranges, the analytic leader, the outputs' origin and
    scale, the formation offsets, then the graph's intervals). ``native``: the scene's
    ``NativeLayout``, ``index`` its ``SceneIndex``, ``outputs`` its ``Domain.outputs``."""
    m, d, n = model, data, int(scenario.n_followers)
    I = np.zeros((1, int_row_width(n)), dtype=np.int64)
    row = I[0]
    row[S_MODEL:S_WARNING + 1] = (
        m._address, d._address, d._address + plugin_offsets()[O_TIME], d.qpos.ctypes.data,
        d.qvel.ctypes.data, d.act.ctypes.data, d.ctrl.ctypes.data, d.userdata.ctypes.data,
        d.sensordata.ctypes.data, d.warning.lastinfo.ctypes.data)
    row[S_NQ:S_NUSERDATA + 1] = (m.nq, m.nv, m.na, m.nu, m.nsensordata, m.nuserdata)
    row[S_N] = n
    ud = native.userdata
    row[S_UD_STATUS], row[S_UD_GAIN], row[S_UD_BIAS] = ud["status"], ud["gain"], ud["bias"]
    row[S_LAW] = int(law)
    row[S_LEADER] = ud["scratch"] + LAW_SCRATCH * n  # the stage's leader (kernels.stage_leader)
    row[S_POSITION], row[S_VELOCITY] = SOURCES[outputs.position], SOURCES[outputs.velocity]
    row[S_ESTIMATE] = int(native.estimate_adr is not None)
    row[S_WARN:S_WARN + 4] = warning_codes()
    rows = row[S_ROWS:].reshape(n, ROW)
    rows[:, R_CTRL:R_CTRL + 2] = native.inputs
    rows[:, R_QPOS:R_QPOS + 2] = index.qpos_adr
    rows[:, R_DOF:R_DOF + 2] = index.dof_adr
    rows[:, R_POSITION:R_POSITION + 2] = outputs.position_adr
    rows[:, R_VELOCITY:R_VELOCITY + 2] = outputs.velocity_adr
    rows[:, R_ESTIMATE] = -1 if native.estimate_adr is None else native.estimate_adr
    schedule = graph.schedule
    if schedule is None:
        links = envtask.links([0.0], [graph.pinning], [graph.adjacency])
    else:
        links = envtask.links(schedule.starts, schedule.pinning, schedule.adjacency)
    F = np.zeros((1, float_row_width(n) + links.size))
    f = F[0]
    f[F_MAX_SPEED], f[F_MAX_POSITION] = ranges
    g = f[F_ROWS:F_ROWS + n * GROW].reshape(n, GROW)
    g[:, G_ORIGIN:G_ORIGIN + 2] = outputs.origin
    g[:, G_SCALE:G_SCALE + 2] = outputs.scale
    g[:, G_OFFSET:G_OFFSET + 2] = offsets
    f[float_row_width(n):] = links
    return I, F


def warning_codes() -> tuple[int, int, int, int]:
    """MuJoCo's bad-qacc, bad-qvel, bad-qpos, bad-ctrl warning codes (``S_WARN``)."""
    w = mujoco.mjtWarning
    return (int(w.mjWARN_BADQACC), int(w.mjWARN_BADQVEL), int(w.mjWARN_BADQPOS),
            int(w.mjWARN_BADCTRL))


__all__ = ["DIVERGED", "INPUT", "OBSERVE", "OK", "SKIP", "SOURCES", "STEP", "advance",
           "float_row_width", "functions", "int_row_width", "step", "tables",
           "warning_codes"]
