#!/usr/bin/env bash
# Tuning round 5 (paper budget, tuning seeds 100-105, never the evaluation seeds 0-9): the
# candidate defaults (transmit_then_move + compact) at the 64 x 64 / batch 32 network against
# the 256 x 256 / batch 64 one. Ran on a frozen checkout of commit e27083f (a git worktree);
# the reading is set explicitly, so from a later checkout pass the network explicitly too
# (as below; at e27083f the 256 rows were the default network). Table:
# results/tuning/final/ (results/tuning/collect.py on the study's store).
set -u
cd "$(dirname "$0")/../.."
DB=${DB:-sqlite:///$PWD/tuning5.db}
R="--preset paper --no-progress --workers 2 --tracking-uri $DB --experiment uavdc-tuning-final --set slot_timing=transmit_then_move --set agent.observation=compact"
python -m sweeps.run fig_training $R --seeds 6 --first-seed 100 --algorithms rla --set "agent.hidden=[64,64]" --set agent.batch_size=32 --results-dir /tmp/study5/h64b32_rla
python -m sweeps.run fig_training $R --seeds 3 --first-seed 100 --algorithms alo,alo_plus,ddqn_alo,fbs --set "agent.hidden=[64,64]" --set agent.batch_size=32 --results-dir /tmp/study5/h64b32_alo
python -m sweeps.run fig_training $R --seeds 3 --first-seed 103 --algorithms rla --set "agent.hidden=[256,256]" --set agent.batch_size=64 --results-dir /tmp/study5/h256b64_rla
python -m sweeps.run fig_training $R --seeds 3 --first-seed 100 --algorithms ddqn_alo,fbs --set "agent.hidden=[256,256]" --set agent.batch_size=64 --results-dir /tmp/study5/h256b64_bench
echo STUDY5 DONE
