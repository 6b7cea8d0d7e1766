"""The ``lockstep`` executor of ``avic compare``: the arm runs stepped together.

``avic compare --level arm --executor lockstep`` runs every job the lockstep engine accepts
(:func:`avic.envs.arm.lockstep.refusal`: arm runs without faults) through
:func:`~avic.envs.arm.lockstep.simulate_lockstep` (one physics batch per scene, the tick's
arithmetic over all runs; docs/lockstep.md), in this process, and every other job on the
normal in-process path (:func:`avic.batch.jobs.run_job`), saying so on stderr. Each run's
files and row are those of the normal path (``runner.write_run``, the same record); a run's
``wall_s`` is its lockstep call's wall time divided by that call's number of runs.

``-j N`` gives the physics batches N threads (``mujoco.batch``, the GIL released); the
rest of the tick runs on this thread. With N >= 2 the finished runs are written (metrics,
trace, files) by a pool of N worker processes while this process steps on, and a suite
of at least ``SPLIT_MIN`` runs is stepped in two calls (whole scenes, about half the runs
each), so that the first half's files are written while the second half steps; the rows
come back as their runs are written (the driver starts each overlay plot as soon as its
runs are in). With ``-j 1`` everything runs in this process, in one call.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

from avic.batch.jobs import failed_row, row_from_record, run_dir_of, run_job
from avic.batch.suite import Job

SPLIT_MIN = 32
"""Fewest runs stepped in two calls (fewer: the two calls' fixed cost per tick, paid on
half the runs each, is not paid back by writing the first half early; estimated from the
paper suite's phases: 48 runs gain ~0.7 s of 5, 24 runs lose ~0.1 s)."""


def write_result(job: Job, trace: Any, wall: float, out_root: Path, plots: bool) -> dict[str, Any]:
    """A finished lockstep run's files and row (what the normal path writes for it)."""
    from avic import runner

    run_dir = run_dir_of(job, out_root)
    try:
        res = runner.result_of(job.scenario, trace, wall)
        runner.write_run(res, run_dir, plots=plots)
        rel = run_dir.relative_to(out_root).as_posix()
        return row_from_record(runner.metrics_record(res), rel)
    except Exception as e:
        return failed_row(job, e, wall)


def _pool_write(job: Job, trace: Any, wall: float, out_root: Path, plots: bool) -> dict[str, Any]:
    from avic.batch.executors import timed

    with timed("job", job.label):  # the timeline's bar of this run (its write)
        return write_result(job, trace, wall, out_root, plots)


def split(jobs: list[tuple[int, Job]]) -> list[list[tuple[int, Job]]]:
    """The lockstep calls of ``jobs``: two (whole scenes, the boundary nearest half the
    runs; a split inside a scene if no boundary leaves each call a quarter) for at least
    ``SPLIT_MIN`` runs, else one."""
    from avic.envs.arm.lockstep import scene_key

    n = len(jobs)
    if n < SPLIT_MIN:
        return [jobs]
    groups: dict[str, list[tuple[int, Job]]] = {}
    for ij in jobs:
        groups.setdefault(scene_key(ij[1].scenario), []).append(ij)
    ordered = [ij for g in groups.values() for ij in g]
    bounds, a = [], 0
    for g in list(groups.values())[:-1]:
        a += len(g)
        bounds.append(a)
    cut = min(bounds, key=lambda b: abs(2 * b - n), default=n // 2)
    if not n // 4 <= cut <= n - n // 4:
        cut = n // 2
    return [ordered[:cut], ordered[cut:]]


class LockstepExecutor:
    """The submitted jobs run from the first poll on: the lockstep ones together (in one or
    two calls), the others one by one (the driver submits up to ``capacity`` = every job
    before it polls). With ``threads`` >= 2 the calls run on a thread of their own (the
    physics releases the GIL, the driver's polls are short) and a pool of ``threads``
    processes writes the runs; with 1 everything runs in the poll, in this thread."""

    def __init__(self, out_root: Path, plots: bool, n_jobs: int, threads: int = 1) -> None:
        self.out_root, self.plots = out_root, plots
        self.capacity = max(1, n_jobs)
        self.threads = max(1, threads)
        self._queue: deque[tuple[int, Job]] = deque()
        self._ready: list[tuple[int, dict[str, Any]]] = []
        # the stepping thread's: calls and normal-path runs not started; its results
        # (futures of the runs being written, rows) go through _done to the polling thread
        self._calls: deque[list[tuple[int, Job]]] = deque()
        self._alone: list[tuple[int, Job]] = []
        self._lock = threading.Lock()
        self._done: list[tuple[Any, int, Job, float]] = []  # (future or row, index, job, wall)
        self._writing: dict[Any, tuple[int, Job, float]] = {}  # future -> (index, job, wall)
        self._running: list[int] = []  # the indices of the call being stepped
        self._aborted = False
        self._stepper: threading.Thread | None = None
        self._error: BaseException | None = None
        self._pool: Any = None
        if self.threads > 1:  # the writers' forkserver imports while the first call steps
            from avic.batch.executors import start_forkserver, worker_preload

            start_forkserver(worker_preload((), plots))

    def submit(self, index: int, job: Job) -> None:
        self._queue.append((index, job))

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]:
        if self._queue:
            self._plan()
            if self.threads > 1:
                self._stepper = threading.Thread(target=self._step_all, daemon=True,
                                                 name="lockstep")  # fmt: skip
                self._stepper.start()
            else:
                self._step_all()
        self._take()
        stepping = self._stepper is not None and self._stepper.is_alive()
        if self._writing:
            self._collect(0.0 if self._ready else timeout)
        elif stepping and not self._ready:
            self._stepper.join(timeout)  # type: ignore[union-attr]  # stepping: not None
        self._take()
        if self._error is not None:  # the stepping thread's own failure: the driver's
            err, self._error = self._error, None
            raise err
        out, self._ready = self._ready, []
        return out

    def _plan(self) -> None:
        from avic.envs.arm.lockstep import refusal

        jobs = list(self._queue)
        self._queue.clear()
        together: list[tuple[int, Job]] = []
        alone: list[tuple[int, Job, str]] = []
        for i, job in jobs:
            why = refusal(job.scenario)
            if why:
                alone.append((i, job, why))
            else:
                together.append((i, job))
        with self._lock:
            if together:
                self._calls.extend(split(together) if self.threads > 1 else [together])
            if alone:
                reasons = sorted({why for _, _, why in alone})
                print(f"compare: lockstep: {len(alone)} run{'s' * (len(alone) != 1)} on the "
                      f"normal path ({'; '.join(reasons)})", file=sys.stderr)  # fmt: skip
                self._alone += [(i, job) for i, job, _ in alone]

    def _step_all(self) -> None:
        """The lockstep calls in turn, then the normal-path runs (on the stepping thread)."""
        try:
            while True:
                with self._lock:
                    call = self._calls.popleft() if self._calls else None
                    self._running = [] if call is None else [i for i, _ in call]
                if call is None:
                    break
                self._lockstep(call)
                with self._lock:
                    self._running = []
            with self._lock:
                alone, self._alone = self._alone, []
            for i, job in alone:
                self._put(self._run_alone(job), i, job, 0.0)
        except BaseException as e:  # reported by the next poll
            self._error = e

    def _put(self, res: Any, i: int, job: Job, wall: float) -> None:
        with self._lock:
            self._done.append((res, i, job, wall))

    def _take(self) -> None:
        """What the stepping thread finished: rows to return, futures to wait for."""
        with self._lock:
            done, self._done = self._done, []
        for res, i, job, wall in done:
            if isinstance(res, dict):
                self._ready.append((i, res))
            else:
                self._writing[res] = (i, job, wall)

    def _run_alone(self, job: Job) -> Any:
        pool = self._writer_pool(2)
        if pool is not None:
            from avic.batch.executors import _pool_job

            with contextlib.suppress(Exception):  # a broken pool: this process runs it
                return pool.submit(_pool_job, job, self.out_root, self.plots)
        return run_job(job, self.out_root, self.plots)

    def _lockstep(self, jobs: list[tuple[int, Job]]) -> None:
        from avic.envs.arm.lockstep import scene_key, simulate_lockstep

        scns = [job.scenario for _, job in jobs]
        t0 = time.perf_counter()
        try:
            traces = simulate_lockstep(scns, nthread=self.threads)
        except Exception as e:  # one run the engine cannot start: every run on its own
            print(f"compare: lockstep: {type(e).__name__}: {' '.join(str(e).split())}; the "
                  f"{len(jobs)} runs go the normal path", file=sys.stderr)  # fmt: skip
            with self._lock:
                self._alone += jobs
            return
        if self._aborted:
            return
        wall = (time.perf_counter() - t0) / len(jobs)
        n_scenes = len({scene_key(s) for s in scns})
        print(f"compare: lockstep: {len(jobs)} run{'s' * (len(jobs) != 1)} in {n_scenes} "
              f"scene{'s' * (n_scenes != 1)} stepped together", file=sys.stderr)  # fmt: skip
        pool = self._writer_pool(len(jobs))
        for (i, job), tr in zip(jobs, traces, strict=True):
            res: Any = None
            if pool is not None:
                with contextlib.suppress(Exception):  # a broken pool: this process writes
                    res = pool.submit(_pool_write, job, tr, wall, self.out_root, self.plots)
            if res is None:
                res = write_result(job, tr, wall, self.out_root, self.plots)
            self._put(res, i, job, wall)

    def _writer_pool(self, n_runs: int) -> Any:
        """The worker processes that write the runs (``-j`` >= 2), made at the first use."""
        if self.threads < 2 or (self._pool is None and n_runs < 2):
            return None
        if self._pool is None:
            from avic.batch.executors import process_pool, worker_preload

            # the forkserver started by __init__ (or the compare) with what writers need
            self._pool = process_pool(self.threads, worker_preload((), self.plots))
        return self._pool

    def _collect(self, timeout: float) -> None:
        """The rows of the runs written, waiting up to ``timeout`` s for the first."""
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(list(self._writing), timeout=timeout, return_when=FIRST_COMPLETED)
        for fut in done:
            i, job, wall = self._writing.pop(fut)
            if fut.cancelled():
                continue
            try:
                self._ready.append((i, fut.result()))
            except Exception as e:  # the worker died (BrokenProcessPool)
                self._ready.append((i, failed_row(job, e, wall)))

    def in_flight(self) -> list[int]:
        with self._lock:
            pending = (self._running + [i for c in self._calls for i, _ in c]
                       + [i for i, _ in self._alone] + [i for _, i, _, _ in self._done])  # fmt: skip
        return ([i for i, _ in self._queue] + pending
                + [i for i, _, _ in self._writing.values()] + [i for i, _ in self._ready])  # fmt: skip

    def cancel_pending(self) -> None:
        """The lockstep calls and normal-path runs not started are dropped (the running
        call and the runs being written finish)."""
        with self._lock:
            self._calls.clear()
            self._alone = []

    def abort(self) -> None:
        self._aborted = True  # a running call writes nothing
        self._queue.clear()
        self.cancel_pending()
        for fut in self._writing:
            fut.cancel()
        self._writing.clear()
        if self._pool is not None:
            from avic.batch.executors import terminate_pool

            terminate_pool(self._pool)
            self._pool = None

    def close(self) -> None:
        if self._stepper is not None:
            self._stepper.join()
            self._take()
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
