"""Run directories: ``config.json``, ``metrics.json``, ``trajectory.npz`` (schema: docs/outputs.md).

Files are written atomically (temporary file + rename) so an interrupted run or campaign never
leaves a half-written file behind.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from datetime import datetime
from pathlib import Path

import numpy as np

from ftf_mj.config import Scenario, to_dict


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


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: Path, obj) -> None:
    atomic_write_bytes(path, (json.dumps(_clean(obj), indent=2) + "\n").encode())


def read_json(path: Path):
    return _restore(json.loads(Path(path).read_text()))


def default_run_dir(scenario_name: str, root: str | Path = "runs") -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    return Path(root) / scenario_name / stamp


def scenario_config(scenario: Scenario, graph=None, controller: str | None = None) -> dict:
    cfg = to_dict(scenario)
    if controller is not None:
        cfg["controller"] = controller
    if graph is not None:
        cfg["resolved_graph"] = graph.to_dict()
    return cfg


def save_run(out_dir: Path, result, metrics: dict) -> Path:
    """Write the three files of a run into ``out_dir``; returns the directory."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "config.json", scenario_config(result.scenario, result.graph,
                                                         result.controller))
    write_json(out_dir / "metrics.json", metrics)
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **result.trajectory)
    atomic_write_bytes(out_dir / "trajectory.npz", buf.getvalue())
    return out_dir


def load_run(run_dir: Path) -> tuple[dict, dict, dict[str, np.ndarray]]:
    """(config dict, metrics dict, trajectory columns) of a saved run."""
    run_dir = Path(run_dir)
    with np.load(run_dir / "trajectory.npz") as z:
        traj = {k: z[k] for k in z.files}
    return read_json(run_dir / "config.json"), read_json(run_dir / "metrics.json"), traj
