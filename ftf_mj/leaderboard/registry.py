"""The leaderboard's policies: one registry of everything that can be scored on a task.

A policy enters with one registration call::

    from ftf_mj.leaderboard import register_policy

    @register_policy("mine", description="my controller")
    def make_mine(env):                  # env: the task's env (gym.make'd, wrapped)
        return MyPolicy(env)             # .reset() per episode, .act(obs) -> action

``register_policy(name, factory, env_kwargs={...})`` makes the task's env with extra kwargs
(the compiled references need ``controller="paper"`` / ``"oracle"``). A factory that raises
``LookupError`` for a task (no trained model, other spaces) skips that task.
``examples/custom_controller.py`` is a worked example. The built-in policies: ``zero``,
``random``, ``pd``, ``consensus``, ``nussbaum-consensus``, ``paper``, ``oracle``, the
trained ``ppo`` of the v1 tasks and the learned baselines of the ladder (``ppo-history``,
``ippo``, ``mappo``, trained by ``benchmarks/train_rl.py`` on the rungs that ship a model).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
#: The trained PPO models (``benchmarks/train_ppo.py``), shipped in the wheel as package data.
PPO_DIR = Path(__file__).resolve().parents[1] / "assets" / "models"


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
    from ftf_mj.controllers.policies import (
        ControllerPolicy,
        NativePolicy,
        OraclePolicy,
        PaperPolicy,
        RandomPolicy,
        ZeroPolicy,
    )

    register_policy("zero", ZeroPolicy.for_env, description="u = 0")
    register_policy("random", RandomPolicy.for_env,
                    description="uniform in the action Box (seeded with the episode seed)")
    register_policy("pd", lambda env: ControllerPolicy.for_env(env, "pd"),
                    description="PD + distributed estimator, nominal control direction, 100 Hz")
    register_policy("consensus", lambda env: ControllerPolicy.for_env(env, "consensus"),
                    description="leader-following PD consensus, no estimator, 100 Hz")
    register_policy("nussbaum-consensus", NativePolicy.factory("nussbaum-consensus"),
                    env_kwargs=NativePolicy.env_kwargs_for("nussbaum-consensus"),
                    description="Nussbaum-gain consensus, no estimator, control direction "
                                "unknown (Ye & Jiang 1998, Chen et al. 2014), natively inside "
                                "the physics (continuous time)")
    register_policy("paper", PaperPolicy.for_env, env_kwargs=PaperPolicy.env_kwargs,
                    description="Feng & Hu's law running natively inside the physics "
                                "(model-based reference, continuous time)")
    register_policy("oracle", OraclePolicy.for_env, env_kwargs=OraclePolicy.env_kwargs,
                    description="the paper's structure with the true fault g_i phi_i, psi_i "
                                "known (no Nussbaum search), natively inside the physics: the "
                                "upper reference of the normalised score")
    register_policy("ppo", ppo_policy, description=ppo_description())
    for algo, text in LEARNED.items():
        register_policy(algo, learned_factory(algo), description=text)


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




#: The ladder's learned baselines (``benchmarks/train_rl.py``, docs/learning.md).
LEARNED = {
    "ppo-history": "SB3 PPO, one policy shared by the followers on each follower's last 4 "
                   "observations (SuperSuit frame stack), trained on the follower's own term "
                   "of the team reward (benchmarks/train_rl.py; seed 0's model)",
    "ippo": "skrl IPPO, one policy and critic per follower on its own observation "
            "(benchmarks/train_rl.py; seed 0's model)",
    "mappo": "skrl MAPPO, one policy per follower, centralised critics on the privileged "
             "state (benchmarks/train_rl.py; seed 0's model)",
}
#: The training seed whose model the leaderboard plays.
LEARNED_SEED = 0


def learned_model_stem(algo: str, task: str, seed: int = LEARNED_SEED) -> Path:
    """Where ``benchmarks/train_rl.py`` writes ``algo``'s model of ``task`` (no suffix)."""
    return PPO_DIR / f"{algo}_{task.replace('/', '_')}_s{seed}"


def learned_factory(algo: str, seed: int = LEARNED_SEED) -> Callable:
    """The policy factory of ``algo``'s model of the env's task trained with ``seed`` (the
    registered rows use ``LEARNED_SEED``; ``benchmarks/rl_seed_policies.py`` the others)."""

    def factory(env):
        task = env.spec.id if env.spec is not None else ""
        stem = learned_model_stem(algo, task, seed)
        meta = stem.with_suffix(".json")
        if not meta.exists():
            raise LookupError(f"no {algo} model trained for {task} (train one with python "
                              f"benchmarks/train_rl.py --algo {algo} --task {task})")
        settings = json.loads(meta.read_text())
        try:
            from ftf_mj import rl

            if settings["library"] == "stable-baselines3":
                return rl.sb3_policy(stem.with_suffix(".zip"), env, settings["frame_stack"])
            return rl.skrl_policy(stem.with_suffix(".pt"), env, algo)
        except ImportError as exc:
            raise LookupError(str(exc)) from None

    def fingerprint(task: str) -> str:  # the model's bytes: a retrained model, new rows
        digest = hashlib.sha256()
        for suffix in (".json", ".zip", ".pt"):
            path = learned_model_stem(algo, task, seed).with_suffix(suffix)
            if path.exists():
                digest.update(suffix.encode() + path.read_bytes())
        return digest.hexdigest()[:16]

    factory.__doc__ = (f"The {algo} model trained for the env's task with seed {seed} "
                       f"(LookupError if none).")
    factory.fingerprint = fingerprint
    return factory
