"""The ``lockstep`` executor of ``avic compare``: the arm runs stepped together.

``avic compare --level arm --executor lockstep`` runs every job the lockstep engine accepts
(:func:`avic.envs.arm.lockstep.refusal`: arm runs without faults) through one
:func:`~avic.envs.arm.lockstep.simulate_lockstep` (one physics batch per scene, the tick's
arithmetic over all runs; docs/lockstep.md), in this process, and every other job on the
normal in-process path (:func:`avic.batch.jobs.run_job`), saying so on stderr. Each run's
files and row are those of the normal path (``runner.write_run``, the same record); a run's
``wall_s`` is the lockstep's wall time divided by its number of runs.

``-j N`` gives the physics batches N threads (``mujoco.batch``, the GIL released); the
rest of the tick runs on this thread.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

from avic.batch.jobs import failed_row, row_from_record, run_dir_of, run_job
from avic.batch.suite import Job


class LockstepExecutor:
    """All submitted jobs run at the first poll: the lockstep ones together, the others
    one by one (the driver submits up to ``capacity`` = every job before it polls)."""

    def __init__(self, out_root: Path, plots: bool, n_jobs: int, threads: int = 1) -> None:
        self.out_root, self.plots = out_root, plots
        self.capacity = max(1, n_jobs)
        self.threads = max(1, threads)
        self._queue: deque[tuple[int, Job]] = deque()
        self._ready: list[tuple[int, dict[str, Any]]] = []

    def submit(self, index: int, job: Job) -> None:
        self._queue.append((index, job))

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]:
        if self._ready:
            out, self._ready = self._ready, []
            return out
        if not self._queue:
            return []
        jobs = list(self._queue)
        self._queue.clear()
        return self._run(jobs)

    def _run(self, jobs: list[tuple[int, Job]]) -> list[tuple[int, dict[str, Any]]]:
        from avic.envs.arm.lockstep import refusal

        together: list[tuple[int, Job]] = []
        alone: list[tuple[int, Job, str]] = []
        for i, job in jobs:
            why = refusal(job.scenario)
            if why:
                alone.append((i, job, why))
            else:
                together.append((i, job))
        out: list[tuple[int, dict[str, Any]]] = []
        if together:
            out += self._lockstep(together)
        if alone:
            reasons = sorted({why for _, _, why in alone})
            print(f"compare: lockstep: {len(alone)} run{'s' * (len(alone) != 1)} on the normal "
                  f"path ({'; '.join(reasons)})", file=sys.stderr)  # fmt: skip
            out += [(i, run_job(job, self.out_root, self.plots)) for i, job, _ in alone]
        return out

    def _lockstep(self, jobs: list[tuple[int, Job]]) -> list[tuple[int, dict[str, Any]]]:
        from avic import runner
        from avic.envs.arm.lockstep import scene_key, simulate_lockstep

        scns = [job.scenario for _, job in jobs]
        t0 = time.perf_counter()
        try:
            traces = simulate_lockstep(scns, nthread=self.threads)
        except Exception as e:  # one run the engine cannot start: every run on its own
            print(f"compare: lockstep: {type(e).__name__}: {' '.join(str(e).split())}; the "
                  f"{len(jobs)} runs go the normal path", file=sys.stderr)  # fmt: skip
            return [(i, run_job(job, self.out_root, self.plots)) for i, job in jobs]
        wall = (time.perf_counter() - t0) / len(jobs)
        n_scenes = len({scene_key(s) for s in scns})
        print(f"compare: lockstep: {len(jobs)} run{'s' * (len(jobs) != 1)} in {n_scenes} "
              f"scene{'s' * (n_scenes != 1)} stepped together", file=sys.stderr)  # fmt: skip
        out = []
        for (i, job), tr in zip(jobs, traces, strict=True):
            run_dir = run_dir_of(job, self.out_root)
            try:
                res = runner.result_of(job.scenario, tr, wall)
                runner.write_run(res, run_dir, plots=self.plots)
                rel = run_dir.relative_to(self.out_root).as_posix()
                out.append((i, row_from_record(runner.metrics_record(res), rel)))
            except Exception as e:
                out.append((i, failed_row(job, e, wall)))
        return out

    def in_flight(self) -> list[int]:
        return [i for i, _ in self._queue] + [i for i, _ in self._ready]

    def cancel_pending(self) -> None:
        pass  # the queued jobs run together at the next poll: they are the "running" ones

    def abort(self) -> None:
        self._queue.clear()

    def close(self) -> None:
        pass
