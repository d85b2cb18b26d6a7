"""Train the ladder's learned baselines with a fixed budget and seed: one command per run.

    python benchmarks/train_rl.py --algo ppo-history --task ftf_mj/Formation-L0-v2 --seed 0
    python benchmarks/train_rl.py --algo ippo --task ftf_mj/Formation-L0-v2 --timesteps 20000
    python benchmarks/train_rl.py --algo mappo --task ftf_mj/Formation-L0-v2 --timesteps 20000
    python benchmarks/train_rl.py --task ftf_mj/Manipulators-L1-v2 --timesteps 60000 \
        --init ftf_mj/assets/models/ppo-history_ftf_mj_Manipulators-L0-v2_s0.zip

* ``ppo-history``: Stable-Baselines3 PPO with **one policy shared by the followers** on
  ``ftf_mj.rl.sb3_vec_env`` (SuperSuit: each follower's last ``--frame-stack`` observations,
  the followers of ``--n-envs`` copies as the members of one SB3 vector env), the task's own
  reward (the team's, every follower the same), actions in the task's [-1, 1], observations
  as the task scales them (no normaliser: the task scales and clips them to +-10).
* ``ippo`` / ``mappo``: skrl's IPPO / MAPPO on ``ftf_mj.rl.skrl_env`` (one policy per
  follower; MAPPO's critic on the PettingZoo face's privileged ``state()``), one env.

Every run: ``torch.set_num_threads(1)``, the seed of the networks and of the episodes, the
settings and the curve (per ended training episode: env steps, team return, success) next
to the model. The curve is written as the episodes end (a run cut short keeps its curve so
far), with a progress line every tenth of the budget; PPO also saves its model at every
tenth (``.partial.zip``, removed when the run ends). Output ``--out`` (default
``ftf_mj/assets/models``):
``<algo>_<task>_s<seed>.zip`` (SB3) or ``.pt`` (skrl), ``.json`` (settings, wall time,
env steps/s) and ``.curve.csv``. Needs the ``rl`` extra.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ALGOS = ("ppo-history", "ippo", "mappo")
#: Env steps per run by algorithm and domain (sized from the measured env steps/s).
DEFAULT_TIMESTEPS = {("ppo-history", "Formation"): 60_000,
                     ("ppo-history", "Manipulators"): 30_000,
                     ("ippo", "Formation"): 20_000, ("ippo", "Manipulators"): 10_000,
                     ("mappo", "Formation"): 20_000, ("mappo", "Manipulators"): 10_000}
PPO = {"n_steps": 128, "batch_size": 512, "n_epochs": 10, "learning_rate": 3e-4,
       "gamma": 0.98, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
       "max_grad_norm": 0.5}
POLICY = {"net_arch": [64, 64], "log_std_init": -1.0}


def stem(algo: str, task: str, seed: int) -> str:
    return f"{algo}_{task.replace('/', '_')}_s{seed}"


def domain(task: str) -> str:
    return "Formation" if "Formation" in task else "Manipulators"


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=ALGOS, default="ppo-history")
    p.add_argument("--task", default="ftf_mj/Formation-L0-v2")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int, default=None, help="env steps (default by task)")
    p.add_argument("--n-envs", type=int, default=4, help="env copies (ppo-history)")
    p.add_argument("--n-steps", type=int, default=PPO["n_steps"], help="rollout per member")
    p.add_argument("--frame-stack", type=int, default=4)
    p.add_argument("--reward", choices=("own", "team"), default="own",
                   help="each follower's own term of the team reward, or the team's")
    p.add_argument("--train-tracking-scale", type=float, default=None,
                   help="s of the training reward s / (s + e_i) (default: the task's; the "
                        "leaderboard scores the task's own)")
    p.add_argument("--log-std-init", type=float, default=POLICY["log_std_init"],
                   help="initial log std of the Gaussian policy (ppo-history)")
    p.add_argument("--init", type=Path, default=None,
                   help="go on from an earlier run's model (ppo-history: its .zip, e.g. "
                        "L1 from L0's; ippo / mappo: its .full.pt)")
    p.add_argument("--duration", type=float, default=None, help="episode length (s; tests)")
    p.add_argument("--out", type=Path, default=ROOT / "ftf_mj" / "assets" / "models")
    return p.parse_args(argv)


def main(argv=None) -> dict:
    args = parse(argv)
    import torch

    torch.set_num_threads(1)
    if args.init is not None:
        want = ".zip" if args.algo == "ppo-history" else ".full.pt"
        if not args.init.name.endswith(want):
            raise SystemExit(f"--init: {args.algo} goes on from a {want} of an earlier run, "
                             f"not {args.init.name}")
        if not args.init.is_file():
            raise SystemExit(f"--init: no model at {args.init}")
    timesteps = args.timesteps or DEFAULT_TIMESTEPS[(args.algo, domain(args.task))]
    env_kwargs = {} if args.duration is None else {"duration": args.duration}
    env_kwargs["agent_rewards"] = args.reward == "own"
    if args.train_tracking_scale is not None:
        env_kwargs["tracking_scale"] = args.train_tracking_scale
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / stem(args.algo, args.task, args.seed)
    start = time.perf_counter()
    with path.with_suffix(".curve.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["env_steps", "return", "success"])
        progress = Progress(timesteps, start)

        def on_episode(row: tuple[int, float, int]) -> None:  # streamed: nothing lost
            writer.writerow(row)
            fh.flush()
            progress(row[0])

        if args.algo == "ppo-history":
            curve, settings = train_ppo(args, timesteps, env_kwargs, path, on_episode)
        else:
            from ftf_mj.rl.marl import train_skrl

            curve, settings = train_skrl(args.algo, args.task, timesteps, args.seed,
                                         env_kwargs, path.with_suffix(".pt"), on_episode,
                                         args.init)
    wall = time.perf_counter() - start
    settings.update({"algo": args.algo, "task": args.task, "seed": args.seed,
                     "reward": args.reward,
                     "init": None if args.init is None else args.init.name,
                     "timesteps": timesteps, "wall_time": wall,
                     "env_steps_per_s": timesteps / wall, **env_kwargs})
    settings.pop("agent_rewards", None)
    settings["train_tracking_scale"] = settings.pop("tracking_scale", None)
    path.with_suffix(".json").write_text(json.dumps(settings, indent=1) + "\n")
    print(f"{path.name}: {timesteps} env steps in {wall:.0f} s ({timesteps / wall:.0f}/s); "
          f"last episodes' return "
          f"{sum(r for _, r, _ in curve[-8:]) / max(1, len(curve[-8:])):.1f}")
    return {"path": path, "curve": curve, "settings": settings}


class Progress:
    """A line on stderr each time the training passes another tenth of its env steps."""

    def __init__(self, timesteps: int, start: float):
        self.timesteps, self.start, self.next = timesteps, start, 0.1

    def __call__(self, steps: int) -> None:
        if steps < self.next * self.timesteps:
            return
        wall = time.perf_counter() - self.start
        print(f"  {steps}/{self.timesteps} env steps, {wall:.0f} s ({steps / wall:.0f}/s)",
              file=sys.stderr, flush=True)
        while self.next * self.timesteps <= steps:
            self.next += 0.1


def train_ppo(args, timesteps: int, env_kwargs: dict, path: Path, on_episode):
    import numpy as np
    from stable_baselines3 import PPO as SB3PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from ftf_mj.rl import sb3_vec_env

    venv = sb3_vec_env(args.task, args.n_envs, frame_stack=args.frame_stack, **env_kwargs)
    n_agents = venv.num_envs // args.n_envs
    curve: list[tuple[int, float, int]] = []

    class Curve(BaseCallback):
        """Per ended episode of a copy (its first follower's member): team return, success."""

        def _on_training_start(self):
            self.returns = [0.0] * args.n_envs
            self.next_save = timesteps / 10

        def _on_step(self) -> bool:
            rewards, dones, infos = (self.locals["rewards"], self.locals["dones"],
                                     self.locals["infos"])
            steps = self.num_timesteps // n_agents
            for c in range(args.n_envs):
                m = c * n_agents
                self.returns[c] += float(np.mean(rewards[m:m + n_agents]))  # the team reward
                if dones[m]:
                    success = int(bool(infos[m].get("metrics", {}).get("success", False)))
                    curve.append((steps, round(self.returns[c], 3), success))
                    on_episode(curve[-1])
                    self.returns[c] = 0.0
            return True

        def _on_rollout_end(self):  # a model every tenth of the budget: nothing lost
            steps = self.num_timesteps // n_agents
            if steps >= self.next_save:
                self.model.save(partial)
                self.next_save += timesteps / 10

    partial = path.with_suffix(".partial.zip")

    batch = min(PPO["batch_size"], args.n_steps * venv.num_envs)
    policy = {**POLICY, "log_std_init": args.log_std_init}
    if args.init is None:
        model = SB3PPO("MlpPolicy", venv, **{**PPO, "n_steps": args.n_steps,
                                              "batch_size": batch},
                       policy_kwargs=policy, seed=args.seed, device="cpu", verbose=0)
    else:  # its network and settings, our env and seed
        model = SB3PPO.load(args.init, env=venv, device="cpu", seed=args.seed,
                            custom_objects={"n_steps": args.n_steps, "batch_size": batch})
    model.learn(total_timesteps=timesteps * n_agents, callback=Curve())
    model.save(path.with_suffix(".zip"))
    partial.unlink(missing_ok=True)
    venv.close()
    settings = {"frame_stack": args.frame_stack, "n_envs": args.n_envs, "ppo": PPO,
                "n_steps": args.n_steps, "policy": policy, "library": "stable-baselines3"}
    return curve, settings


if __name__ == "__main__":
    main()
