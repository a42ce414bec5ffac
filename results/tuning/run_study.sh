#!/usr/bin/env bash
# Tuning round 1 (paper budget, seeds 100-101, never the evaluation seeds 0-9): the paper
# algorithms and the references at the original start (no random warm-up, learning after one
# episode), then the coverage bonus omega = 4 and 16 for RLA and ALO. Each configuration is its
# own sweep, recorded in MLflow experiment uavdc-tuning, exported to results/tuning/<name>/.
# (Run before random_warmup became the default; OLD spells out the start those runs had.)
set -u
cd "$(dirname "$0")/../.."
S="--preset paper --seeds 2 --first-seed 100 --experiment uavdc-tuning --no-progress"
OLD="--set agent.random_warmup=false --set agent.learning_starts=30"
python -m sweeps.run fig_training $S $OLD --algorithms rla,alo,ddqn_alo,fbs,random,greedy --results-dir results/tuning/omega1
python -m sweeps.run fig_training $S $OLD --algorithms rla,alo --set coverage_bonus=4 --results-dir results/tuning/omega4
python -m sweeps.run fig_training $S $OLD --algorithms rla,alo --set coverage_bonus=16 --results-dir results/tuning/omega16
