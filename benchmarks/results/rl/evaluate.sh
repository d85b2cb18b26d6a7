#!/bin/sh
# The learned rows of docs/learning.md from the shipped models (one torch thread, the
# references zero and oracle on the same seeds, every episode kept in episodes.jsonl and
# read back when its stamp, which hashes the model files, is unchanged).
set -e
cd "$(dirname "$0")/../../.."
R=benchmarks/results/rl
lb() { MUJOCO_GL=egl "${PYTHON:-python}" -m ftf_mj.leaderboard --import benchmarks/rl_seed_policies.py \
    --store $R/episodes.jsonl "$@"; }
SEEDS=ppo-history-s1,ppo-history-s2
lb --tasks ftf_mj/Formation-L0-v2 --policies ppo-history,ippo,mappo,pd --seeds 20 --json $R/leaderboard_formation_l0.json
lb --tasks ftf_mj/Formation-L0-v2 --policies $SEEDS,ippo-s1 --seeds 10 --json $R/leaderboard_formation_l0_seeds.json
lb --tasks ftf_mj/Formation-L1-v2 --policies ppo-history --seeds 20 --json $R/leaderboard_formation_l1.json
lb --tasks ftf_mj/Formation-L2-v2,ftf_mj/Formation-L3-v2,ftf_mj/Formation-L4-v2 \
    --policies ppo-history,paper,nussbaum-consensus,pd --seeds 20 --json $R/leaderboard_formation_l2_l4.json
lb --tasks ftf_mj/Formation-L1-v2,ftf_mj/Formation-L2-v2,ftf_mj/Formation-L3-v2,ftf_mj/Formation-L4-v2 \
    --policies $SEEDS --seeds 10 --json $R/leaderboard_formation_l1_l4_seeds.json
lb --tasks ftf_mj/Manipulators-L0-v2,ftf_mj/Manipulators-L1-v2 --policies ppo-history --seeds 10 --json $R/leaderboard_manipulators.json
lb --tasks ftf_mj/Manipulators-L0-v2,ftf_mj/Manipulators-L1-v2 --policies $SEEDS --seeds 10 --json $R/leaderboard_manipulators_seeds.json
