"""Leaderboard rows for the other training seeds of the learned baselines (``--import``).

    python -m ftf_mj.leaderboard --import benchmarks/rl_seed_policies.py \
        --tasks ftf_mj/Formation-L0-v2 --policies ppo-history-s1,ppo-history-s2 --seeds 10

registers ``<algo>-s<seed>`` for seeds 1-4 of ``ppo-history``, ``ippo`` and ``mappo``: the
model ``benchmarks/train_rl.py`` wrote with that seed (a task without one is skipped). The
registered ``ppo-history`` row is seed 0's.
"""

from ftf_mj.leaderboard import register_policy
from ftf_mj.leaderboard.registry import LEARNED, learned_factory

for _algo in LEARNED:
    for _seed in range(1, 5):
        register_policy(f"{_algo}-s{_seed}", learned_factory(_algo, _seed),
                        description=f"{_algo}, the model of training seed {_seed}")
