#!/usr/bin/env bash
# Tuning round 4 (paper budget, tuning seeds 100-102, never the evaluation seeds 0-9), one MLflow
# experiment per study. Each study ran on a frozen checkout of the commit named beside it (a git
# worktree, so edits made meanwhile could not leak into a running study); from a checkout of
# that commit, these are the commands. Tables: results/tuning/<study>/runs.csv (one row per run,
# made by results/tuning/collect.py from the study's store) and summary.csv.
#
#   netsize   (39454cc) network width x batch size, RLA and ALO (issue: performance)
#   readings  (229afbc) slot timing x observation, RLA, ALO and the references (issue: fidelity)
#   variants  (aa10631) ALO variants (ours) under the literal timing, compact observation
#   omega     (f204aa4) the coverage weight omega of eq. (15), RLA and ALO
set -u
cd "$(dirname "$0")/../.."
DB=${DB:-sqlite:///$PWD/tuning.db}
S="--preset paper --seeds 3 --first-seed 100 --no-progress --workers 1 --tracking-uri $DB"

netsize() {
  for cfg in "256 64" "128 64" "64 64" "128 32" "64 32" "256 32"; do
    set -- $cfg
    python -m sweeps.run fig_training $S --experiment uavdc-tuning-netsize --algorithms rla,alo \
        --set "agent.hidden=[$1,$1]" --set agent.batch_size=$2 --results-dir results/tuning/netsize/h$1b$2
  done
  python -m sweeps.run fig_training $S --experiment uavdc-tuning-netsize --algorithms rla,alo \
      --set agent.train_every=2 --results-dir results/tuning/netsize/h256b64te2
  # three more seeds (103-105) for RLA at the candidate sizes
  for cfg in "256 64" "128 32" "64 32"; do
    set -- $cfg
    python -m sweeps.run fig_training ${S/--first-seed 100/--first-seed 103} --experiment uavdc-tuning-netsize \
        --algorithms rla --set "agent.hidden=[$1,$1]" --set agent.batch_size=$2 \
        --results-dir results/tuning/netsize/more_h$1b$2
  done
}

readings() {
  R="--experiment uavdc-tuning-readings"
  python -m sweeps.run fig_training $S $R --algorithms rla,alo,random,greedy,greedy_codebook \
      --set slot_timing=transmit_then_move --results-dir results/tuning/readings/ttm_summary
  python -m sweeps.run fig_training $S $R --algorithms rla,alo,greedy_codebook \
      --set slot_timing=transmit_then_move --set agent.observation=compact --results-dir results/tuning/readings/ttm_compact
  python -m sweeps.run fig_training $S $R --algorithms rla,alo,greedy_codebook \
      --set agent.observation=compact --results-dir results/tuning/readings/mtt_compact
  python -m sweeps.run fig_training $S $R --algorithms random,greedy,greedy_codebook \
      --results-dir results/tuning/readings/mtt_summary_refs
  python -m sweeps.run fig_training $S $R --algorithms rla,alo \
      --set slot_timing=transmit_then_move --set agent.observation=full --results-dir results/tuning/readings/ttm_full
}

variants() {
  V="--experiment uavdc-tuning-variants --set slot_timing=transmit_then_move --set agent.observation=compact"
  python -m sweeps.run fig_training $S $V --algorithms alo_plus --results-dir results/tuning/variants/plus
  python -m sweeps.run fig_training $S $V --algorithms alo_vdn --results-dir results/tuning/variants/vdn
  python -m sweeps.run fig_training $S $V --algorithms alo --set agent.beam_head=shared \
      --results-dir results/tuning/variants/shared
}

omega() {
  for w in 1 4 16 64; do
    python -m sweeps.run fig_training $S --experiment uavdc-tuning-omega --algorithms rla,alo \
        --set coverage_bonus=$w --results-dir results/tuning/omega/omega$w
  done
}

"${@:-netsize}"
