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
from typing import TYPE_CHECKING, Any, Protocol

from avic.batch.executors import (
    PLOT_WORKER_PRELOAD,
    WORKER_ONLY,
    DrawsPlots,
    Executor,
    InProcess,
    LocalPool,
    RayExecutor,
    _one_blas_thread,
    available_cpus,
    discard_plot_process,
    fork_is_safe,
    take_plot_process,
    timed,
    worker_preload,
)
from avic.batch.jobs import STATUSES, finished_row, verify_run
from avic.batch.suite import Job
from avic.batch.summary import (
    REPORT_HTML,
    OverlayPlot,
    draw_overlay,
    overlay_plots,
    summary_markdown,
    write_html_report,
)
from avic.batch.table import RESULTS_CSV, SUMMARY_MD, write_results_csv
from avic.core.errors import BusyError, ConfigError, OutputFault
from avic.core.io import fs_error, sweep_stale, write_json, write_text
from avic.helptext import plural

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
    recomputed: list[tuple[str, str]] = field(default_factory=list)  # (job label, why)
    swept: list[Path] = field(default_factory=list)  # temporaries of killed writers removed
    plots_on_workers: int = 0  # of ``plots``, those drawn by worker processes

    def count(self, status: str) -> int:
        """Rows with ``status``."""
        return sum(r["status"] == status for r in self.rows)

    def line(self) -> str:
        """The final one-line summary."""
        parts = ", ".join(f"{self.count(s)} {s}" for s in STATUSES)
        res = f", {self.resumed} resumed" if self.resumed else ""
        again = f", {len(self.recomputed)} recomputed" if self.recomputed else ""
        return (f"{len(self.rows)} of {plural(self.total, 'run')}: {parts}{res}{again}; "
                f"{self.wall:.1f} s")  # fmt: skip


class _Interrupts:
    """SIGINT in the parent: the first sets ``stop``, the second raises KeyboardInterrupt."""

    def __init__(self, message: Callable[[], str]) -> None:
        self.stop = False
        self._message = message
        self._old: Any = None

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.stop:
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # the abort is not cut short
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


LOCK_FILE = ".avic-compare.lock"
_FAULTS = ("OutputFault:", "EnvironmentFault:")
"""Failed rows whose error is the environment's: they stop the compare."""


def compare_lock(out: Path) -> Any:
    """The lock of compare folder ``out`` (``filelock``: an OS lock on ``OUT/.avic-compare.lock``,
    released by the OS when its holder dies, so a killed compare never blocks the next)."""
    from filelock import FileLock

    return FileLock(str(out / LOCK_FILE), timeout=0)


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
    identity: str = "",
) -> BatchResult:
    """Run jobs and write ``results.csv`` (after every finished job), then ``summary.md`` and
    ``plots/`` (unless interrupted).

    The folder is locked for the whole compare (:func:`compare_lock`): a second writer is
    refused at once (:class:`BusyError`). ``avic-compare.json`` marks it as a compare folder
    (suite, identity, version) before the first run; temporaries that killed writers left in
    it are swept.

    Args:
        jobs: from :func:`make_jobs`.
        out: output folder (created and proven writable; an OutputError if it is a file).
        workers: processes of the local pool (1: every job in this process); for Ray the
            CPUs to use (twice as many tasks are kept in flight). None: every CPU of the
            machine (local) or of the cluster (Ray).
        executor: ``"local"``, ``"ray"`` or ``"lockstep"`` (the arm runs stepped together
            in this process, ``workers`` physics threads; :mod:`avic.batch.lockstep`);
            address: Ray cluster address (None: a local instance, or ``RAY_ADDRESS``).
        resume: reuse the jobs whose run folder verifies (:func:`verify_run`: manifest,
            sizes and hashes, identity, status, a readable trace); every other one is
            recomputed and listed in ``recomputed`` with the reason.
        plots: write the overlay plots; run_plots: also each run's own PNGs.
        quiet: no progress bar (it is also off when stderr is not a terminal).
        identity: what the folder's marker records as the compare's identity (the CLI's
            digest of the job keys); default: computed from ``jobs``.
    """
    from avic import runner
    from filelock import Timeout

    if executor not in ("local", "ray", "lockstep"):
        raise ConfigError(f"got {executor!r}; allowed local, ray, lockstep", field="executor")
    if workers is not None and workers < 1:
        raise ConfigError(f"expected a positive number, got {workers}", field="workers")
    out = runner.check_out_dir(Path(out))
    lock = compare_lock(out)
    try:
        lock.acquire()
    except Timeout:
        raise BusyError(
            f"--out {out}: another avic compare is writing into it (it holds {out / LOCK_FILE}); "
            "wait for it to finish or choose another --out"
        ) from None
    except OSError as e:
        raise fs_error(e, out / LOCK_FILE, "cannot lock the folder") from None
    try:
        return _run_locked(jobs, out, workers=workers, executor=executor, address=address,
                           resume=resume, plots=plots, run_plots=run_plots, quiet=quiet,
                           suite_name=suite_name, identity=identity or job_identity(jobs))  # fmt: skip
    finally:
        lock.release()


def job_identity(jobs: Sequence[Job]) -> str:
    """A short digest of the jobs' keys: which compare a folder holds."""
    import hashlib

    return hashlib.sha256("\n".join(sorted(j.key for j in jobs)).encode()).hexdigest()[:16]


def _run_locked(jobs: Sequence[Job], out: Path, *, workers: int | None, executor: str,
                address: str | None, resume: bool, plots: bool, run_plots: bool, quiet: bool,
                suite_name: str, identity: str) -> BatchResult:  # fmt: skip
    from avic import __version__
    from avic.core.errors import OutputError
    from avic.core.io import ensure_writable_dir
    from avic.runner import COMPARE_MARKER

    t0 = time.perf_counter()
    runs = out / "runs"
    for name in (RESULTS_CSV, SUMMARY_MD, COMPARE_MARKER):  # what the compare will write
        if (out / name).is_dir():
            raise OutputError(f"--out {out}: {name} is a folder; remove it or choose another --out")
    folders = [runs] + ([out / "plots"] if plots else [])
    for d in folders:  # a file there: one error, not N failed rows or a late traceback
        if d.exists() and not d.is_dir():
            raise OutputError(f"--out {out}: {d.name} is a file, where the {d.name}/ folder goes")
    for d in folders:
        ensure_writable_dir(d, what=f"--out {d.name}/")
    swept = sweep_stale([out, runs, out / "plots"])
    if runs.is_dir():
        with contextlib.suppress(OSError):
            swept += sweep_stale([e.path for e in os.scandir(runs) if e.is_dir()])
    write_json(out / COMPARE_MARKER, {"kind": "compare", "suite": suite_name,
                                      "identity": identity, "jobs": len(jobs),
                                      "version": __version__, "pid": os.getpid()})  # fmt: skip
    rows: list[dict[str, Any] | None] = [None] * len(jobs)
    recomputed: list[tuple[str, str]] = []
    if resume:
        for i, job in enumerate(jobs):
            rows[i], why = verify_run(job, out)
            if rows[i] is None and why != "not run yet":
                recomputed.append((job.label, why))
        if recomputed and not quiet:
            print(f"compare: resume: recomputing {plural(len(recomputed), 'run')} whose files "
                  "do not verify:", file=sys.stderr)  # fmt: skip
            for label, why in recomputed[:10]:
                print(f"  {label}: {why}", file=sys.stderr)
            if len(recomputed) > 10:
                print(f"  ... and {len(recomputed) - 10} more", file=sys.stderr)
    resumed = sum(r is not None for r in rows)
    todo = deque(i for i, r in enumerate(rows) if r is None)
    table = out / RESULTS_CSV
    with contextlib.suppress(FileNotFoundError):
        (out / SUMMARY_MD).unlink()  # its presence says the suite finished
    write_results_csv(table, [r for r in rows if r is not None])

    interrupted = False
    aborted: list[int] = []
    levels = {jobs[i].scenario.level for i in todo}
    # the overlay plots on a process of their own beside a pool forked from here
    # (plots_apart), taken (or forked now, before the pool's threads) ahead of that pool
    apart = plots and plots_apart(executor, run_plots) and min(workers or available_cpus(),
                                                                len(todo)) > 1  # fmt: skip
    apart_pool: PlotPool | None = None
    if apart:
        with timed("driver", "plot pool"):
            apart_pool = _plot_pool(None, workers, out, jobs, apart=True)
    discard_plot_process()  # one prestarted by `avic compare` that this compare does not use
    try:
        with timed("driver", "pool"):
            ex = (_executor(executor, workers, out, run_plots, address, len(todo),
                            worker_preload(levels, (plots and not apart) or run_plots))
                  if todo else None)  # fmt: skip
    except BaseException:
        if apart_pool is not None:
            apart_pool.close()
        raise
    blas = _one_blas_thread()  # for the in-process jobs; restored at the end
    with timed("driver", "plot pool"):
        plotter = _Plots(jobs, out, ex if plots and not apart else None,
                         apart_pool if apart else
                         _plot_pool(ex, workers, out, jobs) if plots else None)  # fmt: skip
    if plotter.ex is not None and plotter.ex is ex:  # the last plots side by side
        todo = deque(submission_order(list(todo), plotter.group_of, _parallelism(ex)))
    bar = _progress(len(jobs) + (len(plotter.members) if plots else 0), resumed, quiet)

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

    result = BatchResult([], len(jobs), resumed, 0.0, False, out, recomputed=recomputed,
                         swept=swept)  # fmt: skip
    fault = ""
    try:
        with _Interrupts(stop_message) as sig:
            try:
                for i, r in enumerate(rows):  # resumed: their plots can start now
                    if r is not None:
                        plotter.finished(i, rows)
                while (ex is not None and (todo or ex.in_flight())) or plotter.in_flight():
                    busy = ex is not None and bool(todo or ex.in_flight())
                    if plotter.separate:  # the plots' own pool: collect what it has drawn
                        plotter.wait(0.0 if busy else 0.2)
                    while ex is not None and todo and not sig.stop and (
                            len(ex.in_flight()) < ex.capacity):  # fmt: skip
                        i = todo.popleft()
                        ex.submit(i, jobs[i])
                    polled = ex is not None and (busy or not plotter.separate)  # its plots
                    for i, row in ex.poll(0.2) if ex is not None and polled else ():
                        if row["status"] == "failed" and row["error"].startswith(_FAULTS):
                            # the environment's (a full disk, EIO): every run would fail
                            # the same way; stop, and say it once (exit 1)
                            fault = fault or row["error"].split(": ", 1)[1]
                            todo.clear()
                            ex.cancel_pending()  # type: ignore[union-attr]  # polled: not None
                            plotter.cancel_pending()
                            continue
                        rows[i] = row
                        if table_due():
                            write_results_csv(table, [r for r in rows if r is not None])
                        bar.update(1)
                        if row["status"] == "failed" and not quiet:
                            bar.write(f"compare: failed: {jobs[i].label}: {row['error']}",
                                      file=sys.stderr)  # fmt: skip
                        if not sig.stop:
                            plotter.finished(i, rows)
                    for name, err in plotter.collect():
                        bar.update(1)
                        if err is not None and not quiet:
                            bar.write(f"compare: plot {name} failed on a worker ({err}); "
                                      "drawing it here", file=sys.stderr)  # fmt: skip
                    if sig.stop and not interrupted:
                        interrupted = True
                        todo.clear()
                        if ex is not None:
                            ex.cancel_pending()
                        plotter.cancel_pending()
            except KeyboardInterrupt:  # the second Ctrl-C: abort the running jobs
                interrupted = True
                if ex is not None:
                    aborted = ex.in_flight()
                    ex.abort()
                plotter.abort()
            finally:
                with timed("driver", "close"):
                    if ex is not None:
                        ex.close()
                    plotter.close()
            for i in aborted:  # a job may have finished its files while being aborted
                sweep_stale([runs])
                if rows[i] is None:
                    rows[i] = finished_row(jobs[i], out)
            done = [r for r in rows if r is not None]
            write_results_csv(table, done)
            if fault:
                raise OutputFault(fault)
            result.rows, result.interrupted = done, interrupted
            if not interrupted and not sig.stop:
                if plots:
                    result.plots = plotter.finish(done, bar)
                    result.plots_on_workers = len(plotter.drawn)
                result.wall = time.perf_counter() - t0
                with timed("driver", "summary"):
                    summary = summary_markdown(done, suite_name=suite_name, plots=result.plots,
                                               out=out, wall=result.wall)  # fmt: skip
                    write_html_report(out / REPORT_HTML, summary, result.plots, suite_name)
                    write_text(out / SUMMARY_MD, summary)  # last: its presence says it finished
            elif not interrupted:
                result.interrupted = True
    except KeyboardInterrupt:  # while closing or plotting: the table is consistent already
        result.interrupted = True
        if not result.rows:
            result.rows = [r for r in rows if r is not None]
    finally:
        bar.close()
        blas.restore_original_limits()
    result.wall = time.perf_counter() - t0
    return result


def submission_order(todo: Sequence[int], group_of: Sequence[Any], workers: int) -> list[int]:
    """The jobs ``todo`` (indices, in job order) in the order to submit them when the
    workers also draw the plots: each plot (a group of jobs, ``group_of[i]``) can start
    only when its group's last run is done, so in job order the last group's plot is drawn
    alone at the end while the other workers wait. The jobs of the last ``workers`` groups
    are interleaved instead (one of each in turn): those groups finish together and their
    plots are drawn side by side. Earlier groups keep job order (each plot starts as soon
    as possible, while the runs go on). The results do not depend on this order."""
    groups: dict[Any, list[int]] = {}
    for i in todo:
        groups.setdefault(group_of[i], []).append(i)
    members = list(groups.values())
    if workers <= 1 or len(members) < 2:
        return list(todo)
    head, tail = members[:-workers], members[-workers:]
    order = [i for g in head for i in g]
    for k in range(max(len(g) for g in tail)):
        order += [g[k] for g in tail if k < len(g)]
    return order


def _parallelism(ex: Executor | None) -> int:
    """How many jobs ``ex`` runs at once (its capacity less the one it keeps queued)."""
    if isinstance(ex, LocalPool):
        return max(1, ex.capacity - 1)
    if isinstance(ex, RayExecutor):
        return max(1, ex.capacity // 2)
    return 1


def plots_apart(executor: str, run_plots: bool) -> bool:
    """Whether the overlay plots of a compare with more than one worker go to a pool of
    their own, beside a local pool forked from this process (:func:`fork_is_safe`), rather
    than to its workers: then this process imports no matplotlib before it forks (0.4 s
    that nothing else ran beside), the plot pool's fork server imports it (and only the
    plot modules) while this process imports and checks the suite, and one process draws
    every plot on figures it keeps (docs/batch.md). Not with ``run_plots``: the workers
    draw each run's PNGs then, so they import matplotlib anyway."""
    return executor == "local" and not run_plots and fork_is_safe()


def _plot_pool(ex: Executor | None, workers: int | None, out: Path, jobs: Sequence[Job],
               apart: bool = False) -> PlotPool | None:  # fmt: skip
    """A pool that draws only the overlay plots, for an executor that does not draw them
    (the lockstep one; every job resumed; one job left) when more than one worker is asked
    for and there is more than one plot: a local pool from the fork server, where they are
    drawn side by side, not one after another in this process. With ``apart``
    (:func:`plots_apart`) the one :class:`PlotProcess` beside the local pool (the one
    ``avic compare`` started first thing, else one forked now). None otherwise."""
    if isinstance(ex, DrawsPlots) and not apart:
        return None
    n_plots = len({(j.scenario.name, j.scenario.level) for j in jobs})
    n = min(workers or available_cpus(), n_plots)
    if n <= 1:
        return None
    if apart:
        return take_plot_process(out)
    return LocalPool(n, out, False, PLOT_WORKER_PRELOAD)


class PlotPool(DrawsPlots, Protocol):
    """What draws the overlay plots beside the executor: a :class:`LocalPool` or the
    :class:`PlotProcess` (collected by ``poll``)."""

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]: ...

    def cancel_pending(self) -> None: ...

    def abort(self) -> None: ...

    def close(self) -> None: ...


class _Plots:
    """The overlay plots of a compare: each submitted to the executor (if it draws plots,
    :class:`DrawsPlots`) or to a pool of their own (``pool``) as soon as the last run of
    its scenario × level has finished; what is left at the end (no executor draws them, a
    plot that failed on a worker) is drawn here. The plots are those :func:`overlay_plots`
    makes of the rows."""

    def __init__(self, jobs: Sequence[Job], out: Path, ex: Executor | None,
                 pool: PlotPool | None = None) -> None:  # fmt: skip
        self.out = out
        self.ex: DrawsPlots | None = ex if isinstance(ex, DrawsPlots) else pool
        self._pool = pool if self.ex is pool else None
        self.separate = self._pool is not None  # plots on their own pool (polled here)
        self.group_of: list[tuple[str, str]] = [(j.scenario.name, j.scenario.level)
                                                 for j in jobs]  # fmt: skip
        self.members: dict[tuple[str, str], list[int]] = {}
        for i, g in enumerate(self.group_of):
            self.members.setdefault(g, []).append(i)
        self.levels_of: dict[str, set[str]] = {}
        for scn, lvl in self.members:
            self.levels_of.setdefault(scn, set()).add(lvl)
        self._index = {g: k for k, g in enumerate(self.members)}
        self._submitted: dict[int, OverlayPlot] = {}
        self.drawn: dict[str, Path] = {}  # plot name -> PNG

    def finished(self, i: int, rows: Sequence[dict[str, Any] | None]) -> None:
        """Job ``i`` has its row: submit its group's plot if that was the last run."""
        if self.ex is None:
            return
        g = self.group_of[i]
        k = self._index[g]
        if k in self._submitted or any(rows[j] is None for j in self.members[g]):
            return
        group = [r for j in self.members[g] if (r := rows[j]) is not None]
        for plot in overlay_plots(group, self.levels_of):
            self._submitted[k] = plot
            self.ex.submit_plot(k, plot)

    def in_flight(self) -> bool:
        return self.ex is not None and bool(self.ex.plots_in_flight())

    def wait(self, timeout: float) -> None:
        """The plots' own pool: wait up to ``timeout`` s for a plot to finish."""
        if self._pool is not None:
            self._pool.poll(timeout)  # it has no jobs: it only collects the plots drawn

    def cancel_pending(self) -> None:
        """The plots' own pool: drop the plots that have not started."""
        if self._pool is not None:
            self._pool.cancel_pending()

    def abort(self) -> None:
        """The plots' own pool: stop it now."""
        if self._pool is not None:
            self._pool.abort()

    def close(self) -> None:
        """The plots' own pool: release its workers."""
        if self._pool is not None:
            self._pool.close()

    def collect(self) -> list[tuple[str, BaseException | None]]:
        """Plots the executor has drawn since the last call: (name, its error or None)."""
        if self.ex is None:
            return []
        out: list[tuple[str, BaseException | None]] = []
        for k, res in self.ex.plots_done():
            plot = self._submitted[k]
            if isinstance(res, BaseException):
                out.append((plot.name, res))
            else:
                self.drawn[plot.name] = res
                out.append((plot.name, None))
        return out

    def finish(self, rows: Sequence[dict[str, Any]], bar: Any) -> list[Path]:
        """Every plot of ``rows`` in order, drawing here what the workers did not."""
        paths = []
        todo = [p for p in overlay_plots(rows, self.levels_of) if p.name not in self.drawn]
        if todo:
            with contextlib.suppress(AttributeError):
                bar.set_description("compare: plotting")
        for plot in overlay_plots(rows, self.levels_of):
            if plot.name in self.drawn:
                paths.append(self.drawn[plot.name])
            else:
                with timed("plot", plot.name):
                    paths.append(draw_overlay(plot, self.out))
                if plot not in self._submitted.values():
                    bar.update(1)
        return paths


def _executor(kind: str, workers: int | None, out: Path, plots: bool, address: str | None,
              n_jobs: int, preload: list[str] | None = None) -> Executor:  # fmt: skip
    if kind == "ray":
        return RayExecutor(workers, out, plots, address)
    if kind == "lockstep":  # the arm runs stepped together (avic.batch.lockstep)
        from avic.batch.lockstep import LockstepExecutor

        return LockstepExecutor(out, plots, n_jobs, workers or 1)
    n = min(workers or available_cpus(), n_jobs)
    if n <= 1:
        return InProcess(out, plots)
    if not fork_is_safe():
        return LocalPool(n, out, plots, preload)
    # forked from this process, which has imported the simulation modules (and compiled
    # the scenes) to check the suite, and imports the plots' here, once for every worker
    import importlib

    later = tuple(m for m in preload or () if m in WORKER_ONLY)
    for name in preload or ():
        if name not in later:
            importlib.import_module(name)
    if not fork_is_safe():  # an import started a thread after all
        return LocalPool(n, out, plots, preload)
    pool = LocalPool(n, out, plots, fork=True, imports=later)
    pool.start()  # now, outside the driver's SIGINT handler
    return pool


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def write(self, s: str, file: Any = None) -> None:
        print(s, file=file or sys.stderr)

    def close(self) -> None:
        pass

    def set_description(self, s: str) -> None:
        pass


def _progress(total: int, initial: int, quiet: bool) -> Any:
    if quiet or not sys.stderr.isatty():
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="step", file=sys.stderr, dynamic_ncols=True,
                desc="compare: running")  # fmt: skip
