"""IPPO and MAPPO of skrl on the PettingZoo face of a ladder task (``ftf_mj.rl.skrl_env``).

One Gaussian policy and one value network per follower (skrl's model instantiators, an MLP
of ``HIDDEN`` tanh units): IPPO's critic on the follower's own observation, MAPPO's on the
PettingZoo face's privileged ``state()`` (positions, velocities, leader, time), standardised
by skrl's ``RunningStandardScaler`` (it grows to tens of metres as the leader moves away);
values standardised the same way. ``train_skrl`` runs skrl's ``SequentialTrainer`` for a
fixed number of env steps and saves skrl's checkpoint (every module of every agent, with
the optimisers: ``.full.pt``) and beside it the policies alone (``.pt``, a fifth of the
size: what ships); ``load_policies`` rebuilds the policies from either for the leaderboard
(their mean actions).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from gymnasium import spaces

from ftf_mj.rl.faces import StackedPolicy, require, skrl_env

HIDDEN = [64, 64]
INITIAL_LOG_STD = -1.0
#: skrl IPPO / MAPPO settings (their config dataclasses' fields).
CFG = {"rollouts": 500, "learning_epochs": 10, "mini_batches": 2, "discount_factor": 0.98,
       "gae_lambda": 0.95, "learning_rate": 3e-4, "grad_norm_clip": 0.5, "ratio_clip": 0.2,
       "value_clip": 0.2, "entropy_loss_scale": 0.0, "value_loss_scale": 1.0,
       "time_limit_bootstrap": True}


def _models(observation_space, state_space, action_space):
    inst = require("skrl.utils.model_instantiators.torch")
    net = [{"name": "net", "input": "OBSERVATIONS", "layers": HIDDEN, "activations": "tanh"}]
    policy = inst.gaussian_model(observation_space=observation_space, state_space=state_space,
                                 action_space=action_space, device="cpu", clip_actions=True,
                                 initial_log_std=INITIAL_LOG_STD, network=net,
                                 output="ACTIONS")
    critic_in = "OBSERVATIONS" if state_space is None else "STATES"
    value = inst.deterministic_model(
        observation_space=observation_space, state_space=state_space, action_space=action_space,
        device="cpu", network=[{**net[0], "input": critic_in}], output="ONE")
    return {"policy": policy, "value": value}


def _episode_curve(on_episode=None):
    """A list of (env steps, team return, success) filled by ``record(step, reward, info,
    done)``; each row also goes to ``on_episode(row)`` as its episode ends."""
    curve: list[tuple[int, float, int]] = []
    state = {"ret": 0.0}

    def record(step: int, reward: float, info: dict, done: bool) -> None:
        state["ret"] += reward
        if done:
            success = int(bool(info.get("metrics", {}).get("success", False)))
            curve.append((step, round(state["ret"], 3), success))
            if on_episode is not None:
                on_episode(curve[-1])
            state["ret"] = 0.0

    return curve, record


def train_skrl(algorithm: str, task: str, timesteps: int, seed: int, env_kwargs: dict,
               path: Path, on_episode=None, init=None):
    """Train skrl's ``algorithm`` ("ippo" | "mappo") on ``task`` for ``timesteps`` env steps
    with ``seed``; save the checkpoint at ``path``; return the curve and the settings
    (``on_episode(row)`` gets each curve row as its episode ends). ``init``: an earlier
    run's full checkpoint (``.full.pt``) to go on from (networks, optimisers, scalers)."""
    torch = require("torch")
    skrl_utils = require("skrl.utils")
    memories = require("skrl.memories.torch")
    preprocessors = require("skrl.resources.preprocessors.torch")
    trainers = require("skrl.trainers.torch")

    skrl_utils.set_seed(seed, deterministic=True)
    env = skrl_env(task, **env_kwargs)
    agents = env.possible_agents
    central = algorithm == "mappo"
    if central:
        algo = require("skrl.multi_agents.torch.mappo")
        cls, cfg_cls = algo.MAPPO, algo.MAPPO_CFG
    else:
        algo = require("skrl.multi_agents.torch.ippo")
        cls, cfg_cls = algo.IPPO, algo.IPPO_CFG
    states = {a: env.state_space(a) for a in agents} if central else {a: None for a in agents}
    models = {a: _models(env.observation_space(a), states[a], env.action_space(a))
              for a in agents}
    rollouts = min(CFG["rollouts"], timesteps)
    extra = {"value_preprocessor": preprocessors.RunningStandardScaler,
             "value_preprocessor_kwargs": {"size": 1, "device": "cpu"}}
    if central:
        extra.update({"state_preprocessor": preprocessors.RunningStandardScaler,
                      "state_preprocessor_kwargs": {"size": env.state_space(agents[0]),
                                                    "device": "cpu"}})
    cfg = cfg_cls(**{**CFG, "rollouts": rollouts}, **extra)
    for field in dataclasses.fields(cfg):  # skrl 2.1 reads an empty {} (the defaults of
        value = getattr(cfg, field.name)   # its *_kwargs) as a mapping of no agent: give
        if isinstance(value, dict) and not set(value) & set(agents):  # one per agent
            setattr(cfg, field.name, {a: dict(value) for a in agents})
    cfg.experiment.write_interval = 0
    cfg.experiment.checkpoint_interval = 0
    memory = {a: memories.RandomMemory(memory_size=rollouts, num_envs=env.num_envs,
                                       device="cpu") for a in agents}
    kwargs = {"possible_agents": agents, "models": models, "memories": memory,
              "observation_spaces": env.observation_spaces, "action_spaces": env.action_spaces,
              "state_spaces": env.state_spaces if central else states, "device": "cpu",
              "cfg": cfg}
    agent = cls(**kwargs)
    if init is not None:
        agent.load(str(init))
    curve, record = _episode_curve(on_episode)
    step = env.step
    count = {"n": 0}

    def recording_step(actions):  # the trainer's env.step, with the curve recorded
        out = step(actions)
        count["n"] += 1
        rewards, term, trunc, infos = out[1], out[2], out[3], out[4]
        first = agents[0]
        team = float(np.mean([float(rewards[a].item()) for a in agents]))
        record(count["n"], team, infos.get(first, {}),
               bool(term[first].item() or trunc[first].item()))
        return out

    env.step = recording_step
    trainer = trainers.SequentialTrainer(
        env=env, agents=agent,
        cfg={"timesteps": timesteps, "headless": True, "disable_progressbar": True,
             "close_environment_at_exit": False})
    trainer.train()
    full = Path(path).with_suffix(".full.pt")
    agent.save(str(full))
    policies_only(full, path)
    env.close()
    del torch
    settings = {"library": "skrl", "cfg": CFG | {"rollouts": rollouts}, "hidden": HIDDEN,
                "initial_log_std": INITIAL_LOG_STD}
    return curve, settings


def policies_only(checkpoint, path) -> None:
    """Write at ``path`` the followers' policies of skrl's ``checkpoint`` (no critics, no
    optimisers, no preprocessors: what the leaderboard plays)."""
    torch = require("torch")

    modules = torch.load(checkpoint, map_location="cpu", weights_only=False)
    torch.save({uid: {"policy": m["policy"]} for uid, m in modules.items()}, path)


def load_policies(path, algorithm: str, n_features: int, n_agents: int) -> list:
    """The followers' policies of a ``train_skrl`` checkpoint (``policy(x) -> mean action``,
    x of shape (1, F)), in follower order."""
    torch = require("torch")

    modules = torch.load(path, map_location="cpu", weights_only=False)
    obs = spaces.Box(-10.0, 10.0, (n_features,), np.float32)
    act = spaces.Box(-1.0, 1.0, (2,), np.float32)
    uids = list(modules)
    if len(uids) != n_agents:
        raise LookupError(f"{path} holds {len(uids)} agents, the task has {n_agents}")
    policies = []
    for uid in uids:
        policy = _models(obs, None, act)["policy"]
        policy.load_state_dict(modules[uid]["policy"])
        policy.eval()

        def mean(x, policy=policy):
            return policy.act({"observations": x}, role="policy")[1]["mean_actions"]

        policies.append(mean)
    del algorithm
    return policies


def skrl_policy(path, env, algorithm: str) -> StackedPolicy:
    """The skrl IPPO / MAPPO policies at ``path`` (one per follower, their means) as a
    ``StackedPolicy`` on ``env`` (no stacking)."""
    torch = require("torch")
    torch.set_num_threads(1)

    base = env.unwrapped
    policies = load_policies(path, algorithm, base.n_features, base.n_agents)

    def act_rows(rows: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = torch.as_tensor(rows, dtype=torch.float32)
            return np.stack([p(x[i:i + 1])[0].numpy() for i, p in enumerate(policies)])

    return StackedPolicy(act_rows, base.n_agents, base.n_features, 1)
