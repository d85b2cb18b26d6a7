"""Env steps per second against ``Reacher-v5`` and against the env's own physics, in one run.

Three tables, every ratio taken within this run (the machine this runs on is shared: absolute
rates move with its load, printed before and after):

1. **Single envs** (``gymnasium.make`` defaults, zero actions, resets counted): env steps/s,
   against ``Reacher-v5`` made the same way, and the env's cost per step against the
   *physics-only* cost of the same ``frame_skip`` ``mj_step`` s on the same model (the env's own
   ``MjModel`` and ``MjData``, ``mujoco.mj_step(model, data, nstep=frame_skip)``, no Python in
   between): the v1 ids (their default ``estimator="sampled"``, numpy; ``"integrated"``, inside
   the physics; the paper's law native), the ladder's v2 ids.
2. **Vector envs** (``gym.make_vec(..., vectorization_mode="vector_entry_point")``, K members,
   zero actions, autoresets counted) against ``Reacher-v5`` in Gymnasium's ``SyncVectorEnv``
   with the same K: member steps/s, the ratio, and the cost per member step against the
   physics-only cost, with 1 and 2 threads.
3. **Threads**: the vector env K = 32 with 2 threads against 1, and the bare physics of the
   same K models in 2 Python threads against 1 (``mj_step`` releases the GIL), the machine's
   own ceiling.

Every case is timed ``--rounds`` times, interleaved with the others; within a round the env
and its physics-only twin alternate in ``CHUNKS`` short chunks, and each keeps its fastest
chunk (the least disturbed by the other jobs, and the two measured under the same load).
Never asserts on time.

    python benchmarks/bench_env.py
    python benchmarks/bench_env.py --rounds 5 --json benchmarks/results/bench_env.json
    python benchmarks/bench_env.py --quick        # fewer steps, one round
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import ftf_mj  # noqa: E402, F401  (registers the ids)
import ftf_mj.envs  # noqa: E402, F401  (the vector entry points)

#: short timed chunks per case and round: env and physics alternate, each keeps its fastest
#: chunk (on a shared machine the fastest is the least disturbed)
CHUNKS = 10
#: (label, env id, make kwargs, simulated agents)
SINGLE = [
    ("Reacher-v5", "Reacher-v5", {}, 1),
    ("Formation-v1", "ftf_mj/Formation-v1", {}, 6),
    ("Formation-v1 integrated", "ftf_mj/Formation-v1", {"estimator": "integrated"}, 6),
    ("Formation-v1 paper (native)", "ftf_mj/Formation-v1", {"controller": "paper"}, 6),
    ("Manipulators-v1", "ftf_mj/Manipulators-v1", {}, 6),
    ("Manipulators-v1 integrated", "ftf_mj/Manipulators-v1", {"estimator": "integrated"}, 6),
    ("Manipulators-v1 paper (native)", "ftf_mj/Manipulators-v1", {"controller": "paper"}, 6),
    ("Formation-L0-v2", "ftf_mj/Formation-L0-v2", {}, 6),
    ("Formation-L4-v2", "ftf_mj/Formation-L4-v2", {}, 6),
    ("Manipulators-L0-v2", "ftf_mj/Manipulators-L0-v2", {}, 6),
]
#: (label, env id, make kwargs): the vector cases (Reacher-v5 in SyncVectorEnv first)
VECTOR = [
    ("Reacher-v5 (sync)", "Reacher-v5", {}),
    ("Formation-v1", "ftf_mj/Formation-v1", {}),
    ("Formation-v1 integrated", "ftf_mj/Formation-v1", {"estimator": "integrated"}),
    ("Manipulators-v1", "ftf_mj/Manipulators-v1", {}),
    ("Manipulators-v1 integrated", "ftf_mj/Manipulators-v1", {"estimator": "integrated"}),
    ("Formation-L0-v2", "ftf_mj/Formation-L0-v2", {}),
    ("Manipulators-L0-v2", "ftf_mj/Manipulators-L0-v2", {}),
]


def machine() -> dict:
    """CPU model, CPU count and load average (the load says how busy the machine was)."""
    info = {"nproc": os.cpu_count(), "load_average": list(os.getloadavg())}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["Model name"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return info


def _zero(space) -> np.ndarray:
    return np.zeros(space.shape, dtype=space.dtype)


def time_single(env, steps: int) -> float:
    """Seconds per env step (zero actions, resets counted)."""
    action = _zero(env.action_space)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    return (time.perf_counter() - start) / steps


def time_physics(models: list, nstep: int, calls: int, nthread: int = 1) -> float:
    """Seconds per (model, ``nstep`` mj_step s) over ``models`` in ``nthread`` threads."""
    chunks = [models[i::nthread] for i in range(nthread)]

    def run(chunk):
        for _ in range(calls):
            for m, d in chunk:
                mujoco.mj_step(m, d, nstep=nstep)

    threads = [threading.Thread(target=run, args=(c,)) for c in chunks]
    start = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return (time.perf_counter() - start) / (calls * len(models))


def time_vector(env, calls: int) -> float:
    """Seconds per member step of a vector env (zero actions, autoresets counted)."""
    action = _zero(env.action_space)
    start = time.perf_counter()
    for _ in range(calls):
        env.step(action)
    return (time.perf_counter() - start) / (calls * env.num_envs)


def physics_of(env) -> tuple[object, object, int]:
    """(model, data, frame_skip) of an env's (first member's) simulation; Reacher's own."""
    base = env.unwrapped
    if hasattr(base, "envs") and hasattr(base, "core"):  # FtfVectorEnv
        base = base.envs[0]
    if hasattr(base, "simulation"):
        return base.simulation.model, base.simulation.data, base.frame_skip
    return base.model, base.data, base.frame_skip


def run_single(steps: int, rounds: int) -> list[dict]:
    envs = {}
    for label, env_id, kwargs, agents in SINGLE:
        env = gym.make(env_id, **kwargs)
        env.reset(seed=0)
        n = steps if "L0-v2" not in label or "Manipulators" not in label else max(50, steps // 5)
        time_single(env, min(50, n))  # warm-up
        m, d, skip = physics_of(env)
        copy = mujoco.MjData(m)  # the env's model, its state: a copy, so the env goes on
        mujoco.mj_copyData(copy, m, d)
        envs[label] = (env, n, agents, env_id, kwargs, (m, copy, skip))
    best = {label: [np.inf, np.inf] for label in envs}
    for _ in range(rounds):
        for label, (env, n, _a, _i, _k, (m, copy, skip)) in envs.items():
            chunk = max(5, n // CHUNKS)  # env and physics alternate in short chunks
            for _ in range(CHUNKS):
                best[label][0] = min(best[label][0], time_single(env, chunk))
                best[label][1] = min(best[label][1], time_physics([(m, copy)], skip, chunk))
    reacher = best["Reacher-v5"][0]
    rows = []
    for label, (env, n, agents, env_id, kwargs, _) in envs.items():
        step, physics = best[label]
        rows.append({"case": label, "env_id": env_id, "kwargs": kwargs, "agents": agents,
                     "frame_skip": physics_of(env)[2], "steps_per_s": 1.0 / step,
                     "vs_reacher": reacher / step, "step_us": step * 1e6,
                     "physics_us": physics * 1e6, "vs_physics": step / physics})
        env.close()
    print(f"{'single env':>31} {'steps/s':>8} {'vs Reacher':>10} {'phys/step':>9} "
          f"{'env us':>8} {'physics us':>10} {'env / physics':>13}")
    for r in rows:
        print(f"{r['case']:>31} {r['steps_per_s']:>8.0f} {r['vs_reacher']:>9.2f}x "
              f"{r['frame_skip']:>9} {r['step_us']:>8.1f} {r['physics_us']:>10.1f} "
              f"{r['vs_physics']:>12.2f}x")
    return rows


def run_vector(k: int, member_steps: int, rounds: int) -> list[dict]:
    cases = {}
    for label, env_id, kwargs in VECTOR:
        threads = (1,) if env_id == "Reacher-v5" else (1, 2)
        for nthread in threads:
            if env_id == "Reacher-v5":
                env = gym.make_vec(env_id, num_envs=k, vectorization_mode="sync", **kwargs)
            else:
                env = gym.make_vec(env_id, num_envs=k, vectorization_mode="vector_entry_point",
                                   nthread=nthread, **kwargs)
            env.reset(seed=0)
            calls = max(5, member_steps // k)
            if "Manipulators-L0" in label:
                calls = max(3, calls // 5)
            time_vector(env, max(2, calls // 10))  # warm-up
            cases[(label, nthread)] = (env, calls, env_id)
    twins = {}  # label -> the physics-only twin: the K members' models, frame_skip
    for (label, nthread), (env, calls, env_id) in cases.items():
        if nthread == 1:  # the physics of the K members' models (copies of their data)
            models = []
            for member in env.unwrapped.envs:
                m, d, skip = physics_of(member)
                copy = mujoco.MjData(m)
                mujoco.mj_copyData(copy, m, d)
                models.append((m, copy))
            twins[label] = (models, skip)
    best = {key: [np.inf, np.inf] for key in cases}
    for _ in range(rounds):
        for key, (env, calls, env_id) in cases.items():
            chunk = max(1, calls // CHUNKS)  # env and physics alternate in short chunks
            models, skip = twins[key[0]]
            for _ in range(max(1, calls // chunk)):
                best[key][0] = min(best[key][0], time_vector(env, chunk))
                best[key][1] = min(best[key][1], time_physics(models, skip, chunk))
    reacher = best[("Reacher-v5 (sync)", 1)][0]
    rows = []
    for (label, nthread), (env, calls, env_id) in cases.items():
        step = best[(label, nthread)][0]
        physics = min(best[(label, 1)][1], best[(label, nthread)][1])
        rows.append({"case": label, "env_id": env_id, "K": k, "nthread": nthread,
                     "member_steps_per_s": 1.0 / step, "vs_reacher": reacher / step,
                     "member_step_us": step * 1e6, "physics_us": physics * 1e6,
                     "vs_physics": step / physics})
        env.close()
    print(f"{'vector env, K = ' + str(k):>31} {'thr':>3} {'member steps/s':>14} "
          f"{'vs Reacher':>10} {'member us':>9} {'physics us':>10} {'vs physics':>10}")
    for r in rows:
        print(f"{r['case']:>31} {r['nthread']:>3} {r['member_steps_per_s']:>14.0f} "
              f"{r['vs_reacher']:>9.2f}x {r['member_step_us']:>9.1f} {r['physics_us']:>10.1f} "
              f"{r['vs_physics']:>9.2f}x")
    return rows


def run_threads(vector: list[dict], k: int, rounds: int) -> dict:
    """2 threads against 1: the vector env's member steps (from ``vector``) and the bare
    physics of K models in Python threads."""
    out = {}
    for r in vector:
        if r["nthread"] == 2:
            one = next(x for x in vector if x["case"] == r["case"] and x["nthread"] == 1)
            out[r["case"]] = one["member_step_us"] / r["member_step_us"]
    env = gym.make_vec("ftf_mj/Formation-L0-v2", num_envs=k,
                       vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    models = []
    for member in env.unwrapped.envs:
        m, d, skip = physics_of(member)
        models.append((m, d))
    t = {1: np.inf, 2: np.inf}
    for _ in range(rounds):
        for nthread in (1, 2):
            t[nthread] = min(t[nthread], time_physics(models, skip, 10, nthread))
    env.close()
    out["physics only (Formation-L0-v2 models, Python threads)"] = t[1] / t[2]
    print(f"{'2 threads / 1 thread':>56}")
    for label, ratio in out.items():
        print(f"{label:>56} {ratio:>6.2f}x")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1000, help="env steps per single case")
    p.add_argument("--vector-steps", type=int, default=3200,
                   help="member steps per vector case")
    p.add_argument("--k", type=int, default=32, help="members of the vector envs (default 32)")
    p.add_argument("--rounds", type=int, default=3, help="rounds per case; the best is kept")
    p.add_argument("--quick", action="store_true", help="200 steps, 640 member steps, 1 round")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the figures as JSON")
    args = p.parse_args(argv)
    if args.quick:
        args.steps, args.vector_steps, args.rounds = 200, 640, 1
    info = machine()
    print(f"machine: {info.get('Model name', '?')}, {info['nproc']} CPUs, load average "
          f"{', '.join(f'{v:.2f}' for v in info['load_average'])}")
    single = run_single(args.steps, args.rounds)
    vector = run_vector(args.k, args.vector_steps, args.rounds)
    threads = run_threads(vector, args.k, args.rounds)
    info["load_average_after"] = list(os.getloadavg())
    print(f"load average after: {', '.join(f'{v:.2f}' for v in info['load_average_after'])}")
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "steps": args.steps,
                                         "rounds": args.rounds, "single": single,
                                         "vector_steps": args.vector_steps, "vector": vector,
                                         "threads": threads}, indent=2, default=str) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
