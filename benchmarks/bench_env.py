"""Gymnasium env steps per second: ``ftf_mj/Formation-v0`` and ``ftf_mj/Manipulators-v0``
against ``Reacher-v5`` in the same process.

Each env is made with ``gymnasium.make``, reset with a fixed seed and stepped with zero actions
(the cost of the env, not of a policy; episodes that end are reset and the reset is counted).
Printed per env: env steps/s, physics steps per env step, simulated agents (6 followers for
ours, 1 arm for Reacher) and agent-steps/s = env steps/s x agents, the figure the target is
about. The v1 tasks are timed at their defaults (dt = 1e-3, frame_skip = 10: a 10 ms control
period, flat observation with the env-side estimator), also with the paper's law running
natively (``controller="paper"``); the legacy v0 ids at theirs (the scenario's dt, frame_skip
1) and at ``dt=1e-3, frame_skip=10``. An env id that is not registered (yet) is skipped with a
note. Never asserts on time.

With ``--vector`` (the default also runs it): the native vector env
(``gym.make_vec(id, num_envs=K, vectorization_mode="vector_entry_point")``, zero actions,
autoresets included) for K = 1, 8, 32 against ``Reacher-v5`` in Gymnasium's sync vector env
with the same K, in the same process: env steps/s (member steps: K per ``step``), agent-steps/s
and agent-physics-steps/s, each against Reacher's, and the share of the wall time spent in
the physics call (the rest is Python: inputs, checks, estimator, observations, infos).

    python benchmarks/bench_env.py
    python benchmarks/bench_env.py --steps 5000 --json bench_env.json
    python benchmarks/bench_env.py --only-vector --nthread 1 --json bench_env.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

CASES = [
    # (label, env id, make kwargs, simulated agents)
    ("Reacher-v5", "Reacher-v5", {}, 1),
    ("Formation-v1", "ftf_mj/Formation-v1", {}, 6),
    ("Formation-v1 paper (native)", "ftf_mj/Formation-v1", {"controller": "paper"}, 6),
    ("Manipulators-v1", "ftf_mj/Manipulators-v1", {}, 6),
    ("Manipulators-v1 paper (native)", "ftf_mj/Manipulators-v1", {"controller": "paper"}, 6),
    ("Formation-v0", "ftf_mj/Formation-v0", {}, 6),
    ("Formation-v0 dt=1e-3 x10", "ftf_mj/Formation-v0", {"dt": 1e-3, "frame_skip": 10}, 6),
    ("Manipulators-v0", "ftf_mj/Manipulators-v0", {}, 6),
    ("Manipulators-v0 dt=1e-3 x10", "ftf_mj/Manipulators-v0", {"dt": 1e-3, "frame_skip": 10}, 6),
]


def physics_per_step(env) -> int | None:
    base = env.unwrapped
    skip = getattr(base, "frame_skip", None)
    return int(skip) if skip is not None else None


def bench(env_id: str, kwargs: dict, steps: int, seed: int = 0) -> dict:
    import gymnasium as gym
    import numpy as np

    import ftf_mj  # noqa: F401  (registers the ftf_mj ids)

    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as exc:  # NameNotFound (not registered yet), ...
        return {"skipped": f"{type(exc).__name__}: {exc}"}
    except ImportError as exc:  # Reacher-v5 needs gymnasium's mujoco extra (imageio)
        return {"skipped": f"{exc} (pip install 'gymnasium[mujoco]')"}
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    env.reset(seed=seed)
    for _ in range(min(100, steps)):  # warm-up
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    resets = 0
    start = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
            resets += 1
    wall = time.perf_counter() - start
    out = {"steps_per_s": steps / wall, "physics_per_step": physics_per_step(env),
           "resets": resets}
    env.close()
    return out


VECTOR_CASES = [
    # (label, env id, make_vec kwargs, simulated agents)
    ("Reacher-v5 (sync)", "Reacher-v5", {"vectorization_mode": "sync"}, 1),
    ("Formation-v1 (native vector)", "ftf_mj/Formation-v1",
     {"vectorization_mode": "vector_entry_point"}, 6),
    ("Manipulators-v1 (native vector)", "ftf_mj/Manipulators-v1",
     {"vectorization_mode": "vector_entry_point"}, 6),
]
VECTOR_K = (1, 8, 32)


def bench_vector(env_id: str, kwargs: dict, k: int, member_steps: int, nthread: int,
                 seed: int = 0) -> dict:
    """Member steps per second of a vector env of K members (zero actions, autoreset)."""
    import gymnasium as gym
    import numpy as np

    import ftf_mj.envs  # noqa: F401  (the vector entry points)

    kwargs = dict(kwargs)
    native = kwargs["vectorization_mode"] == "vector_entry_point"
    if native:
        kwargs["nthread"] = nthread
    try:
        env = gym.make_vec(env_id, num_envs=k, **kwargs)
    except ImportError as exc:
        return {"skipped": f"{exc} (pip install 'gymnasium[mujoco]')"}
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    env.reset(seed=seed)
    physics = [0.0]
    if native:  # time the one physics call of each step
        base = env.unwrapped
        inner = base._physics

        def timed(members):
            t0 = time.perf_counter()
            inner(members)
            physics[0] += time.perf_counter() - t0

        base._physics = timed
    calls = max(10, member_steps // k)
    for _ in range(max(2, calls // 10)):  # warm-up
        env.step(action)
    physics[0] = 0.0
    start = time.perf_counter()
    for _ in range(calls):
        env.step(action)
    wall = time.perf_counter() - start
    skip = env.unwrapped.frame_skip if native else 2  # Reacher-v5: frame_skip 2
    env.close()
    return {"steps_per_s": calls * k / wall, "physics_per_step": skip,
            "physics_share": physics[0] / wall if native else None, "calls": calls}


def run_vector(member_steps: int, nthread: int) -> list[dict]:
    rows = []
    for k in VECTOR_K:
        for label, env_id, kwargs, agents in VECTOR_CASES:
            r = bench_vector(env_id, kwargs, k, member_steps, nthread)
            r.update({"case": label, "env_id": env_id, "K": k, "agents": agents,
                      "nthread": nthread if "native" in label else 1})
            if "steps_per_s" in r:
                r["agent_steps_per_s"] = r["steps_per_s"] * agents
                r["agent_physics_steps_per_s"] = r["agent_steps_per_s"] * r["physics_per_step"]
            rows.append(r)
        reacher = next((r for r in rows if r["K"] == k and r["env_id"] == "Reacher-v5"
                        and "steps_per_s" in r), None)
        for r in rows:
            if r["K"] == k and reacher and "steps_per_s" in r:
                r["env_steps_vs_reacher"] = r["steps_per_s"] / reacher["steps_per_s"]
                r["agent_physics_steps_vs_reacher"] = (r["agent_physics_steps_per_s"]
                                                       / reacher["agent_physics_steps_per_s"])
    head = (f"{'vector env':>32} {'K':>3} {'env steps/s':>11} {'agent-phys-steps/s':>18} "
            f"{'vs Reacher (env step)':>21} {'vs Reacher (agent-phys)':>23} {'physics':>8}")
    print(head)
    print("-" * len(head))
    for r in rows:
        if "skipped" in r:
            print(f"{r['case']:>32} {r['K']:>3}  skipped: {r['skipped']}")
            continue
        share = "-" if r["physics_share"] is None else f"{r['physics_share']:.0%}"
        print(f"{r['case']:>32} {r['K']:>3} {r['steps_per_s']:>11.0f} "
              f"{r['agent_physics_steps_per_s']:>18.0f} "
              f"{r.get('env_steps_vs_reacher', float('nan')):>20.2f}x "
              f"{r.get('agent_physics_steps_vs_reacher', float('nan')):>22.2f}x {share:>8}")
    print("(goal: 10x Reacher per agent-physics-step; physics = share of the wall time in the "
          "one physics call)")
    return rows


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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=3000, help="env steps per case (default 3000)")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the figures as JSON")
    p.add_argument("--vector-steps", type=int, default=4000,
                   help="member steps per vector case (default 4000)")
    p.add_argument("--nthread", type=int, default=1,
                   help="physics threads of the native vector env (default 1)")
    p.add_argument("--only-vector", action="store_true", help="only the vector env cases")
    args = p.parse_args(argv)
    info = machine()
    rows = []
    for label, env_id, kwargs, agents in ([] if args.only_vector else CASES):
        r = bench(env_id, kwargs, args.steps)
        r.update({"case": label, "env_id": env_id, "kwargs": kwargs, "agents": agents})
        if "steps_per_s" in r:
            r["agent_steps_per_s"] = r["steps_per_s"] * agents
        rows.append(r)
    reacher = next((r for r in rows if r["case"] == "Reacher-v5" and "steps_per_s" in r), None)
    print(f"machine: {info.get('Model name', '?')}, {info['nproc']} CPUs, load average "
          f"{', '.join(f'{v:.2f}' for v in info['load_average'])}")
    head = (f"{'env':>31} {'steps/s':>9} {'phys/step':>9} {'agents':>6} {'agent-steps/s':>13} "
            f"{'vs Reacher':>10} {'agent-physics-steps/s':>21}")
    print(head)
    print("-" * len(head))
    for r in rows:
        if "skipped" in r:
            print(f"{r['case']:>31}  skipped: {r['skipped']}")
            continue
        ratio = (r["agent_steps_per_s"] / reacher["agent_steps_per_s"]) if reacher else None
        r["agent_steps_vs_reacher"] = ratio
        phys = r["physics_per_step"]
        r["agent_physics_steps_per_s"] = r["agent_steps_per_s"] * phys if phys else None
        print(f"{r['case']:>31} {r['steps_per_s']:>9.0f} {phys!s:>9} "
              f"{r['agents']:>6} {r['agent_steps_per_s']:>13.0f} "
              f"{'-' if ratio is None else f'{ratio:.2f}x':>10} "
              f"{'-' if not phys else format(r['agent_physics_steps_per_s'], '.0f'):>21}")
    print("(target: agent-steps/s above Reacher-v5's; resets are included in the timing)")
    vector = run_vector(args.vector_steps, args.nthread)
    info["load_average_after"] = list(os.getloadavg())
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "steps": args.steps, "rows": rows,
                                         "vector_steps": args.vector_steps, "vector": vector},
                                        indent=2, default=str) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
