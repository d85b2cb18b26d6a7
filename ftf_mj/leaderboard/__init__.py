"""The leaderboard: registered policies scored on the ladder's tasks (``docs/leaderboard.md``).

``registry`` holds the policies (``register_policy``), ``evaluate`` plays the episodes
(resumable, over processes), ``ftf_mj.scores`` turns them into success rates and normalised
scores with their intervals, ``page`` writes the page and ``cli`` is
``python -m ftf_mj.leaderboard``.
"""

from ftf_mj.leaderboard.evaluate import evaluate, run_episode
from ftf_mj.leaderboard.registry import (
    BASE_TASKS,
    POLICIES,
    PPO_DIR,
    PolicyEntry,
    _builtin,
    ppo_description,
    ppo_model_path,
    ppo_policy,
    ppo_settings,
    register_policy,
    registered_policies,
)

__all__ = ["BASE_TASKS", "POLICIES", "PPO_DIR", "PolicyEntry", "_builtin", "evaluate",
           "ppo_description", "ppo_model_path", "ppo_policy", "ppo_settings", "register_policy",
           "registered_policies", "run_episode"]
