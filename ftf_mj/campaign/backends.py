"""Running a campaign: batches of runs on the local process, on supervised worker processes
or on Ray; each run stored as its batch finishes; one sweep per output directory.

``run_campaign`` plans (``ftf_mj.campaign.spec``), skips the runs already stored, runs the
rest in batches (``ftf_mj.sim.batch``: ``plan_batches`` cuts them along the scene,
``batch_rollout`` runs one) and writes the report (``ftf_mj.campaign.report``). Supervision,
the lock and Ctrl-C are described in the package docstring (``ftf_mj.campaign``).
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
from multiprocessing.connection import wait
from pathlib import Path

from ftf_mj import outputs, raycluster
from ftf_mj.campaign.report import (
    OUTPUT_FILES,
    CampaignResult,
    error_record,
    run_record,
    write_outputs,
)
from ftf_mj.campaign.spec import Plan, Run, plan_campaign
from ftf_mj.errors import ConfigError
from ftf_mj.scenarios import scenario_from_dict
from ftf_mj.sim.batch import batch_rollout, plan_batches
from ftf_mj.sim.io import (
    _clean,
    _restore,
    check_output_dir,
    check_output_file,
    is_temporary,
    read_json,
    write_json,
)
from ftf_mj.sim.loop import rollout

#: Times a batch whose worker process died is run again before its runs become error rows.
MAX_RETRIES = 2

LOCK_NAME = outputs.LOCK_NAME


# -- one batch -----------------------------------------------------------------------------


def run_chunk(configs: list[dict], batch: int = 16) -> list[dict]:
    """Run resolved configs (one batch; ``batch`` = 1: the serial rollout each) and return one
    record per config: {"row", "metrics", "wall_time"}. Never raises for a bad run."""
    scenarios = []
    for cfg in configs:
        cfg = {k: v for k, v in cfg.items() if k != "resolved_graph"}
        scenarios.append(scenario_from_dict(cfg))
    if batch > 1 and len(scenarios) > 1:
        try:
            return [run_record(r) for r in batch_rollout(scenarios)]
        except KeyboardInterrupt:
            raise
        except Exception:  # noqa: BLE001, S110 - a member that cannot be built: run one by one
            pass
    records = []
    for cfg, sc in zip(configs, scenarios):
        try:
            records.append(run_record(rollout(sc)))
        except KeyboardInterrupt:
            raise
        except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a crash
            records.append(error_record(cfg, exc))
    return records

def _chunks(runs: list[Run], batch: int) -> list[list[Run]]:
    """Runs grouped by scene and cut into batches (``ftf_mj.sim.batch.plan_batches``)."""
    return [[runs[k] for k in members]
            for members in plan_batches([run.scenario for run in runs], batch)]


# -- the run store -------------------------------------------------------------------------


def _run_path(out: Path, run_id: str) -> Path:
    return out / "runs" / f"{run_id}.json"

def _load_done(out: Path, runs: list[Run]) -> dict[str, dict]:
    """The stored records of ``runs`` whose config is the planned one (others run again)."""
    done = {}
    for run in runs:
        path = _run_path(out, run.run_id)
        if run.run_id in done or not path.is_file():
            continue
        try:
            stored = read_json(path)
        except (OSError, ValueError):
            continue  # unreadable: run it again
        if _is_record(stored) and stored.get("config") == read_json_like(_clean(run.config)):
            done[run.run_id] = stored
    return done

def _is_record(stored) -> bool:
    """Whether a stored JSON value has a run record's shape (a damaged one runs again)."""
    return (isinstance(stored, dict) and isinstance(stored.get("row"), dict)
            and isinstance(stored["row"].get("status"), str))

def read_json_like(obj):
    """``obj`` as it reads back from JSON (inf strings restored, tuples as lists)."""
    return _restore(json.loads(json.dumps(obj)))

def _save(out: Path, plan: Plan, run: Run, record: dict) -> dict:
    stored = _clean_record(plan, run, record)
    write_json(_run_path(out, run.run_id), stored)
    return read_json_like(stored)  # as a restarted campaign reads it back

def _clean_record(plan: Plan, run: Run, record: dict) -> dict:
    return _clean({"run_id": run.run_id, "campaign": plan.name, "params": run.params,
                   "config": run.config, **record})


# -- the backends --------------------------------------------------------------------------


def _execute(plan: Plan, chunks: list[list[Run]], out: Path, log,
             results: dict[str, dict] | None = None) -> dict[str, dict]:
    """Run the chunks on the chosen backend; store each run as its chunk finishes, into
    ``out/runs`` and into ``results`` (returned; on KeyboardInterrupt it holds what is done)."""
    opts = plan.options
    results = {} if results is None else results
    total = sum(len(c) for c in chunks)
    finished = 0
    start = time.perf_counter()

    def collect(chunk: list[Run], records: list[dict], store: bool = True) -> bool:
        nonlocal finished
        interrupted = False
        for run, record in zip(chunk, records):
            if record["row"]["status"] == "interrupted":
                interrupted = True
                continue  # not done: a restart runs it again
            if store:
                results[run.run_id] = _save(out, plan, run, record)
            else:  # in this table only: a restart runs it again
                results[run.run_id] = read_json_like(_clean_record(plan, run, record))
        finished += len(chunk)
        counts: dict[str, int] = {}
        for record in records:
            counts[record["row"]["status"]] = counts.get(record["row"]["status"], 0) + 1
        log(f"[{finished}/{total}] {len(chunk)} {chunk[0].scenario.kind} runs: "
            + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
            + f" ({time.perf_counter() - start:.1f} s)")
        return interrupted

    payloads = [[run.config for run in chunk] for chunk in chunks]
    batch = opts["batch"]
    if opts["backend"] == "ray":
        import ray  # optional (the ray extra): checked installed when the plan was made

        started = raycluster.start(opts.get("address"))  # its processes end with this one
        try:
            task = ray.remote(num_cpus=1)(run_chunk)
            pending = {task.remote(p, batch): chunk for p, chunk in zip(payloads, chunks)}
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    chunk = pending.pop(ref)
                    collect(chunk, ray.get(ref))
        finally:
            if started:
                raycluster.stop()
    elif opts["workers"] > 1 and len(chunks) > 1:
        _supervise(chunks, payloads, batch, opts["workers"], collect, log)
    else:
        for payload, chunk in zip(payloads, chunks):
            if collect(chunk, run_chunk(payload, batch)):
                raise KeyboardInterrupt
    return results


# -- worker processes ------------------------------------------------------------------------


def _die_with_parent(parent: int) -> None:
    """Make this worker process end when its parent ``parent`` does: the kernel's parent death
    signal on Linux, and everywhere a thread that polls the parent's pid."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()

def _worker(conn, parent: int) -> None:
    """A worker process: run the (configs, batch) it receives, send back ("ok", records) or
    ("error", cause), until it receives None or its parent ends. Ctrl-C and SIGTERM are the
    parent's (a signal to the whole process group reaches the workers too)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # as Ctrl-C: the parent stops the workers
    _die_with_parent(parent)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        try:
            reply = ("ok", run_chunk(*task))
        except Exception as exc:  # noqa: BLE001 - reported as the batch's error rows
            reply = ("error", f"{type(exc).__name__} in the worker process: {exc}")
        conn.send(reply)

class _Process:
    """One worker process, its pipe, and the index of the chunk it is running (or None)."""

    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(child, os.getpid()), daemon=True,
                                name="ftf_mj-campaign-worker")
        self.proc.start()
        child.close()
        self.task: int | None = None

    def give(self, task: int, payload: tuple) -> bool:
        """Send a task; False when the process is gone."""
        try:
            self.conn.send(payload)
        except (OSError, EOFError):
            return False
        self.task = task
        return True

    def reply(self):
        """The worker's reply, or None when it died without one."""
        try:
            if self.conn.poll():
                return self.conn.recv()
        except (EOFError, OSError):
            pass
        return None

    def stop(self, timeout: float = 2.0) -> None:
        """Ask the worker to exit; kill it if it is still running after ``timeout``."""
        with contextlib.suppress(OSError, EOFError, ValueError):
            self.conn.send(None)
        self.proc.join(timeout if self.task is None else 0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()

def _death(exitcode: int | None) -> str:
    """"killed by SIGKILL" for a process that ended with exit code ``exitcode``."""
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with code {exitcode} without replying"

def _supervise(chunks: list[list[Run]], payloads: list[list[dict]], batch: int, workers: int,
               collect, log) -> None:
    """Run the chunks on ``workers`` processes, one chunk each at a time (see the module
    docstring, Supervision): a chunk whose worker dies runs again on a fresh one, at most
    ``MAX_RETRIES`` times, then its runs are error rows naming the signal."""
    ctx = multiprocessing.get_context("spawn")
    todo = collections.deque(range(len(chunks)))
    deaths = [0] * len(chunks)
    pool: list[_Process] = []
    try:
        pool = [_Process(ctx) for _ in range(min(workers, len(chunks)))]
        while todo or any(w.task is not None for w in pool):
            for k, w in enumerate(pool):
                while w.task is None and todo:
                    i = todo.popleft()
                    if not w.give(i, (payloads[i], batch)):  # died idle: not the chunk's fault
                        todo.appendleft(i)
                        w.stop()
                        w = pool[k] = _Process(ctx)
            busy = [w for w in pool if w.task is not None]
            wait([w.conn for w in busy] + [w.proc.sentinel for w in busy])
            for k, w in enumerate(pool):
                i = w.task
                if i is None or not (w.conn.poll() or not w.proc.is_alive()):
                    continue
                reply = w.reply()
                if reply is not None:
                    w.task = None
                    status, value = reply
                    collect(chunks[i], value if status == "ok" else
                            [error_record(cfg, value) for cfg in payloads[i]])
                    continue
                w.proc.join()
                cause = f"worker process {_death(w.proc.exitcode)}"
                w.task = None
                w.stop()
                pool[k] = _Process(ctx)
                deaths[i] += 1
                if deaths[i] <= MAX_RETRIES:
                    log(f"{cause} while running {len(chunks[i])} run(s); running them again "
                        f"({deaths[i]}/{MAX_RETRIES})")
                    todo.appendleft(i)
                else:
                    collect(chunks[i], [error_record(cfg, f"{cause} ({deaths[i]} attempts)")
                                        for cfg in payloads[i]], store=False)
    finally:
        for w in pool:
            w.stop()


# -- one sweep per output directory ---------------------------------------------------------------


def check_out_dir(out: Path, flag: str = "--out", name: str | None = None) -> Path:
    """``out`` as a campaign's output directory: writable (``check_output_dir``), its
    ``runs/`` too, its output files replaceable (``check_output_file``), and not a directory
    holding a campaign's output files without its ``campaign.json`` (files of something
    else, which the sweep would overwrite) nor one of another campaign than ``name``."""
    out = check_output_dir(out, flag)
    check_output_dir(out / "runs", flag)
    for file in OUTPUT_FILES:
        check_output_file(out / file, flag, stream=False)
    if not out.is_dir():
        return out
    if not (out / "campaign.json").is_file():
        foreign = [name for name in OUTPUT_FILES if (out / name).exists()]
        if foreign:
            raise ConfigError(f"{flag} {out} holds a {foreign[0]} but no campaign.json: not a "
                              f"campaign's directory; refusing to overwrite it (choose another "
                              f"directory)")
    elif name is not None:
        try:
            stored = read_json(out / "campaign.json")
            other = stored["options"]["name"]
        except (ConfigError, KeyError, TypeError):
            raise ConfigError(f"{flag} {out}: its campaign.json is not a campaign's; refusing "
                              f"to overwrite it (choose another directory)") from None
        if other != name:
            raise ConfigError(f"{flag} {out} holds the campaign {other!r}, not {name!r}; "
                              f"refusing to mix them (choose another directory)")
    return out

def exclusive(out: Path):
    """Hold the sweep lock of ``out`` (``ftf_mj.outputs.exclusive``; see the module
    docstring); ConfigError naming the process that holds it when another sweep does."""
    return outputs.exclusive(out, "sweep")

def _remove_leftovers(out: Path) -> None:
    """Remove the temporary files a killed sweep may have left (only under the lock)."""
    for folder in (out, out / "runs"):
        if folder.is_dir():
            for path in folder.iterdir():
                if is_temporary(path) and path.is_file():
                    with contextlib.suppress(OSError):
                        path.unlink()


# -- the campaign -------------------------------------------------------------------------------


def run_campaign(path_or_dict: str | Path | dict, *, backend: str | None = None,
                 out: str | Path | None = None, address: str | None = None,
                 workers: int | None = None, batch: int | None = None,
                 max_memory: float | None = None, log=None) -> CampaignResult:
    """Plan, run (skipping runs already in ``out/runs``) and summarise a campaign.

    ``backend``/``address``/``workers``/``batch``/``max_memory`` override the file's
    ``[campaign]`` options; ``log`` (default: print to stderr) receives one line per finished
    batch. Raises ConfigError before anything runs if the campaign, or its output directory,
    is invalid, or another sweep is writing into that directory; KeyboardInterrupt after
    saving the finished runs and the table of what is done.
    """
    if log is None:
        def log(msg):
            print(msg, file=sys.stderr, flush=True)

    if out is not None:
        check_out_dir(Path(out))
    plan = plan_campaign(path_or_dict, backend=backend, address=address, workers=workers,
                         batch=batch, max_memory=max_memory)
    opts = plan.options
    out_dir = check_out_dir(Path(out if out is not None else opts["out"]
                                 or Path("runs/campaigns") / plan.name), name=plan.name)
    out_dir.mkdir(parents=True, exist_ok=True)
    with exclusive(out_dir):
        _remove_leftovers(out_dir)
        write_json(out_dir / "campaign.json", {"campaign": plan.spec, "options": opts,
                                               "runs": [r.run_id for r in plan.runs]})
        start = time.perf_counter()
        stored = _load_done(out_dir, plan.runs)
        todo, seen = [], set(stored)
        for run in plan.runs:
            if run.run_id not in seen:
                todo.append(run)
                seen.add(run.run_id)
        skipped = len({r.run_id for r in plan.runs}) - len(todo)
        if skipped:
            log(f"{skipped} run(s) already done in {out_dir}, {len(todo)} to go")
        try:
            _execute(plan, _chunks(todo, opts["batch"]), out_dir, log, stored)
        except KeyboardInterrupt:  # the table of what is stored (Ctrl-C may land mid-save)
            stored.update(_load_done(out_dir, plan.runs))
            write_outputs(plan, out_dir, stored, len(todo), skipped,
                          time.perf_counter() - start, log, figure=False)
            raise
        return write_outputs(plan, out_dir, stored, len(todo), skipped,
                             time.perf_counter() - start, log)


__all__ = ["LOCK_NAME", "MAX_RETRIES", "check_out_dir", "exclusive", "read_json_like",
           "run_campaign", "run_chunk"]
