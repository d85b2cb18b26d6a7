"""Running a family: its runs in chunks through ``batch_rollout`` (local threads) or as Ray
tasks, each chunk's rows appended whole to the family's CSV (resumable: ``ftf_mj.suite.rows``);
an env-facing policy's runs as env episodes (``ftf_mj.suite.policies``)."""

from __future__ import annotations

import contextlib
import csv
import io
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ftf_mj import raycluster
from ftf_mj.errors import ConfigError
from ftf_mj.families import DEFAULT_DOMAIN, PAPER, Family, SuiteRun, get_family
from ftf_mj.outputs import append_bytes, check_output_dir, check_output_file, exclusive
from ftf_mj.sim.batch import batch_rollout
from ftf_mj.suite.policies import check_controller, is_env_policy, policy_rows
from ftf_mj.suite.rows import columns as family_columns
from ftf_mj.suite.rows import csv_path, format_cell, result_row, resume_rows, run_columns

BACKENDS = ("local", "ray")


def chunk_rows(part: list[SuiteRun], nthread: int, tag: str) -> list[dict]:
    """The CSV rows of one chunk of runs (``batch_rollout``: each member equals its serial run;
    an env-facing policy such as ``ppo``: one env episode per run, ``ftf_mj.suite.policies``)."""
    if part and is_env_policy(part[0].controller):
        rows = policy_rows(part)
        return [{**run_columns(r), **row, "overrides": tag, "config": r.config}
                for r, row in zip(part, rows)]
    results = batch_rollout([r.scenario for r in part], nthread=nthread)
    return [{**result_row(r, res), "overrides": tag, "config": r.config}
            for r, res in zip(part, results)]


def _chunk_results(parts: list[list[SuiteRun]], nthread: int, tag: str, backend: str,
                   address: str | None):
    """(chunk, rows) in chunk order, run here or as Ray tasks."""
    if backend == "local":
        for part in parts:
            yield part, chunk_rows(part, nthread, tag)
        return
    try:
        import ray  # optional: the ray extra
    except ImportError:
        raise ConfigError("the ray backend needs the ray extra: pip install 'ftf_mj[ray]'") \
            from None
    started = raycluster.start(address)  # bounded connect; its processes end with this one
    try:
        task = ray.remote(num_cpus=1)(chunk_rows)
        refs = [task.remote(part, 1, tag) for part in parts]  # all submitted, read in order
        for part, ref in zip(parts, refs):
            yield part, ray.get(ref)
    finally:
        if started:
            raycluster.stop()


def run_family(family: str | Family, domain: str = DEFAULT_DOMAIN, n_runs: int = 10,
               seed: int = 0, level: str = "medium", *, controller: str = PAPER,
               out: str | Path | None = None, nthread: int = 2, chunk: int | None = None,
               overrides: Sequence[str] = (), progress: Callable[[str], None] | None = print,
               resume: bool = True, backend: str = "local", address: str | None = None,
               on_chunk: Callable[[int], None] | None = None) -> list[dict]:
    """Run ``n_runs`` runs of a family through ``batch_rollout`` in chunks; with ``out``, append
    each chunk's rows to ``csv_path(out, ...)`` (rows whose key is already there are skipped when
    ``resume``). Returns the rows of all ``n_runs`` runs (read back ones included).

    ``backend="ray"`` (the ray extra) runs every chunk as a Ray task (one CPU each, its members
    one after the other; ``address`` an existing cluster, else a local one is started). Rows
    are written in the same order and equal the local backend's but for ``wall_time``.
    ``on_chunk(n)``: called after each chunk with the number of runs done so far by this call
    (the skipped ones not counted), e.g. to time a campaign."""
    if backend not in BACKENDS:
        raise ConfigError(f"suite backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        raycluster.check_address(address)
    for what, v, low in (("runs", n_runs, 1), ("seed", seed, 0), ("threads", nthread, 1),
                         ("chunk", 1 if chunk is None else chunk, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
            raise ConfigError(f"suite {what} must be an integer >= {low}, got {v!r}")
    fam = get_family(family) if isinstance(family, str) else family
    check_controller(controller, domain)
    runs = fam.scenarios(domain, n_runs, seed, level, controller=controller, overrides=overrides)
    tag = ";".join(overrides)
    columns = family_columns(fam)
    path = csv_path(check_output_dir(out), fam.name, domain, level, controller) \
        if out is not None else None
    with contextlib.ExitStack() as stack:
        done: dict[str, dict] = {}
        if path is not None:
            check_output_file(path, "--out", stream=False)
            path.parent.mkdir(parents=True, exist_ok=True)
            stack.enter_context(exclusive(path.parent, "suite"))  # one writer per folder
            if not resume and (path.exists() or path.is_symlink()):
                path.unlink()
            done = resume_rows(path, runs, tag, columns, progress)
        return _run_todo(fam, domain, level, controller, runs, done, path, columns, nthread,
                         chunk, tag, backend, address, on_chunk, progress)


def _run_todo(fam, domain, level, controller, runs, done, path, columns, nthread, chunk, tag,
              backend, address, on_chunk, progress) -> list[dict]:
    """``run_family`` after its checks: the runs not in ``done``, chunk by chunk."""
    todo = [r for r in runs if r.key not in done]
    chunk = chunk or max(1, 4 * nthread)
    rows: dict[str, dict] = {}
    start = time.perf_counter()
    ran = 0
    parts = [todo[c:c + chunk] for c in range(0, len(todo), chunk)]
    for part, new in _chunk_results(parts, nthread, tag, backend, address):
        if path is not None:  # a written row is returned as it reads back, so a resumed
            # campaign summarises to the same numbers as a fresh one and as `report`
            new = [{k: str(format_cell(r.get(k))) for k in columns} for r in new]
            buf = io.StringIO()
            csv.DictWriter(buf, fieldnames=columns).writerows(new)
            append_bytes(path, buf.getvalue().encode())  # whole rows, or none on failure
        for r in new:
            rows[r["key"]] = r
        ran += len(part)
        if on_chunk is not None:
            on_chunk(ran)
        if progress:
            el = time.perf_counter() - start
            ok = sum(int(float(r["success"] or 0)) for r in rows.values())
            eta = el / ran * (len(todo) - ran)
            progress(f"[{fam.name} {domain} {level} {controller}] {ran}/{len(todo)} runs "
                     f"({len(done)} skipped), {ok}/{ran} success, {el:.0f} s elapsed, "
                     f"{ran / el * 60:.1f} runs/min, eta {eta:.0f} s")
    return [rows.get(r.key, done.get(r.key)) for r in runs]


__all__ = ["BACKENDS", "chunk_rows", "run_family"]
