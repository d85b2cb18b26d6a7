"""The engine plugin's callbacks: MuJoCo's raw pointers onto the world's and the law's kernels.

An ftf_mj scene instantiates one MuJoCo engine plugin per team (``<extension><plugin
plugin="ftf_mj.<domain>[.<law>]"><instance name="team"/>``, ``ftf_mj.native.scene``); the
followers' inputs, their controller states and Example A's leader are actuators of that
instance. ``ftf_mj.native.plugin`` compiles, per (domain, law) pair, numba ``cfunc``s that
call the functions below with this process's struct offsets as constants and the pair's
kernels as arguments (the domain's world template and plant terms, the law's kernel), so
that nothing is dispatched at run time. MuJoCo calls them (``mj_forwardSkip``, MuJoCo 4.2) at
every evaluation of the dynamics, i.e. at every RK4 stage:

=====================  ============================  =========================================
plugin callback        where MuJoCo calls it         what runs
=====================  ============================  =========================================
``compute(PASSIVE)``   ``mj_passive``, after the     the plant terms (friction / drift,
                       passive forces                disturbances) added to ``qfrc_passive``
``actuator_act_dot``   ``mj_fwdActuation``, after    the stage's fault gains g phi and biases
                       the built-in act_dot, before  g psi, the leader, the markers, then (by
                       any actuator force            mode) estimator + law -> ``ctrl`` and the
                                                     state derivatives -> ``act_dot``
``compute(ACTUATOR)``  ``mj_fwdActuation``, after    the followers' inputs' force
                       the built-in forces           g phi ctrl + g psi (``actuator_force``)
``init``               ``mj_makeData``, a copy       remembers the data (``plugin_data``)
``reset``              ``mj_resetData`` (and so      the keyframe ``initial``: t = 0, joints,
                       ``MjData(model)``)            leader and controller states
=====================  ============================  =========================================

This is the order the former ``mjcb_passive`` / ``mjcb_control`` / ``mjcb_act_gain`` /
``mjcb_act_bias`` / ``mjcb_act_dyn`` callbacks ran in, on the same inputs (nothing the law
reads changes between ``mjcb_control`` and the act_dot stage), so every number is the same;
nothing is process-global. The input force is computed as MuJoCo computes a built-in
actuator's, ``gain * ctrl`` then ``+ bias``, with ctrl read as ``0`` when any ctrl is bad
(MuJoCo's ``mjWARN_BADCTRL`` rule).

A block belongs to one instance (``H_INSTANCE``); a model without one (a plugin instance whose
model carries no ftf_mj block, e.g. while MuJoCo compiles the scene) is left alone.
"""

from __future__ import annotations

import numba
from numba import types

from ftf_mj.native import kernels
from ftf_mj.native.common import template
from ftf_mj.native.estimate import estimate
from ftf_mj.native.layout import (
    H_INSTANCE,
    H_NA,
    H_NBODY,
    H_NMOCAP,
    H_NQ,
    H_NSITE,
    H_NU,
    H_NUSERDATA,
    H_NV,
    H_RESET_KEY,
    HEADER,
    MAGIC,
    O_ACT,
    O_ACT_DOT,
    O_ACTUATOR_FORCE,
    O_CTRL,
    O_CVEL,
    O_KEY_ACT,
    O_KEY_CTRL,
    O_KEY_MPOS,
    O_KEY_MQUAT,
    O_KEY_QPOS,
    O_KEY_QVEL,
    O_KEY_TIME,
    O_MOCAP_POS,
    O_MOCAP_QUAT,
    O_NNUMERIC,
    O_NUMERIC_ADR,
    O_NUMERIC_DATA,
    O_NUMERIC_SIZE,
    O_NUSERDATA,
    O_PLUGIN_DATA,
    O_QFRC_PASSIVE,
    O_QPOS,
    O_QVEL,
    O_SITE_XPOS,
    O_SUBTREE_COM,
    O_TIME,
    O_USERDATA,
)
from ftf_mj.native.plugin_abi import ACTUATOR, PASSIVE
from ftf_mj.native.pointers import f64, i32, i64, load_f64, load_i32, load_i64

jit = numba.njit(cache=True, error_model="numpy")
# the cfuncs' C signatures (mjplugin.h), pointers as integers
SIG_NSTATE = types.intc(types.intp, types.intc)
SIG_INIT = types.intc(types.intp, types.intp, types.intc)
SIG_RESET = types.void(types.intp, types.intp, types.intp, types.intc)
SIG_COMPUTE = types.void(types.intp, types.intp, types.intc, types.intc)
SIG_ACT_DOT = types.void(types.intp, types.intp, types.intc)


@jit
def parameters(m, off, instance):
    """The parameter block of plugin instance ``instance`` (a custom numeric of the model), or
    an empty array when the model has none."""
    n = load_i32(m + off[O_NNUMERIC])
    if n < 1:
        return f64(0, 0)
    sizes = i32(load_i64(m + off[O_NUMERIC_SIZE]), n)
    adrs = i32(load_i64(m + off[O_NUMERIC_ADR]), n)
    data = load_i64(m + off[O_NUMERIC_DATA])
    nuserdata = load_i32(m + off[O_NUSERDATA])
    for k in range(n):
        if sizes[k] < HEADER:
            continue
        block = f64(data + 8 * adrs[k], sizes[k])
        if block[0] == MAGIC and block[H_INSTANCE] == instance \
                and nuserdata >= block[H_NUSERDATA]:
            return block
    return f64(0, 0)


@jit
def _data(d, off, field, n):
    return f64(load_i64(d + off[field]), n)


@jit
def nstate(m, instance):
    """No plugin state: the controller states are MuJoCo's ``act``, the scratch ``userdata``."""
    return 0


@jit
def init(m, d, instance, off):
    """A new (or copied-into) mjData: store its own address as the instance's plugin data,
    which MuJoCo hands to ``reset`` (reset receives no mjData)."""
    i64(load_i64(d + off[O_PLUGIN_DATA]), instance + 1)[instance] = d
    return 0


@jit
def reset(m, d, instance, off):
    """``mj_resetData``: after MuJoCo's reset, the keyframe the block names (the closed loop
    at t = 0, as ``mj_resetDataKeyframe`` sets it); ``d``: the plugin data (``init``)."""
    if d == 0:
        return
    P = parameters(m, off, instance)
    if P.size == 0 or P[H_RESET_KEY] < 0:
        return
    key = int(P[H_RESET_KEY])
    nq, nv, na, nu, nmocap = int(P[H_NQ]), int(P[H_NV]), int(P[H_NA]), int(P[H_NU]), int(
        P[H_NMOCAP])
    f64(d + off[O_TIME], 1)[0] = f64(load_i64(m + off[O_KEY_TIME]), key + 1)[key]
    for field, source, n in ((O_QPOS, O_KEY_QPOS, nq), (O_QVEL, O_KEY_QVEL, nv),
                             (O_ACT, O_KEY_ACT, na), (O_MOCAP_POS, O_KEY_MPOS, 3 * nmocap),
                             (O_MOCAP_QUAT, O_KEY_MQUAT, 4 * nmocap), (O_CTRL, O_KEY_CTRL, nu)):
        dst = _data(d, off, field, n)
        src = f64(load_i64(m + off[source]) + 8 * key * n, n)
        for k in range(n):
            dst[k] = src[k]


@template
def compute(m, d, instance, bit, off, plant):
    """``compute``: the plant terms (passive bit) or the inputs' forces (actuator bit)."""
    P = parameters(m, off, instance)
    if P.size == 0:
        return
    ud = _data(d, off, O_USERDATA, int(P[H_NUSERDATA]))
    if bit == PASSIVE:
        nq, nv = int(P[H_NQ]), int(P[H_NV])
        plant(P, load_f64(d + off[O_TIME]), _data(d, off, O_QPOS, nq), _data(d, off, O_QVEL, nv),
              _data(d, off, O_QFRC_PASSIVE, nv), ud)
    elif bit == ACTUATOR:
        nu = int(P[H_NU])
        kernels.input_forces(P, _data(d, off, O_CTRL, nu), _data(d, off, O_ACTUATOR_FORCE, nu),
                             ud)


@template
def act_dot(m, d, instance, off, faults, leader, markers, measure, laws, law0, law1, kinds):
    """``actuator_act_dot``: the world and the law at this stage (``kernels.stage`` with the
    domain's kernels, the law's and the registered fault kinds' ``kinds``), then the states'
    derivatives into ``act_dot``."""
    P = parameters(m, off, instance)
    if P.size == 0:
        return
    nq, nv, na, nu = int(P[H_NQ]), int(P[H_NV]), int(P[H_NA]), int(P[H_NU])
    ud = _data(d, off, O_USERDATA, int(P[H_NUSERDATA]))
    kernels.stage(P, load_f64(d + off[O_TIME]), _data(d, off, O_QPOS, nq),
                  _data(d, off, O_QVEL, nv), _data(d, off, O_ACT, na),
                  _data(d, off, O_SITE_XPOS, 3 * int(P[H_NSITE])),
                  _data(d, off, O_CVEL, 6 * int(P[H_NBODY])),
                  _data(d, off, O_SUBTREE_COM, 3 * int(P[H_NBODY])),
                  _data(d, off, O_MOCAP_POS, 3 * int(P[H_NMOCAP])), _data(d, off, O_CTRL, nu),
                  ud, kinds, faults, leader, markers, measure, laws, law0, law1)
    kernels.write_act_dot(P, _data(d, off, O_ACT_DOT, na), ud)
    # the env's own estimator, where the scene has one (ftf_mj.native.estimate)
    estimate(P, load_f64(d + off[O_TIME]), _data(d, off, O_ACT, na), _data(d, off, O_ACT_DOT, na),
             ud)


__all__ = ["SIG_ACT_DOT", "SIG_COMPUTE", "SIG_INIT", "SIG_NSTATE", "SIG_RESET", "act_dot",
           "compute", "init", "nstate", "parameters", "reset"]
