"""Train Stable-Baselines3 PPO on a v1 task with a fixed budget and seed: one policy shared by
the followers; save the model, its observation normalisation, its settings and the curve.

    python benchmarks/train_ppo.py                                   # both base tasks
    python benchmarks/train_ppo.py --task ftf_mj/Manipulators-v1 --timesteps 600000

Why not PPO on the joint action: the team's 12-dimensional action in [-1, 1] (u = b a, b =
1000 N / 5000 N m) makes PPO's initial exploration (std 1, i.e. +-b) saturate the bounds, and
the bounded reward is flat (-1) at the errors where an episode starts. What this script does:

* **one policy for every follower** (parameter sharing, as PettingZoo + SuperSuit would do):
  the input of follower i is its own row of the flat observation (``FtfEnvBase``,
  Observation Space: only what follower i may use) and its index i (the followers' faults,
  whose signs are unknown and differ, are fixed in the base tasks; the index lets the shared
  policy tell them apart): ``agent_inputs`` appends a one-hot of i ("onehot", the arms) or
  places the row in follower i's own block of N F zeros ("kron", the point masses: a first
  layer per follower, the deeper layers shared). Its output is the follower's 2 inputs. The
  N followers of K members are N K samples per env step.
* **per-follower reward**: the team reward (the task's, bounded) plus the follower's own
  tracking term minus the team's mean tracking term (so the followers' rewards average to
  the team's; a divergence charges every follower the team's charge).
* **training-only shaping**: the tracking scale s of the reward is ``TRAIN_TRACKING_SCALE``
  (larger than the task's) so that the reward has a slope at the initial errors; the
  evaluation and the leaderboard use the task's own reward.
* **fixed action scale**: the policy's output in [-1, 1] is multiplied by ``ACTION_SCALE``
  (a fraction of the task's bound) before it reaches the env; the leaderboard's PPO policy
  applies the same scale (stored next to the model). Initial log std -0.5.
* the native vector env (``ftf_mj.envs.FtfVectorEnv``, K members, SAME_STEP autoreset),
  ``VecNormalize`` on observations only, gamma 0.98 (a horizon of about 0.5 s at 10 ms
  steps), GAE lambda 0.95, one CPU thread (``torch.set_num_threads(1)``).

Writes ``ftf_mj/assets/models/<task>.zip`` (the SB3 model), ``<task>.norm.npz`` (mean, var,
clip of the observation normaliser), ``<task>.json`` (the settings the policy needs:
per-agent, action scale, ...), ``<task>.curve.csv`` (team episode returns under the
training reward vs env steps) and ``docs/figures/leaderboard_ppo_curve.png``.
``ftf_mj.leaderboard`` evaluates the model of a task, or the base task's model on its
variants (same spaces). Needs ``pip install ".[rl]"`` (SB3, CPU torch).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TASKS = ("ftf_mj/Formation-v1", "ftf_mj/Manipulators-v1")
#: Training-only tracking scale s of the reward, by task family (the tasks use 1.0 / 0.1).
TRAIN_TRACKING_SCALE = {"Formation": 3.0, "Manipulators": 1.0}
#: The policy's [-1, 1] output times this = the env action (a fraction of the bound b).
ACTION_SCALE = {"Formation": 0.1, "Manipulators": 0.1}
DEFAULT_TIMESTEPS = 450_000  # env steps per task (x 6 followers = agent samples)
#: Observations divided by this (fixed scaling; None: VecNormalize's running statistics).
OBS_SCALE = None
#: How the shared policy tells the followers apart (``agent_inputs``), by task family.
AGENT_INPUT = {"Formation": "kron", "Manipulators": "onehot"}


def family(task: str) -> str:
    return "Formation" if "Formation" in task else "Manipulators"


def make_agent_vec_env(task: str, n_envs: int, seed: int, tracking_scale: float,
                       action_scale: float, obs_scale: float | None = None,
                       agent_input: str = "onehot", **env_kwargs):
    """The N followers of ``n_envs`` members of the task's vector env as N n_envs SB3 envs
    (see the module docstring)."""
    import gymnasium as gym
    import numpy as np
    from stable_baselines3.common.vec_env import VecEnv

    import ftf_mj.envs  # noqa: F401  (registers the vector entry points)

    venv = gym.make_vec(task, num_envs=n_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode="SameStep", tracking_scale=tracking_scale,
                        **env_kwargs).unwrapped
    base = venv.envs[0]
    K, N, F = n_envs, base.n_agents, base.n_features

    def rows(flat):
        r = np.asarray(flat, dtype=np.float32).reshape(-1, N, F)
        if obs_scale is not None:  # fixed scaling (instead of VecNormalize)
            r = r / np.float32(obs_scale)
        return agent_inputs(r, agent_input).reshape(-1, width)

    width = F * N + N if agent_input == "kron" else F + N

    class AgentVecEnv(VecEnv):
        def __init__(self):
            obs_space = gym.spaces.Box(-np.inf, np.inf, (width,), np.float32)
            act_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
            super().__init__(K * N, obs_space, act_space)
            self.venv = venv
            self._seed = seed
            self._actions = None
            self._returns = np.zeros(K)
            self._steps = 0
            self.curve: list[tuple[int, float]] = []

        def reset(self):
            obs, _ = venv.reset(seed=self._seed)
            self._seed = None
            self._returns[:] = 0.0
            return rows(obs)

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            a = np.clip(np.asarray(self._actions, dtype=np.float32), -1, 1)
            obs, reward, term, trunc, info = venv.step(a.reshape(K, N, 2) * action_scale)
            self._steps += K
            done = term | trunc
            per_agent = np.repeat(np.asarray(reward, dtype=np.float64)[:, None], N, axis=1)
            final = info.get("final_info", {})
            for k in range(K):  # + own tracking term - the team's mean tracking term
                src = final if done[k] else info
                mask = src.get("_tracking_error")
                if mask is not None and mask[k]:  # absent on a diverging step
                    own = -np.tanh((np.asarray(src["tracking_error"][k]) / tracking_scale) ** 2)
                    per_agent[k] += own - own.mean()
            self._returns += reward
            infos = [{} for _ in range(K * N)]
            for k in np.flatnonzero(done):
                self.curve.append((self._steps, float(self._returns[k])))
                self._returns[k] = 0.0
                last = rows(info["final_obs"][k])
                for i in range(N):
                    infos[k * N + i] = {"terminal_observation": last[i],
                                        "TimeLimit.truncated": bool(trunc[k] and not term[k])}
            return (rows(obs), per_agent.ravel().astype(np.float32),
                    np.repeat(done, N), infos)

        def close(self):
            venv.close()

        def get_attr(self, name, indices=None):
            return [getattr(self, name, None)] * len(self._idx(indices))

        def set_attr(self, name, value, indices=None):
            setattr(self, name, value)

        def env_method(self, name, *args, indices=None, **kwargs):
            return [None] * len(self._idx(indices))

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._idx(indices))

        def _idx(self, indices):
            if indices is None:
                return range(self.num_envs)
            return [indices] if isinstance(indices, int) else list(indices)

    return AgentVecEnv()


def agent_inputs(rows, agent_input: str = "onehot"):
    """The shared policy's inputs of the N followers from their (..., N, F) rows: the row plus
    a one-hot of the follower's index ("onehot"), or the row placed in the follower's own
    block of N F zeros plus the one-hot ("kron": the first layer then has weights per
    follower, the deeper layers are shared)."""
    import numpy as np

    rows = np.asarray(rows, dtype=np.float32)
    n, f = rows.shape[-2:]
    eye = np.broadcast_to(np.eye(n, dtype=np.float32), rows.shape[:-2] + (n, n))
    if agent_input == "onehot":
        return np.concatenate([rows, eye], axis=-1)
    if agent_input != "kron":
        raise ValueError(f"agent_input must be 'onehot' or 'kron', got {agent_input!r}")
    blocks = eye[..., :, :, None] * rows[..., :, None, :]  # (..., N, N, F)
    return np.concatenate([blocks.reshape(rows.shape[:-2] + (n, n * f)), eye], axis=-1)


def train(task: str, timesteps: int, seed: int, out: Path, n_envs: int = 8, n_steps: int = 64,
          duration: float | None = None, eval_seeds=(100, 101, 102),
          obs_scale: float | None = OBS_SCALE, agent_input: str | None = None) -> dict:
    import numpy as np
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    fam = family(task)
    agent_input = agent_input or AGENT_INPUT[fam]
    settings = {"per_agent": True, "agent_id": True, "action_scale": ACTION_SCALE[fam],
                "train_tracking_scale": TRAIN_TRACKING_SCALE[fam], "timesteps": timesteps,
                "seed": seed, "n_envs": n_envs, "n_steps": n_steps, "gamma": 0.98,
                "gae_lambda": 0.95, "log_std_init": -0.5, "net_arch": [128, 128],
                "learning_rate": 3e-4, "n_epochs": 5, "obs_scale": obs_scale,
                "agent_input": agent_input}
    kwargs = {} if duration is None else {"duration": duration}
    agents = make_agent_vec_env(task, n_envs, seed, settings["train_tracking_scale"],
                                settings["action_scale"], obs_scale, agent_input, **kwargs)
    venv = agents if obs_scale is not None else VecNormalize(
        agents, norm_obs=True, norm_reward=False, clip_obs=10.0)
    n_agents = agents.num_envs // n_envs
    batch = min(1024, n_steps * agents.num_envs)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch, n_epochs=5,
                gamma=settings["gamma"], gae_lambda=settings["gae_lambda"],
                learning_rate=settings["learning_rate"], seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": settings["net_arch"],
                               "log_std_init": settings["log_std_init"]})
    start, cpu = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=timesteps * n_agents)  # SB3 counts agent samples
    wall = time.perf_counter() - start
    settings["cpu_time"] = time.process_time() - cpu
    out.mkdir(parents=True, exist_ok=True)
    stem = out / task.replace("/", "_")
    model.save(stem.with_suffix(".zip"))
    if obs_scale is None:
        np.savez(stem.with_suffix(".norm.npz"), mean=venv.obs_rms.mean, var=venv.obs_rms.var,
                 clip=venv.clip_obs)
    else:  # the fixed scaling in the same form: (x - 0) / obs_scale, the one-hot as is
        f = agents.observation_space.shape[0] - n_agents
        var = np.concatenate([np.full(f, obs_scale ** 2), np.ones(n_agents)])
        np.savez(stem.with_suffix(".norm.npz"), mean=np.zeros(f + n_agents), var=var - 1e-8,
                 clip=np.inf)
    settings["wall_time"] = wall
    stem.with_suffix(".json").write_text(json.dumps(settings, indent=1) + "\n")
    curve = agents.curve
    with open(stem.with_suffix(".curve.csv"), "w") as f:
        f.write("env_steps,episode_return_training_reward\n")
        for s, r in curve:
            f.write(f"{s},{r:.6g}\n")
    venv.close()
    # deterministic evaluation on held-out seeds, with the task's reward, through the
    # leaderboard's loader; zero action on the same seeds for comparison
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
    zero = [leaderboard.run_episode(task, leaderboard.POLICIES["zero"], s, kwargs)
            for s in eval_seeds]
    return {"task": task, "timesteps": timesteps, "seed": seed, "wall_time": wall,
            "model": str(stem.with_suffix(".zip")), "curve": curve, "settings": settings,
            "eval_return": float(np.mean([r["return"] for r in rows])),
            "eval_success": float(np.mean([r["success"] for r in rows])),
            "eval_diverged": int(sum(bool(r["diverged"]) for r in rows)),
            "zero_return": float(np.mean([r["return"] for r in zero]))}


def read_curve(out: Path, task: str) -> list[tuple[int, float]]:
    """The learning curve a run wrote (``<task>.curve.csv``)."""
    path = out / (task.replace("/", "_") + ".curve.csv")
    if not path.exists():
        return []
    lines = path.read_text().splitlines()[1:]
    return [(int(a), float(b)) for a, b in (line.split(",") for line in lines)]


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
        ax.set_ylabel("episode return (training reward)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    os.environ.setdefault("MUJOCO_GL", "egl")
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", nargs="*", default=list(TASKS))
    p.add_argument("--timesteps", type=int, default=DEFAULT_TIMESTEPS,
                   help=f"env steps per task (default {DEFAULT_TIMESTEPS})")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=8, help="members of the vector env")
    p.add_argument("--n-steps", type=int, default=64, help="env steps per rollout")
    p.add_argument("--duration", type=float, help="episode length override (smoke tests)")
    p.add_argument("--eval-seeds", type=int, nargs="*", default=[100, 101, 102])
    p.add_argument("--obs-scale", type=float, default=OBS_SCALE,
                   help="fixed observation scaling instead of VecNormalize")
    p.add_argument("--agent-input", choices=("onehot", "kron"),
                   help="default: AGENT_INPUT of the task's family")
    p.add_argument("--out", type=Path, default=ROOT / "ftf_mj" / "assets" / "models",
                   help="where the models go (default: the package data the leaderboard loads)")
    p.add_argument("--figure", type=Path,
                   default=ROOT / "docs" / "figures" / "leaderboard_ppo_curve.png")
    args = p.parse_args(argv)
    results = []
    for task in args.task:
        r = train(task, args.timesteps, args.seed, args.out, args.n_envs, args.n_steps,
                  args.duration, tuple(args.eval_seeds), args.obs_scale, args.agent_input)
        print(f"{task}: {args.timesteps} env steps in {r['wall_time']:.0f} s, held-out return "
              f"{r['eval_return']:.1f} (zero action {r['zero_return']:.1f}), diverged "
              f"{r['eval_diverged']}/{len(args.eval_seeds)}, success {r['eval_success']:.0%}",
              flush=True)
        results.append(r)
    if argv is None:  # the command line: the figure and a summary next to the models
        summary_path = args.out / "summary.json"
        old = json.loads(summary_path.read_text()) if summary_path.exists() else []
        done = {r["task"] for r in results}
        summary = [r for r in old if r["task"] not in done and r["task"] in TASKS]
        summary += [{k: v for k, v in r.items() if k != "curve"} for r in results]
        summary.sort(key=lambda r: TASKS.index(r["task"]) if r["task"] in TASKS else 99)
        summary_path.write_text(json.dumps(summary, indent=1) + "\n")
        plot([{**r, "curve": read_curve(args.out, r["task"])} for r in summary], args.figure)
    return results[0] if len(results) == 1 else {"results": results}


if __name__ == "__main__":
    main()
