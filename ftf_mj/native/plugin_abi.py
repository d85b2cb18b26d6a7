"""MuJoCo's engine-plugin ABI from Python: the ``mjpPlugin`` struct and its registration.

``register_plugin(name, functions)`` fills an ``mjpPlugin`` (``mujoco/include/mujoco/
mjplugin.h``: name, nattribute, attributes, capabilityflags, needstage, then the function
pointers nstate, nsensordata, init, destroy, copy, reset, compute, advance, visualize,
actuator_act_dot and five for signed distance fields) and hands it to ``mjp_registerPlugin`` of
the ``libmujoco`` the bindings load (the library next to ``mujoco/__init__.py``), which copies
it into MuJoCo's process-wide table of plugin *types*. Instances are per model (an MJCF
``<extension><plugin plugin="NAME"><instance .../>``); a model that instantiates none never
calls the functions.

The functions are raw C function pointers (here: numba ``cfunc`` addresses). MuJoCo cannot
unregister a plugin, and registering a name again with other functions is an error inside
MuJoCo, so a name is registered once per process (``registered`` tells whether it is).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import threading

import mujoco

#: mjtPluginCapabilityBit
ACTUATOR, SENSOR, PASSIVE = 1, 2, 4

_P = ctypes.c_void_p
_INT = ctypes.c_int
#: name -> ctypes function type of the ``mjpPlugin`` field
SIGNATURES = {
    "nstate": ctypes.CFUNCTYPE(_INT, _P, _INT),
    "nsensordata": ctypes.CFUNCTYPE(_INT, _P, _INT, _INT),
    "init": ctypes.CFUNCTYPE(_INT, _P, _P, _INT),
    "destroy": ctypes.CFUNCTYPE(None, _P, _INT),
    "copy": ctypes.CFUNCTYPE(None, _P, _P, _P, _INT),
    "reset": ctypes.CFUNCTYPE(None, _P, _P, _P, _INT),
    "compute": ctypes.CFUNCTYPE(None, _P, _P, _INT, _INT),
    "advance": ctypes.CFUNCTYPE(None, _P, _P, _INT),
    "visualize": ctypes.CFUNCTYPE(None, _P, _P, _P, _P, _INT),
    "actuator_act_dot": ctypes.CFUNCTYPE(None, _P, _P, _INT),
}


class MjpPlugin(ctypes.Structure):
    """``mjpPlugin`` of mjplugin.h, field for field."""

    _fields_ = ([("name", ctypes.c_char_p), ("nattribute", _INT),
                 ("attributes", ctypes.POINTER(ctypes.c_char_p)), ("capabilityflags", _INT),
                 ("needstage", _INT)]
                + list(SIGNATURES.items())
                + [(name, _P) for name in ("sdf_distance", "sdf_gradient", "sdf_staticdistance",
                                           "sdf_attribute", "sdf_aabb")])


_state: dict = {}
_lock = threading.RLock()
_keep: list = []  # what MuJoCo's table points into lives as long as the process


def library() -> ctypes.CDLL:
    """The MuJoCo shared library the bindings use."""
    if "lib" not in _state:
        path = os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")
        lib = ctypes.CDLL(path)
        lib.mjp_defaultPlugin.argtypes = [ctypes.POINTER(MjpPlugin)]
        lib.mjp_registerPlugin.argtypes = [ctypes.POINTER(MjpPlugin)]
        lib.mjp_registerPlugin.restype = _INT
        lib.mjp_getPlugin.argtypes = [ctypes.c_char_p, ctypes.POINTER(_INT)]
        lib.mjp_getPlugin.restype = _P
        _state["lib"] = lib
    return _state["lib"]


def registered(name: str) -> int:
    """The slot of plugin type ``name`` in MuJoCo's table, or -1 when it is not registered."""
    slot = _INT(-1)
    found = library().mjp_getPlugin(name.encode(), ctypes.byref(slot))
    return slot.value if found else -1


def _noop_functions() -> dict[str, int]:
    """ctypes callbacks that do nothing (a probe plugin whose instances are never stepped)."""
    py = {"nstate": SIGNATURES["nstate"](lambda m, i: 0),
          "init": SIGNATURES["init"](lambda m, d, i: 0),
          "reset": SIGNATURES["reset"](lambda m, s, p, i: None),
          "compute": SIGNATURES["compute"](lambda m, d, i, bit: None)}
    _keep.append(py)
    return {k: ctypes.cast(f, _P).value for k, f in py.items()}


def register_plugin(name: str, functions: dict[str, int] | None = None, *,
                    capabilities: int = PASSIVE, attributes: tuple[str, ...] = (),
                    python: bool = False) -> int:
    """Register plugin type ``name`` with ``functions`` (field name -> C function address);
    ``python=True``: do-nothing callbacks instead. Returns the slot; a name that is already
    registered is returned as it is (its functions are not replaced)."""
    with _lock:
        slot = registered(name)
        if slot >= 0:
            return slot
        functions = _noop_functions() if python else dict(functions or {})
        unknown = set(functions) - set(SIGNATURES)
        if unknown:
            raise ValueError(f"mjpPlugin has no function fields {sorted(unknown)}")
        plugin = MjpPlugin()
        library().mjp_defaultPlugin(ctypes.byref(plugin))
        encoded = name.encode()
        attrs = (ctypes.c_char_p * max(1, len(attributes)))(*[a.encode() for a in attributes])
        plugin.name = encoded
        plugin.nattribute = len(attributes)
        plugin.attributes = attrs
        plugin.capabilityflags = capabilities
        for field, address in functions.items():
            setattr(plugin, field, SIGNATURES[field](address))
        _keep.append((plugin, encoded, attrs))
        return library().mjp_registerPlugin(ctypes.byref(plugin))


_CALLBACKS = ("control", "passive", "act_gain", "act_bias", "act_dyn")


@contextlib.contextmanager
def compiling():
    """Compile a model with the process's ``mjcb_*`` callbacks unset, then put them back.

    MuJoCo's compiler evaluates the model (``mj_setConst``) and so calls the global callbacks;
    a Python callback set with ``mujoco.set_mjcb_control`` cannot be called there (the
    bindings know no Python object for the compiler's own model: "engine error: Python
    exception raised"), so in MuJoCo 4.2 no model compiles while one is set. ftf_mj's own
    compiles (the scene, the struct probe) are not the user's business: the user's callbacks
    are left out of them and are the same objects again afterwards. The callbacks are
    process-global, so another thread's ``mj_step`` during these milliseconds runs without
    them (the price of compiling while they are set at all)."""
    with _lock:
        saved = {name: getattr(mujoco, f"get_mjcb_{name}")() for name in _CALLBACKS}
        saved = {name: cb for name, cb in saved.items() if cb is not None}
        for name in saved:
            getattr(mujoco, f"set_mjcb_{name}")(None)
        try:
            yield
        finally:
            for name, cb in saved.items():
                getattr(mujoco, f"set_mjcb_{name}")(cb)


__all__ = ["ACTUATOR", "PASSIVE", "SENSOR", "MjpPlugin", "compiling", "register_plugin",
           "registered"]
