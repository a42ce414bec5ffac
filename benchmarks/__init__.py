"""The benchmark suite: ``python -m benchmarks`` (see ``benchmarks/__main__.py``).

Every figure is reported with a baseline measured in the same run and the ratio between them,
because the machine is shared and absolute timings drift by tens of per cent from one minute
to the next. Nothing here asserts a timing; ``tests/test_benchmarks.py`` only checks that the
cheapest pieces run and report the documented keys.

| module | measures |
|---|---|
| :mod:`benchmarks.bench_beamforming` | ``sca_vs_mmse_time_ratio``, ``sca_mmse_rate_gap`` |
| :mod:`benchmarks.bench_env` | ``env_steps_per_s`` |
| :mod:`benchmarks.bench_training` | ``train_steps_per_s`` (and the bare-MLP DQN floor) |
| :mod:`benchmarks.bench_workers` | ``worker_scaling`` (through :mod:`benchmarks.sweeps_bench`) |
| :mod:`benchmarks.bench_runs` | ``seconds_per_paper_run``, ``paper_preset_hours``, ``peak_rss_mb_per_run`` |
"""
