"""Fingerprints of whole episodes of the leaderboard's policies, for the bit-for-bit checks.

``play(task, policy, seed)`` plays one episode as ``ftf_mj.leaderboard.evaluate.run_episode``
does (the policy's env kwargs, the random policy seeded with the episode seed) and hashes, per
step, what a leaderboard or a calibration reads: the reward, ``terminated`` / ``truncated``,
every ``info`` field (reward terms, errors, the input, the true fault state, the leader, the
time, the divergence, the metrics but ``obs_clipped``, the clipped share of the flat
observation, which counts its estimator entries too) and the dictionary observation
(``dict_observation()``, what
the PD and consensus policies read); the flat observation is hashed twice, its estimator
columns (``est_*``) apart from the others. A fingerprint is a digest after ``CHECKPOINT`` steps
and one at the episode's end, so a test may play a prefix only.

``tests/data/golden_episodes.json`` holds the fingerprints of the env before its step was
compiled: recorded by this script on a checkout of main at 6d8d358 (the env-side estimator in
numpy, the observation and reward in Python, the presets of that commit; the
``nussbaum-consensus`` episodes again at 820c8a3, where that law moved inside the physics with
new gains); the tests compare
today's against them (tests/test_env_step.py). Regenerate only when a change of numbers is
intended, from the numpy env (a checkout of that code on ``PYTHONPATH``)::

    python tests/golden_episodes.py --out tests/data/golden_episodes.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np

CHECKPOINT = 100  # env steps of the prefix digest

#: (task, policies, seeds) of the stored fingerprints
CASES = [
    *((f"ftf_mj/{task}-L{k}-v2", ("zero", "random", "pd", "nussbaum-consensus", "paper",
                                  "oracle"), (0, 1))
      for task in ("Formation", "Manipulators") for k in range(5)),
    ("ftf_mj/Formation-v1", ("zero", "random", "pd", "consensus", "paper"), (0, 1)),
    ("ftf_mj/FormationRandomGraph-v1", ("random", "pd"), (0,)),
    ("ftf_mj/Manipulators-v1", ("zero", "random", "pd", "consensus", "paper"), (0, 1)),
    ("ftf_mj/ManipulatorsRandomFaults-v1", ("random", "pd"), (0,)),
]


def _feed(h, value) -> None:
    if isinstance(value, dict):
        for key in sorted(value):
            h.update(key.encode())
            _feed(h, value[key])
    elif isinstance(value, np.ndarray):
        h.update(f"{value.dtype}{value.shape}".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (float, np.floating)):
        h.update(np.float64(value).tobytes())
    elif isinstance(value, (bool, np.bool_, int, np.integer, str, type(None))):
        h.update(repr(value).encode())
    elif isinstance(value, (list, tuple)):
        h.update(b"[")
        for v in value:
            _feed(h, v)
        h.update(b"]")
    else:
        raise TypeError(type(value))


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return repr(v) if not math.isfinite(v) else v
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def play(task: str, policy: str, seed: int, steps: int | None = None, **kwargs) -> dict:
    """One episode's fingerprints (``steps``: stop after that many env steps; ``kwargs``: more
    arguments of the env)."""
    import gymnasium as gym

    import ftf_mj  # noqa: F401  (registers the ids)
    from ftf_mj.errors import Divergence
    from ftf_mj.leaderboard.registry import registered_policies

    entry = registered_policies()[policy]
    env = gym.make(task, **{**entry.env_kwargs, **kwargs})
    base = env.unwrapped
    est = np.array([name.startswith("est_") for name in base.feature_names])
    hashes = {key: hashlib.sha256() for key in ("core", "dict", "flat", "est")}
    out: dict = {"task": task, "policy": policy, "seed": seed}

    def record(obs, reward, terminated, truncated, info):
        if "obs_clipped" in info.get("metrics", {}):  # counts the estimator's entries too
            info = {**info, "metrics": {k: v for k, v in info["metrics"].items()
                                        if k != "obs_clipped"}}
        _feed(hashes["core"], [reward, terminated, truncated, info])
        _feed(hashes["dict"], base.dict_observation())
        if isinstance(obs, np.ndarray):
            rows = base.agent_rows(obs)
            _feed(hashes["flat"], np.ascontiguousarray(rows[:, ~est]))
            _feed(hashes["est"], np.ascontiguousarray(rows[:, est]))

    try:
        p = entry.factory(env)
        obs, info = env.reset(seed=seed)
        if hasattr(p, "rng"):
            p.reset(seed)
        else:
            p.reset()
        record(obs, 0.0, False, False, info)
        total, n = 0.0, 0
        while True:
            try:
                action = p.act(obs)
            except Divergence as exc:  # the policy's own law failed (charged by the board)
                out["policy_raised"] = str(exc)
                break
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            n += 1
            record(obs, reward, terminated, truncated, info)
            if n == CHECKPOINT:
                out["prefix"] = {k: h.hexdigest() for k, h in hashes.items()}
            if terminated or truncated or (steps is not None and n >= steps):
                break
    finally:
        env.close()
    out["steps"] = n
    out["return"] = total
    out["metrics"] = _jsonable(info.get("metrics"))
    out["end"] = {k: h.hexdigest() for k, h in hashes.items()}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    rows = []
    for task, policies, seeds in CASES:
        for policy in policies:
            for seed in seeds:
                rows.append(play(task, policy, seed))
                print(task, policy, seed, rows[-1]["steps"], rows[-1]["return"], flush=True)
    args.out.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
