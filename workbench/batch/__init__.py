"""Batch comparison of controllers: suites of runs on a local process pool or a Ray cluster.

A *suite* is scenarios × levels × controllers × seeds. It expands into :class:`Job` s (one
resolved scenario each, keyed by :meth:`Scenario.key`), which :func:`run_suite` runs on an
executor and collects into ``results.csv``, ``summary.md`` and overlay plots (docs/batch.md)::

    from pathlib import Path
    from avic.batch import make_jobs, paper_suite, run_suite

    result = run_suite(make_jobs(paper_suite()), Path("results/compare"), workers=2)

Modules: :mod:`~avic.batch.suite` (suites and jobs), :mod:`~avic.batch.jobs` (one job and
its row), :mod:`~avic.batch.executors` (in-process, local pool, Ray),
:mod:`~avic.batch.driver` (:func:`run_suite`), :mod:`~avic.batch.table` (``results.csv``),
:mod:`~avic.batch.summary` (``summary.md``, overlay plots), :mod:`~avic.batch.cli`
(``avic compare``).

Every executor calls the same :func:`run_job` (in-process for ``workers=1``), which writes the
run's files into ``OUT/runs/<scenario>__<controller>__<level>__s<seed>__<key>/`` and returns
a flat row. A run whose ``metrics.json`` exists is complete (runner.write_run writes it last),
which is what ``resume`` relies on. Ctrl-C stops submitting and lets the running jobs finish
(a second Ctrl-C aborts them); every file is written atomically.
"""

from __future__ import annotations

from avic.batch.cli import (
    add_compare_parser,
    cmd_compare,
)
from avic.batch.driver import (
    TABLE_EVERY_JOB_MAX,
    BatchResult,
    run_suite,
    submission_order,
)
from avic.batch.executors import (
    WORKER_PRELOAD,
    DrawsPlots,
    Executor,
    InProcess,
    LocalPool,
    RayExecutor,
    available_cpus,
)
from avic.batch.jobs import (
    STATUSES,
    JobOutput,
    failed_row,
    finished_row,
    row_from_record,
    run_dir_of,
    run_job,
    run_job_detached,
    store_job_output,
)
from avic.batch.suite import (
    BUILTIN_SUITES,
    PAPER_RAW_SUITE,
    PAPER_SUITE,
    SUITE_KEYS,
    Job,
    Suite,
    check_controllers,
    check_level,
    check_seeds,
    job_scenario,
    load_suite,
    make_jobs,
    paper_case_names,
    paper_raw_suite,
    paper_suite,
    resolve_suite,
    suite_from_mapping,
)
from avic.batch.summary import (
    GENERIC,
    OverlayPlot,
    draw_overlay,
    generic_table_markdown,
    overlay_plots,
    paper_cells,
    summary_markdown,
    write_overlay_plots,
)
from avic.batch.table import (
    ID_COLUMNS,
    RESULTS_CSV,
    SUMMARY_MD,
    TAIL_COLUMNS,
    read_results_csv,
    results_csv,
    table_columns,
    write_results_csv,
)

__all__ = [
    "BUILTIN_SUITES",
    "GENERIC",
    "ID_COLUMNS",
    "PAPER_RAW_SUITE",
    "PAPER_SUITE",
    "RESULTS_CSV",
    "STATUSES",
    "SUITE_KEYS",
    "SUMMARY_MD",
    "TABLE_EVERY_JOB_MAX",
    "TAIL_COLUMNS",
    "WORKER_PRELOAD",
    "BatchResult",
    "DrawsPlots",
    "Executor",
    "InProcess",
    "Job",
    "JobOutput",
    "LocalPool",
    "OverlayPlot",
    "RayExecutor",
    "Suite",
    "add_compare_parser",
    "available_cpus",
    "check_controllers",
    "check_level",
    "check_seeds",
    "cmd_compare",
    "draw_overlay",
    "failed_row",
    "finished_row",
    "generic_table_markdown",
    "job_scenario",
    "load_suite",
    "make_jobs",
    "overlay_plots",
    "paper_case_names",
    "paper_cells",
    "paper_raw_suite",
    "paper_suite",
    "read_results_csv",
    "resolve_suite",
    "results_csv",
    "row_from_record",
    "run_dir_of",
    "run_job",
    "run_job_detached",
    "run_suite",
    "store_job_output",
    "submission_order",
    "suite_from_mapping",
    "summary_markdown",
    "table_columns",
    "write_overlay_plots",
    "write_results_csv",
]
