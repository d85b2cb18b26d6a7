"""Bring your own controller: register it with one call and compare it on the leaderboard.

    python examples/custom_controller.py                      # a quick comparison, printed
    python -m ftf_mj.leaderboard --import examples/custom_controller.py \
        --policies mine,pd,zero --seeds 5                     # scored like the references

``MyPolicy`` is a deliberately simple distributed law acting on the flat observation only:
each follower pushes its own error against its own leader estimate (columns ``est_err_*``,
scaled by the task's position and velocity scales) toward zero with a PD gain, assuming the
nominal control direction. It knows nothing of the faults, so it climbs the ladder's L0 and
falls at L2, where the directions are drawn.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ftf_mj.leaderboard import evaluate, register_policy  # noqa: E402
from ftf_mj.scores import records  # noqa: E402


class MyPolicy:
    """u_i = -(k_p e_i + k_d e_i') / b from follower i's own row of the flat observation."""

    def __init__(self, env, k_p: float = 25.0, k_d: float = 10.0):
        base = env.unwrapped
        self.n, self.names = base.n_agents, base.feature_names
        self.cols = [self.names.index(c) for c in ("est_err_x", "est_err_y",
                                                     "est_err_vx", "est_err_vy")]
        self.scale = base.action_bound if base.normalize_actions else 1.0
        ladder = getattr(base, "ladder", None)  # the v2 tasks scale their observation
        self.lp = ladder.position_scale if ladder else 1.0
        self.lv = ladder.velocity_scale if ladder else 1.0
        self.k_p, self.k_d = k_p, k_d
        # the domain says whether the output is an arm's tip (joint features in the row)
        self.arms = base.domain.joint_observation
        if self.arms:  # task-space gains, the arms are heavier
            self.k_p, self.k_d = 400.0, 60.0
        self.base = base

    def reset(self):
        pass

    def act(self, obs):
        rows = np.asarray(obs, dtype=float).reshape(self.n, -1)
        e, de = rows[:, self.cols[:2]] * self.lp, rows[:, self.cols[2:]] * self.lv
        force = -(self.k_p * e + self.k_d * de)
        if self.arms:  # map the task-space force through J^T (own joints)
            names = self.names
            s = rows[:, [names.index("sin_q1"), names.index("sin_q2")]]
            c = rows[:, [names.index("cos_q1"), names.index("cos_q2")]]
            q1, q2 = np.arctan2(s[:, 0], c[:, 0]), np.arctan2(s[:, 1], c[:, 1])
            l1 = l2 = 2.0  # nominal link lengths (design-time knowledge)
            j11 = -l1 * np.sin(q1) - l2 * np.sin(q1 + q2)
            j12 = -l2 * np.sin(q1 + q2)
            j21 = l1 * np.cos(q1) + l2 * np.cos(q1 + q2)
            j22 = l2 * np.cos(q1 + q2)
            force = np.stack([j11 * force[:, 0] + j21 * force[:, 1],
                              j12 * force[:, 0] + j22 * force[:, 1]], axis=1)
        return (force / self.scale).astype(np.float32)


# the one registration call
register_policy("mine", MyPolicy, description="examples/custom_controller.py: PD on the "
                "flat observation's own estimate error")


def main(argv=None):
    p = argparse.ArgumentParser(description="compare MyPolicy with the built-in baselines")
    p.add_argument("--tasks", nargs="*",
                   default=["ftf_mj/Formation-L0-v2", "ftf_mj/Formation-L2-v2"])
    p.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2])
    p.add_argument("--duration", type=float, help="episode length override (smoke tests)")
    p.add_argument("--no-write", action="store_true", help="print only")
    args = p.parse_args(argv)
    kwargs = {} if args.duration is None else {"duration": args.duration}
    rows = evaluate(args.tasks, ["mine", "pd", "zero", "oracle"], args.seeds,
                    env_kwargs=kwargs)
    for r in records(rows):  # the score: zero = 0, oracle = 1 on the same seeds
        print(f"{r['task']:<32} {r['policy']:<6} return {r['return']:8.1f}  "
              f"score {r['score']:6.2f}  success {r['success']:.0%}")
    return rows


if __name__ == "__main__":
    main()
