"""The trained models of the leaderboard's learned rows. Package data: they ship in the wheel,
``ftf_mj.leaderboard.PPO_DIR`` finds them.

* ``ppo`` of the v1 tasks (``benchmarks/train_ppo.py``), one per base task: ``<task>.zip``
  (the SB3 model), ``.norm.npz`` (observation statistics), ``.json`` (the training's
  settings), ``.curve.csv`` (its learning curve).
* ``ppo-history``, ``ippo``, ``mappo`` of the ladder's tasks (``benchmarks/train_rl.py``,
  docs/learning.md): ``<algo>_<task>_s<seed>.zip`` (SB3) or ``.pt`` (skrl's checkpoint),
  ``.json`` (settings, wall time, env steps/s), ``.curve.csv`` (per training episode: env
  steps, team return, success); the leaderboard plays seed 0's.
"""
