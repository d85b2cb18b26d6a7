"""The trained PPO models of the leaderboard's ``ppo`` row (``benchmarks/train_ppo.py``), one per
base task: ``<task>.zip`` (the SB3 model), ``.norm.npz`` (observation statistics), ``.json``
(the training's settings), ``.curve.csv`` (its learning curve). Package data: they ship in the
wheel, ``ftf_mj.leaderboard.PPO_DIR`` finds them."""
