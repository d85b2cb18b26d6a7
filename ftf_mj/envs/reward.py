"""What an env's episode is worth: the reward modes and their terms, the charge of a divergence,
and the metrics of a finished episode.

Per step (``ftf_mj.native.envtask.reward`` computes them; tests/test_env_step.py holds the
numpy reference), with e_i the tracking error after the step, s the tracking scale, u_i the
designed input at the step's start, b the action bound, effort_i = min(||u_i / b||^2 / 2, 1):

==========  ===================================================================================
bounded     -mean_i tanh(e_i^2 / s^2) - w mean_i effort_i                     (v1; in [-(1 + w), 0])
cost        -(w_e mean_i e_i^2 + w_v mean_i ev_i^2 + w_u mean_i ||u_i / b||^2) h        (v0)
ratio       mean_i s / (s + e_i) (1 - w effort_i)                            (v2; in [0, 1])
==========  ===================================================================================

A divergence ends the episode and is charged as each mode says (``divergence_reward``).
"""

from __future__ import annotations

import numpy as np

from ftf_mj.native.envtask import BOUNDED, COST, RATIO
from ftf_mj.sim.metrics import settling_time

REWARDS = ("bounded", "cost")  # the v1 / v0 modes (the ladder adds "ratio")
REWARD_CODES = {"bounded": BOUNDED, "cost": COST, "ratio": RATIO}
#: the names of a step's reward terms in ``info``, per mode (they sum to the reward)
TERM_NAMES = {"bounded": ("reward_tracking", "reward_effort"),
              "cost": ("reward_tracking", "reward_velocity", "reward_control"),
              "ratio": ("reward_tracking", "reward_effort")}


def step_terms(mode: str, terms: np.ndarray) -> dict[str, float]:
    """A step's reward terms from the step's ``terms`` row (``envtask.TERMS``)."""
    return {name: float(terms[i]) for i, name in enumerate(TERM_NAMES[mode])}


def divergence_reward(env) -> tuple[float, dict[str, float]]:
    """The reward of the step that diverged, and its terms for ``info``: "bounded", the worst
    per-step reward for this step and every remaining one; "cost", -divergence_penalty;
    "ratio", 0 (every step's reward is >= 0: the steps no longer played are charged 0)."""
    mode = env.reward_mode
    if mode == "bounded":
        remaining = env.episode_steps - env._steps + 1
        reward = env.worst_reward * max(remaining, 1)
        return reward, {"reward_tracking": -1.0, "reward_effort": -env.effort_weight,
                        "reward_divergence": reward - env.worst_reward}
    if mode == "cost":
        reward = -env.divergence_penalty
        return reward, {"reward_tracking": 0.0, "reward_velocity": 0.0, "reward_control": 0.0,
                        "reward_divergence": reward}
    return 0.0, {"reward_tracking": 0.0, "reward_effort": 0.0, "reward_divergence": 0.0}


def episode_metrics(t: np.ndarray, e: np.ndarray, effort: np.ndarray, umax: float, ret: float,
                    steps: int, divergence: dict | None, window: float, tolerance: float
                    ) -> dict:
    """The metrics ``info["metrics"]`` holds at an episode's end, as ``ftf_mj.sim.metrics``
    computes them for a run: times (K,) and errors (K, N) of the logged steps, their efforts,
    the largest |u|, the return, the steps played, the divergence (or None), the final
    window (s) over which the RMS errors are taken and the success tolerance."""
    t_end = float(t[-1])
    last = t >= t_end - window
    rms = np.sqrt(np.mean(e[last] ** 2, axis=0))
    worst = float(rms.max())
    settle = settling_time(t, e.max(axis=1), tolerance)
    return {"return": float(ret), "steps": int(steps),
            "diverged": divergence is not None,
            "diverged_at": None if divergence is None else float(divergence["t"]),
            "rms_tracking_error": worst, "mean_rms_tracking_error": float(rms.mean()),
            "settling_time": None if divergence is not None else settle,
            "effort": float(np.mean(effort)) if effort.size else 0.0,
            "max_abs_input": float(umax), "window": [t_end - window, t_end],
            "success": bool(divergence is None and worst < tolerance)}


__all__ = ["REWARDS", "REWARD_CODES", "TERM_NAMES", "divergence_reward", "episode_metrics",
           "step_terms"]
