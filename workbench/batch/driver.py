"""The driver: run a suite's jobs on an executor, collect the rows, write the table, the
summary and the plots; Ctrl-C stops submitting, a second one aborts; ``resume`` reuses
finished runs.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from avic.batch.executors import (
    Executor,
    InProcess,
    LocalPool,
    RayExecutor,
    _one_blas_thread,
    available_cpus,
)
from avic.batch.jobs import STATUSES, finished_row, run_dir_of
from avic.batch.suite import Job
from avic.batch.summary import (
    REPORT_HTML,
    summary_markdown,
    write_html_report,
    write_overlay_plots,
)
from avic.batch.table import RESULTS_CSV, SUMMARY_MD, write_results_csv
from avic.core.errors import ConfigError
from avic.core.io import write_text

if TYPE_CHECKING:  # the heavy modules are imported where they are used: `avic --help` stays fast
    pass


TABLE_EVERY_JOB_MAX = 20  # beyond this many rows the table is rewritten at most once a second

# ----------------------------------------------------------------------------------------
# the driver


@dataclass
class BatchResult:
    """What :func:`run_suite` did."""

    rows: list[dict[str, Any]]  # finished jobs, in job order
    total: int  # jobs in the suite
    resumed: int  # rows read back from an earlier run
    wall: float  # [s]
    interrupted: bool
    out: Path
    plots: list[Path] = field(default_factory=list)

    def count(self, status: str) -> int:
        """Rows with ``status``."""
        return sum(r["status"] == status for r in self.rows)

    def line(self) -> str:
        """The final one-line summary."""
        parts = ", ".join(f"{self.count(s)} {s}" for s in STATUSES)
        res = f", {self.resumed} resumed" if self.resumed else ""
        return f"{len(self.rows)} of {self.total} runs: {parts}{res}; {self.wall:.1f} s"


class _Interrupts:
    """SIGINT in the parent: the first sets ``stop``, the second raises KeyboardInterrupt."""

    def __init__(self, message: Callable[[], str]) -> None:
        self.stop = False
        self._message = message
        self._old: Any = None

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.stop:
            raise KeyboardInterrupt
        self.stop = True
        os.write(2, f"\n{self._message()}\n".encode())

    def __enter__(self) -> _Interrupts:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def run_suite(
    jobs: Sequence[Job],
    out: Path,
    *,
    workers: int | None = 1,
    executor: str = "local",
    address: str | None = None,
    resume: bool = False,
    plots: bool = True,
    run_plots: bool = False,
    quiet: bool = True,
    suite_name: str = "",
) -> BatchResult:
    """Run jobs and write ``results.csv`` (after every finished job), then ``summary.md`` and
    ``plots/`` (unless interrupted).

    Args:
        jobs: from :func:`make_jobs`.
        out: output folder (created; an OutputError if it is a file).
        workers: processes of the local pool (1: every job in this process); for Ray the
            CPUs to use (twice as many tasks are kept in flight). None: every CPU of the
            machine (local) or of the cluster (Ray).
        executor: ``"local"`` or ``"ray"``; address: Ray cluster address (None: a local
            instance, or ``RAY_ADDRESS``).
        resume: skip jobs whose complete run (same key and version) is in ``out/runs``.
        plots: write the overlay plots; run_plots: also each run's own PNGs.
        quiet: no progress bar (it is also off when stderr is not a terminal).
    """
    from avic import runner

    t0 = time.perf_counter()
    out = runner.check_out_dir(Path(out))
    if executor not in ("local", "ray"):
        raise ConfigError(f"got {executor!r}; allowed local, ray", field="executor")
    if workers is not None and workers < 1:
        raise ConfigError(f"expected a positive number, got {workers}", field="workers")
    rows: list[dict[str, Any] | None] = [None] * len(jobs)
    if resume:
        for i, job in enumerate(jobs):
            rows[i] = finished_row(job, out)
    resumed = sum(r is not None for r in rows)
    todo = deque(i for i, r in enumerate(rows) if r is None)
    table = out / RESULTS_CSV
    with contextlib.suppress(FileNotFoundError):
        (out / SUMMARY_MD).unlink()  # its presence says the suite finished
    write_results_csv(table, [r for r in rows if r is not None])

    interrupted = False
    aborted: list[int] = []
    ex = _executor(executor, workers, out, run_plots, address, len(todo)) if todo else None
    blas = _one_blas_thread()  # for the in-process jobs; restored at the end
    bar = _progress(len(jobs), resumed, quiet)

    last_write = [0.0]

    def table_due() -> bool:
        """After every finished job; at most once a second beyond TABLE_EVERY_JOB_MAX rows."""
        now = time.monotonic()
        n = sum(r is not None for r in rows)
        if n <= TABLE_EVERY_JOB_MAX or now - last_write[0] >= 1.0:
            last_write[0] = now
            return True
        return False

    def stop_message() -> str:
        return "compare: interrupted: letting the running runs finish (Ctrl-C again aborts them)"

    try:
        with _Interrupts(stop_message) as sig:
            try:
                while ex is not None and (todo or ex.in_flight()):
                    while todo and not sig.stop and len(ex.in_flight()) < ex.capacity:
                        i = todo.popleft()
                        ex.submit(i, jobs[i])
                    for i, row in ex.poll(0.2):
                        rows[i] = row
                        if table_due():
                            write_results_csv(table, [r for r in rows if r is not None])
                        bar.update(1)
                        if row["status"] == "failed" and not quiet:
                            bar.write(f"compare: failed: {jobs[i].label}: {row['error']}",
                                      file=sys.stderr)  # fmt: skip
                    if sig.stop and not interrupted:
                        interrupted = True
                        todo.clear()
                        ex.cancel_pending()
            except KeyboardInterrupt:  # the second Ctrl-C: abort the running jobs
                interrupted = True
                if ex is not None:
                    aborted = ex.in_flight()
                    ex.abort()
            finally:
                bar.close()
                if ex is not None:
                    ex.close()
    except KeyboardInterrupt:  # while closing: the table is consistent already
        interrupted = True
    finally:
        blas.restore_original_limits()
    for i in aborted:  # a job may have finished its files while being aborted
        _sweep_temporaries([run_dir_of(jobs[i], out)])
        if rows[i] is None:
            rows[i] = finished_row(jobs[i], out)
    done = [r for r in rows if r is not None]
    write_results_csv(table, done)
    result = BatchResult(done, len(jobs), resumed, 0.0, interrupted, out)
    if not interrupted:
        if plots:
            result.plots = write_overlay_plots(done, out)
        result.wall = time.perf_counter() - t0
        summary = summary_markdown(done, suite_name=suite_name, plots=result.plots, out=out,
                                   wall=result.wall)  # fmt: skip
        write_html_report(out / REPORT_HTML, summary, result.plots, suite_name)
        write_text(out / SUMMARY_MD, summary)  # last: its presence says the suite finished
    result.wall = time.perf_counter() - t0
    return result


def _executor(kind: str, workers: int | None, out: Path, plots: bool, address: str | None,
              n_jobs: int) -> Executor:  # fmt: skip
    if kind == "ray":
        return RayExecutor(workers, out, plots, address)
    n = min(workers or available_cpus(), n_jobs)
    return InProcess(out, plots) if n <= 1 else LocalPool(n, out, plots)


def _sweep_temporaries(run_dirs: Sequence[Path]) -> None:
    """Remove temporary files (``.name.*``) an aborted job may have left in its folder."""
    for d in run_dirs:
        with contextlib.suppress(FileNotFoundError):
            for p in d.iterdir():
                if p.name.startswith(".") and p.is_file():
                    p.unlink(missing_ok=True)


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def write(self, s: str, file: Any = None) -> None:
        print(s, file=file or sys.stderr)

    def close(self) -> None:
        pass


def _progress(total: int, initial: int, quiet: bool) -> Any:
    if quiet or not sys.stderr.isatty():
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="run", file=sys.stderr, dynamic_ncols=True,
                desc="compare")  # fmt: skip
