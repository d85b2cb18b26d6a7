"""Run directories: ``config.json``, ``metrics.json``, ``trajectory.npz`` and their
``manifest.json`` (schema: docs/outputs.md).

Writing is safe (every file through ``ftf_mj.outputs``, the package's one writer):

* every file is written to a temporary name in its own directory, then renamed onto its name
  (``os.replace``), so an interrupted run or campaign never leaves a half-written file behind;
* a run directory is saved as one: its files are all written and flushed before the first
  rename, ``manifest.json`` (each file's size and SHA-256) is renamed first, and ``load_run``
  refuses a directory whose files do not match it (a save that stopped between two renames);
* a symbolic link at the destination is replaced by the file, never written through;
* new files get the mode ``0o666`` less the umask, as any other program's files;
* output paths are checked before any work (``check_output_dir``, ``check_output_file``,
  ``check_run_dir``): a file where a directory is expected, a directory that cannot be
  written, a path under a file or a directory holding files of something else than a run are
  ``ConfigError``\\ s naming the path.

Reading is defensive (``load_run``): a run directory is untrusted input, so a truncated or
corrupt file, or one too large to be a run's, is a ``ConfigError`` naming the file.
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
import zipfile
from datetime import datetime
from pathlib import Path
from typing import IO

import numpy as np
from numpy.lib import format as npformat

from ftf_mj.config import Scenario, to_dict
from ftf_mj.errors import ConfigError
from ftf_mj.outputs import (  # noqa: F401  (re-exported: the writers' historical home)
    atomic_file,
    atomic_group,
    atomic_path,
    atomic_write_bytes,
    check_name,
    check_output_dir,
    check_output_file,
    is_temporary,
    write_error,
)

RUN_FILES = ("config.json", "metrics.json", "trajectory.npz")
#: Sizes and SHA-256 of a saved run's files (written by this version; older runs have none).
MANIFEST = "manifest.json"
#: Largest config.json / metrics.json read back (a run's are a few kB).
MAX_JSON_BYTES = 16 * 2**20
#: Largest decompressed trajectory.npz read back by default.
MAX_TRAJECTORY_BYTES = 2 * 2**30


def _clean(obj):
    """JSON-safe: inf -> "inf", NaN -> null, numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    return obj


def _restore(obj):
    if isinstance(obj, dict):
        return {k: _restore(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_restore(v) for v in obj]
    if obj == "inf":
        return math.inf
    if obj == "-inf":
        return -math.inf
    return obj


# -- writing (ftf_mj.outputs: one writer for every file) ------------------------------------------


def _json_bytes(obj) -> bytes:
    return (json.dumps(_clean(obj), indent=2) + "\n").encode()


def write_json(path: Path, obj) -> None:
    atomic_write_bytes(path, _json_bytes(obj))


def read_json(path: Path, limit: int = MAX_JSON_BYTES):
    """A JSON file's content (inf restored); ConfigError if unreadable, too large or not JSON."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > limit:
            raise ConfigError(f"{path} is {size / 2**20:.1f} MiB, larger than any file this "
                              f"program writes ({limit / 2**20:.0f} MiB)")
        return _restore(json.loads(path.read_bytes().decode("utf-8")))
    except ConfigError:
        raise
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ConfigError(f"{path} is not valid JSON ({exc})") from None


# -- output paths, checked before anything runs --------------------------------------------------


def check_link_free_dir(path: str | Path, flag: str = "--out") -> Path:
    """``check_output_dir``, and refuse a directory that is, or holds, a symbolic link: for
    writers that open files by name (the figures), which would write through one."""
    path = check_output_dir(path, flag)
    links = [p.name for p in path.iterdir() if p.is_symlink()] if path.is_dir() else []
    if path.is_symlink() or links:
        what = f"holds a symbolic link ({links[0]})" if links else "is a symbolic link"
        raise ConfigError(f"{flag} {path} {what}; refusing to write through it")
    return path


def _is_run_config(path: Path) -> bool:
    if path.is_symlink() or not path.is_file():
        return False
    try:
        data = read_json(path)
    except ConfigError:
        return False
    return isinstance(data, dict) and {"kind", "sim", "resolved_graph"} <= data.keys()


def check_run_dir(path: str | Path, flag: str = "--out") -> Path:
    """``check_output_dir``, and refuse a directory holding a ``config.json``,
    ``metrics.json`` or ``trajectory.npz`` that a run did not write (a run directory, whose
    ``config.json`` is a run's, may be written again)."""
    path = check_output_dir(path, flag)
    if not path.is_dir():
        return path
    present = [name for name in (*RUN_FILES, MANIFEST)
               if (path / name).exists() or (path / name).is_symlink()]
    if present and not _is_run_config(path / "config.json"):
        raise ConfigError(f"{flag} {path} holds a {present[0]} that is not a run's; refusing to "
                          f"overwrite it (choose another directory)")
    for name in present:
        if (path / name).is_symlink() or not (path / name).is_file():
            raise ConfigError(f"{flag} {path}: {name} is not a regular file; refusing to "
                              f"replace it (choose another directory)")
    return path


# -- run directories ------------------------------------------------------------------------------


def default_run_dir(scenario_name: str, root: str | Path = "runs") -> Path:
    """``root/<scenario name>/<time stamp>``; ConfigError unless the name is one path
    component (``--set name=..`` must not write outside ``root``)."""
    check_name(scenario_name, "Scenario.name")
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    return Path(root) / scenario_name / stamp


def scenario_config(scenario: Scenario, graph=None, controller: str | None = None) -> dict:
    cfg = to_dict(scenario)
    if controller is not None:
        cfg["controller"] = controller
    if graph is not None:
        cfg["resolved_graph"] = graph.to_dict()
    return cfg


def config_hash(config: dict) -> str:
    """16 hex digits of SHA-256 over the canonical JSON of a resolved config: two configs
    that differ anywhere have different hashes (run ids, recording ids)."""
    text = json.dumps(_clean(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def recording_id(scenario: Scenario, controller: str, graph=None) -> str:
    """``<scenario>-<controller>-<hash of the resolved config>``: one id per distinct run."""
    return f"{scenario.name}-{controller}-" \
           f"{config_hash(scenario_config(scenario, graph, controller))}"


def _digest(path: Path) -> dict:
    sha = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            sha.update(chunk)
    return {"bytes": path.stat().st_size, "sha256": sha.hexdigest()}


def save_run(out_dir: Path, result, metrics: dict) -> Path:
    """Write the files of a run into ``out_dir`` as one (see the module docstring): a save that
    fails (disk full, a file-size limit) leaves the directory as it was; returns it."""
    out_dir = check_run_dir(out_dir, "run directory")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(out_dir, exc) from None
    config = scenario_config(result.scenario, result.graph, result.controller)
    writers = {
        "config.json": lambda fh: fh.write(_json_bytes(config)),
        "metrics.json": lambda fh: fh.write(_json_bytes(metrics)),
        "trajectory.npz": lambda fh: np.savez_compressed(fh, **result.trajectory),
    }
    paths = [out_dir / MANIFEST] + [out_dir / name for name in RUN_FILES]
    with atomic_group(*paths, flag="run directory") as (manifest, *temps):
        for name, tmp in zip(RUN_FILES, temps):
            try:
                with open(tmp, "wb") as fh:
                    writers[name](fh)
            except OSError as exc:
                raise write_error(out_dir / name, exc) from None
        files = {name: _digest(tmp) for name, tmp in zip(RUN_FILES, temps)}
        manifest.write_bytes(_json_bytes({"files": files}))
    return out_dir


def check_manifest(run_dir: Path) -> None:
    """ConfigError when ``run_dir`` has a ``manifest.json`` its files do not match (a mixture
    of two saves); a run without one (saved by an older version) is not checked."""
    path = Path(run_dir) / MANIFEST
    if not (path.exists() or path.is_symlink()):
        return
    manifest = read_json(path)
    files = manifest.get("files") if isinstance(manifest, dict) else None
    if not isinstance(files, dict) or set(files) != set(RUN_FILES):
        raise ConfigError(f"{path} does not list the run's files; the directory is damaged")
    for name in RUN_FILES:
        try:
            actual = _digest(Path(run_dir) / name)
        except OSError as exc:
            raise ConfigError(f"cannot read {Path(run_dir) / name}: {exc.strerror or exc}") \
                from None
        if actual != files[name]:
            raise ConfigError(f"{Path(run_dir) / name} does not match {MANIFEST}: the directory "
                              f"mixes files of two saves (one did not finish); refusing to use it")


def _check_layout(zf: zipfile.ZipFile, fh: IO[bytes]) -> None:
    """ConfigError unless the members' local headers and data tile the archive exactly up to
    its central directory (a corrupt directory entry would otherwise hide members)."""
    pos = 0
    for info in sorted(zf.infolist(), key=lambda i: i.header_offset):
        fh.seek(pos)
        header = fh.read(30)
        if info.header_offset != pos or len(header) < 30 or header[:4] != b"PK\x03\x04":
            raise ConfigError(f"member {info.filename!r} is not where the archive's directory "
                              f"says")
        name_len, extra_len = struct.unpack("<HH", header[26:30])
        pos += 30 + name_len + extra_len + info.compress_size
        if info.flag_bits & 0x08:  # a data descriptor follows the data
            fh.seek(pos)
            pos += 16 if fh.read(4) == b"PK\x07\x08" else 12
    if pos != zf.start_dir:
        raise ConfigError("the archive's directory does not account for all of its members")


def _check_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    """ConfigError unless the member is a .npy array of plain dtype whose header declares no
    more data than the member holds (so reading it allocates what is there, no more)."""
    if not info.filename.endswith(".npy"):
        raise ConfigError(f"unexpected member {info.filename!r} (not a .npy array)")
    with zf.open(info) as fh:
        version = npformat.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = npformat.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, _, dtype = npformat.read_array_header_2_0(fh)
        else:
            raise ConfigError(f"member {info.filename!r}: unsupported .npy version {version}")
    if dtype.hasobject or dtype.kind not in "fiub":
        raise ConfigError(f"column {info.filename[:-4]!r} is not a numeric array ({dtype})")
    if math.prod(shape) * dtype.itemsize > info.file_size:
        raise ConfigError(f"column {info.filename[:-4]!r} declares shape {shape}, more data "
                          f"than the archive holds")


def load_trajectory(path: Path, max_bytes: float = MAX_TRAJECTORY_BYTES
                    ) -> dict[str, np.ndarray]:
    """The columns of a ``trajectory.npz``; ConfigError if it is not an intact npz archive of
    numeric arrays, or would decompress to more than ``max_bytes``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path} is missing or not a file")
    try:
        with open(path, "rb") as fh, zipfile.ZipFile(fh) as zf:
            total = sum(info.file_size for info in zf.infolist())
            if total > max_bytes:
                raise ConfigError(f"{path} would decompress to {total / 2**30:.2f} GiB, above "
                                  f"the limit of {max_bytes / 2**30:.2f} GiB")
            try:
                _check_layout(zf, fh)
                for info in zf.infolist():
                    _check_member(zf, info)
            except ConfigError as exc:
                raise ConfigError(f"{path} is corrupt: {exc}") from None
        with np.load(path, allow_pickle=False) as z:
            columns = {name: z[name] for name in z.files}
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - untrusted bytes: any parser failure is bad input
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise ConfigError(f"{path} is truncated or corrupt ({reason})") from None
    for name, value in columns.items():
        if not isinstance(value, np.ndarray) or value.dtype.kind not in "fiub":
            raise ConfigError(f"{path}: column {name!r} is not a numeric array")
    return columns


def load_run(run_dir: Path, *, verify: bool = True) -> tuple[dict, dict, dict[str, np.ndarray]]:
    """(config dict, metrics dict, trajectory columns) of a saved run; ConfigError naming the
    file when one is missing, unreadable, corrupt or of the wrong shape, then (``verify``)
    when the files do not match their manifest (``check_manifest``). The manifest comes last,
    so that a damaged file is reported as what it is; a reader with checks of its own
    (``ftf_mj.viz.replay.load``) passes ``verify=False`` and calls ``check_manifest`` after
    them."""
    run_dir = Path(run_dir)
    config = read_json(run_dir / "config.json")
    metrics = read_json(run_dir / "metrics.json")
    for name, value in (("config.json", config), ("metrics.json", metrics)):
        if not isinstance(value, dict):
            raise ConfigError(f"{run_dir / name} does not hold a JSON object")
    trajectory = load_trajectory(run_dir / "trajectory.npz")
    if verify:
        check_manifest(run_dir)
    return config, metrics, trajectory
