"""Executors of a batch: in-process, a local process pool, a Ray cluster."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import time
import weakref
from collections import deque
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from avic.batch.jobs import failed_row, run_job, run_job_detached, store_job_output
from avic.batch.suite import Job
from avic.batch.summary import OverlayPlot, draw_overlay, draw_overlay_png
from avic.core.errors import AvicError
from avic.core.io import write_bytes

if TYPE_CHECKING:  # the heavy modules are imported where they are used: `avic --help` stays fast
    pass


# what the forkserver imports once for every pool worker (the workers are forked from it:
# they start with these imported and share their pages)
# (pyarrow.parquet, the traces' format: 0.1 s that each worker would import on its own)
WORKER_PRELOAD = ["avic.batch", "avic.runner", "avic.reproduce", "avic.envs.oned",
                  "pyarrow.parquet"]  # fmt: skip
ARM_PRELOAD = ["avic.envs.arm.run", "avic.robot_assets"]  # MuJoCo, Pinocchio, the arm loop
PLOT_PRELOAD = ["avic.plots"]  # matplotlib (Agg)
PLOT_WORKER_PRELOAD = ["avic.batch.summary", "avic.plots", "matplotlib.backends.backend_agg",
                       "pyarrow.parquet"]  # fmt: skip
"""What a process that only draws overlay plots needs (no controllers, no simulator: 0.5 s
to import against 1.0 s with :data:`WORKER_PRELOAD`): the plot pool's fork server."""


def worker_preload(levels: Iterable[str], plots: bool) -> list[str]:
    """The modules the pool's workers need for jobs on ``levels`` (and the overlay plots)."""
    return WORKER_PRELOAD + (ARM_PRELOAD if "arm" in levels else []) + (
        PLOT_PRELOAD if plots else [])  # fmt: skip


def start_forkserver(preload: list[str]) -> None:
    """Start the local pool's forkserver now with ``preload``: it imports them while this
    process goes on (checking the suite); a :class:`LocalPool` made later forks its workers
    from it. Does nothing if it runs already (its preload is then what it was started with)."""
    import multiprocessing as mp
    from multiprocessing import forkserver

    mp.get_context("forkserver").set_forkserver_preload(preload)
    forkserver.ensure_running()


WORKER_ONLY = ("pyarrow.parquet",)
"""Of :func:`worker_preload`, what a worker forked from the driver imports itself: pyarrow
starts native threads when imported (jemalloc's), which a fork must not copy. The rest,
matplotlib included (no thread), the driver imports before it forks: once for all workers,
their pages shared."""


# ----------------------------------------------------------------------------------------
# the timeline (scripts/bench_batch.py --only timeline)

TIMELINE_ENV = "AVIC_BATCH_TIMELINE"


def timeline_event(kind: str, name: str, start: float, end: float, cpu: float,
                   faults: int = 0) -> None:  # fmt: skip
    """With ``AVIC_BATCH_TIMELINE=FILE`` in the environment: append one JSON line (pid, ppid,
    kind, name, wall start and end [s since the epoch], CPU [s], the process's minor page
    faults meanwhile) to FILE; else nothing."""
    path = os.environ.get(TIMELINE_ENV)
    if not path:
        return
    line = json.dumps({"pid": os.getpid(), "ppid": os.getppid(), "kind": kind, "name": name,
                       "start": start, "end": end, "cpu": cpu, "faults": faults})  # fmt: skip
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, (line + "\n").encode())  # one short append: whole lines, any writer
    finally:
        os.close(fd)


@contextlib.contextmanager
def timed(kind: str, name: str) -> Iterator[None]:
    """A :func:`timeline_event` for the block (``kind``: job, plot, driver), its CPU the
    thread's; costs one environment lookup when no timeline is asked for."""
    if not os.environ.get(TIMELINE_ENV):
        yield
        return
    import resource

    t0, c0 = time.time(), time.thread_time()
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    try:
        yield
    finally:
        faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0
        timeline_event(kind, name, t0, time.time(), time.thread_time() - c0, faults)


# ----------------------------------------------------------------------------------------
# executors


class Executor(Protocol):
    """Runs jobs; the driver keeps at most ``capacity`` in flight."""

    capacity: int

    def submit(self, index: int, job: Job) -> None:
        """Start a job."""

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]:
        """Finished jobs (index, row), waiting up to ``timeout`` s for the first."""

    def in_flight(self) -> list[int]:
        """Indices of submitted jobs not yet returned by poll."""

    def cancel_pending(self) -> None:
        """Drop submitted jobs that have not started (they return no row)."""

    def abort(self) -> None:
        """Stop the running jobs now (their atomic writes clean up)."""

    def close(self) -> None:
        """Release the workers (after the last poll)."""


@runtime_checkable
class DrawsPlots(Protocol):
    """An executor that also draws the overlay plots on its workers, while jobs run (the
    driver submits a plot as soon as its runs are done; an executor without this protocol
    gets them drawn in the driver at the end). ``poll`` wakes up for finished plots too."""

    def submit_plot(self, index: int, plot: OverlayPlot) -> None:
        """Start drawing ``plot`` (its runs' files are in the compare folder)."""

    def plots_done(self) -> list[tuple[int, Path | BaseException]]:
        """Plots drawn since the last call: (index, the PNG written, or the error)."""

    def plots_in_flight(self) -> list[int]:
        """Indices of submitted plots not yet returned by plots_done."""


class InProcess:
    """``-j 1``: each job runs in this process when polled."""

    capacity = 1

    def __init__(self, out_root: Path, plots: bool) -> None:
        self.out_root, self.plots = out_root, plots
        self._queue: deque[tuple[int, Job]] = deque()

    def submit(self, index: int, job: Job) -> None:
        self._queue.append((index, job))

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]:
        if not self._queue:
            return []
        index, job = self._queue[0]
        with timed("job", job.label):
            row = run_job(job, self.out_root, self.plots)
        self._queue.popleft()
        return [(index, row)]

    def in_flight(self) -> list[int]:
        return [i for i, _ in self._queue]

    def cancel_pending(self) -> None:
        pass  # the one queued job runs at the next poll: it is the "running" one

    def abort(self) -> None:
        self._queue.clear()

    def close(self) -> None:
        pass


# worker side of the local pool: SIGINT is the parent's; SIGTERM (abort) exits after the
# running job's atomic writes have removed their temporary files
_IN_JOB = False


class _Terminated(BaseException):
    pass


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    if _IN_JOB:
        raise _Terminated
    os._exit(128 + signum)


def _worker_init(imports: tuple[str, ...] = ()) -> None:
    """A pool worker's start: SIGINT ignored (the parent's), SIGTERM aborts the running job,
    one BLAS thread, then ``imports`` (what a worker forked from the driver still needs:
    the trace format and the plots, imported here while the driver checks the suite)."""
    import importlib

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)
    _one_blas_thread()
    for name in imports:
        importlib.import_module(name)


def _ready() -> None:
    """A no-op task: submitting it makes the pool start its workers now."""


def _one_blas_thread() -> Any:
    """Limit BLAS/OpenMP pools to one thread in this process (a run is a scalar loop: with a
    BLAS pool per worker the processes spin against each other, 1.6× slower on 2 cores)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


def _pool_job(job: Job, out_root: Path, plots: bool) -> dict[str, Any]:
    global _IN_JOB
    _IN_JOB = True
    try:
        with timed("job", job.label):
            return run_job(job, out_root, plots)
    except _Terminated:
        os._exit(128 + signal.SIGTERM)
    finally:
        _IN_JOB = False


def _pool_plot(plot: OverlayPlot, out_root: Path) -> Path:
    global _IN_JOB
    _IN_JOB = True
    try:
        with timed("plot", plot.name):
            return draw_overlay(plot, out_root)
    except _Terminated:
        os._exit(128 + signal.SIGTERM)
    finally:
        _IN_JOB = False


# ----------------------------------------------------------------------------------------
# the plot process: the overlay plots beside a pool forked from the driver (plots_apart)

PLOTS_IN_FLIGHT = 2
"""Plots sent to the :class:`PlotProcess` at once: one drawing, one waiting in the pipe, so
that it never waits for the driver's next poll; the rest wait here, where
:meth:`PlotProcess.cancel_pending` can drop them."""

_PLOT_PROCESSES: weakref.WeakSet[PlotProcess] = weakref.WeakSet()
_PRESTARTED: list[PlotProcess] = []  # started by `avic compare` first thing, not taken yet


def _close_plot_pipes_in_child() -> None:
    """After any fork of this process: the child closes its copies of the driver's ends of
    the plot processes' pipes, so that a plot process sees end-of-file when the driver is
    gone (a forked job worker would otherwise hold its pipe open)."""
    for proc in list(_PLOT_PROCESSES):
        with contextlib.suppress(OSError):
            proc._conn.close()
    _PLOT_PROCESSES.clear()
    _PRESTARTED.clear()


os.register_at_fork(after_in_child=_close_plot_pipes_in_child)


def _plot_server(conn: Any, parent_end: Any) -> None:
    """The plot process: ``(index, plot, out_root)`` in, ``(index, PNG path or the
    exception)`` out, one after another, until ``None`` or end-of-file (the driver is gone)."""
    parent_end.close()
    _worker_init(tuple(PLOT_WORKER_PRELOAD))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, plot, out_root = msg
        res: Path | BaseException
        try:
            res = _pool_plot(plot, out_root)
        except Exception as e:  # reported to the driver, which draws the plot itself
            res = e
        try:
            conn.send((index, res))
        except (EOFError, OSError):
            return
        except Exception:  # an exception that does not pickle: its text
            conn.send((index, AvicError(f"{type(res).__name__}: {res}")))


class PlotProcess:
    """One process that draws the overlay plots (:func:`_pool_plot`), forked from this
    process and fed over a pipe (no threads here, no fork server, no resource tracker).

    ``avic compare`` starts it first thing (:func:`prestart_plot_process`), before it
    imports the simulation modules: the process then holds only what drawing needs
    (:data:`PLOT_WORKER_PRELOAD`, imported there while the driver imports and checks the
    suite), and the job workers forked later do not carry matplotlib. It keeps one figure
    per layout for all the plots, as ``-j 1`` does. The same methods as a
    :class:`LocalPool` that only draws plots (:class:`DrawsPlots`, ``poll``,
    ``cancel_pending``, ``abort``, ``close``); it draws into :attr:`out_root`."""

    def __init__(self) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        conn, child = ctx.Pipe()
        try:
            old: Any = signal.signal(signal.SIGINT, signal.SIG_IGN)  # ignored from its start
        except ValueError:  # not the main thread
            old = None
        try:
            self._proc = ctx.Process(target=_plot_server, args=(child, conn), daemon=True,
                                     name="avic-plots")  # fmt: skip
            self._proc.start()
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
            child.close()
        self._conn = conn
        _PLOT_PROCESSES.add(self)
        self.pid = self._proc.pid
        self.out_root: Path | None = None
        self.closed = False
        self._dead = False
        self._pending: deque[tuple[int, OverlayPlot]] = deque()
        self._sent: list[int] = []
        self._done: list[tuple[int, Path | BaseException]] = []

    def _died(self) -> None:
        self._dead = True
        err = AvicError("the plot worker died")
        self._done += [(k, err) for k in self._sent] + [(k, err) for k, _ in self._pending]
        self._sent.clear()
        self._pending.clear()

    def _pump(self) -> None:
        while self._pending and len(self._sent) < PLOTS_IN_FLIGHT and not self._dead:
            k, plot = self._pending[0]
            try:
                self._conn.send((k, plot, self.out_root))
            except (EOFError, OSError):
                self._died()
                return
            self._pending.popleft()
            self._sent.append(k)

    def submit_plot(self, index: int, plot: OverlayPlot) -> None:
        if self.out_root is None:
            raise AvicError("PlotProcess.submit_plot: no out_root set")
        self._pending.append((index, plot))
        if self._dead:
            self._died()
        self._pump()

    def plots_done(self) -> list[tuple[int, Path | BaseException]]:
        out, self._done = self._done, []
        return out

    def plots_in_flight(self) -> list[int]:
        return self._sent + [k for k, _ in self._pending]

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]:
        """Collect the plots drawn, waiting up to ``timeout`` s for one; it runs no jobs."""
        if not self._sent:
            return []
        try:
            ready = self._conn.poll(timeout)
            while ready:
                k, res = self._conn.recv()
                self._sent.remove(k)
                self._done.append((k, res))
                ready = self._conn.poll(0)
        except (EOFError, OSError):
            self._died()
        self._pump()
        return []

    def cancel_pending(self) -> None:
        self._pending.clear()  # (the plots already sent are drawn)

    def abort(self) -> None:
        self.closed = True
        self._pending.clear()
        self._sent.clear()
        self._proc.terminate()
        self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=10)
        self._conn.close()

    def close(self) -> None:
        """Let the process finish what it was sent and end (the results not collected)."""
        if self.closed:
            return
        self.closed = True
        self._pending.clear()
        with contextlib.suppress(OSError):
            self._conn.send(None)
        self._proc.join()
        self._conn.close()


def prestart_plot_process() -> PlotProcess | None:
    """Start the :class:`PlotProcess` now, for :func:`take_plot_process` to hand to the
    compare (``avic compare`` calls this first thing, before the suite's imports); None
    where this process may not fork (:func:`fork_is_safe`)."""
    if _PRESTARTED:
        return _PRESTARTED[0]
    if not fork_is_safe():
        return None
    _PRESTARTED.append(PlotProcess())
    return _PRESTARTED[0]


def take_plot_process(out_root: Path) -> PlotProcess:
    """The prestarted :class:`PlotProcess` if there is one, else one started now (forked
    from this process as it is: call it before any pool whose threads rule a fork out),
    drawing into ``out_root``."""
    proc = _PRESTARTED.pop() if _PRESTARTED else PlotProcess()
    proc.out_root = out_root
    return proc


def discard_plot_process() -> None:
    """End a prestarted :class:`PlotProcess` that no compare took."""
    while _PRESTARTED:
        _PRESTARTED.pop().close()


POOL_START_ENV = "AVIC_POOL_START"
"""``forkserver`` in the environment: never fork the workers from the driver (docs/batch.md)."""


def fork_is_safe() -> bool:
    """Whether this process may fork pool workers from itself: Linux's ``fork`` start
    method, only the main Python thread, neither Ray nor pyarrow imported (their native
    thread pools), and not disabled by ``AVIC_POOL_START=forkserver``. The native threads
    left then are the BLAS libraries' own pools (OpenBLAS re-initialises them in a forked
    child) and none holds a lock the workers need."""
    import multiprocessing as mp
    import sys
    import threading

    return (sys.platform == "linux" and "fork" in mp.get_all_start_methods()
            and os.environ.get(POOL_START_ENV, "") != "forkserver"
            and threading.active_count() == 1
            and not any(m in sys.modules for m in ("ray", "pyarrow")))  # fmt: skip


def process_pool(workers: int, preload: list[str] | None = None, *, fork: bool = False,
                 imports: tuple[str, ...] = ()) -> Any:  # fmt: skip
    """A ``ProcessPoolExecutor`` of ``workers`` pool workers (:func:`_worker_init`), forked
    from this process as it is (``fork``, then ``imports`` imported in each worker) or
    started by the forkserver with ``preload`` (default ``WORKER_PRELOAD``) imported there."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    if fork:
        ctx: Any = mp.get_context("fork")
    else:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(WORKER_PRELOAD if preload is None else preload)
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                               initargs=(tuple(imports),))  # fmt: skip


def terminate_pool(pool: Any) -> None:
    """Stop a ``ProcessPoolExecutor`` at once: its worker processes terminated and waited
    for (10 s each), the pool shut down without waiting for its queued work."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(timeout=10)
    pool.shutdown(wait=False, cancel_futures=True)


class LocalPool:
    """``concurrent.futures.ProcessPoolExecutor`` with ``workers`` processes.

    Started by the forkserver (safe when the parent has threads; ``preload`` imported once
    there), or with ``fork=True`` forked from this process as it is (:func:`fork_is_safe`:
    the driver has imported the simulation modules and compiled the scenes to check the
    suite; its workers start with them, in milliseconds, and import only ``imports``
    themselves). ``start()`` launches the workers now rather than at the first job."""

    def __init__(self, workers: int, out_root: Path, plots: bool,
                 preload: list[str] | None = None, *, fork: bool = False,
                 imports: tuple[str, ...] = ()) -> None:  # fmt: skip
        self.forked = fork
        self.workers = workers
        self.capacity = workers + 1  # one queued: no worker waits while the parent writes
        self.out_root, self.plots = out_root, plots
        self._pool = process_pool(workers, preload, fork=fork, imports=imports)
        self.closed = False
        self._frozen = False
        self._futures: dict[Any, int] = {}
        self._jobs: dict[int, Job] = {}
        self._plot_futures: dict[Any, int] = {}
        self._plots_done: list[tuple[int, Path | BaseException]] = []

    def _submit(self, fn: Any, *args: Any) -> Any:
        try:
            return self._pool.submit(fn, *args)
        except Exception as e:  # a broken pool: the task fails, the others too
            from concurrent.futures import Future

            fut: Future[Any] = Future()
            fut.set_exception(e)
            return fut

    def start(self) -> None:
        """Start the workers now (a fork start method forks them all at the first task).

        Forked: SIGINT is ignored while they are forked, so that none inherits Python's
        handler before its initializer ignores it; and the objects this process holds are
        frozen first (``gc.freeze``, undone at :meth:`close`): the workers' collections
        then never walk the ~10⁵ inherited objects (a full collection cost 0.24 s), nor
        write to their pages (copy-on-write), as Python's documentation advises before a
        fork."""
        if self.forked:
            import gc

            gc.freeze()
            self._frozen = True
        try:
            old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not the main thread
            self._submit(_ready)
            return
        try:
            self._submit(_ready)
        finally:
            signal.signal(signal.SIGINT, old)

    def _unfreeze(self) -> None:
        if self._frozen:
            import gc

            gc.unfreeze()
            self._frozen = False

    def submit(self, index: int, job: Job) -> None:
        self._jobs[index] = job
        self._futures[self._submit(_pool_job, job, self.out_root, self.plots)] = index

    def submit_plot(self, index: int, plot: OverlayPlot) -> None:
        self._plot_futures[self._submit(_pool_plot, plot, self.out_root)] = index

    def plots_done(self) -> list[tuple[int, Path | BaseException]]:
        out, self._plots_done = self._plots_done, []
        return out

    def plots_in_flight(self) -> list[int]:
        return list(self._plot_futures.values())

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]:
        from concurrent.futures import FIRST_COMPLETED, wait

        if not self._futures and not self._plot_futures:
            return []
        done, _ = wait([*self._futures, *self._plot_futures], timeout=timeout,
                       return_when=FIRST_COMPLETED)  # fmt: skip
        out = []
        for fut in done:
            if fut in self._plot_futures:
                pi = self._plot_futures.pop(fut)
                if not fut.cancelled():
                    err = fut.exception()
                    self._plots_done.append((pi, fut.result() if err is None else err))
                continue
            index = self._futures.pop(fut)
            job = self._jobs.pop(index)
            if fut.cancelled():
                continue
            try:
                out.append((index, fut.result()))
            except Exception as e:  # the worker died (BrokenProcessPool) or was cancelled
                out.append((index, failed_row(job, e)))
        return out

    def in_flight(self) -> list[int]:
        return list(self._futures.values())

    def cancel_pending(self) -> None:
        for fut in list(self._futures):
            if fut.cancel():
                self._jobs.pop(self._futures.pop(fut))
        for fut in list(self._plot_futures):
            if fut.cancel():
                self._plot_futures.pop(fut)

    def abort(self) -> None:
        self.closed = True
        for fut in [*self._futures, *self._plot_futures]:
            fut.cancel()
        terminate_pool(self._pool)
        self._futures.clear()
        self._plot_futures.clear()
        self._unfreeze()

    def close(self) -> None:
        self.closed = True
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._unfreeze()


def _ray_plot(plot: OverlayPlot, traces: dict[str, bytes]) -> bytes:
    return draw_overlay_png(plot, traces)


class RayExecutor:
    """One Ray task per job on a local instance (``address=None``) or a cluster.

    Connects with ``ray.init`` unless Ray is already initialised in this process (then it
    uses that instance and leaves it running). No storage is shared: a task runs its job
    into a temporary folder of its node and returns the files as bytes through Ray's object
    store (:func:`~avic.batch.jobs.run_job_detached`); the overlay plots get their traces
    the same way and return PNG bytes. Only the driver writes the output folder.
    """

    def __init__(self, workers: int | None, out_root: Path, plots: bool,
                 address: str | None = None) -> None:  # fmt: skip
        try:
            import ray
        except ImportError:
            raise AvicError("--executor ray needs Ray: pip install 'avic-sim[ray]'") from None
        import logging

        self._ray = ray
        self._owner = not ray.is_initialized()
        if self._owner:
            kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.ERROR,
                                      "log_to_driver": False, "configure_logging": True}  # fmt: skip
            if address:
                kwargs["address"] = address
            else:
                kwargs["num_cpus"] = workers or available_cpus()
            try:
                ray.init(**kwargs)
            except ConnectionError as e:
                raise AvicError(f"--address {address}: cannot connect to Ray ({e})") from None
        cpus = int(ray.cluster_resources().get("CPU", 1)) or 1
        n = workers if workers else cpus
        self.capacity = 2 * max(1, n)
        self.out_root, self.plots = out_root, plots
        self._task: Any = ray.remote(num_cpus=1, max_retries=0)(run_job_detached)
        self._plot_task: Any = ray.remote(num_cpus=1, max_retries=0)(_ray_plot)
        self._refs: dict[Any, int] = {}
        self._jobs: dict[int, Job] = {}
        self._plot_refs: dict[Any, tuple[int, OverlayPlot]] = {}
        self._plots_done: list[tuple[int, Path | BaseException]] = []

    def submit(self, index: int, job: Job) -> None:
        self._jobs[index] = job
        self._refs[self._task.remote(job, self.plots)] = index

    def submit_plot(self, index: int, plot: OverlayPlot) -> None:
        try:
            traces = {ctl: (self.out_root / d / "trace.parquet").read_bytes()
                      for ctl, d in plot.runs}  # fmt: skip
        except OSError as e:
            self._plots_done.append((index, e))
            return
        self._plot_refs[self._plot_task.remote(plot, traces)] = (index, plot)

    def plots_done(self) -> list[tuple[int, Path | BaseException]]:
        out, self._plots_done = self._plots_done, []
        return out

    def plots_in_flight(self) -> list[int]:
        return [i for i, _ in self._plot_refs.values()]

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]:
        pending = [*self._refs, *self._plot_refs]
        if not pending:
            return []
        ready, _ = self._ray.wait(pending, num_returns=len(pending), timeout=timeout,
                                  fetch_local=True)  # fmt: skip
        out = []
        for ref in ready:
            if ref in self._plot_refs:
                pi, plot = self._plot_refs.pop(ref)
                try:
                    path = plot.path(self.out_root)
                    write_bytes(path, self._ray.get(ref))
                    self._plots_done.append((pi, path))
                except Exception as e:
                    self._plots_done.append((pi, e))
                continue
            index = self._refs.pop(ref)
            job = self._jobs.pop(index)
            try:
                row = store_job_output(job, self.out_root, self._ray.get(ref))
            except Exception as e:  # a worker crashed or the task was cancelled
                row = failed_row(job, e)
            out.append((index, row))
        return out

    def in_flight(self) -> list[int]:
        return list(self._refs.values())

    def cancel_pending(self) -> None:
        pass  # Ray cannot tell queued from running tasks: the submitted ones finish

    def abort(self) -> None:
        refs = [*self._refs, *self._plot_refs]
        for ref in refs:
            with contextlib.suppress(Exception):
                self._ray.cancel(ref, force=False)  # KeyboardInterrupt in the task
        with contextlib.suppress(Exception):
            self._ray.wait(refs, num_returns=len(refs), timeout=10)
        self._refs.clear()
        self._plot_refs.clear()

    def close(self) -> None:
        if self._owner:
            self._ray.shutdown()


def available_cpus() -> int:
    """CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1
