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
# (IPPO and MAPPO at 20 000 env steps, kept as budget20k_*)
run --algo ippo --task ftf_mj/Formation-L0-v2 --seed 0 --timesteps 20000 --out $diag/budget20k
run --algo mappo --task ftf_mj/Formation-L0-v2 --seed 0 --timesteps 20000 --out $diag/budget20k
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --seed 1
run --algo ppo-history --task ftf_mj/Formation-L0-v2 --seed 2
# probe (probe_logstd-2_*): a smaller initial exploration on the arms
run --algo ppo-history --task ftf_mj/Manipulators-L0-v2 --seed 0 --train-tracking-scale 0.5 \
    --log-std-init -2 --out $diag/probe
# --- on the compiled env step ---
# the arms' L0 at ten times the budget, with the training tracking scale 0.5 m (seeds 0-2)
for S in 0 1 2; do
run --algo ppo-history --task ftf_mj/Manipulators-L0-v2 --seed $S --timesteps 300000 --train-tracking-scale 0.5
done
# the arms' L1 from scratch (seed 0, kept as scratch_*: it does not learn), then fine-tuned
# from each L0 seed's model (the shipped L1 models)
run --algo ppo-history --task ftf_mj/Manipulators-L1-v2 --seed 0 --timesteps 300000 --train-tracking-scale 0.5 --out $diag/scratch
for S in 0 1 2; do
run --algo ppo-history --task ftf_mj/Manipulators-L1-v2 --seed $S --timesteps 60000 --train-tracking-scale 0.5 \
    --init ftf_mj/assets/models/ppo-history_ftf_mj_Manipulators-L0-v2_s$S.zip
done
# the point masses' L1 (seeds 1, 2), L2-L4 (seeds 0-2) at 120 000 env steps
run --algo ppo-history --task ftf_mj/Formation-L1-v2 --seed 1
run --algo ppo-history --task ftf_mj/Formation-L1-v2 --seed 2
for S in 0 1 2; do for L in 2 3 4; do
run --algo ppo-history --task ftf_mj/Formation-L$L-v2 --seed $S --timesteps 120000
done; done
# IPPO and MAPPO at 180 000 env steps (seed 0; their full checkpoints kept in $diag/full)
run --algo ippo --task ftf_mj/Formation-L0-v2 --seed 0 --timesteps 180000 --out $diag/full
run --algo mappo --task ftf_mj/Formation-L0-v2 --seed 0 --timesteps 180000 --out $diag/full
cp $diag/full/ippo_*_s0.pt $diag/full/ippo_*_s0.json $diag/full/ippo_*_s0.curve.csv ftf_mj/assets/models/
cp $diag/full/mappo_*_s0.pt $diag/full/mappo_*_s0.json $diag/full/mappo_*_s0.curve.csv ftf_mj/assets/models/
# probes on the point masses' L2 (seed 0, not shipped: probe_600k_*, probe_from_l0_*)
run --algo ppo-history --task ftf_mj/Formation-L2-v2 --seed 0 --timesteps 600000 --out $diag/probe_600k
run --algo ppo-history --task ftf_mj/Formation-L2-v2 --seed 0 --timesteps 120000 \
    --init ftf_mj/assets/models/ppo-history_ftf_mj_Formation-L0-v2_s0.zip --out $diag/probe_from_l0
