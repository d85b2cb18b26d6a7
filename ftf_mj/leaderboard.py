"""The leaderboard: every registered policy on every task (``ftf_mj.TASK_IDS``) over fixed seeds.

``python -m ftf_mj.leaderboard`` (or ``main()``) writes ``docs/leaderboard.md`` (mean +- std
of the return and of the task metrics, success rate) and ``docs/figures/leaderboard.png``.
A policy enters with one registration call::

    from ftf_mj.leaderboard import register_policy

    @register_policy("mine", description="my controller")
    def make_mine(env):                  # env: the task's env (gym.make'd, wrapped)
        return MyPolicy(env)             # .reset() per episode, .act(obs) -> action

``register_policy(name, factory, env_kwargs={...})`` makes the task's env with extra kwargs
(the paper's law needs ``controller="paper"``). ``examples/custom_controller.py`` is a worked
example. Each (task, policy, seed) episode runs ``gym.make(task, **env_kwargs)`` reset with
``seed``; the random policy is seeded with the same seed. The metrics are the env's
``info["metrics"]`` at the episode's end (``FormationTrackingEnv``, Reward section).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ftf_mj.entry import OneLineParser, command, path_arg
from ftf_mj.errors import ConfigError
from ftf_mj.outputs import atomic_path, check_output_file, is_stream, write_text

ROOT = Path(__file__).resolve().parents[1]
SEEDS = (0, 1, 2, 3, 4)
#: The trained PPO models (``benchmarks/train_ppo.py``), shipped in the wheel as package data.
PPO_DIR = Path(__file__).resolve().parent / "assets" / "models"
#: Where ``main`` writes by default: the page and its figures under ``docs/`` of the working
#: directory (in a checkout, the repository's own), never into the installed package.
DEFAULT_OUT = Path("docs") / "leaderboard.md"
DEFAULT_FIGURE = Path("docs") / "figures" / "leaderboard.png"


@dataclass
class PolicyEntry:
    name: str
    factory: Callable  # (env) -> policy with reset() and act(obs)
    env_kwargs: dict = field(default_factory=dict)
    description: str = ""
    tasks: tuple[str, ...] | None = None  # None: every task it can be built for


POLICIES: dict[str, PolicyEntry] = {}


def register_policy(name: str, factory: Callable | None = None, *, env_kwargs: dict | None = None,
                    description: str = "", tasks: Sequence[str] | None = None):
    """Register ``factory(env) -> policy`` under ``name`` (usable as a decorator). A factory
    that raises ``LookupError`` for a task (e.g. no trained model) skips that task."""

    def deco(fn: Callable) -> Callable:
        POLICIES[name] = PolicyEntry(name, fn, dict(env_kwargs or {}), description,
                                     None if tasks is None else tuple(tasks))
        return fn

    return deco(factory) if factory is not None else deco


_BUILTIN = {"done": False}


def registered_policies() -> dict[str, PolicyEntry]:
    """Every registered policy, the built-in ones included (registered at the first call)."""
    if not _BUILTIN["done"]:
        _builtin()
    return POLICIES


def _builtin() -> None:
    _BUILTIN["done"] = True
    from ftf_mj.controllers.policies import ControllerPolicy, PaperPolicy, RandomPolicy, ZeroPolicy

    register_policy("zero", ZeroPolicy.for_env, description="u = 0")
    register_policy("random", RandomPolicy.for_env,
                    description="uniform in the action Box (seeded with the episode seed)")
    register_policy("pd", lambda env: ControllerPolicy.for_env(env, "pd"),
                    description="PD + distributed estimator, nominal control direction, 100 Hz")
    register_policy("consensus", lambda env: ControllerPolicy.for_env(env, "consensus"),
                    description="leader-following PD consensus, no estimator, 100 Hz")
    register_policy("nussbaum-consensus",
                    lambda env: ControllerPolicy.for_env(env, "nussbaum-consensus"),
                    description="Nussbaum-gain consensus, no estimator, control direction "
                                "unknown (Ye & Jiang 1998, Chen et al. 2014), 100 Hz")
    register_policy("paper", PaperPolicy.for_env, env_kwargs=PaperPolicy.env_kwargs,
                    description="Feng & Hu's law running natively inside the physics "
                                "(model-based reference, continuous time)")
    register_policy("ppo", ppo_policy, description=ppo_description())


BASE_TASKS = ("ftf_mj/Formation-v1", "ftf_mj/Manipulators-v1")


def ppo_settings(task: str) -> dict:
    """The settings ``benchmarks/train_ppo.py`` stored next to a task's model ({} if none)."""
    meta = ppo_model_path(task).with_suffix(".json")
    return json.loads(meta.read_text()) if meta.exists() else {}


def ppo_description() -> str:
    """What the PPO row is, from the stored training settings."""
    runs = {t: ppo_settings(t) for t in BASE_TASKS}
    runs = {t: r for t, r in runs.items() if r}
    if not runs:
        return "SB3 PPO trained by benchmarks/train_ppo.py (no model trained yet)"
    first = next(iter(runs.values()))
    steps = ", ".join(f"{r['timesteps']:,} env steps on {t.split('/')[-1]} "
                      f"({r.get('wall_time', 0) / 60:.0f} min wall)" for t, r in runs.items())
    if not first.get("per_agent"):
        return f"SB3 PPO trained by benchmarks/train_ppo.py ({steps}, seed {first['seed']})"
    inputs = {"kron": "its row in follower i's own input block (a first layer per follower)",
              "onehot": "its row + a one-hot of i"}
    how = "; ".join(f"{t.split('/')[-1]}: {inputs[r.get('agent_input') or 'onehot']}"
                    for t, r in runs.items())
    return (f"SB3 PPO trained by benchmarks/train_ppo.py: one policy shared by the followers, "
            f"follower i's input from its own row of the flat observation ({how}) -> its 2 "
            f"inputs; {first['n_envs']} members of the native vector env, {steps} on the "
            f"shared 2-core machine, seed {first['seed']}, one CPU thread; output x "
            f"{first['action_scale']} of the action bound; trained on the task's reward with a "
            f"larger tracking scale (shaping: "
            f"{', '.join(str(r['train_tracking_scale']) for r in runs.values())}) and evaluated "
            f"on the task's own. Trained on the base tasks only: the variants run the base "
            f"task's model, which learned that task's fixed fault signs and does not transfer")


def ppo_model_path(task: str) -> Path:
    return PPO_DIR / (task.replace("/", "_") + ".zip")


def ppo_policy(env):
    """The PPO policy trained by ``benchmarks/train_ppo.py`` for this task (LookupError when
    there is none or stable-baselines3 is not installed)."""
    task = env.spec.id if env.spec is not None else ""
    path = ppo_model_path(task)
    if not path.exists():  # a variant: the base task's model (same spaces)
        base = "ftf_mj/Formation-v1" if "Formation" in task else "ftf_mj/Manipulators-v1"
        path = ppo_model_path(base)
    if not path.exists():
        raise LookupError(f"no trained PPO model at {ppo_model_path(task)} (the package ships "
                          f"one per base task; train your own with python "
                          f"benchmarks/train_ppo.py from a checkout of the repository)")
    try:
        from stable_baselines3 import PPO
    except ImportError as exc:
        raise LookupError(f"stable-baselines3 is not installed ({exc})") from None
    model = PPO.load(path, device="cpu")
    stats = path.with_suffix(".norm.npz")
    norm = np.load(stats) if stats.exists() else None
    meta = path.with_suffix(".json")
    settings = json.loads(meta.read_text()) if meta.exists() else {}  # the training's
    base = env.unwrapped
    n, f = base.n_agents, base.n_features
    scale = float(settings.get("action_scale", 1.0))
    ids = np.eye(n, dtype=np.float32)

    class _PPO:
        """The trained policy: per follower (its row of the flat observation + a one-hot of
        its index -> its 2 inputs) when trained shared, else on the joint observation; the
        output times the stored action scale."""

        def reset(self):
            pass

        def act(self, obs):
            x = np.asarray(obs, dtype=np.float32)
            if settings.get("per_agent"):
                x = x.reshape(n, f)
                if settings.get("agent_input") == "kron":  # own block of N F, + one-hot
                    x = np.concatenate([(ids[:, :, None] * x[:, None, :]).reshape(n, -1), ids],
                                       axis=1)
                elif settings.get("agent_id"):
                    x = np.concatenate([x, ids], axis=1)
            if norm is not None:
                x = np.clip((x - norm["mean"]) / np.sqrt(norm["var"] + 1e-8),
                            -float(norm["clip"]), float(norm["clip"])).astype(np.float32)
            action, _ = model.predict(x, deterministic=True)
            return (np.clip(action, -1.0, 1.0) * scale).reshape(n, 2).astype(np.float32)

    return _PPO()


# -- evaluation -----------------------------------------------------------------------------------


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
            except Exception as exc:  # the policy itself failed (e.g. its law overflowed)
                from ftf_mj.errors import Divergence

                if not isinstance(exc, Divergence):
                    raise
                return _charged(env, steps, str(exc))
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            if terminated or truncated:
                break
        wall = time.perf_counter() - start
    finally:
        env.close()
    metrics = dict(info.get("metrics", {}))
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


def evaluate(tasks: Sequence[str] | None = None, policies: Sequence[str] | None = None,
             seeds: Sequence[int] = SEEDS, env_kwargs: dict | None = None,
             progress: bool = True) -> list[dict]:
    """Rows (task, policy, seed, metrics...) of every policy on every task."""
    import ftf_mj

    if not POLICIES:
        _builtin()
    tasks = list(ftf_mj.TASK_IDS if tasks is None else tasks)
    names = list(POLICIES if policies is None else policies)
    unknown = [p for p in names if p not in POLICIES]
    if unknown:
        raise ConfigError(f"unknown policy {unknown[0]!r}; registered: {', '.join(POLICIES)}")
    rows = []
    for task in tasks:
        for name in names:
            entry = POLICIES[name]
            if entry.tasks is not None and task not in entry.tasks:
                continue
            for seed in seeds:
                try:
                    m = run_episode(task, entry, seed, env_kwargs)
                except LookupError as exc:
                    if progress:
                        print(f"  {task} / {name}: skipped ({exc})", file=sys.stderr)
                    break
                rows.append({"task": task, "policy": name, "seed": seed, **m})
            if progress and rows and rows[-1]["policy"] == name and rows[-1]["task"] == task:
                r = [x["return"] for x in rows if x["task"] == task and x["policy"] == name]
                print(f"  {task:<36} {name:<12} return {np.mean(r):9.2f} +- {np.std(r):7.2f}",
                      file=sys.stderr)
    return rows


def summarize(rows: list[dict]) -> list[dict]:
    """Mean and std per (task, policy)."""
    out = []
    keys = sorted({(r["task"], r["policy"]) for r in rows},
                  key=lambda k: ([r["task"] for r in rows].index(k[0]),
                                 [r["policy"] for r in rows].index(k[1])))
    for task, policy in keys:
        sel = [r for r in rows if r["task"] == task and r["policy"] == policy]

        def stat(key):
            v = np.array([np.nan if r.get(key) is None else float(r[key]) for r in sel])
            v = v[np.isfinite(v)]
            return (float(v.mean()), float(v.std())) if v.size else (math.nan, math.nan)

        out.append({"task": task, "policy": policy, "episodes": len(sel),
                    "return": stat("return"), "rms_tracking_error": stat("rms_tracking_error"),
                    "settling_time": stat("settling_time"), "effort": stat("effort"),
                    "success_rate": float(np.mean([bool(r["success"]) for r in sel])),
                    "diverged": int(sum(bool(r["diverged"]) for r in sel)),
                    "env_steps_per_s": stat("env_steps_per_s")})
    return out


def _fmt(pair, spec=".3g"):
    m, s = pair
    if not math.isfinite(m):
        return "–"
    return f"{m:{spec}} ± {s:{spec}}"


def markdown(summary: list[dict], seeds: Sequence[int], command: str) -> str:
    if not POLICIES:
        _builtin()
    lines = ["# Leaderboard", "",
             f"Every registered policy on every v1 task, seeds {list(seeds)} (one episode "
             f"each; mean ± std over the episodes). Generated by `{command}`; do not edit by "
             "hand.", "",
             "* **return**: the sum of the bounded per-step reward (tracking term "
             "−mean tanh(e²/s²) in [−1, 0] plus the effort term in [−0.1, 0]); a divergence "
             "charges every remaining step the worst reward −1.1. Higher is better; the floor "
             "is −1.1 × episode steps (500 agents, 300 arms).",
             "* **RMS error**: max over followers of the RMS tracking error over the "
             "episode's final window (its second half), m (task-space units for the arms); "
             "for a diverged episode, of the final window of what ran before the divergence.",
             "* **settling**: first time after which every follower's error stays below the "
             "success tolerance (0.25 m agents, 0.05 arms), s; – if never.",
             "* **success**: no divergence and RMS error below the success tolerance.",
             "* **effort**: mean ||u_i / b||² (b the action bound).", "",
             "Policies:", ""]
    for entry in POLICIES.values():
        lines.append(f"* `{entry.name}`: {entry.description}"
                     + (f" (env kwargs {entry.env_kwargs})" if entry.env_kwargs else ""))
    lines.append("")
    task = None
    for row in summary:
        if row["task"] != task:
            task = row["task"]
            lines += ["", f"## {task}", "",
                      "| policy | return | RMS error | settling (s) | success | diverged | "
                      "effort | env steps/s |",
                      "|---|---|---|---|---|---|---|---|"]
        lines.append(f"| {row['policy']} | {_fmt(row['return'], '.1f')} | "
                     f"{_fmt(row['rms_tracking_error'])} | {_fmt(row['settling_time'])} | "
                     f"{row['success_rate']:.0%} | {row['diverged']}/{row['episodes']} | "
                     f"{_fmt(row['effort'])} | {row['env_steps_per_s'][0]:.0f} |")
    lines += ppo_verdict(summary)
    lines += ["", "![returns](figures/leaderboard.png)", "",
              "## Reproduce", "",
              "```",
              "python benchmarks/train_ppo.py        # PPO per base task, fixed budget, seed 0 "
              "(<= ~10 min each on one core)",
              "python -m ftf_mj.leaderboard          # this page and its figure",
              "python -m ftf_mj.leaderboard --import examples/custom_controller.py   "
              "# with your policy",
              "```", "",
              "Learning curves of the PPO runs (team episode return under the training "
              "reward): ![PPO](figures/leaderboard_ppo_curve.png)", "",
              "## The scenes", "",
              "A frame of each task's scene (the paper's law, 1 s into the episode; "
              "`ftf_mj.envs.video.write_frames`) and short videos "
              "([agents](video_agents.mp4), [manipulators](video_manipulators.mp4)):", "",
              "![agents](figures/scene_agents.png)", "",
              "![manipulators](figures/scene_manipulators.png)", ""]
    return "\n".join(lines)


def ppo_verdict(summary: list[dict]) -> list[str]:
    """Lines saying, per task, whether the PPO row beats zero action and PD (mean return)."""
    by = {(r["task"], r["policy"]): r for r in summary}
    lines = []
    for task in dict.fromkeys(r["task"] for r in summary):
        ppo, zero, pd = by.get((task, "ppo")), by.get((task, "zero")), by.get((task, "pd"))
        if ppo is None or zero is None or pd is None:
            continue
        p, z, d = ppo["return"][0], zero["return"][0], pd["return"][0]
        lines.append(f"* {task.split('/')[-1]}: PPO {p:.1f} against zero {z:.1f} "
                     f"({'beats' if p > z else 'does not beat'} it) and PD {d:.1f} "
                     f"({'beats' if p > d else 'does not beat'} it); "
                     f"{ppo['diverged']}/{ppo['episodes']} PPO episodes diverged")
    if lines:
        lines = ["", "## Does PPO beat zero action and PD? (mean return over the seeds)", "",
                 *lines]
    return lines


def _scene_domains():
    """The domains of the base tasks, whose scenes ``scene_frames`` draws."""
    from ftf_mj.domains.agents import AGENTS
    from ftf_mj.domains.manipulators import MANIPULATORS

    return AGENTS, MANIPULATORS


def scene_frames(out_dir: Path, t: float = 1.0) -> list[Path]:
    """``scene_<domain>.png``: a 1280 x 720 frame of each base task's scene at ``t`` s (the
    paper's law), via ``ftf_mj.envs.video.write_frames``."""
    from ftf_mj.envs.video import write_frames

    out = []
    for domain in _scene_domains():
        prefix = out_dir / f"scene_{domain.name}"
        (path,) = write_frames(domain.name, (t,), prefix=str(prefix))
        final = out_dir / f"scene_{domain.name}.png"
        path.replace(final)
        out.append(final)
    return out


def figure(summary: list[dict], path: Path) -> None:
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(r["task"] for r in summary))
    policies = list(dict.fromkeys(r["policy"] for r in summary))
    fig, ax = plt.subplots(figsize=(12, 4.8))
    width = 0.8 / max(len(policies), 1)
    for k, p in enumerate(policies):
        xs, ms, ss = [], [], []
        for i, t in enumerate(tasks):
            row = next((r for r in summary if r["task"] == t and r["policy"] == p), None)
            if row is None:
                continue
            steps = 500 if "Formation" in t else 300
            xs.append(i + (k - (len(policies) - 1) / 2) * width)
            ms.append(row["return"][0] / steps)
            ss.append(row["return"][1] / steps)
        ax.bar(xs, ms, width, yerr=ss, label=p, capsize=2)
    ax.set_xticks(range(len(tasks)))
    ax.set_xticklabels([t.split("/")[-1] for t in tasks], rotation=20, ha="right")
    ax.set_ylabel("return / episode steps (per-step reward)")
    ax.set_ylim(-1.15, 0.02)
    ax.axhline(-1.1, color="k", lw=0.6, ls=":")
    ax.legend(ncol=len(policies), fontsize=8, loc="lower right")
    ax.set_title("ftf_mj leaderboard: mean per-step reward (higher is better)")
    fig.tight_layout()
    with atomic_path(path, "--figure") as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def parser() -> OneLineParser:
    p = OneLineParser(prog="python -m ftf_mj.leaderboard",
                      description="Evaluate every registered policy on every task.")
    p.add_argument("--tasks", nargs="*", help="task ids (default: every v1 task)")
    p.add_argument("--policies", nargs="*", help="policy names (default: all registered)")
    p.add_argument("--seeds", type=_seed, nargs="*", default=list(SEEDS))
    p.add_argument("--out", type=path_arg, default=DEFAULT_OUT,
                   help=f"the page (default {DEFAULT_OUT}, in the working directory; - for "
                        f"standard output)")
    p.add_argument("--figure", type=path_arg, default=DEFAULT_FIGURE,
                   help=f"the figure (default {DEFAULT_FIGURE}); the scene frames go next to it")
    p.add_argument("--json", type=path_arg, help="also write the per-episode rows as JSON")
    p.add_argument("--import", dest="imports", nargs="*", default=[],
                   help="modules to import first (they register their policies)")
    p.add_argument("--from-json", type=path_arg, help="re-render the page from saved rows")
    p.add_argument("--no-frames", action="store_true",
                   help="do not render the scene frames (docs/figures/scene_*.png)")
    return p


def _seed(text: str) -> int:
    """An argparse type: a seed, an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed is an integer >= 0, got {value}")
    return value


def _import_plugins(modules: Sequence[str]) -> None:
    """Run each ``--import`` (a .py file or a module name); ConfigError naming the one that
    cannot be found or fails."""
    import importlib
    import runpy

    for mod in modules:
        try:
            if mod.endswith(".py"):
                if not Path(mod).is_file():
                    raise ConfigError(f"--import {mod}: no such file")
                runpy.run_path(mod, run_name="ftf_mj_leaderboard_plugin")
            else:
                importlib.import_module(mod)
        except ConfigError:
            raise
        except ImportError as exc:
            raise ConfigError(f"--import {mod}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - a plugin's own failure, in one line
            raise ConfigError(f"--import {mod} failed: {type(exc).__name__}: {exc}") from None


def _saved_rows(path: Path) -> list[dict]:
    """The rows of ``--from-json``: a list of tables with task, policy and seed."""
    from ftf_mj.sim.io import read_json

    rows = read_json(path)
    if not isinstance(rows, list) or not rows or not all(
            isinstance(r, dict) and isinstance(r.get("task"), str)
            and isinstance(r.get("policy"), str) and isinstance(r.get("seed"), int)
            and isinstance(r.get("return"), (int, float)) for r in rows):
        raise ConfigError(f"--from-json {path}: expected the list of episode rows a "
                          f"leaderboard run writes with --json (task, policy, seed, return, ...)")
    return rows


def _check_arguments(args) -> None:
    """Every argument and output before any episode runs (ConfigError naming the flag)."""
    import ftf_mj

    check_output_file(args.out, "--out")
    check_output_file(args.figure, "--figure")
    if args.json is not None:
        check_output_file(args.json, "--json")
    if not args.no_frames:
        if is_stream(args.figure):
            raise ConfigError("--figure: the scene frames go next to the figure; give a file "
                              "name, or pass --no-frames")
        for domain in _scene_domains():  # scene_frames' files
            check_output_file(args.figure.parent / f"scene_{domain.name}.png", "--figure")
    if args.tasks is not None:
        unknown = [t for t in args.tasks if t not in ftf_mj.TASK_IDS]
        if unknown or not args.tasks:
            raise ConfigError(f"--tasks: unknown task {unknown[0]!r}" if unknown else
                              "--tasks: give at least one task id" + f"; tasks: "
                              f"{', '.join(ftf_mj.TASK_IDS)}")
    if args.policies is not None:
        unknown = [p for p in args.policies if p not in POLICIES]
        if unknown or not args.policies:
            raise ConfigError((f"--policies: unknown policy {unknown[0]!r}" if unknown else
                               "--policies: give at least one policy") +
                              f"; registered: {', '.join(POLICIES)}")
    if not args.seeds:
        raise ConfigError("--seeds: give at least one seed")


@command
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    _builtin()
    _import_plugins(args.imports)
    _check_arguments(args)
    if args.from_json:
        rows = _saved_rows(args.from_json)
        args.seeds = sorted({r["seed"] for r in rows})
    else:
        rows = evaluate(args.tasks, args.policies, args.seeds)
    summary = summarize(rows)
    command_line = "python -m ftf_mj.leaderboard" + (" " + " ".join(argv) if argv else "")
    write_text(args.out, markdown(summary, args.seeds, command_line), "--out")
    figure(summary, args.figure)
    if not args.no_frames:
        for path in scene_frames(args.figure.parent):
            print(f"wrote {path}")
    if args.json:
        write_text(args.json, json.dumps(rows, indent=1, default=str) + "\n", "--json")
    print(f"wrote {args.out} and {args.figure}", file=sys.stderr if is_stream(args.out)
          else sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
