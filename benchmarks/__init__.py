"""The benchmark suite: ``python -m benchmarks`` (see ``benchmarks/__main__.py``).

Every figure is reported with a baseline measured in the same run and the ratio between them,
because the machine is shared and absolute timings drift by tens of per cent from one minute
to the next. Nothing here asserts a timing; ``tests/test_benchmarks.py`` only checks that the
cheapest pieces run and report the documented keys.

Each benchmark runs one way, as a module, from any directory (``benchmarks`` is an installed
package; no module edits ``sys.path``). The suite's groups, ``python -m benchmarks --only
GROUP`` (a comma list for several; no ``--only``: all), each one module:

- ``beamforming`` (:mod:`benchmarks.bench_beamforming`): ``sca_vs_mmse_time_ratio``,
  ``sca_mmse_rate_gap``, ``mmse_sinr_stack``;
- ``env`` (:mod:`benchmarks.bench_env`): ``env_steps_per_s``, with the observation modes' step
  cost;
- ``train`` (:mod:`benchmarks.bench_training`): ``train_steps_per_s`` and its tables, of a
  stack of one seed against the bare-MLP DQN floor (the one-seed baseline: runs train S seeds
  at once, the ``stacked`` group);
- ``workers`` (:mod:`benchmarks.bench_workers`): ``worker_scaling``, through
  :mod:`benchmarks.sweeps_bench`;
- ``runs`` (:mod:`benchmarks.bench_runs`): ``seconds_per_paper_run``, ``paper_preset_hours``,
  ``peak_rss_mb_per_run``;
- ``stacked`` (:mod:`benchmarks.bench_stacked`): ``stacked_train_cost``, ``stacked_train_cost_alo``,
  ``stacked_train_cost_alo_plus``, ``vec_env_cost``, ``paper_preset_hours_stacked``, ``stack_peak_rss_mb``.

What the suite does not run has a command of its own (``--help`` for the options):

- ``python -m benchmarks.bench_runs --set agent.FIELD=VALUE``: the ``runs`` extrapolations for
  another agent configuration (no RSS);
- ``python -m benchmarks.sca_timing``: one ``sca`` call against one ``mmse`` call, per variant
  (``--full``, ``--sdr``);
- ``python -m benchmarks.sweeps_bench``: any job list on 1 and 2 workers, and the harness
  overhead per job;
- ``python -m benchmarks.schedule_tail``: a sweep's idle tail per job order (from a results
  table, ``--real``, ``--tracking``).
"""
