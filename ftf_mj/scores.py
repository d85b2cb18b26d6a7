"""The leaderboard's statistics: success rates with their Wilson interval, the normalised score.

The normalised score of an episode of policy P on a task (``docs/ladder.md``)::

    score = (R - mean R_zero) / (mean R_oracle - mean R_zero)

with R the episode's return and the means over the *same seeds* of the references ``zero``
(u = 0, the floor) and ``oracle`` (the paper's structure with the true fault known, the
ceiling). By construction the zero policy's mean score is 0 and the oracle's 1; a policy's
mean score is reported with the 95 % Student-t interval over its episodes, its success rate
with the 95 % Wilson score interval. Nothing here runs a simulation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Z95 = 1.959964  # the normal quantile of a two-sided 95 % interval
FLOOR, CEILING = "zero", "oracle"  # the score's references


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """Wilson score interval of a success rate (95 % for the default z): unlike the normal
    approximation it stays inside [0, 1] and is not empty at 0/n or n/n (None for n = 0)."""
    if n <= 0:
        return None
    p, z2 = successes / n, z * z
    center = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, center - half), min(1.0, center + half)


def t_quantile(df: int) -> float:
    """The 97.5 % quantile of Student's t with ``df`` >= 1 degrees of freedom."""
    from scipy.stats import t as student  # scipy comes with dm-control, a dependency

    return float(student.ppf(0.975, df))


def mean_interval(values: Sequence[float]) -> tuple[float, tuple[float, float] | None]:
    """(mean, 95 % Student-t interval) of ``values`` (interval None below two values)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return math.nan, None
    mean = float(v.mean())
    if v.size < 2:
        return mean, None
    half = t_quantile(v.size - 1) * float(v.std(ddof=1)) / math.sqrt(v.size)
    return mean, (mean - half, mean + half)


def references(rows: Sequence[dict], task: str) -> tuple[float, float] | None:
    """(mean R_zero, mean R_oracle) of ``task`` over the seeds both references ran, or None
    when either is missing or they coincide (no scale to normalise by)."""
    by = {}
    for name in (FLOOR, CEILING):
        by[name] = {r["seed"]: float(r["return"]) for r in rows
                    if r["task"] == task and r["policy"] == name}
    seeds = sorted(set(by[FLOOR]) & set(by[CEILING]))  # the order records() averages in
    if not seeds:
        return None
    floor = float(np.mean([by[FLOOR][s] for s in seeds]))
    ceiling = float(np.mean([by[CEILING][s] for s in seeds]))
    if not ceiling > floor:
        return None
    return floor, ceiling


def normalised(ret: float, refs: tuple[float, float] | None) -> float:
    """An episode's normalised score (nan without references)."""
    if refs is None:
        return math.nan
    floor, ceiling = refs
    return (float(ret) - floor) / (ceiling - floor)


def records(rows: Sequence[dict]) -> list[dict]:
    """One record per (task, policy) of episode rows (``task``, ``policy``, ``seed``,
    ``return``, ``success``, ...): ``episodes``, ``success`` and ``success_ci95``, ``score``
    and ``score_ci95``, the mean return, diverged episodes, the mean final RMS error."""
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    out = []
    for task in tasks:
        refs = references(rows, task)
        for policy in dict.fromkeys(r["policy"] for r in rows if r["task"] == task):
            sel = sorted((r for r in rows if r["task"] == task and r["policy"] == policy),
                         key=lambda r: r["seed"])
            wins = sum(bool(r["success"]) for r in sel)
            # the mean score is the score of the mean return (equal in exact arithmetic; in
            # floating point the references score exactly 0 and 1), its interval the
            # episodes' scores' half-width around it
            _, score_ci = mean_interval([normalised(r["return"], refs) for r in sel])
            score = normalised(float(np.mean([float(r["return"]) for r in sel])), refs)
            if score_ci is not None:
                half = (score_ci[1] - score_ci[0]) / 2
                score_ci = (score - half, score + half)
            ret, ret_ci = mean_interval([float(r["return"]) for r in sel])
            rms = [float(r["rms_tracking_error"]) for r in sel
                   if not r.get("diverged") and r.get("rms_tracking_error") is not None]
            out.append({"task": task, "policy": policy, "episodes": len(sel),
                        "success": wins / len(sel), "success_ci95": wilson_interval(wins,
                                                                                   len(sel)),
                        "score": score, "score_ci95": score_ci, "return": ret,
                        "return_ci95": ret_ci,
                        "diverged": int(sum(bool(r.get("diverged")) for r in sel)),
                        "rms_tracking_error": float(np.median(rms)) if rms else math.nan,
                        "seeds": sorted(r["seed"] for r in sel)})
    return out


__all__ = ["CEILING", "FLOOR", "mean_interval", "normalised", "records", "references",
           "t_quantile", "wilson_interval"]
