"""Where MuJoCo keeps what the engine plugin reads: offsets of ``mjModel``/``mjData`` fields.

A plugin callback receives raw ``mjModel*`` / ``mjData*`` pointers. The offsets of the fields it
reads (array pointers such as ``mjData.qpos``, sizes such as ``mjModel.nnumeric``, the scalar
``mjData.time``) depend on the MuJoCo build, so they are found here once per process by probing
small models: an array field is the 64-bit word of the struct that equals the array's address as
the Python bindings report it, a size is the 32-bit word that follows the model's size, a scalar
the word that holds a sentinel written through the bindings. Every offset is then checked on a
second, differently sized model (``ProbeError`` if anything is ambiguous or disagrees), so a
MuJoCo whose layout the probe cannot pin down fails loudly at import instead of misreading
memory.

The structs are read page by page and only until every field is found, never past a page that
holds part of the struct.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import mujoco
import numpy as np

from ftf_mj.native.plugin_abi import compiling, register_plugin

#: mjModel sizes (int) read by the plugin.
MODEL_SIZES = ("nnumeric", "nuserdata")
#: mjModel arrays read by the plugin (the keyframe's: ``reset`` restores the closed loop's t = 0).
MODEL_ARRAYS = ("numeric_adr", "numeric_size", "numeric_data", "key_time", "key_qpos",
                "key_qvel", "key_act", "key_mpos", "key_mquat", "key_ctrl")
#: mjData arrays read or written by the plugin (``plugin_data``: ``init`` stores the data's
#: own address there, for ``reset``, which MuJoCo hands only the plugin's data).
DATA_ARRAYS = ("qpos", "qvel", "act", "act_dot", "ctrl", "qfrc_passive", "userdata", "site_xpos",
               "cvel", "subtree_com", "mocap_pos", "mocap_quat", "actuator_force", "plugin_data")

_PAGE = 4096
_MAX_BYTES = 1 << 22  # never read more than 4 MiB of a struct

_PROBE_XML = """
<mujoco>
  <size nuserdata="{nuser}"/>
  <extension><plugin plugin="{plugin}"><instance name="probe"/></plugin></extension>
  <custom>{numerics}</custom>
  <worldbody>
    {bodies}
    <body name="mocap" mocap="true"><geom size="0.1" contype="0" conaffinity="0"/></body>
  </worldbody>
  <actuator>{actuators}</actuator>
  <keyframe><key time="0.5"/></keyframe>
</mujoco>
"""
#: A do-nothing engine plugin instantiated in the probe models, so that ``mjData.plugin_data``
#: is not empty (registered at the first probe; its callbacks are never called in a step).
PROBE_PLUGIN = "ftf_mj.probe"
_probe_plugin: list = []


class ProbeError(RuntimeError):
    """The layout of MuJoCo's structs could not be determined unambiguously."""


def _probe_model(n_bodies: int, n_balls: int, n_numeric: int, n_user: int, n_act: int,
                 n_motors: int) -> mujoco.MjModel:
    balls = "".join(f'<body pos="0 {i + 1} 0"><joint type="ball"/><geom size="0.1" contype="0" '
                    f'conaffinity="0"/></body>' for i in range(n_balls))
    bodies = balls + "".join(
        f'<body name="b{i}" pos="{i} 0 0"><joint name="j{i}" type="hinge" axis="0 1 0"/>'
        f'<joint name="s{i}" type="slide" axis="1 0 0"/>'
        f'<geom size="0.1" contype="0" conaffinity="0"/><site name="site{i}"/></body>'
        for i in range(n_bodies))
    numerics = "".join(f'<numeric name="n{i}" data="{" ".join(["1"] * (i + 2))}"/>'
                       for i in range(n_numeric))
    actuators = "".join(f'<general joint="j{i % n_bodies}" dyntype="user" actdim="{i + 2}" '
                        f'gainprm="0"/>' for i in range(n_act))
    actuators += "".join(f'<motor joint="s{i % n_bodies}"/>' for i in range(n_motors))
    register_probe_plugin()
    with compiling():
        return mujoco.MjModel.from_xml_string(_PROBE_XML.format(
            nuser=n_user, numerics=numerics, bodies=bodies, actuators=actuators,
            plugin=PROBE_PLUGIN))


def register_probe_plugin() -> None:
    """Register ``PROBE_PLUGIN`` once per process (ctypes callbacks that do nothing)."""
    if not _probe_plugin:
        _probe_plugin.append(register_plugin(PROBE_PLUGIN, python=True))


def _read(address: int, nbytes: int) -> bytes:
    return ctypes.string_at(address, nbytes)


def _scan(address: int, wanted: dict[str, int], width: int) -> dict[str, int]:
    """Byte offsets (from ``address``) of the words equal to each wanted value, reading page
    by page until all are found. Every wanted value must occur exactly once in what is read."""
    found: dict[str, list[int]] = {k: [] for k in wanted}
    dtype = np.int64 if width == 8 else np.int32
    start = address
    end = (address // _PAGE + 1) * _PAGE  # the first read stops at a page boundary
    while end - address <= _MAX_BYTES:
        words = np.frombuffer(_read(start, end - start), dtype=dtype)
        base = start - address
        for key, value in wanted.items():
            for k in np.flatnonzero(words == value):
                found[key].append(base + int(k) * width)
        # all found once, and the last page scanned past the largest: stop
        if all(found.values()) and max(v[0] for v in found.values()) < base:
            break
        start, end = end, end + _PAGE
    missing = [k for k, v in found.items() if not v]
    if missing:
        raise ProbeError(f"MuJoCo struct fields not found: {', '.join(missing)}")
    return {k: v for k, v in found.items()}


def _unique(probes: list[dict[str, list[int]]], arrays: tuple[str, ...]) -> dict[str, int]:
    """The one offset per field common to all probes.

    An array field may share its address with the empty arrays laid out just before it (an
    array of size zero takes no room in MuJoCo's buffer); fields are laid out in struct order,
    so of the common candidates the last one is the field itself.
    """
    out = {}
    for key in probes[0]:
        common = sorted(set.intersection(*(set(p[key]) for p in probes)))
        if key in arrays and common:
            common = common[-1:]
        if len(common) != 1:
            raise ProbeError(f"MuJoCo struct field {key!r} is ambiguous ({len(common)} "
                             f"candidate offsets)")
        out[key] = common[0]
    return out


@dataclass(frozen=True)
class Offsets:
    """Byte offsets of the fields the native callbacks use (``model`` / ``data`` dicts)."""

    model: dict[str, int]
    data: dict[str, int]

    def as_array(self) -> np.ndarray:
        """int64 array in the order MODEL_SIZES + MODEL_ARRAYS + ("time",) + DATA_ARRAYS."""
        keys = [self.model[k] for k in MODEL_SIZES + MODEL_ARRAYS]
        keys += [self.data[k] for k in ("time",) + DATA_ARRAYS]
        return np.array(keys, dtype=np.int64)


def _model_candidates(model: mujoco.MjModel) -> dict[str, list[int]]:
    arrays = _scan(model._address, {k: getattr(model, k).ctypes.data for k in MODEL_ARRAYS}, 8)
    sizes = _scan(model._address, {k: int(getattr(model, k)) for k in MODEL_SIZES}, 4)
    return {**arrays, **sizes}


def _data_candidates(model: mujoco.MjModel) -> dict[str, list[int]]:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    sentinel = 1.2345678901234567e-77
    data.time = sentinel
    wanted = {k: getattr(data, k).ctypes.data for k in DATA_ARRAYS}
    wanted["time"] = int(np.array(sentinel).view(np.int64))
    return _scan(data._address, wanted, 8)


def probe() -> Offsets:
    """Find and cross-check the offsets on two probe models of different sizes."""
    a = _probe_model(n_bodies=3, n_balls=1, n_numeric=5, n_user=11, n_act=2, n_motors=5)
    b = _probe_model(n_bodies=7, n_balls=3, n_numeric=13, n_user=29, n_act=3, n_motors=14)
    c = _probe_model(n_bodies=5, n_balls=8, n_numeric=19, n_user=41, n_act=4, n_motors=33)
    model = _unique([_model_candidates(x) for x in (a, b, c)], MODEL_ARRAYS)
    data = _unique([_data_candidates(x) for x in (a, b, c)], DATA_ARRAYS)
    offsets = Offsets(model, data)
    _verify(offsets, _probe_model(n_bodies=4, n_balls=2, n_numeric=3, n_user=7, n_act=1,
                                  n_motors=2))
    return offsets


def _verify(offsets: Offsets, model: mujoco.MjModel) -> None:
    """Read every field of a fresh model/data through the offsets and compare."""
    data = mujoco.MjData(model)
    raw_m = _read(model._address, max(offsets.model.values()) + 8)
    raw_d = _read(data._address, max(offsets.data.values()) + 8)
    for key in MODEL_SIZES:
        if int(np.frombuffer(raw_m, np.int32, 1, offsets.model[key])[0]) != getattr(model, key):
            raise ProbeError(f"offset of mjModel.{key} does not verify")
    for key in MODEL_ARRAYS:
        if int(np.frombuffer(raw_m, np.int64, 1, offsets.model[key])[0]) != \
                getattr(model, key).ctypes.data:
            raise ProbeError(f"offset of mjModel.{key} does not verify")
    for key in DATA_ARRAYS:
        if int(np.frombuffer(raw_d, np.int64, 1, offsets.data[key])[0]) != \
                getattr(data, key).ctypes.data:
            raise ProbeError(f"offset of mjData.{key} does not verify")
    data.time = 0.625
    raw_d = _read(data._address, max(offsets.data.values()) + 8)
    if float(np.frombuffer(raw_d, np.float64, 1, offsets.data["time"])[0]) != 0.625:
        raise ProbeError("offset of mjData.time does not verify")


__all__ = ["DATA_ARRAYS", "MODEL_ARRAYS", "MODEL_SIZES", "Offsets", "ProbeError", "probe"]
