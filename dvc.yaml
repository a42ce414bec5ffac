# The whole reproduction: `dvc repro` runs every sweep, then rebuilds reports/ from
# results/${preset}/ (results/paper/ as committed).
#
# Sweep stages run `python -m sweeps.run FIGURE` with the params of params.yaml. A sweep
# resumes from the MLflow database at <project>/mlflow.db (a fixed path resolved from the code,
# whatever directory dvc is started from; not a DVC output, so DVC never deletes it) and
# exports results/${preset}/<figure>.csv at the end: every table the report of one preset reads
# is in that preset's folder (fig_inner_loop and the diagnostics, which run on budgets of their
# own, included), so switching the preset never overwrites another preset's tables. The paper
# preset's folder is committed to git; the others are gitignored. Outputs are cache: false
# and persist (persist: true: DVC does not delete them before re-running the stage, so an
# interrupted re-run leaves the last export in place). DVC runs the stages one at a time, so
# the stages never write the SQLite database concurrently; runs that several figures share
# (the default point) are computed by the first stage and resumed by the others.
#
# A sweep stage's code deps are the code that decides its numbers and its tables: uavdc/ (the
# model, the learners, the trainer), the figures' grids and the job expansion (figures.py,
# jobs.py), the job function (worker.py) and the export (export.py). The rest of sweeps/
# (scheduling, claiming jobs, MLflow bookkeeping, resume) decides which process runs a job and
# when, never what it computes, so a change there does not re-run hours of training; the
# behavioural fingerprints (sweeps/fingerprint.py) still refuse to resume runs whose numbers the
# current code would not reproduce.
#
# params.yaml `seeds: 0` means the preset's own seed count (sweeps.run reads --seeds 0 so).
stages:
  fig_training:
    cmd: python -m sweeps.run fig_training --preset ${preset} --workers ${workers} --seeds ${seeds}
      --results-dir results/${preset}
    deps:
      - uavdc
      - sweeps/figures.py
      - sweeps/jobs.py
      - sweeps/worker.py
      - sweeps/export.py
    params:
      - preset
      - seeds
      - workers
    outs:
      - results/${preset}/fig_training.csv:
          cache: false
          persist: true
      - results/${preset}/fig_training_history.csv:
          cache: false
          persist: true

  fig_antenna:
    cmd: python -m sweeps.run fig_antenna --preset ${preset} --workers ${workers} --seeds ${seeds}
      --results-dir results/${preset}
    deps:
      - uavdc
      - sweeps/figures.py
      - sweeps/jobs.py
      - sweeps/worker.py
      - sweeps/export.py
    params:
      - preset
      - seeds
      - workers
    outs:
      - results/${preset}/fig_antenna.csv:
          cache: false
          persist: true

  # fig_power and fig_energy are the same runs (companion figures): one stage runs them once
  # and owns both exports. (A separate fig_energy stage would list the same jobs again and
  # own a file that this stage's command also writes; DVC forbids overlapping outputs.)
  fig_power:
    cmd: python -m sweeps.run fig_power --preset ${preset} --workers ${workers} --seeds ${seeds}
      --results-dir results/${preset}
    deps:
      - uavdc
      - sweeps/figures.py
      - sweeps/jobs.py
      - sweeps/worker.py
      - sweeps/export.py
    params:
      - preset
      - seeds
      - workers
    outs:
      - results/${preset}/fig_power.csv:
          cache: false
          persist: true
      - results/${preset}/fig_energy.csv:
          cache: false
          persist: true

  fig_jain:
    cmd: python -m sweeps.run fig_jain --preset ${preset} --workers ${workers} --seeds ${seeds}
      --results-dir results/${preset}
    deps:
      - uavdc
      - sweeps/figures.py
      - sweeps/jobs.py
      - sweeps/worker.py
      - sweeps/export.py
    params:
      - preset
      - seeds
      - workers
    outs:
      - results/${preset}/fig_jain.csv:
          cache: false
          persist: true

  # Our labelled variants (uavdc.algorithms, role extra; params.yaml `variants`), each chosen
  # on the tuning seeds and confirmed once on 110-119, on the evaluation seeds at every grid
  # point of the three sweeps beside the heuristic references. Their own MLflow experiment, so
  # that neither this export nor the figures' picks up the other's runs; the report compares
  # them with the heuristics in a section of their own.
  variants:
    cmd: python -m sweeps.run fig_antenna fig_power fig_jain --preset ${preset} --workers ${workers}
      --seeds ${seeds} --algorithms ${variants.algorithms} --experiment uavdc-variants
      --results-dir results/${preset}/variants
    deps:
      - uavdc
      - sweeps/figures.py
      - sweeps/jobs.py
      - sweeps/worker.py
      - sweeps/export.py
    params:
      - preset
      - seeds
      - workers
      - variants
    outs:
      - results/${preset}/variants/fig_antenna.csv:
          cache: false
          persist: true
      - results/${preset}/variants/fig_power.csv:
          cache: false
          persist: true
      - results/${preset}/variants/fig_energy.csv:
          cache: false
          persist: true
      - results/${preset}/variants/fig_jain.csv:
          cache: false
          persist: true

  fig_trajectory:
    cmd: python -m sweeps.run fig_trajectory --preset ${preset} --workers ${workers} --seeds ${seeds}
      --results-dir results/${preset}
    deps:
      - uavdc
      - sweeps/figures.py
      - sweeps/jobs.py
      - sweeps/worker.py
      - sweeps/export.py
    params:
      - preset
      - seeds
      - workers
    outs:
      - results/${preset}/fig_trajectory.csv:
          cache: false
          persist: true
      - results/${preset}/fig_trajectory_path.csv:
          cache: false
          persist: true
      - results/${preset}/fig_trajectory_gns.csv:
          cache: false
          persist: true

  # Not a figure of the paper: RLA with the MMSE inner loop against the SCA + SDR inner loop,
  # paired by seed, on the small preset of params.yaml `inner_loop`.
  fig_inner_loop:
    cmd: python -m sweeps.run fig_inner_loop --preset ${inner_loop.preset} --workers ${workers} --seeds ${inner_loop.seeds}
      --results-dir results/${preset}
    deps:
      - uavdc
      - sweeps/figures.py
      - sweeps/jobs.py
      - sweeps/worker.py
      - sweeps/export.py
    params:
      - preset
      - inner_loop
      - workers
    outs:
      - results/${preset}/fig_inner_loop.csv:
          cache: false
          persist: true

  # The diagnostic tables the report's analysis cites: the codebook table (no training,
  # seconds) and the inner-loop swap (5 quick RLA trainings, about a minute).
  diagnostics:
    cmd: python -m sweeps.diagnostics codebook inner_loop --seeds 10
      --out results/${preset}/diag_codebook.csv --inner-loop-out results/${preset}/diag_inner_loop.csv
    deps:
      - uavdc
      - sweeps/diagnostics.py
    outs:
      - results/${preset}/diag_codebook.csv:
          cache: false
      - results/${preset}/diag_inner_loop.csv:
          cache: false

  # ALO retrained as in fig_training (same seeds, same policy), its beams replaced: separates
  # its flight from its beam branches. Paper budget, so minutes per seed.
  diag_alo:
    cmd: python -m sweeps.diagnostics alo_beams --alo-preset ${alo_beams.preset} --alo-seeds ${alo_beams.seeds}
      --alo-out results/${preset}/diag_alo_beams.csv
    deps:
      - uavdc
      - sweeps/diagnostics.py
    params:
      - alo_beams.preset
      - alo_beams.seeds
    outs:
      - results/${preset}/diag_alo_beams.csv:
          cache: false

  # Figures, the per-point CSV tables and REPORT.md from the exports. Not persisted: DVC clears
  # them first, so the folders hold exactly what this build wrote. The code deps are listed file by file, since
  # the outputs live inside reports/.
  report:
    cmd: python -m reports.build --results results/${preset} --out reports
    deps:
      - results/${preset}/fig_training.csv
      - results/${preset}/fig_training_history.csv
      - results/${preset}/fig_antenna.csv
      - results/${preset}/fig_power.csv
      - results/${preset}/fig_energy.csv
      - results/${preset}/fig_jain.csv
      - results/${preset}/fig_trajectory.csv
      - results/${preset}/fig_trajectory_path.csv
      - results/${preset}/fig_trajectory_gns.csv
      - results/${preset}/fig_inner_loop.csv
      - results/${preset}/diag_codebook.csv
      - results/${preset}/diag_inner_loop.csv
      - results/${preset}/diag_alo_beams.csv
      - results/${preset}/variants/fig_antenna.csv
      - results/${preset}/variants/fig_power.csv
      - results/${preset}/variants/fig_jain.csv
      - reports/findings.md
      - reports/__init__.py
      - reports/aggregate.py
      - reports/build.py
      - reports/checks.py
      - reports/claims.py
      - reports/diagnostics.py
      - reports/drift.py
      - reports/load.py
      - reports/objective.py
      - reports/plots.py
      - reports/render.py
      - reports/sections.py
      - reports/specs.py
      - reports/stats.py
      - reports/templates          # the page's sentences
      - uavdc/provenance.py
      - uavdc/config.py            # today's defaults and the presets' seeds, which each table is checked against
      - uavdc/algorithms.py        # labels and order of the algorithms
      - sweeps/figures.py          # the figures' grids and algorithms, which each table is checked against
      - results/tuning
    outs:
      - reports/figures:
          cache: false
      - reports/tables:
          cache: false
      - reports/REPORT.md:
          cache: false
