# Parameters of the DVC pipeline (dvc.yaml). Change them here, or per experiment:
#   dvc exp run -S preset=quick
# Every sweep stage depends on all three, so changing one re-runs the sweeps; runs already in
# the MLflow database (<project>/mlflow.db) are resumed, not recomputed.

# Budget preset of uavdc.config.PRESETS: smoke (seconds per run, for CI), quick (minutes per
# figure on 2 cores), paper (E_max = 500 episodes, 10 seeds: the paper's budget). Every stage
# writes its tables to results/<preset>/ and the report is built from there, so one preset's
# tables never replace another's (results/paper/ is committed, the others are gitignored).
preset: paper

# Seeds per grid point and algorithm, seeds 0..seeds-1. 0 = the preset's own default
# (smoke 2, quick 3, paper 10), so switching the preset alone gives that preset's seeds.
seeds: 0

# Worker processes of a sweep (joblib, loky). Does not change any result.
workers: 2

# RLA's inner loop, closed-form MMSE against the paper's SCA + SDR (stage fig_inner_loop, not a
# figure of the paper). SCA costs ~15 ms a call against MMSE's ~40 us, so this comparison runs
# on a small preset of its own, whatever `preset` above says.
inner_loop:
  preset: quick
  seeds: 5

# ALO's trained policy with its beams replaced (stage diag_alo): ALO retrained on the budget of
# fig_training for seeds 0..seeds-1 (so the same policies as that figure's runs), minutes a seed.
alo_beams:
  preset: paper
  seeds: 3

# Our labelled variants run on the evaluation seeds beside the references (stage variants):
# the algorithms of that sweep, the variants and the references they are held against.
variants:
  algorithms: rla_plus,greedy
