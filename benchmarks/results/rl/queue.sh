#!/bin/sh
# The runs of docs/learning.md, in this order, one at a time (nice 10, one thread each).
set -e
cd "$(dirname "$0")/../../.."
run() { MUJOCO_GL=egl nice -n 10 "${PYTHON:-python}" benchmarks/train_rl.py "$@"; }
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --seed 0
run --algo ppo-history --task ftf_mj/Manipulators-L0-v2 --seed 0
run --algo ppo-history --task ftf_mj/Formation-L1-v2 --seed 0
run --algo ippo --task ftf_mj/Formation-L0-v2 --seed 0
run --algo mappo --task ftf_mj/Formation-L0-v2 --seed 0
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --seed 1
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --seed 2
run --algo ppo-history --task ftf_mj/Manipulators-L0-v2 --seed 1
run --algo ppo-history --task ftf_mj/Manipulators-L0-v2 --seed 2
