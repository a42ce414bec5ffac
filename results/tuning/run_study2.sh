#!/usr/bin/env bash
# Tuning round 2 (RLA, paper budget, seeds 100-103, never the evaluation seeds 0-9): how the
# learner starts (uniform random warm-up of 300 steps) and the reward scale (x 0.01).
# Outcome: the warm-up became the default (README, "Warm-up"); the reward scale did not.
# (Run before that; OLD spells out the original start, learning after one 30-step episode.)
set -u
cd "$(dirname "$0")/../.."
S="--preset paper --seeds 4 --first-seed 100 --experiment uavdc-tuning --no-progress --algorithms rla"
OLD="--set agent.random_warmup=false --set agent.learning_starts=30"
W="--set agent.random_warmup=true --set agent.learning_starts=300"
python -m sweeps.run fig_training $S $OLD --results-dir results/tuning/base
python -m sweeps.run fig_training $S $W --results-dir results/tuning/warmup
python -m sweeps.run fig_training $S $OLD --set agent.reward_scale=0.01 --results-dir results/tuning/scale
python -m sweeps.run fig_training $S $W --set agent.reward_scale=0.01 --results-dir results/tuning/warmup_scale
