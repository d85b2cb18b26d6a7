"""Speed of the compiled closed loop against raw MuJoCo (ratios within one run; never asserts).

Measures, on this machine:
* per step: ``mj_step`` of the plain scene (no callbacks, fixed/affine actuators) against the
  native scene with the paper's whole closed loop inside (same dt and integrator), both
  scenes; and the previous Python loop's cost for reference (the numpy law, sampled each step);
* ``mujoco.rollout`` with 1 and 2 threads on the native scene (throughput);
* ``python -m ftf_mj.run manipulators`` wall time, warm compile cache (and the cold first
  run if ``--cold``: the numba cache directory is emptied first);
* the Gymnasium env with the law's faults/plant inside: env steps/s at dt = 1e-3.

Writes ``benchmarks/results/bench_native.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np

import ftf_mj
from ftf_mj.config import apply_overrides
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.loop import build_spec, rollout

OUT = Path(__file__).parent / "results" / "bench_native.json"


def per_step(model, data, nstep: int, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        mujoco.mj_resetDataKeyframe(model, data, 0) if model.nkey else mujoco.mj_resetData(
            model, data)
        t = time.perf_counter()
        mujoco.mj_step(model, data, nstep=nstep)
        best = min(best, (time.perf_counter() - t) / nstep)
    return best * 1e6


def bench_steps(name: str, nstep: int) -> dict:
    sc = apply_overrides(get_scenario(name), ["sim.dt=1e-3"])
    raw = build_spec(sc).compile()
    raw_data = mujoco.MjData(raw)
    model, data = ftf_mj.make_model(sc)
    raw_us = per_step(raw, raw_data, nstep)
    native_us = per_step(model, data, nstep)
    py = rollout(apply_overrides(sc, ["sim.law=numpy", "sim.duration=1.0"]))
    python_us = py.wall_time / max(py.steps, 1) * 1e6
    return {"raw_us": raw_us, "native_us": native_us, "ratio": native_us / raw_us,
            "numpy_law_us": python_us, "numpy_over_native": python_us / native_us}


def bench_rollout(nstep: int, nsim: int = 8) -> dict:
    model, data = ftf_mj.make_model("manipulators")
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.stack([state] * nsim)
    out = {}
    for threads in (1, 2):
        datas = [mujoco.MjData(model) for _ in range(threads)]
        best = np.inf
        for _ in range(3):
            t = time.perf_counter()
            mujoco.rollout.rollout(model, datas, init, nstep=nstep)
            best = min(best, time.perf_counter() - t)
        out[f"threads_{threads}_s"] = best
        out[f"threads_{threads}_steps_per_s"] = nsim * nstep / best
    out["speedup"] = out["threads_1_s"] / out["threads_2_s"]
    return out


def bench_cli(cold: bool) -> dict:
    out = {}
    cmd = [sys.executable, "-m", "ftf_mj.run", "manipulators", "--quiet", "--out",
           str(Path("/tmp") / "ftf_mj_bench_cli")]
    if cold:
        cache = Path(ftf_mj.__file__).parent / "native" / "__pycache__"
        shutil.rmtree(cache, ignore_errors=True)
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        out["cold_s"] = time.perf_counter() - t
    walls = []
    for _ in range(3):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        walls.append(time.perf_counter() - t)
    out["warm_s"] = min(walls)
    return out


def bench_env(steps: int) -> dict:
    import gymnasium as gym

    env = gym.make("ftf_mj/Manipulators-v0", dt=1e-3, frame_skip=10, duration=1e6)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    t = time.perf_counter()
    for _ in range(steps):
        env.step(action)
    wall = time.perf_counter() - t
    env.close()
    return {"env_steps_per_s": steps / wall, "physics_steps_per_s": 10 * steps / wall}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--cold", action="store_true", help="also time a cold compile")
    args = p.parse_args()
    res = {"machine": {"cpus": os.cpu_count(), "mujoco": mujoco.__version__}}
    for name in ("agents", "manipulators"):
        res[name] = bench_steps(name, args.steps)
    res["rollout"] = bench_rollout(args.steps // 4)
    res["cli"] = bench_cli(args.cold)
    res["env"] = bench_env(2000)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(res, indent=2) + "\n")
    for name in ("agents", "manipulators"):
        r = res[name]
        print(f"{name:13s} raw {r['raw_us']:.1f} us/step, closed loop inside MuJoCo "
              f"{r['native_us']:.1f} us/step ({r['ratio']:.2f}x raw); numpy law in Python "
              f"{r['numpy_law_us']:.0f} us/step ({r['numpy_over_native']:.0f}x native)")
    r = res["rollout"]
    print(f"mujoco.rollout: 1 thread {r['threads_1_steps_per_s']:.0f} steps/s, 2 threads "
          f"{r['threads_2_steps_per_s']:.0f} steps/s ({r['speedup']:.2f}x)")
    print(f"CLI manipulators (30 s simulated): warm {res['cli']['warm_s']:.2f} s"
          + (f", cold {res['cli']['cold_s']:.2f} s" if "cold_s" in res["cli"] else ""))
    print(f"env: {res['env']['env_steps_per_s']:.0f} env steps/s "
          f"({res['env']['physics_steps_per_s']:.0f} physics steps/s)")


if __name__ == "__main__":
    main()
