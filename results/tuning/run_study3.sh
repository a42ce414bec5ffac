#!/usr/bin/env bash
# Tuning round 3 (ALO, paper budget, seeds 100-101, never the evaluation seeds 0-9). The
# diagnostic `python -m reports.diagnostics alo_beams` showed ALO's flight is as good as RLA's
# (with MMSE beams put in) while its beam branches pick at chance. Hypothesis: the Huber loss
# (delta 1) saturates on this reward's scale (Q ~ 10^2-10^3), so the small beam-dependent part
# of the TD error never shapes the beam branches. Test: the learner's reward x 0.01.
set -u
cd "$(dirname "$0")/../.."
S="--preset paper --seeds 2 --first-seed 100 --experiment uavdc-tuning --no-progress --algorithms alo"
python -m sweeps.run fig_training $S --workers 1 --results-dir results/tuning/alo_default
python -m sweeps.run fig_training $S --workers 1 --set agent.reward_scale=0.01 --results-dir results/tuning/alo_scale
