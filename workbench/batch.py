"""Batch comparison of controllers: suites of runs on a local process pool or a Ray cluster.

A *suite* is scenarios × levels × controllers × seeds. It expands into :class:`Job` s (one
resolved scenario each, keyed by :meth:`Scenario.key`), which :func:`run_suite` runs on an
executor and collects into ``results.csv``, ``summary.md`` and overlay plots (docs/batch.md)::

    from pathlib import Path
    from avic.batch import make_jobs, paper_suite, run_suite

    result = run_suite(make_jobs(paper_suite()), Path("results/compare"), workers=2)

Every executor calls the same :func:`run_job` (in-process for ``workers=1``), which writes the
run's files into ``OUT/runs/<scenario>__<controller>__<level>__s<seed>__<key>/`` and returns
a flat row. A run whose ``metrics.json`` exists is complete (runner.write_run writes it last),
which is what ``resume`` relies on. Ctrl-C stops submitting and lets the running jobs finish
(a second Ctrl-C aborts them); every file is written atomically.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import functools
import io
import json
import math
import os
import re
import signal
import sys
import threading
import time
import tomllib
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any, Protocol

from avic import __version__
from avic.core.errors import AvicError, ConfigError, OutputError, ScenarioError
from avic.core.io import write_text

if TYPE_CHECKING:  # the heavy modules are imported where they are used: `avic --help` stays fast
    from avic import paper
    from avic.reproduce import CellResult
    from avic.scenario import Scenario

# what the forkserver imports once for every pool worker
WORKER_PRELOAD = ["avic.batch", "avic.runner", "avic.reproduce", "avic.envs.oned"]

PAPER_SUITE = "paper"
BUILTIN_SUITES = (PAPER_SUITE,)
SUITE_KEYS = ("name", "scenarios", "controllers", "levels", "seeds", "paper_ntd")
STATUSES = ("ok", "stopped", "failed")
RESULTS_CSV = "results.csv"
SUMMARY_MD = "summary.md"
ID_COLUMNS = ("scenario", "controller", "level", "seed", "status", "error", "stop_reason")
TAIL_COLUMNS = ("samples", "wall_s", "key", "run_dir")
TABLE_EVERY_JOB_MAX = 20  # beyond this many rows the table is rewritten at most once a second


# ----------------------------------------------------------------------------------------
# suites and jobs


@dataclass(frozen=True)
class Suite:
    """Scenarios × levels × controllers × seeds.

    Attributes:
        name: shown in the summary.
        scenarios: resolved scenarios, in order.
        controllers: controller kinds; empty: each scenario's own controller.
        levels: ``"1d"``/``"arm"``; empty: each scenario's own level.
        seeds: seeds; empty: each scenario's own seed.
        paper_ntd: run the baselines without the NTD as the paper's tables do
            (``avic.paper.TABLE_NTD``), so the numbers equal ``avic reproduce``'s.
        source: where the suite came from (``"paper"`` or the file), for messages.
    """

    name: str
    scenarios: tuple[Scenario, ...]
    controllers: tuple[str, ...] = ()
    levels: tuple[str, ...] = ()
    seeds: tuple[int, ...] = ()
    paper_ntd: bool = False
    source: str = ""

    def override(
        self,
        *,
        controllers: Sequence[str] | None = None,
        level: str | None = None,
        seeds: Sequence[int] | None = None,
    ) -> Suite:
        """The suite with the command line's ``--controllers``, ``--level``, ``--seeds``."""
        out = self
        if controllers is not None:
            out = dataclasses.replace(out, controllers=tuple(check_controllers(controllers)))
        if level is not None:
            out = dataclasses.replace(out, levels=(check_level(level),))
        if seeds is not None:
            out = dataclasses.replace(out, seeds=tuple(check_seeds(seeds)))
        return out

    def jobs(self) -> list[Job]:
        """The suite's jobs in order (see :func:`make_jobs`)."""
        return make_jobs(self)


@dataclass(frozen=True)
class Job:
    """One run of a suite: a resolved scenario and its key (hash of it and the version)."""

    scenario: Scenario
    key: str

    @classmethod
    def of(cls, scenario: Scenario) -> Job:
        """The job of a resolved scenario."""
        return cls(scenario=scenario, key=scenario.key())

    @property
    def dirname(self) -> str:
        """``<scenario>__<controller>__<level>__s<seed>__<key>`` (safe for any file system)."""
        s = self.scenario
        return f"{_safe(s.name)}__{s.controller.KIND}__{s.level}__s{s.seed}__{self.key}"

    @property
    def label(self) -> str:
        """``scenario · controller · level · seed`` for messages."""
        s = self.scenario
        return f"{s.name} · {s.controller.KIND} · {s.level} · seed {s.seed}"


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip(".") or "scenario"


def check_controllers(names: Sequence[str]) -> list[str]:
    """Controller kinds, validated against ``CONFIG_KINDS``."""
    from avic.controllers import CONFIG_KINDS

    names = [n.strip() for n in names if n.strip()]
    unknown = [n for n in names if n not in CONFIG_KINDS]
    if unknown:
        raise ConfigError(
            f"unknown {', '.join(repr(n) for n in unknown)}; allowed {', '.join(CONFIG_KINDS)}",
            field="controllers",
        )
    if not names:
        raise ConfigError("needs at least one controller", field="controllers")
    return names


def check_level(level: str) -> str:
    """A level name."""
    from avic.scenario import LEVELS

    if level not in LEVELS:
        raise ConfigError(f"got {level!r}; allowed {', '.join(LEVELS)}", field="level")
    return level


def check_seeds(seeds: Sequence[Any]) -> list[int]:
    """Seeds: integers in [0, 2**63 - 1]."""
    out = []
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= 2**63 - 1:
            raise ConfigError(f"expected integers in [0, 2**63 - 1], got {s!r}", field="seeds")
        out.append(s)
    if not out:
        raise ConfigError("needs at least one seed", field="seeds")
    return out


def paper_suite() -> Suite:
    """Every case of Tables 2-7 (constant and sinusoidal force) × the four table controllers
    on the 1-D level, the baselines without the NTD as in the paper (= ``avic reproduce``)."""
    from avic import paper
    from avic.scenario import builtin_scenarios

    scns = tuple(s for name, s in builtin_scenarios().items() if name in paper_case_names())
    return Suite(
        name=PAPER_SUITE,
        scenarios=scns,
        controllers=paper.TABLE_CONTROLLERS,
        levels=("1d",),
        paper_ntd=True,
        source=PAPER_SUITE,
    )


def paper_case_names() -> dict[str, tuple[paper.TableCase, str]]:
    """Built-in scenario name -> (table case, ``"constant"``/``"sinusoidal"``)."""
    from avic import paper

    out = {}
    for case in paper.table_cases():
        kind = "constant" if case.force_kind == "constant" else "sine"
        out[f"{case.name.replace('_', '-')}-{kind}"] = (case, case.force_kind)
    return out


def load_suite(path: str | Path) -> Suite:
    """Read a suite TOML file; errors name the file and the key.

    Keys: ``scenarios`` (built-in names or scenario TOML paths, relative to the suite file's
    folder), optional ``controllers``, ``levels``, ``seeds``, ``name``, ``paper_ntd``.
    """
    p = Path(path)
    if not p.exists():
        raise ScenarioError(
            f"{p}: no such suite file; built-in suites: {', '.join(BUILTIN_SUITES)}"
        )
    if p.is_dir():
        raise ScenarioError(f"{p}: is a folder, not a suite file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{p}: cannot read it ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{p}: not valid TOML ({e})") from None
    return suite_from_mapping(data, source=str(p), base=p.parent, default_name=p.stem)


def suite_from_mapping(
    data: Mapping[str, Any], *, source: str, base: Path, default_name: str = "suite"
) -> Suite:
    """Validate a parsed suite document; relative scenario paths are taken from ``base``."""
    for k in data:
        if k not in SUITE_KEYS:
            raise ScenarioError(f"{source}: unknown key {k!r}; allowed {', '.join(SUITE_KEYS)}")
    if "scenarios" not in data:
        raise ScenarioError(f"{source}: scenarios: missing (a list of scenario names or files)")

    def strings(key: str) -> list[str]:
        v = data[key]
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ScenarioError(f"{source}: {key}: expected a list of strings, got {v!r}")
        if not v:
            raise ScenarioError(f"{source}: {key}: must not be empty")
        return v

    try:
        name = data.get("name", default_name)
        if not isinstance(name, str) or not name:
            raise ConfigError(f"expected a non-empty string, got {name!r}", field="name")
        paper_ntd = data.get("paper_ntd", False)
        if not isinstance(paper_ntd, bool):
            raise ConfigError(f"expected true or false, got {paper_ntd!r}", field="paper_ntd")
        controllers = (
            tuple(check_controllers(strings("controllers"))) if "controllers" in data else ()
        )
        levels = tuple(check_level(x) for x in strings("levels")) if "levels" in data else ()
        seeds: tuple[int, ...] = ()
        if "seeds" in data:
            if not isinstance(data["seeds"], list):
                raise ConfigError(
                    f"expected a list of integers, got {data['seeds']!r}", field="seeds"
                )
            seeds = tuple(check_seeds(data["seeds"]))
    except ConfigError as e:
        raise ScenarioError(f"{source}: {e}") from None
    from avic.scenario import all_scenarios

    builtins = all_scenarios()
    scns = [
        _resolve_entry(entry, i, source, base, builtins)
        for i, entry in enumerate(strings("scenarios"))
    ]
    return Suite(
        name=name,
        scenarios=_unique(scns, source),
        controllers=controllers,
        levels=levels,
        seeds=seeds,
        paper_ntd=paper_ntd,
        source=source,
    )


def _resolve_entry(
    entry: str, i: int, source: str, base: Path, builtins: Mapping[str, Scenario]
) -> Scenario:
    if entry in builtins:
        return builtins[entry]
    p = Path(entry)
    p = p if p.is_absolute() else base / p
    if p.suffix != ".toml" and not p.exists():
        raise ScenarioError(
            f"{source}: scenarios[{i}]: {entry!r} is neither a built-in scenario nor a file "
            f"(paths are relative to the suite file's folder); built-in: {', '.join(builtins)}"
        )
    from avic.scenario import load

    try:
        return load(p)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: scenarios[{i}]: {e}") from None


def _unique(scns: list[Scenario], source: str) -> tuple[Scenario, ...]:
    by_name: dict[str, Scenario] = {}
    for s in scns:
        if s.name in by_name and by_name[s.name] != s:
            raise ScenarioError(
                f"{source}: two different scenarios are named {s.name!r}; give each its own "
                "`name` (tables, plots and run folders are labelled by it)"
            )
        by_name.setdefault(s.name, s)
    return tuple(by_name.values())


def resolve_suite(source: str) -> Suite:
    """A built-in suite by name (``paper``) or a suite TOML file by path."""
    if source == PAPER_SUITE:
        return paper_suite()
    p = Path(source)
    if p.suffix != ".toml" and not p.exists():
        raise ScenarioError(
            f"--suite {source!r}: neither a built-in suite nor a file; built-in suites: "
            f"{', '.join(BUILTIN_SUITES)}"
        )
    return load_suite(p)


def job_scenario(
    scn: Scenario, *, level: str | None, controller: str | None, seed: int | None,
    paper_ntd: bool = False,
) -> Scenario:  # fmt: skip
    """A scenario with a level, controller and seed applied (None: keep the scenario's).

    A controller of the scenario's own kind keeps the scenario's config (its gains); another
    kind gets that kind's defaults with the scenario's T, dt and NTD (``with_controller``).
    With ``paper_ntd`` the kinds in ``avic.paper.TABLE_NTD`` get their NTD switched as there.
    """
    from avic import paper

    if level is not None:
        scn = scn.with_level(level)
    if controller is not None and controller != scn.controller.KIND:
        scn = scn.with_controller(controller)
    kind = scn.controller.KIND
    if paper_ntd and kind in paper.TABLE_NTD:
        ctl = scn.controller
        scn = scn.replace(
            controller=ctl.replace(ntd=ctl.ntd.replace(enabled=paper.TABLE_NTD[kind]))
        )
    if seed is not None:
        scn = scn.replace(seed=seed)
    return scn


def make_jobs(suite: Suite) -> list[Job]:
    """Scenarios (outer) × levels × controllers × seeds (inner), duplicates dropped."""
    jobs: list[Job] = []
    seen: set[str] = set()
    levels: Sequence[str | None] = suite.levels or (None,)
    controllers: Sequence[str | None] = suite.controllers or (None,)
    seeds: Sequence[int | None] = suite.seeds or (None,)
    for scn in suite.scenarios:
        for level in levels:
            for ctl in controllers:
                for seed in seeds:
                    try:
                        s = job_scenario(scn, level=level, controller=ctl, seed=seed,
                                         paper_ntd=suite.paper_ntd)  # fmt: skip
                    except ConfigError as e:
                        raise ScenarioError(
                            f"{suite.source or suite.name}: {scn.name}: {e}"
                        ) from None
                    job = Job.of(s)
                    if job.key not in seen:
                        seen.add(job.key)
                        jobs.append(job)
    return jobs


# ----------------------------------------------------------------------------------------
# one job


def run_dir_of(job: Job, out_root: Path) -> Path:
    """Where a job's files go."""
    return out_root / "runs" / job.dirname


def run_job(job: Job, out_root: Path, plots: bool = False) -> dict[str, Any]:
    """Run a job, write its files (``runner.write_run``) and return its results row.

    Never raises for a failing run: an exception becomes a row with status ``failed`` and
    ``error`` = ``"Type: message"`` (one line). ``plots`` adds the per-run PNGs.
    """
    from avic import runner

    run_dir = run_dir_of(job, out_root)
    t0 = time.perf_counter()
    try:
        res = runner.run(job.scenario)
        runner.write_run(res, run_dir, plots=plots)
        return row_from_record(runner.metrics_record(res), _rel(run_dir, out_root))
    except Exception as e:
        return failed_row(job, e, time.perf_counter() - t0)


def _rel(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


def failed_row(job: Job, err: BaseException, wall: float = math.nan) -> dict[str, Any]:
    """The row of a job that raised ``err``."""
    s = job.scenario
    msg = " ".join(f"{type(err).__name__}: {err}".split())
    return {"scenario": s.name, "controller": s.controller.KIND, "level": s.level,
            "seed": s.seed, "status": "failed", "error": msg, "stop_reason": "",
            "samples": 0, "wall_s": wall, "key": job.key, "run_dir": ""}  # fmt: skip


def row_from_record(rec: Mapping[str, Any], run_dir: str) -> dict[str, Any]:
    """A results row from a ``metrics.json`` record (fresh or read back: the same row)."""
    row: dict[str, Any] = {
        "scenario": rec["scenario"],
        "controller": rec["controller"],
        "level": rec["level"],
        "seed": rec["seed"],
        "status": rec["status"],
        "error": "",
        "stop_reason": rec.get("stop_reason") or "",
    }
    for prefix in ("true", "meas"):
        for k, v in rec[f"metrics_{prefix}"].items():
            row[f"{prefix}_{k}"] = math.nan if v is None else float(v)
    row.update(samples=rec["samples"], wall_s=rec["wall_s"], key=rec["key"], run_dir=run_dir)
    return row


def finished_row(job: Job, out_root: Path) -> dict[str, Any] | None:
    """The row of a job whose complete run is on disk (same key and version), else None."""
    run_dir = run_dir_of(job, out_root)
    try:
        rec = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("key") != job.key or rec.get("version") != __version__:
        return None
    if not (run_dir / "trace.parquet").exists():
        return None
    try:
        return row_from_record(rec, _rel(run_dir, out_root))
    except (KeyError, TypeError, ValueError, AttributeError):
        return None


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


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)
    _one_blas_thread()


def _one_blas_thread() -> Any:
    """Limit BLAS/OpenMP pools to one thread in this process (a run is a scalar loop: with a
    BLAS pool per worker the processes spin against each other, 1.6× slower on 2 cores)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


def _pool_job(job: Job, out_root: Path, plots: bool) -> dict[str, Any]:
    global _IN_JOB
    _IN_JOB = True
    try:
        return run_job(job, out_root, plots)
    except _Terminated:
        os._exit(128 + signal.SIGTERM)
    finally:
        _IN_JOB = False


class LocalPool:
    """``concurrent.futures.ProcessPoolExecutor`` with ``workers`` processes (forkserver:
    safe when the parent has threads; ``avic.batch`` is preloaded once)."""

    def __init__(self, workers: int, out_root: Path, plots: bool) -> None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(WORKER_PRELOAD)
        self.capacity = workers + 1  # one queued: no worker waits while the parent writes
        self.out_root, self.plots = out_root, plots
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                         initializer=_worker_init)  # fmt: skip
        self._futures: dict[Any, int] = {}
        self._jobs: dict[int, Job] = {}

    def submit(self, index: int, job: Job) -> None:
        self._jobs[index] = job
        try:
            fut = self._pool.submit(_pool_job, job, self.out_root, self.plots)
        except Exception as e:  # a broken pool: the job fails, the others too
            from concurrent.futures import Future

            fut = Future()
            fut.set_exception(e)
        self._futures[fut] = index

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]:
        from concurrent.futures import FIRST_COMPLETED, wait

        if not self._futures:
            return []
        done, _ = wait(list(self._futures), timeout=timeout, return_when=FIRST_COMPLETED)
        out = []
        for fut in done:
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

    def abort(self) -> None:
        procs = list(getattr(self._pool, "_processes", {}).values())
        for fut in self._futures:
            fut.cancel()
        for p in procs:
            with contextlib.suppress(Exception):
                p.terminate()
        for p in procs:
            with contextlib.suppress(Exception):
                p.join(timeout=10)
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._futures.clear()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayExecutor:
    """One Ray task per job on a local instance (``address=None``) or a cluster.

    Connects with ``ray.init`` unless Ray is already initialised in this process (then it
    uses that instance and leaves it running). On a cluster the output folder must be on a
    file system every node sees under the same path.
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
        self._task = ray.remote(num_cpus=1, max_retries=0)(run_job)
        self._refs: dict[Any, int] = {}
        self._jobs: dict[int, Job] = {}

    def submit(self, index: int, job: Job) -> None:
        self._jobs[index] = job
        self._refs[self._task.remote(job, self.out_root, self.plots)] = index

    def poll(self, timeout: float) -> list[tuple[int, dict[str, Any]]]:
        if not self._refs:
            return []
        ready, _ = self._ray.wait(list(self._refs), num_returns=len(self._refs),
                                  timeout=timeout, fetch_local=True)  # fmt: skip
        if not ready:
            return []
        out = []
        for ref in ready:
            index = self._refs.pop(ref)
            job = self._jobs.pop(index)
            try:
                out.append((index, self._ray.get(ref)))
            except Exception as e:  # a worker crashed or the task was cancelled
                out.append((index, failed_row(job, e)))
        return out

    def in_flight(self) -> list[int]:
        return list(self._refs.values())

    def cancel_pending(self) -> None:
        pass  # Ray cannot tell queued from running tasks: the submitted ones finish

    def abort(self) -> None:
        for ref in self._refs:
            with contextlib.suppress(Exception):
                self._ray.cancel(ref, force=False)  # KeyboardInterrupt in the task
        with contextlib.suppress(Exception):
            self._ray.wait(list(self._refs), num_returns=len(self._refs), timeout=10)
        self._refs.clear()

    def close(self) -> None:
        if self._owner:
            self._ray.shutdown()


def available_cpus() -> int:
    """CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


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
        write_text(out / SUMMARY_MD, summary_markdown(done, suite_name=suite_name,
                                                      plots=result.plots, out=out,
                                                      wall=result.wall))  # fmt: skip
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


# ----------------------------------------------------------------------------------------
# results table


@functools.cache
def _metric_fields() -> tuple[list[str], list[str]]:
    from avic import metrics as M

    run = [f.name for f in dataclasses.fields(M.Metrics) if f.name != "segments"]
    return run, [f.name for f in dataclasses.fields(M.SegmentMetrics)]


def _metric_order(name: str) -> tuple[int, int, int, str]:
    run_fields, seg_fields = _metric_fields()
    prefix, _, rest = name.partition("_")
    p = ("true", "meas").index(prefix)
    m = re.fullmatch(r"seg(\d+)_(.+)", rest)
    if m:
        f = m.group(2)
        return p, 1 + int(m.group(1)), seg_fields.index(f) if f in seg_fields else 99, f
    return p, 0, run_fields.index(rest) if rest in run_fields else 99, rest


def table_columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Identity, status, every metric (true_ then meas_, run then per segment), tail."""
    fixed = set(ID_COLUMNS) | set(TAIL_COLUMNS)
    metrics = {k for r in rows for k in r if k not in fixed}
    return [*ID_COLUMNS, *sorted(metrics, key=_metric_order), *TAIL_COLUMNS]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def results_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The rows as CSV text (NaN and missing cells empty; floats at full precision)."""
    cols = table_columns(rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue()


def write_results_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """Write the table atomically."""
    write_text(path, results_csv(rows))


def read_results_csv(path: Path) -> list[dict[str, str]]:
    """The table as string cells."""
    with open(path, encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


# ----------------------------------------------------------------------------------------
# summary


def _mean(rows: Sequence[Mapping[str, Any]], key: str) -> float:
    vals = [float(r[key]) for r in rows if isinstance(r.get(key), (int, float))]
    vals = [v for v in vals if not math.isnan(v)]
    return sum(vals) / len(vals) if vals else math.nan


def _groups(
    rows: Sequence[Mapping[str, Any]],
) -> dict[tuple[str, str, str], list[Mapping[str, Any]]]:
    g: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        g.setdefault((r["scenario"], r["level"], r["controller"]), []).append(r)
    return g


def _status_text(group: Sequence[Mapping[str, Any]]) -> str:
    """ "" when every run is ok; else "failed"/"stopped" (or counts)."""
    counts = {s: sum(r["status"] == s for r in group) for s in STATUSES}
    if counts["ok"] == len(group):
        return ""
    if counts["failed"] == len(group):
        return "failed"
    return ", ".join(f"{n} {s}" for s, n in counts.items() if n)


def paper_cells(rows: Sequence[Mapping[str, Any]], level: str) -> tuple[list[CellResult], dict]:
    """Table cells (means over seeds) of the rows of paper scenarios on ``level``, and the
    status notes for :func:`paper_tables_markdown`."""
    from avic import paper
    from avic.reproduce import CellResult

    cases = paper_case_names()
    cells: list[CellResult] = []
    notes: dict[tuple[str, str, str], str] = {}
    for (scn, lvl, ctl), group in _groups(rows).items():
        if lvl != level or scn not in cases:
            continue
        case, force_kind = cases[scn]
        ok = [r for r in group if r["status"] != "failed"]
        st = _status_text(group)
        if len(ok) > 1:
            st = ", ".join(x for x in (st, f"mean of {len(ok)}") if x)
        if st:
            notes[(case.name, force_kind, ctl)] = st
        for row, key in case.cells:
            cells.append(
                CellResult(case.table, case.name, case.label, row, force_kind, ctl,
                           _mean(ok, f"true_{key}"), paper.paper_value(case, row, ctl),
                           _mean(ok, "true_settling_time"), _mean(ok, "true_ss_error"))
            )  # fmt: skip
    return cells, notes


GENERIC = (("true_overshoot", "overshoot [N]", 2), ("true_settling_time", "settling [s]", 2),
           ("true_ss_error", "ss error [N]", 3), ("true_rmse", "RMSE [N]", 3),
           ("true_peak_force", "peak force [N]", 2),
           ("meas_overshoot", "overshoot, measured [N]", 2))  # fmt: skip


def generic_table_markdown(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """One line per scenario × level × controller: the main metrics on the true force (means
    over seeds), and the overshoot of the measured force."""
    from avic.reproduce import fmt_number as _fmt

    head = (
        "| scenario | level | controller | runs | status | "
        + " | ".join(h for _, h, _ in GENERIC)
        + " |"
    )
    out = [head, "|" + "---|" * (5 + len(GENERIC))]
    for (scn, lvl, ctl), group in _groups(rows).items():
        ok = [r for r in group if r["status"] != "failed"]
        vals = " | ".join(_fmt(_mean(ok, k), nd) if ok else "—" for k, _, nd in GENERIC)
        out.append(
            f"| {scn} | {lvl} | {ctl} | {len(group)} | {_status_text(group) or 'ok'} | {vals} |"
        )
    return [*out, ""]


def summary_markdown(
    rows: Sequence[Mapping[str, Any]],
    *,
    suite_name: str = "",
    plots: Sequence[Path] = (),
    out: Path | None = None,
    wall: float = math.nan,
) -> str:
    """``summary.md``: the paper's Tables 2-7 for paper scenarios (per level), a generic table
    for the others, failed runs, plots."""
    n = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    title = f"# Controller comparison{f': suite {suite_name}' if suite_name else ''}"
    lines = [
        title,
        "",
        f"Generated by `avic compare` ({__version__}): {len(rows)} runs, "
        + ", ".join(f"{v} {k}" for k, v in n.items())
        + (f", {wall:.1f} s" if not math.isnan(wall) else "")
        + ". Every number is on the true contact force; the full table is `results.csv`.",
        "",
    ]
    cases = paper_case_names()
    paper_rows = [r for r in rows if r["scenario"] in cases]
    other = [r for r in rows if r["scenario"] not in cases]
    levels = list(dict.fromkeys(r["level"] for r in paper_rows))
    if paper_rows:
        lines += [
            "Tables 2-7 of the paper: each cell shows **ours** beside the paper's number. "
            "Overshoot is max(f_e − f_d) against the raw desired force after first contact; for "
            "the change scenarios it is taken on the segment after each switch "
            "(docs/metrics.md). Where ours differs from the paper's by more than 20 % the last "
            "column says why we think so (as in `avic reproduce`'s report).",
            "",
        ]
        controllers = list(dict.fromkeys(r["controller"] for r in paper_rows))
        for level in levels:
            cells, notes = paper_cells(paper_rows, level)
            suffix = f" ({level})" if len(levels) > 1 or level != "1d" else ""
            from avic.reproduce import paper_tables_markdown

            lines += paper_tables_markdown(cells, controllers, heading_suffix=suffix, notes=notes)
    if other:
        lines += ["## Other scenarios", "", *generic_table_markdown(other)]
    failed = [r for r in rows if r["status"] == "failed"]
    if failed:
        lines += ["## Failed runs", ""]
        lines += [f"- {r['scenario']} · {r['controller']} · {r['level']} · seed {r['seed']}: "
                  f"{r['error']}" for r in failed]  # fmt: skip
        lines.append("")
    if plots:
        lines += ["## Plots", ""]
        for p in plots:
            rel = p.relative_to(out).as_posix() if out is not None else p.as_posix()
            lines.append(f"- [{p.stem}]({rel})")
        lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------
# plots


def _trace_from_file(path: Path) -> Any:
    from avic import runner
    from avic.core.trace import CORE_COLUMNS, Trace

    cols = runner.read_trace_columns(path)
    return Trace(**{k: cols[k] for k in CORE_COLUMNS})


def write_overlay_plots(rows: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    """``plots/<scenario>.png`` (``<scenario>__<level>.png`` when a scenario runs on several
    levels): true force against time, every controller, the first seed. Traces are read
    back from the runs' files one scenario at a time."""
    from avic.plots import FIGURE_OF, plot_force_overlay

    cases = paper_case_names()
    groups: dict[tuple[str, str], dict[str, Mapping[str, Any]]] = {}
    for r in rows:
        if r["status"] != "failed" and r.get("run_dir"):
            groups.setdefault((r["scenario"], r["level"]), {}).setdefault(r["controller"], r)
    levels_of: dict[str, set[str]] = {}
    for scn, lvl in groups:
        levels_of.setdefault(scn, set()).add(lvl)
    paths = []
    for (scn, lvl), by_ctl in groups.items():
        traces = {
            ctl: _trace_from_file(out / r["run_dir"] / "trace.parquet") for ctl, r in by_ctl.items()
        }
        if scn in cases and lvl == "1d":
            case, force_kind = cases[scn]
            sub = "a" if force_kind == "constant" else "b"
            title = (f"Figure {FIGURE_OF.get(case.name, 0)}({sub}): {case.name.replace('_', ' ')}, "
                     f"{force_kind} force (1-D)")  # fmt: skip
        else:
            title = f"{scn} ({lvl}): true contact force"
        seeds = {r["seed"] for r in by_ctl.values()}
        if len(seeds) > 1:
            title += " (first seed)"
        name = _safe(scn) + (f"__{lvl}" if len(levels_of[scn]) > 1 else "")
        paths.append(plot_force_overlay(traces, title, out / "plots" / f"{name}.png"))
        del traces
    return paths


# ----------------------------------------------------------------------------------------
# command line


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``compare`` subcommand to an ``add_subparsers()`` object."""
    from avic.helptext import examples_epilog as _examples

    p = subparsers.add_parser(
        "compare",
        help="run a suite of scenarios × controllers (× levels × seeds) in parallel; tables and plots",
        description=cmd_compare.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=_examples(
            "avic compare                         # the paper suite (48 1-D runs) -> results/compare/",
            "avic compare --suite examples/suite-small.toml -j 2",
            "avic compare --controllers aic,pid_p_anfis_avic --seeds 0,1",
            "avic compare --resume                # after Ctrl-C: runs only what is missing",
            "avic compare --executor ray          # a local Ray instance",
            "avic compare --address ray://head:10001 --out /shared/cmp   # a Ray cluster",
        ),
    )
    p.add_argument("--suite", default=PAPER_SUITE, metavar="paper|FILE",
                   help="built-in suite 'paper' (default) or a suite TOML file")  # fmt: skip
    p.add_argument("--controllers", default=None, metavar="A,B,...",
                   help="controller kinds for every scenario (aic, avic, impedance, pid_p_avic, "
                        "pid_p_anfis_avic; `avic list`)")  # fmt: skip
    p.add_argument("--level", default=None, metavar="1d|arm", help="run every job on this level")
    p.add_argument("--seeds", default=None, metavar="0,1,...", help="seeds for every scenario")
    p.add_argument("-j", "--jobs", type=int, default=None, metavar="N",
                   help=f"worker processes (default: every CPU, {available_cpus()} here); "
                        "1 runs in this process")  # fmt: skip
    p.add_argument("--executor", default=None, choices=("local", "ray"),
                   help="local process pool (default) or Ray")  # fmt: skip
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="Ray cluster address (implies --executor ray)")  # fmt: skip
    p.add_argument("--resume", action="store_true",
                   help="skip runs already complete in --out (same scenario and version)")  # fmt: skip
    p.add_argument("--out", default="results/compare", help="output folder")
    p.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True,
                   help="overlay plots per scenario in OUT/plots (default: on)")  # fmt: skip
    p.add_argument("--run-plots", action="store_true",
                   help="also each run's force.png and controller.png (slower)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar or failure lines")
    p.set_defaults(func=cmd_compare)
    return p


def _split(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def cmd_compare(args: argparse.Namespace) -> int:
    """Run a suite of scenarios × controllers (× levels × seeds) on a local process pool or
    Ray, and write OUT/results.csv (one row per run), OUT/summary.md (the paper's Tables 2-7
    where the suite has them) and OUT/plots/<scenario>.png. Ctrl-C stops cleanly; --resume
    continues. Exit status 0, 1 if a run failed, 130 after Ctrl-C."""
    try:
        suite = resolve_suite(args.suite)
        seeds = None
        if args.seeds is not None:
            try:
                seeds = [int(s) for s in _split(args.seeds)]
            except ValueError:
                raise ConfigError(f"expected integers, got {args.seeds!r}", field="seeds") from None
        suite = suite.override(
            controllers=_split(args.controllers) if args.controllers is not None else None,
            level=args.level,
            seeds=seeds,
        )
    except ConfigError as e:
        raise ScenarioError(f"--{e}") from None
    jobs = make_jobs(suite)
    executor = args.executor or ("ray" if args.address else "local")
    if args.address and executor != "ray":
        raise AvicError("--address needs --executor ray")
    if args.jobs is not None and args.jobs < 1:
        raise AvicError(f"-j {args.jobs}: expected a positive number")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {args.out}: exists and is not a folder")
    res = run_suite(jobs, out, workers=args.jobs, executor=executor, address=args.address,
                    resume=args.resume, plots=args.plots, run_plots=args.run_plots,
                    quiet=args.quiet, suite_name=suite.name)  # fmt: skip
    if res.interrupted:
        print(f"compare: interrupted: {len(res.rows)} of {res.total} runs finished "
              f"(in {out / RESULTS_CSV}); run again with --resume to continue", file=sys.stderr)  # fmt: skip
        return 130
    n_plots = len(res.plots)
    plots = f", {n_plots} plot{'s' if n_plots != 1 else ''} in {out / 'plots'}" if n_plots else ""
    print(f"compare: {res.line()} -> {out / RESULTS_CSV}, {out / SUMMARY_MD}{plots}")
    return 1 if res.count("failed") else 0


def main(argv: Sequence[str] | None = None) -> int:
    """``avic compare ARGS`` on its own (errors: one line, status 2; Ctrl-C: 130)."""
    parser = argparse.ArgumentParser(prog="avic")
    sub = parser.add_subparsers(dest="command")
    add_compare_parser(sub)
    args = parser.parse_args(["compare", *(sys.argv[1:] if argv is None else argv)])
    try:
        return cmd_compare(args)
    except AvicError as e:
        print(f"avic compare: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("avic compare: interrupted", file=sys.stderr)
        return 130
