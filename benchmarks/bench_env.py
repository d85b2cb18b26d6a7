"""Gymnasium env steps per second: ``ftf_mj/Formation-v0`` and ``ftf_mj/Manipulators-v0``
against ``Reacher-v5`` in the same process (issue #7: faster than Reacher per simulated agent).

Each env is made with ``gymnasium.make``, reset with a fixed seed and stepped with zero actions
(the cost of the env, not of a policy; episodes that end are reset and the reset is counted).
Printed per env: env steps/s, physics steps per env step, simulated agents (6 followers for
ours, 1 arm for Reacher) and agent-steps/s = env steps/s x agents, the figure the target is
about. The v1 tasks are timed at their defaults (dt = 1e-3, frame_skip = 10: a 10 ms control
period, flat observation with the env-side estimator), also with the paper's law running
natively (``controller="paper"``); the legacy v0 ids at theirs (the scenario's dt, frame_skip
1) and at ``dt=1e-3, frame_skip=10``. An env id that is not registered (yet) is skipped with a
note. Never asserts on time.

    python benchmarks/bench_env.py
    python benchmarks/bench_env.py --steps 5000 --json bench_env.json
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
    args = p.parse_args(argv)
    info = machine()
    rows = []
    for label, env_id, kwargs, agents in CASES:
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
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "steps": args.steps, "rows": rows},
                                        indent=2, default=str) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
