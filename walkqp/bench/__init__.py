"""Stage 4 of the data flow: the benchmark, from window QPs and adapters to rows and tables.

=================  ==========================================================
module             what it holds
=================  ==========================================================
``plan``           the combinations of a solver set, the run's options
``defaults``       the plain command's defaults (time limit = control period, ...)
``solving``        calling an adapter: repeats, in process or isolated
``replay``         the reference windows fed in order to every combination
``rollouts``       closed loop per backend: each drives its own rollout
``budgeted``       what the controller applies when a budget ends, and its cost
``rows``           one row per solve, the summary per combination
``reasons``        the rule and the reason of every failed row, notes by rule
``journal``        the incremental, resumable journal of rows
``runner``         :func:`run_scenario`: one scenario, every combination, its tables
``environment``    the machine a run ran on, one-thread BLAS
``metrics``        accuracy of a solution against the exact one
``solversets``     solver-set TOML files
``preflight``      checks of a run's input before anything runs (exit 2)
``export``         a rollout as files (qpbenchmark's Parquet layout)
``files``          atomic writes, :class:`OutputWriteError` naming the file
``progress``       the progress bar
=================  ==========================================================
"""
