"""Train Stable-Baselines3 PPO on a v1 task with a fixed budget and seed; save the model, the
observation normalisation and the learning curve.

    python benchmarks/train_ppo.py                                   # both base tasks
    python benchmarks/train_ppo.py --task ftf_mj/Manipulators-v1 --timesteps 200000

Defaults: 50 000 env steps per task, seed 0, 4 envs (DummyVecEnv) of the task at its
registered defaults (10 ms control, [-1, 1] actions, flat observation, bounded reward),
``VecNormalize`` on observations (not rewards: they are already bounded), PPO's default
hyper-parameters except n_steps = 512 per env, batch 256, gamma 0.99. Writes
``benchmarks/results/ppo/<task>.zip`` (+ ``.norm.npz``, mean/var/clip of the observation
normaliser, which ``ftf_mj.leaderboard`` applies), ``<task>.curve.csv`` (episode returns vs
env steps) and ``docs/figures/leaderboard_ppo_curve.png``. The leaderboard evaluates the
model of a task, or the base task's model on its variants (same spaces).

Needs ``pip install stable-baselines3 torch`` (CPU torch is enough).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TASKS = ("ftf_mj/Formation-v1", "ftf_mj/Manipulators-v1")


def train(task: str, timesteps: int, seed: int, out: Path, n_envs: int = 4, n_steps: int = 512,
          duration: float | None = None, eval_seeds=(100, 101, 102)) -> dict:
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import ftf_mj  # noqa: F401

    torch.set_num_threads(1)
    kwargs = {} if duration is None else {"duration": duration}
    curve: list[tuple[int, float]] = []
    counter = {"steps": 0}

    class Curve(gym.Wrapper):
        def __init__(self, env):
            super().__init__(env)
            self._ret = 0.0

        def reset(self, **kw):
            self._ret = 0.0
            return self.env.reset(**kw)

        def step(self, action):
            obs, r, te, tr, info = self.env.step(action)
            self._ret += r
            counter["steps"] += 1
            if te or tr:
                curve.append((counter["steps"], self._ret))
            return obs, r, te, tr, info

    def make(i):
        def thunk():
            env = Curve(Monitor(gym.make(task, **kwargs)))
            env.reset(seed=seed * 1000 + i)
            return env
        return thunk

    venv = VecNormalize(DummyVecEnv([make(i) for i in range(n_envs)]), norm_obs=True,
                        norm_reward=False, clip_obs=10.0)
    venv.seed(seed)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=min(256, n_steps * n_envs),
                gamma=0.99, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": [256, 256]})
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    wall = time.perf_counter() - start
    out.mkdir(parents=True, exist_ok=True)
    stem = out / task.replace("/", "_")
    model.save(stem.with_suffix(".zip"))
    np.savez(stem.with_suffix(".norm.npz"), mean=venv.obs_rms.mean, var=venv.obs_rms.var,
             clip=venv.clip_obs)
    with open(stem.with_suffix(".curve.csv"), "w") as f:
        f.write("env_steps,episode_return\n")
        for s, r in curve:
            f.write(f"{s},{r:.6g}\n")
    # deterministic evaluation on held-out seeds, through the leaderboard's loader
    from ftf_mj import leaderboard

    if not leaderboard.POLICIES:
        leaderboard._builtin()
    old = leaderboard.PPO_DIR
    leaderboard.PPO_DIR = out
    try:
        rows = [leaderboard.run_episode(task, leaderboard.POLICIES["ppo"], s, kwargs)
                for s in eval_seeds]
    finally:
        leaderboard.PPO_DIR = old
    result = {"task": task, "timesteps": timesteps, "seed": seed, "wall_time": wall,
              "model": str(stem.with_suffix(".zip")), "curve": curve,
              "eval_return": float(np.mean([r["return"] for r in rows])),
              "eval_success": float(np.mean([r["success"] for r in rows]))}
    return result


def plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 3.6), squeeze=False)
    for ax, r in zip(axes[0], results):
        c = np.array(r["curve"], dtype=float).reshape(-1, 2)
        if c.size:
            ax.plot(c[:, 0], c[:, 1], ".", ms=2, alpha=0.4)
            k = max(1, len(c) // 20)
            smooth = np.convolve(c[:, 1], np.ones(k) / k, mode="valid")
            ax.plot(c[k - 1:, 0], smooth, lw=2)
        ax.set_title(f"PPO on {r['task'].split('/')[-1]} (seed {r['seed']})")
        ax.set_xlabel("env steps")
        ax.set_ylabel("episode return")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", nargs="*", default=list(TASKS))
    p.add_argument("--timesteps", type=int, default=50_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=4)
    p.add_argument("--n-steps", type=int, default=512)
    p.add_argument("--duration", type=float, help="episode length override (smoke tests)")
    p.add_argument("--eval-seeds", type=int, nargs="*", default=[100, 101, 102])
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "ppo")
    p.add_argument("--figure", type=Path,
                   default=ROOT / "docs" / "figures" / "leaderboard_ppo_curve.png")
    args = p.parse_args(argv)
    results = []
    for task in args.task:
        r = train(task, args.timesteps, args.seed, args.out, args.n_envs, args.n_steps,
                  args.duration, tuple(args.eval_seeds))
        print(f"{task}: {args.timesteps} steps in {r['wall_time']:.0f} s, held-out return "
              f"{r['eval_return']:.1f}, success {r['eval_success']:.0%}")
        results.append(r)
    if argv is None:  # the command line: the figure and a summary next to the models
        plot(results, args.figure)
        (args.out / "summary.json").write_text(json.dumps(
            [{k: v for k, v in r.items() if k != "curve"} for r in results], indent=1) + "\n")
    return results[0] if len(results) == 1 else {"results": results}


if __name__ == "__main__":
    main()
