"""MuJoCo's native callbacks for ftf_mj scenes: compiled, process-global, inert for other models.

``install()`` sets ``mjcb_control``, ``mjcb_passive``, ``mjcb_act_gain``, ``mjcb_act_bias`` and
``mjcb_act_dyn`` to numba ``cfunc`` trampolines, so that ``mj_step`` (and ``mujoco.rollout``,
and MuJoCo's viewer) runs the paper's world with no Python inside:

* ``mjcb_passive``: the plant terms (friction or drift, disturbances) added to ``qfrc_passive``
  at every integrator stage;
* ``mjcb_control``: the fault gains g(x,t) phi(t) and biases g(x,t) psi(t) of the stage, the
  leader, and (native law) the controller: ``ctrl`` and the state derivatives;
* ``mjcb_act_gain`` / ``mjcb_act_bias``: the follower inputs' user gain and bias;
* ``mjcb_act_dyn``: the controller states' and the leader's derivatives into ``act_dot``.

A mixed team's block (``H_DOMAIN = MIXED``) runs ``ftf_mj.native.mixed_kernels`` instead of
``kernels.control`` and ``kernels.plant_force``.

Callbacks are global to the process. Each one first reads the model's parameter block
(``ftf_mj.native.layout``): a model without one (any other MuJoCo model, e.g. Gymnasium's
``Reacher-v5``) gets exactly what MuJoCo does without a callback (gain 1, bias 0, act_dot 0,
nothing else touched). Everything is read per model and per data, so different scenarios run
side by side, in threads too. Callbacks that were installed by someone else are replaced; the
previous ones are returned by ``install`` for the record.

The heavy kernels are compiled once and cached on disk (numba ``cache=True``); the trampolines,
which carry this process's struct offsets (``ftf_mj.native.mjstruct``) as constants, are
compiled at ``install``. Numba invalidates a cached function only when its own file changes,
not when a kernel it calls (in another file) does, so this module keys the caches on a hash of
every compiled source (``kernel_sources_key``): when it changes, the stale caches of
``ftf_mj/native`` and ``ftf_mj/controllers`` are removed at import, before anything compiles,
and the trampolines' generated module gets a new name.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import sys
import threading
from pathlib import Path

import mujoco
import numba
from numba import types

from ftf_mj.native import kernels, mixed_kernels
from ftf_mj.native.layout import (
    H_DOMAIN,
    H_NA,
    H_NBODY,
    H_NMOCAP,
    H_NQ,
    H_NSITE,
    H_NU,
    H_NUSERDATA,
    H_NV,
    H_UD_BIAS,
    H_UD_GAIN,
    HEADER,
    MAGIC,
    MIXED,
    O_ACT,
    O_ACT_DOT,
    O_CTRL,
    O_CVEL,
    O_MOCAP_POS,
    O_NNUMERIC,
    O_NUMERIC_ADR,
    O_NUMERIC_DATA,
    O_NUMERIC_SIZE,
    O_NUSERDATA,
    O_QFRC_PASSIVE,
    O_QPOS,
    O_QVEL,
    O_SITE_XPOS,
    O_SUBTREE_COM,
    O_TIME,
    O_USERDATA,
)
from ftf_mj.native.mjstruct import probe
from ftf_mj.native.pointers import f64, i32, load_f64, load_i32, load_i64

jit = numba.njit(cache=True, error_model="numpy")
_EMPTY_ADDRESS = 0
_PACKAGE = Path(__file__).resolve().parent.parent  # ftf_mj/
_COMPILED_DIRS = ("native", "controllers")  # where the numba kernels live


def kernel_sources_key() -> str:
    """A hash of every source file in ftf_mj/native and ftf_mj/controllers that uses numba."""
    digest = hashlib.sha256()
    for folder in _COMPILED_DIRS:
        for path in sorted((_PACKAGE / folder).glob("*.py")):
            text = path.read_bytes()
            if b"jit" in text or b"numba" in text:
                digest.update(path.name.encode() + b"\0" + text)
    return digest.hexdigest()[:16]


def _drop_stale_caches(key: str) -> None:
    """Remove numba's cache files of the compiled folders when the sources' key changed (a
    kernel edited in one file would otherwise stay inlined, stale, in its callers' caches)."""
    marker = _PACKAGE / "native" / "__pycache__" / "kernel-sources.key"
    try:
        if marker.exists() and marker.read_text() == key:
            return
        for folder in _COMPILED_DIRS:
            for pattern in ("*.nbi", "*.nbc"):
                for path in (_PACKAGE / folder / "__pycache__").glob(pattern):
                    path.unlink(missing_ok=True)
        marker.parent.mkdir(parents=True, exist_ok=True)
        tmp = marker.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(key)
        os.replace(tmp, marker)
    except OSError:  # a read-only install: its sources do not change either
        pass


_SOURCES_KEY = kernel_sources_key()
_drop_stale_caches(_SOURCES_KEY)


@jit
def parameters(m, off):
    """The model's parameter block, or an empty array when m is not an ftf_mj model."""
    if load_i32(m + off[O_NNUMERIC]) < 1:
        return f64(_EMPTY_ADDRESS, 0)
    size = i32(load_i64(m + off[O_NUMERIC_SIZE]), 1)[0]
    if size < HEADER:
        return f64(_EMPTY_ADDRESS, 0)
    adr = i32(load_i64(m + off[O_NUMERIC_ADR]), 1)[0]
    block = f64(load_i64(m + off[O_NUMERIC_DATA]) + 8 * adr, size)
    if block[0] != MAGIC or load_i32(m + off[O_NUSERDATA]) < block[H_NUSERDATA]:
        return f64(_EMPTY_ADDRESS, 0)
    return block


@jit
def _data(d, off, field, n):
    return f64(load_i64(d + off[field]), n)


@jit
def control_callback(m, d, off):
    P = parameters(m, off)
    if P.size == 0:
        return
    nq, nv, na, nu = int(P[H_NQ]), int(P[H_NV]), int(P[H_NA]), int(P[H_NU])
    args = (P, load_f64(d + off[O_TIME]), _data(d, off, O_QPOS, nq), _data(d, off, O_QVEL, nv),
            _data(d, off, O_ACT, na), _data(d, off, O_SITE_XPOS, 3 * int(P[H_NSITE])),
            _data(d, off, O_CVEL, 6 * int(P[H_NBODY])),
            _data(d, off, O_SUBTREE_COM, 3 * int(P[H_NBODY])),
            _data(d, off, O_MOCAP_POS, 3 * int(P[H_NMOCAP])), _data(d, off, O_CTRL, nu),
            _data(d, off, O_USERDATA, int(P[H_NUSERDATA])))
    if P[H_DOMAIN] == MIXED:  # a team of two kinds: the per-kind dispatch
        mixed_kernels.control(*args)
    else:
        kernels.control(*args)


@jit
def passive_callback(m, d, off):
    P = parameters(m, off)
    if P.size == 0:
        return
    nq, nv = int(P[H_NQ]), int(P[H_NV])
    args = (P, load_f64(d + off[O_TIME]), _data(d, off, O_QPOS, nq), _data(d, off, O_QVEL, nv),
            _data(d, off, O_QFRC_PASSIVE, nv), _data(d, off, O_USERDATA, int(P[H_NUSERDATA])))
    if P[H_DOMAIN] == MIXED:
        mixed_kernels.plant_force(*args)
    else:
        kernels.plant_force(*args)


@jit
def gain_callback(m, d, i, off):
    P = parameters(m, off)
    if P.size == 0:
        return 1.0  # MuJoCo's user gain without a callback
    return _data(d, off, O_USERDATA, int(P[H_NUSERDATA]))[int(P[H_UD_GAIN]) + i]


@jit
def bias_callback(m, d, i, off):
    P = parameters(m, off)
    if P.size == 0:
        return 0.0
    return _data(d, off, O_USERDATA, int(P[H_NUSERDATA]))[int(P[H_UD_BIAS]) + i]


@jit
def act_dyn_callback(m, d, i, off):
    P = parameters(m, off)
    if P.size == 0:
        return 0.0
    return kernels.act_dot(P, i, _data(d, off, O_ACT_DOT, int(P[H_NA])),
                           _data(d, off, O_USERDATA, int(P[H_NUSERDATA])))


_lock = threading.Lock()
_installed: dict[str, object] = {}


def _offsets_cache() -> Path:
    """A file per MuJoCo build (version, library path, size and mtime) for the probed offsets."""
    lib = Path(mujoco.__file__).parent
    libs = sorted(lib.glob("libmujoco*"))
    stamp = [mujoco.__version__] + [f"{p.name}:{p.stat().st_size}:{p.stat().st_mtime_ns}"
                                    for p in libs]
    key = hashlib.sha256(json.dumps(stamp).encode()).hexdigest()[:16]
    return Path(__file__).parent / "__pycache__" / f"mjstruct-{key}.json"


def offsets() -> tuple[int, ...]:
    """This process's struct offsets: probed once per MuJoCo build, then read from a small
    cache file next to numba's (re-probed if the file is missing or unreadable)."""
    if "offsets" not in _installed:
        path = _offsets_cache()
        try:
            values = tuple(int(v) for v in json.loads(path.read_text()))
        except (OSError, ValueError, TypeError):
            values = tuple(int(v) for v in probe().as_array())
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(json.dumps(list(values)))
                os.replace(tmp, path)
            except OSError:  # a read-only install: probe every time
                pass
        _installed["offsets"] = values
    return _installed["offsets"]  # type: ignore[return-value]


_VOID = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
_SCALAR = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)


def _trampolines(off: tuple[int, ...]) -> dict[str, object]:
    """cfuncs with this process's offsets as constants (compiled here, not cached)."""
    void = types.void(types.intp, types.intp)
    scalar = types.float64(types.intp, types.intp, types.int32)

    @numba.cfunc(void)
    def control(m, d):
        control_callback(m, d, off)

    @numba.cfunc(void)
    def passive(m, d):
        passive_callback(m, d, off)

    @numba.cfunc(scalar)
    def act_gain(m, d, i):
        return gain_callback(m, d, i, off)

    @numba.cfunc(scalar)
    def act_bias(m, d, i):
        return bias_callback(m, d, i, off)

    @numba.cfunc(scalar)
    def act_dyn(m, d, i):
        return act_dyn_callback(m, d, i, off)

    return {"control": control, "passive": passive, "act_gain": act_gain,
            "act_bias": act_bias, "act_dyn": act_dyn}


_SETTERS = {
    "control": (mujoco.set_mjcb_control, mujoco.get_mjcb_control, _VOID),
    "passive": (mujoco.set_mjcb_passive, mujoco.get_mjcb_passive, _VOID),
    "act_gain": (mujoco.set_mjcb_act_gain, mujoco.get_mjcb_act_gain, _SCALAR),
    "act_bias": (mujoco.set_mjcb_act_bias, mujoco.get_mjcb_act_bias, _SCALAR),
    "act_dyn": (mujoco.set_mjcb_act_dyn, mujoco.get_mjcb_act_dyn, _SCALAR),
}


_GENERATED = '''"""ftf_mj's MuJoCo callbacks for one MuJoCo build (generated; safe to delete)."""
import numba
from numba import types

from ftf_mj.native.callbacks import (act_dyn_callback, bias_callback, control_callback,
                                     gain_callback, passive_callback)

OFF = {offsets!r}
VOID = types.void(types.intp, types.intp)
SCALAR = types.float64(types.intp, types.intp, types.int32)


@numba.cfunc(VOID, cache=True)
def control(m, d):
    control_callback(m, d, OFF)


@numba.cfunc(VOID, cache=True)
def passive(m, d):
    passive_callback(m, d, OFF)


@numba.cfunc(SCALAR, cache=True)
def act_gain(m, d, i):
    return gain_callback(m, d, i, OFF)


@numba.cfunc(SCALAR, cache=True)
def act_bias(m, d, i):
    return bias_callback(m, d, i, OFF)


@numba.cfunc(SCALAR, cache=True)
def act_dyn(m, d, i):
    return act_dyn_callback(m, d, i, OFF)
'''


def _cached_trampolines(off: tuple[int, ...]) -> dict[str, object] | None:
    """The trampolines from a generated module with the offsets as literals, so that numba
    can cache them on disk (the file name carries a hash of the offsets); None if the cache
    directory is not writable."""
    import importlib.util

    key = hashlib.sha256((repr(off) + _SOURCES_KEY).encode()).hexdigest()[:16]
    root = Path(os.environ.get("FTF_MJ_CACHE_DIR", Path.home() / ".cache" / "ftf_mj"))
    path = root / f"callbacks_{key}.py"
    try:
        source = _GENERATED.format(offsets=off)
        if not path.exists() or path.read_text() != source:
            root.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(source)
            os.replace(tmp, path)
        name = f"ftf_mj_callbacks_{key}"
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # numba's cache finds the module by name
        spec.loader.exec_module(module)
    except Exception:  # an unwritable or damaged cache: compile in this process instead
        return None
    return {name: getattr(module, name) for name in _SETTERS}


def install() -> None:
    """Install the five callbacks (once per process; later calls re-install them if someone
    replaced them)."""
    with _lock:
        if "functions" not in _installed:
            off = offsets()
            funcs = _cached_trampolines(off) or _trampolines(off)
            _installed["functions"] = funcs
            _installed["pointers"] = {name: _SETTERS[name][2](funcs[name].address)
                                      for name in funcs}
        pointers = _installed["pointers"]
        for name, (setter, getter, _) in _SETTERS.items():
            current = getter()
            if current is None or ctypes.cast(current, ctypes.c_void_p).value != \
                    ctypes.cast(pointers[name], ctypes.c_void_p).value:
                setter(pointers[name])


def installed() -> bool:
    """Whether MuJoCo's callbacks are ftf_mj's right now."""
    pointers = _installed.get("pointers")
    if not pointers:
        return False
    for name, (_, getter, _) in _SETTERS.items():
        current = getter()
        if current is None or ctypes.cast(current, ctypes.c_void_p).value != \
                ctypes.cast(pointers[name], ctypes.c_void_p).value:
            return False
    return True


__all__ = ["install", "installed", "offsets", "parameters"]
