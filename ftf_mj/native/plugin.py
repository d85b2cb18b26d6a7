"""The engine plugin of a (domain, law) pair: compiled once, cached on disk, registered once.

``plugin_for(domain, law)`` returns the name of the MuJoCo engine plugin that runs ``law`` (a
``ftf_mj.controllers.compiled.NativeLaw``, or None: ctrl from outside) on ``domain``'s
scenes, ``ftf_mj.<domain>.<law>`` (``ftf_mj.<domain>`` without a law). On first use in a
process it composes the plugin's callbacks (``ftf_mj.native.engine``) from the kernels each
side declares: the domain's world (``Domain.native_kernels``: ``plant_force``, ``leader``,
``markers``, ``measure``, and for a team of parts ``faults`` and ``laws``),
the law's kernel(s) and the kernel of any registered fault kind its scene uses
(``ftf_mj.faults.register_fault_kind``; the plugin's name then ends in ``+<kind>``), as numba
``cfunc``s with this process's struct offsets (``ftf_mj.native.mjstruct``) as literals, and
registers them with MuJoCo (``ftf_mj.native.plugin_abi``). Nothing is dispatched at run time
and nothing is global to the process but the plugin *type*: instances are per model, so other
models, other plugins and a user's own ``mjcb_*`` callbacks are untouched.

The cfuncs live in a generated module, one per pair and MuJoCo build, under
``$FTF_MJ_CACHE_DIR`` (default ``~/.cache/ftf_mj``), so numba caches them on disk; its name
carries a hash of the offsets and of every source compiled into it (the package's compiled
sources and the law's kernel files), so an edited kernel is never run stale. Numba itself
invalidates a cached function only when its own file changes, not when a kernel it calls (in
another file) does, so the package's caches are keyed on a hash of every compiled source
(``kernel_sources_key``): when it changes, the stale caches of ``ftf_mj/native``,
``ftf_mj/controllers`` and ``ftf_mj/domains`` are removed at import, before anything compiles.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import json
import os
import re
import sys
import threading
import types
from pathlib import Path

import mujoco

from ftf_mj.controllers.compiled import NATIVE_LAWS
from ftf_mj.domains import domain_of
from ftf_mj.errors import ConfigError
from ftf_mj.faults import FAULT_KINDS
from ftf_mj.native import mjstruct
from ftf_mj.native.kernels import no_law
from ftf_mj.native.plugin_abi import ACTUATOR, PASSIVE, compiling, register_plugin, registered

_PACKAGE = Path(__file__).resolve().parent.parent  # ftf_mj/
_COMPILED_DIRS = ("native", "controllers", "domains")  # where the package's kernels live
#: the callbacks the plugin provides (``mjpPlugin`` fields) and their cfuncs' names below
_FIELDS = ("nstate", "init", "reset", "compute", "actuator_act_dot")


def kernel_sources_key() -> str:
    """A hash of every source file in ftf_mj/native, ftf_mj/controllers and ftf_mj/domains
    that uses numba."""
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

_lock = threading.RLock()
_state: dict[str, object] = {}
#: plugin name -> (the kernels it was compiled with, its cfuncs): registered in this process
_PLUGINS: dict[str, tuple[tuple, dict]] = {}


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _offsets_cache() -> Path:
    """A file per MuJoCo build (version, library path, size and mtime, the probed fields)."""
    lib = Path(mujoco.__file__).parent
    libs = sorted(lib.glob("libmujoco*"))
    stamp = [mujoco.__version__] + [f"{p.name}:{p.stat().st_size}:{p.stat().st_mtime_ns}"
                                    for p in libs]
    stamp += [mjstruct.MODEL_SIZES, mjstruct.MODEL_ARRAYS, mjstruct.DATA_ARRAYS]
    key = hashlib.sha256(json.dumps(stamp).encode()).hexdigest()[:16]
    return Path(__file__).parent / "__pycache__" / f"mjstruct-{key}.json"


def offsets() -> tuple[int, ...]:
    """This process's struct offsets: probed once per MuJoCo build, then read from a small
    cache file next to numba's (re-probed if the file is missing or unreadable)."""
    with _lock:
        if "offsets" not in _state:
            path = _offsets_cache()
            try:
                values = tuple(int(v) for v in json.loads(path.read_text()))
            except (OSError, ValueError, TypeError):
                with compiling():  # the probe's own models, not the user's callbacks' business
                    values = tuple(int(v) for v in mjstruct.probe().as_array())
                try:
                    _atomic_write(path, json.dumps(list(values)))
                except OSError:  # a read-only install: probe every time
                    pass
            _state["offsets"] = values
        return _state["offsets"]  # type: ignore[return-value]


_GENERATED = '''"""ftf_mj's engine plugin {name!r} for one MuJoCo build (generated; safe to delete).

Its callbacks with this process's struct offsets as literals, the domain's world kernels
(WORLD), the law's (LAW0, LAW1) and the registered fault kinds' (``kinds``) compiled in. The
kernels are named as module attributes: numba then calls them directly (a dispatcher bound to
a global name would be passed as a pointer to the Python object, which numba cannot cache)."""
import numba

import {world} as WORLD
import {law0_module} as LAW0
import {law1_module} as LAW1
import {kinds_module} as KINDS
from ftf_mj.native import engine
from ftf_mj.native import kernels as STAGE

OFF = {offsets!r}


@numba.cfunc(engine.SIG_NSTATE, cache={cache})
def nstate(m, i):
    return engine.nstate(m, i)


@numba.cfunc(engine.SIG_INIT, cache={cache})
def init(m, d, i):
    return engine.init(m, d, i, OFF)


@numba.cfunc(engine.SIG_RESET, cache={cache})
def reset(m, plugin_state, plugin_data, i):
    engine.reset(m, plugin_data, i, OFF)


@numba.cfunc(engine.SIG_COMPUTE, cache={cache})
def compute(m, d, i, bit):
    engine.compute(m, d, i, bit, OFF, WORLD.plant_force)


@numba.cfunc(engine.SIG_ACT_DOT, cache={cache})
def actuator_act_dot(m, d, i):
    engine.act_dot(m, d, i, OFF, {faults}, WORLD.leader, WORLD.markers, WORLD.measure, {laws},
                   LAW0.{law0}, LAW1.{law1}, KINDS.{kinds})
'''


def plugin_name(domain, law=None, kinds: tuple = ()) -> str:
    """``ftf_mj.<domain>`` or ``ftf_mj.<domain>.<law>``, then ``+<kind>`` for each registered
    fault kind compiled in: the plugin a scene declares."""
    return (f"ftf_mj.{domain.name}" + ("" if law is None else f".{law.name}")
            + "".join(f"+{k.name}" for k in kinds))


def _module_function(fn, what: str) -> tuple[str, str]:
    """(module, attribute) of a module-level numba function (the generated module imports it)."""
    py = getattr(fn, "py_func", fn)
    module = sys.modules.get(py.__module__)
    if module is None or getattr(module, py.__name__, None) is not fn:
        raise ConfigError(f"{what}: its kernel must be a module-level function "
                          f"({py.__module__}.{py.__name__} is not)")
    return py.__module__, py.__name__


_KINDS = '''"""ftf_mj's fault kinds {names} for the engine plugins (generated; safe to delete).

One branch per kind's code, each calling the kind's kernel (a module attribute, so that numba
calls it directly and caches this dispatcher)."""
import numba

{imports}

@numba.njit(cache={cache}, error_model="numpy")
def kinds(P, r, kind, t, phi, psi):
{branches}    return phi, psi
'''


def _load_kinds(kernels: dict, cache: bool) -> tuple[str, str]:
    """(module, attribute) of the dispatcher of the registered fault kinds ``kernels``
    declares (``ftf_mj.native.kernels.no_fault_kind`` for none): a generated module, written
    beside the plugins' (or, without a writable cache, executed in memory)."""
    if not kernels["kind_branches"]:
        return "ftf_mj.native.kernels", "no_fault_kind"
    source = _KINDS.format(names=kernels["kind_names"], imports=kernels["kind_imports"],
                           branches=kernels["kind_branches"], cache=cache)
    name = f"ftf_mj_kinds_{hashlib.sha256(source.encode()).hexdigest()[:16]}"
    if name in sys.modules:
        return name, "kinds"
    if cache:
        path = _cache_root() / f"{name}.py"
        try:
            if not path.exists() or path.read_text() != source:
                _atomic_write(path, source)
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module  # numba's cache finds the module by name
            spec.loader.exec_module(module)
            return name, "kinds"
        except OSError:  # an unwritable cache: in memory instead
            sys.modules.pop(name, None)
    module = types.ModuleType(name)
    exec(compile(source, f"<{name}>", "exec"), module.__dict__)  # noqa: S102
    sys.modules[name] = module
    return name, "kinds"


def _cache_root() -> Path:
    return Path(os.environ.get("FTF_MJ_CACHE_DIR", Path.home() / ".cache" / "ftf_mj"))


def _kernels(domain, law, kinds: tuple = ()) -> dict[str, object]:
    """The generated module's parameters: the domain's world module, the law's kernels
    (``no_law`` in the slots a law does not fill), each as (module, attribute), and the
    registered fault kinds' kernels (a branch per code)."""
    laws = () if law is None else law.kernels
    if len(laws) > 2:
        raise ConfigError(f"compiled law {law.name!r}: at most two kernels (one per part)")
    out = {"world": domain.native_kernels}
    world = importlib.import_module(domain.native_kernels)
    missing = [k for k in ("plant_force", "leader", "markers", "measure")
               if not hasattr(world, k)]
    if missing:
        raise ConfigError(f"domain {domain.name!r}: its kernels' module {domain.native_kernels} "
                          f"has no {', '.join(missing)} (ftf_mj.native.kernels)")
    # a team of parts brings its own faults and laws; one kind uses the stage's
    out["faults"] = "WORLD.faults" if hasattr(world, "faults") else "STAGE.fault_gains"
    out["laws"] = "WORLD.laws" if hasattr(world, "laws") else "STAGE.one_law"
    for k, kernel in enumerate(laws + (no_law,) * (2 - len(laws))):
        what = "compiled law" if law is None else f"compiled law {law.name!r}"
        out[f"law{k}_module"], out[f"law{k}"] = _module_function(kernel, what)
    imports, branches = [], []
    for j, kind in enumerate(kinds):
        module, attr = _module_function(kind.kernel, f"fault kind {kind.name!r}")
        imports.append(f"import {module} as KIND{j}\n")
        branches.append(f"    if kind == {kind.code}:\n"
                        f"        return KIND{j}.{attr}(P, r, t, phi, psi)\n")
    out["kind_imports"], out["kind_branches"] = "".join(imports), "".join(branches)
    out["kind_names"] = ", ".join(k.name for k in kinds)
    return out


def _sources_hash(domain, law, kinds: tuple, kernels: dict, off: tuple[int, ...]) -> str:
    digest = hashlib.sha256((repr(off) + _SOURCES_KEY + plugin_name(domain, law, kinds)
                             + repr(sorted(kernels.items()))).encode())
    files = [importlib.import_module(domain.native_kernels).__file__]
    files += list(law.sources) if law is not None else []
    files += [inspect.getsourcefile(k.kernel.py_func) for k in kinds]
    for name in files:
        try:
            digest.update(Path(name).read_bytes())
        except (OSError, TypeError):
            return ""  # a kernel without a source file: no disk cache
    return digest.hexdigest()[:16]


def _compile(name: str, kernels: dict, off: tuple[int, ...], key: str) -> dict:
    """Execute the generated module (from the disk cache's file when ``key``, else in
    memory) and return its cfuncs."""
    if key:
        slug = re.sub(r"[^A-Za-z0-9_]", "_", name)
        path = _cache_root() / f"plugin_{slug}_{key}.py"
        module_kinds, kinds = _load_kinds(kernels, cache=True)
        source = _GENERATED.format(name=name, offsets=off, cache=True, kinds_module=module_kinds,
                                   kinds=kinds, **kernels)
        try:
            if not path.exists() or path.read_text() != source:
                _atomic_write(path, source)
            writable = True
        except OSError:  # an unwritable cache: compile in this process instead
            writable = False
        if writable:
            module_name = f"ftf_mj_plugin_{slug}_{key}"
            spec = importlib.util.spec_from_file_location(module_name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[module_name] = module  # numba's cache finds the module by name
            spec.loader.exec_module(module)
            return {f: getattr(module, f) for f in _FIELDS}
    module_kinds, kinds = _load_kinds(kernels, cache=False)
    namespace = {"__name__": f"ftf_mj_plugin_{name}"}
    exec(compile(_GENERATED.format(name=name, offsets=off, cache=False,  # noqa: S102
                                   kinds_module=module_kinds, kinds=kinds, **kernels),
                 f"<ftf_mj plugin {name}>", "exec"), namespace)
    return {f: namespace[f] for f in _FIELDS}


def register_named(name: str) -> str:
    """Register the plugin ``ftf_mj.<domain>[.<law>][+<kind>...]`` by its name (e.g. one an
    exported MJCF declares): the law and the fault kinds must be registered in this process
    (their modules imported)."""
    head, *kind_names = name.split("+")
    parts = head.split(".", 2)
    if len(parts) < 2 or parts[0] != "ftf_mj":
        raise ConfigError(f"{name!r} is not an ftf_mj plugin (ftf_mj.<domain>[.<law>])")
    domain = domain_of(parts[1])
    law = None
    if len(parts) == 3:
        law = NATIVE_LAWS.get((domain.name, parts[2]))
        if law is None:
            raise ConfigError(f"plugin {name!r}: no compiled law {parts[2]!r} for "
                              f"{domain.name} in this process (import the module that "
                              f"registers it)")
    missing = [k for k in kind_names if k not in FAULT_KINDS or FAULT_KINDS[k].kernel is None]
    if missing:
        raise ConfigError(f"plugin {name!r}: no registered fault kind {missing[0]!r} in this "
                          f"process (import the module that registers it)")
    return plugin_for(domain, law, tuple(FAULT_KINDS[k] for k in kind_names))


def plugin_for(domain, law=None, kinds: tuple = ()) -> str:
    """The engine plugin running ``law`` (a NativeLaw or None) on ``domain`` with the
    registered fault ``kinds`` (``ftf_mj.faults.FaultKind``; the package's own kinds are
    always in): compiled and registered with MuJoCo at the first call in a process; returns
    its name."""
    name = plugin_name(domain, law, kinds)
    kernels = _kernels(domain, law, kinds)
    identity = (tuple(kernels.values()), () if law is None else law.kernels,
                tuple(k.kernel for k in kinds))
    with _lock:
        if name in _PLUGINS:
            if _PLUGINS[name][0] != identity:
                raise ConfigError(f"engine plugin {name!r} is already registered in this "
                                  f"process with other kernels (MuJoCo cannot replace a "
                                  f"plugin); give the law another name")
            return name
        if registered(name) >= 0:
            raise ConfigError(f"a MuJoCo plugin named {name!r} is already registered by "
                              f"someone else in this process")
        off = offsets()
        funcs = _compile(name, kernels, off, _sources_hash(domain, law, kinds, kernels, off))
        register_plugin(name, {f: funcs[f].address for f in _FIELDS},
                        capabilities=ACTUATOR | PASSIVE)
        _PLUGINS[name] = (identity, funcs)
    return name


__all__ = ["kernel_sources_key", "offsets", "plugin_for", "plugin_name", "register_named"]
