"""Episodes of registered policies on tasks: one row per (task, policy, seed), resumable.

``run_episode(task, entry, seed)`` plays one episode (``gym.make(task, **env_kwargs)`` reset
with ``seed``; the random policy seeded with the same seed) and returns the env's
end-of-episode metrics (``info["metrics"]``) plus timing. ``evaluate`` plays every
(task, policy, seed) in this process or over ``workers`` processes (the same rows either
way, in the same order, except the timing columns) and, given a ``store`` (a JSON-lines
file), appends each finished episode at once and reuses the episodes already there whose
``stamp`` (the task's registered kwargs, the policy's env kwargs and the package version) is
the current one: an interrupted evaluation resumes where it stopped.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.leaderboard.registry import PolicyEntry, registered_policies
from ftf_mj.outputs import append_bytes, repair_tail
from ftf_mj.run import import_modules

#: The columns of an episode row that depend on the machine, not on the episode.
TIMING = ("wall_time", "env_steps_per_s")


def run_episode(task: str, entry: PolicyEntry, seed: int, env_kwargs: dict | None = None) -> dict:
    """One episode of ``entry`` on ``task`` from ``seed``: the env's end-of-episode metrics
    plus ``wall_time`` and ``env_steps_per_s``."""
    import gymnasium as gym

    import ftf_mj  # noqa: F401  (registers the ids)

    env = gym.make(task, **{**entry.env_kwargs, **(env_kwargs or {})})
    try:
        policy = entry.factory(env)
        obs, _ = env.reset(seed=seed)
        if hasattr(policy, "rng"):  # the random policy: seeded with the episode seed
            policy.reset(seed)
        else:
            policy.reset()
        start = time.perf_counter()
        steps = 0
        info: dict = {}
        while True:
            try:
                action = policy.act(obs)
            except Divergence as exc:  # the policy itself failed (e.g. its law overflowed)
                return _charged(env, steps, str(exc))
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            if terminated or truncated:
                break
        wall = time.perf_counter() - start
    finally:
        env.close()
    metrics = dict(info.get("metrics", {}))
    if "divergence" in info:
        metrics["cause"] = info["divergence"]["cause"]
    metrics["wall_time"] = wall
    metrics["env_steps_per_s"] = steps / wall if wall > 0 else float("nan")
    return metrics


def _charged(env, steps: int, cause: str) -> dict:
    """A policy that raised: charged like a divergence (every remaining step the worst)."""
    base = env.unwrapped
    ret = base._log.get("return", 0.0) + base.worst_reward * (base.episode_steps - steps)
    return {"return": ret, "steps": steps, "diverged": True, "success": False,
            "rms_tracking_error": float("nan"), "mean_rms_tracking_error": float("nan"),
            "settling_time": None, "effort": float("nan"), "max_abs_input": float("nan"),
            "cause": cause, "wall_time": 0.0, "env_steps_per_s": float("nan")}


def stamp(task: str, entry: PolicyEntry) -> str:
    """What an episode row was made under: the task's registered kwargs and fingerprint (the
    ladder's: its rung, task numbers and preset), the policy's env kwargs, the package
    version and, where its factory has one, ``factory.fingerprint(task)`` (a learned policy's
    model: another model, another stamp). A row with another stamp is played again."""
    import ftf_mj

    spec = ftf_mj.ENV_SPECS.get(task)
    fingerprint = ""
    if spec is not None:  # a task class that says what its episodes depend on (the ladder's)
        module, name = spec[0].split(":")
        cls = getattr(importlib.import_module(module), name)
        if hasattr(cls, "fingerprint"):
            fingerprint = cls.fingerprint(**spec[1])
    parts = [task, None if spec is None else [spec[0], spec[1], spec[2]],
             entry.name, entry.env_kwargs, ftf_mj.__version__, fingerprint]
    model = getattr(entry.factory, "fingerprint", None)  # a learned policy's model file
    if model is not None:
        parts.append(model(task))
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _clean(value):
    """JSON-safe numbers: nan and inf as None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return _clean(value.item())
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def read_store(path: Path) -> list[dict]:
    """The rows of a JSON-lines store; an incomplete last line (an interrupted write) is
    dropped, any other unreadable line is a one-line ConfigError."""
    if not path.exists():
        return []
    repair_tail(path, "--store")  # an interrupted append: its partial line goes
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from None
    rows = []
    for k, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if k == len(lines) - 1:
                break
            raise ConfigError(f"{path}:{k + 1} is not a JSON row; move the file away") from None
    return rows


def _append(path: Path, row: dict) -> None:
    """One episode appended whole (``ftf_mj.outputs.append_bytes``: flushed, cut back on a
    failed write, never through a link)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    append_bytes(path, (json.dumps({k: _clean(v) for k, v in row.items()}) + "\n").encode(),
                 "--store")


def _play(job: tuple) -> dict:
    """One job of ``evaluate`` (a worker process imports the policies' plug-ins first)."""
    task, name, seed, env_kwargs, imports = job
    load_plugins(imports)
    entry = registered_policies()[name]
    try:
        return {"task": task, "policy": name, "seed": seed,
                **run_episode(task, entry, seed, env_kwargs)}
    except LookupError as exc:
        return {"task": task, "policy": name, "seed": seed, "skipped": str(exc)}


def load_plugins(imports: Sequence[str]) -> None:
    """Import user modules (dotted names or ``.py`` paths, as the CLI's ``--import``) that
    register policies or compiled laws; each once per process."""
    todo = [m for m in imports if m not in _LOADED]
    import_modules(todo)
    _LOADED.update(todo)


_LOADED: set[str] = set()


def evaluate(tasks: Sequence[str], policies: Sequence[str], seeds: Sequence[int],
             env_kwargs: dict | None = None, *, workers: int = 1, store: Path | None = None,
             imports: Sequence[str] = (), progress: Callable[[str], None] | None = None
             ) -> list[dict]:
    """Rows (task, policy, seed, metrics...) of every policy on every task and seed, in that
    order; a policy that cannot be built for a task (``LookupError``) has no rows there."""
    entries = registered_policies()
    unknown = [p for p in policies if p not in entries]
    if unknown:
        raise ConfigError(f"unknown policy {unknown[0]!r}; registered: {', '.join(entries)}")
    jobs = [(t, p, int(s)) for t in tasks for p in policies for s in seeds
            if entries[p].tasks is None or t in entries[p].tasks]
    stamps = {(t, p): stamp(t, entries[p]) for t in tasks for p in policies}
    done: dict[tuple, dict] = {}
    if store is not None:
        for row in read_store(store):
            key = (row.get("task"), row.get("policy"), row.get("seed"))
            if stamps.get(key[:2]) is not None and row.get("stamp") == stamps[key[:2]] \
                    and not env_kwargs:
                done[key] = row
    todo = [j for j in jobs if j not in done]
    if progress and done:
        progress(f"{len(jobs) - len(todo)} of {len(jobs)} episodes read back from {store}")
    start = time.perf_counter()

    def finished(row: dict, n: int) -> None:
        key = (row["task"], row["policy"], row["seed"])
        row["stamp"] = stamps[(row["task"], row["policy"])]
        done[key] = row
        if store is not None and "skipped" not in row and not env_kwargs:
            _append(store, row)
        if progress and (n % 10 == 0 or n == len(todo)):
            rate = n / max(time.perf_counter() - start, 1e-9)
            progress(f"{n}/{len(todo)} episodes, {rate:.2f}/s, eta "
                     f"{(len(todo) - n) / max(rate, 1e-9):.0f} s")

    payload = [(t, p, s, env_kwargs, tuple(imports)) for t, p, s in todo]
    if workers > 1 and len(payload) > 1:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")  # a fresh interpreter: no forked MuJoCo
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            for n, row in enumerate(pool.map(_play, payload, chunksize=1), 1):
                finished(row, n)
    else:
        for n, job in enumerate(payload, 1):
            finished(_play(job), n)
    rows = [done[j] for j in jobs if j in done and "skipped" not in done[j]]
    skipped = {(j[0], j[1]) for j in jobs if j in done and "skipped" in done[j]}
    if progress:
        for task, name in sorted(skipped):
            progress(f"{task} / {name}: skipped ({done[(task, name, seeds[0])]['skipped']})")
    return rows


def print_progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


__all__ = ["TIMING", "evaluate", "load_plugins", "print_progress", "read_store",
           "run_episode", "stamp"]
