#!/bin/sh
# The runs of docs/learning.md, one at a time (nice 10, one torch thread each). The shipped
# models land in ftf_mj/assets/models; the diagnosis runs in benchmarks/results/rl/runs
# (kept there under the names diagnosis_* and first_*).
set -e
cd "$(dirname "$0")/../../.."
run() { MUJOCO_GL=egl nice -n 10 "${PYTHON:-python}" benchmarks/train_rl.py "$@"; }
diag=benchmarks/results/rl/runs
# diagnosis: the team reward against each follower's own term, 30 000 env steps
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --timesteps 30000 --reward team --out $diag/team
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --timesteps 30000 --out $diag/own
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --seed 0
run --algo ppo-history --task ftf_mj/Manipulators-L0-v2 --seed 0 --out $diag/first
run --algo ppo-history --task ftf_mj/Formation-L1-v2 --seed 0
run --algo ppo-history --task ftf_mj/Manipulators-L0-v2 --seed 0 --train-tracking-scale 0.5
run --algo ippo --task ftf_mj/Formation-L0-v2 --seed 0
run --algo mappo --task ftf_mj/Formation-L0-v2 --seed 0
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --seed 1
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --seed 2
# probe (probe_logstd-2_*): a smaller initial exploration on the arms
run --algo ppo-history --task ftf_mj/Manipulators-L0-v2 --seed 0 --train-tracking-scale 0.5 \
    --log-std-init -2 --out $diag/probe
