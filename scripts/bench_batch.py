"""Batch figures of avic-sim (issue 15.3 and 15.6): ``avic compare --level arm`` (the paper
suite, 48 arm runs, with its plots) on 1 and 2 local workers, and its memory.

Usage::

    python scripts/bench_batch.py [--quick] [--rounds N] [--before REV,...] [--as-is]
                                   [--only compare|memory|phases|timeline|scaling]

Prints every figure with its target, reached / NOT reached and the load average while it
was measured. ``scripts/benchmark.py`` runs the same :data:`SECTIONS` (its ``TARGETS`` are
added to the benchmark's) and prints them in its table.

Figures:

* ``compare_arm_j1_s``, ``compare_arm_j2_s``: wall time of the whole command (a fresh
  interpreter: start-up, imports, the checks of the suite, the runs, their files, the
  overlay plots, the summary) with ``-j 1`` and ``-j 2``, measured interleaved round by
  round (the order swapped every round);
* ``compare_arm_speedup``: the median of the per-round ratios ``-j 1`` wall over ``-j 2``
  wall. Only meaningful when the machine is otherwise idle (load below 2 on 2 cores): the
  load average is reported beside it. Linux's autogroup scheduling (on here) shares the CPU
  fairly between *sessions*, not processes: under load from other sessions the two workers
  together get the share one process would, and the ratio tends to 1 whatever the code;
* ``compare_arm_cpu_j1_s``, ``compare_arm_cpu_j2_s``: CPU time (user + system) of the
  whole command's process tree (sampled from ``/proc`` every 20 ms): what the work costs, which the load disturbs
  far less than the wall time; their difference is what the pool adds;
* ``compare_arm_speedup_est`` (informational): ``-j 1``'s CPU time over the ``-j 2`` run's
  critical path counted in CPU time (the driver's CPU, all of it taken as serial, plus the
  busiest worker's, or the workers' CPU over the 2 cores when that is more: the plot
  worker runs beside the two job workers): what the ratio would be on an idle machine, an
  estimate for when the load makes the wall ratio meaningless;
* ``compare_arm_mem_mb``: peak memory of the whole process tree of ``avic compare --level
  arm -j 2`` (the driver, the fork server, the workers, the resource tracker): the peak of
  the summed PSS (proportional set size: each page shared by k processes counted 1/k in
  each, so the sum is what the tree occupies), sampled every 20 ms from
  ``/proc/PID/smaps_rollup``;
* ``compare_arm_rss_sum_mb``: the same tree's peak summed RSS, which counts every shared
  page (the libraries, the modules the workers inherit from the fork server) once per
  process: an upper bound, reported beside it;
* ``scaling_arm_*``, ``scaling_python_*`` (``--only scaling``; informational): what this
  machine gives two processes at once: the same warm arm runs (8 per process, every kind
  of the paper suite) in one process alone and in each of two started together, and a
  pure-Python loop that stays in the caches; ``slowdown`` = two at once over alone,
  ``speedup`` = 2 / slowdown, the ceiling of any ``-j 1`` / ``-j 2`` ratio of that work
  before the compare's own start-up and tail;
* ``compare_phase_*`` (``--only phases``; informational): where the time of ``-j 1``
  goes, measured in this process: the checks of the suite (``make_jobs``), the runs, writing
  their files, the overlay plots, per phase in total.

Bytecode: with ``PYTHONDONTWRITEBYTECODE`` set (as in the sessions on this machine) Python
never writes ``__pycache__``, and every measured process would compile avic's modules from
source (0.1 s of the serial start); the measured trees are compiled first, as ``pip
install`` does (:func:`compile_bytecode`; ``--as-is`` measures without).

``--quick`` replaces the paper suite by two 0.5 s arm runs (a smoke run: the figures are
then not comparable to the targets).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

# figure -> (unit, comparison, target); comparison ">=", "<=" or "" (measured only)
TARGETS: dict[str, tuple[str, str, float | None]] = {
    "compare_arm_j1_s": ("s", "", None),
    "compare_arm_j2_s": ("s", "<=", 5.0),
    "compare_arm_speedup": ("×", ">=", 1.8),
    "compare_arm_cpu_j1_s": ("s", "", None),
    "compare_arm_cpu_j2_s": ("s", "", None),
    "compare_arm_speedup_est": ("×", "", None),
    "compare_arm_mem_mb": ("MB", "<=", 600.0),
    "compare_arm_rss_sum_mb": ("MB", "<=", 600.0),
}
PHASE_TARGETS: dict[str, tuple[str, str, float | None]] = {
    f"compare_phase_{k}_s": ("s", "", None)
    for k in ("import", "make_jobs", "runs", "write", "plots", "summary")
}
TARGETS.update(PHASE_TARGETS)
TIMELINE_KEYS = ("wall_s", "start_s", "jobs_cpu_s", "plots_cpu_s", "summary_s", "idle_s",
                 "tail_s")  # fmt: skip
TIMELINE_TARGETS: dict[str, tuple[str, str, float | None]] = {
    f"timeline_j{j}_{k}": ("s", "", None) for j in (1, 2) for k in TIMELINE_KEYS
}
TARGETS.update(TIMELINE_TARGETS)
SCALING_TARGETS: dict[str, tuple[str, str, float | None]] = {
    f"scaling_{w}_{k}": (u, "", None)
    for w in ("arm", "python")
    for k, u in (("slowdown", "×"), ("cpu_slowdown", "×"), ("speedup", "×"))
}
TARGETS.update(SCALING_TARGETS)

SAMPLE_EVERY = 0.02  # [s] sampling period of the process tree


def load_average() -> float:
    """The 1-minute load average."""
    return float(os.getloadavg()[0])


def figure(samples: list[float] | float | None, key: str, note: str = "",
           load: list[float] | None = None) -> dict[str, Any]:  # fmt: skip
    """A figure record (the same fields as ``scripts/benchmark.py``'s ``figure``)."""
    unit, op, target = TARGETS[key]
    vals = [] if samples is None else [float(v) for v in (samples if isinstance(samples, list)
                                                          else [samples])]  # fmt: skip
    med = statistics.median(vals) if vals else None
    reached = None
    if med is not None and target is not None:
        reached = med >= target if op == ">=" else med <= target
    loads = load if load else [load_average()]
    return {"median": med, "min": min(vals) if vals else None,
            "max": max(vals) if vals else None, "samples": vals, "unit": unit,
            "target": target, "op": op, "reached": reached, "note": note,
            "load": [min(loads), max(loads)]}  # fmt: skip


def _figure_of(opts: Any) -> Callable[..., dict[str, Any]]:
    return getattr(opts, "figure", figure) if opts is not None else figure


def avic_cmd(*args: str) -> list[str]:
    """``avic ARGS`` with this interpreter."""
    return [sys.executable, "-c", "import sys; from avic.cli import main; sys.exit(main())",
            *args]  # fmt: skip


def _quick_suite(d: Path) -> Path:
    """Two 0.5 s arm runs (the smoke workload of ``--quick``)."""
    from avic.scenario import all_scenarios, dumps

    scn = all_scenarios()["plane-constant"].replace(name="bench-plane", duration=0.5)
    (d / "bench-plane.toml").write_text(dumps(scn), encoding="utf-8")
    suite = d / "suite.toml"
    suite.write_text('name = "bench"\nscenarios = ["bench-plane.toml"]\n'
                     'controllers = ["aic", "pid_p_anfis_avic"]\nlevels = ["arm"]\n'
                     "paper_ntd = true\n", encoding="utf-8")  # fmt: skip
    return suite


def compare_args(d: Path, quick: bool, jobs: int, out: Path) -> list[str]:
    """The command line of the measured compare (the paper suite on the arm, plots on)."""
    suite = ["--suite", str(_quick_suite(d))] if quick else ["--level", "arm"]
    return avic_cmd("compare", *suite, "-j", str(jobs), "--quiet", "--force", "--out", str(out))


# ----------------------------------------------------------------------------------------
# the process tree's memory


def _tree(pid: int) -> list[tuple[int, int]]:
    """``pid`` and its descendants with their depth below it (0 for ``pid``; from
    ``/proc/PID/task/TID/children``)."""
    out, todo = [], [(pid, 0)]
    while todo:
        p, depth = todo.pop()
        out.append((p, depth))
        try:
            for t in os.scandir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{t.name}/children") as f:
                    todo += [(int(c), depth + 1) for c in f.read().split()]
        except OSError:
            continue
    return out


def _cpu_s(pid: int) -> float:
    """User + system CPU [s] of a process so far (0 when it is gone)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return 0.0
    fields = stat[stat.rindex(b")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _rss_pss_kb(pid: int) -> tuple[int, int]:
    """(RSS, PSS) [kB] of a process, (0, 0) when it is gone."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            vals = {ln.split(":")[0]: int(ln.split()[1]) for ln in f if ln.endswith("kB\n")}
        return vals.get("Rss", 0), vals.get("Pss", 0)
    except (OSError, ValueError, IndexError):
        return 0, 0


def _is_helper(pid: int) -> bool:
    """Whether a child of the driver is multiprocessing's fork server or resource tracker
    (by its command line; a process gone counts as one: it did no job)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read()
    except OSError:
        return True
    return b"forkserver" in cmd or b"resource_tracker" in cmd


def run_tree(args: list[str], cwd: Path, memory: bool = False,
             env: dict[str, str] | None = None) -> dict[str, Any]:  # fmt: skip
    """Run ``args`` and follow its process tree every :data:`SAMPLE_EVERY` s: its wall time
    [s], CPU (user + system of every process of the tree, the last reading of each) [s],
    and with ``memory`` the peaks of its summed RSS and PSS [MB]."""
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(args, cwd=cwd, stdout=subprocess.DEVNULL, stderr=err, env=env)
        cpu: dict[int, float] = {}
        helper: dict[int, bool] = {}  # the fork server, the resource tracker: not workers
        peak_rss = peak_pss = 0
        while proc.poll() is None:
            rss = pss = 0
            for p, depth in _tree(proc.pid):
                cpu[p] = max(cpu.get(p, 0.0), _cpu_s(p))
                if p not in helper:
                    # (the fork server's children name it in their command line too)
                    helper[p] = depth == 1 and _is_helper(p)
                if memory:
                    r, q = _rss_pss_kb(p)
                    rss, pss = rss + r, pss + q
            peak_rss, peak_pss = max(peak_rss, rss), max(peak_pss, pss)
            time.sleep(SAMPLE_EVERY)
        wall = time.perf_counter() - t0
        err.seek(0)
        text = err.read().decode(errors="replace")
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(args[-8:])} failed ({proc.returncode}): {text[-800:]}")
    # the workers: forked from the driver or from its fork server
    workers = [c for p, c in cpu.items() if p != proc.pid and not helper.get(p, True)]
    return {"wall": wall, "cpu": sum(cpu.values()), "rss_mb": peak_rss / 1024.0,
            "pss_mb": peak_pss / 1024.0, "cpu_driver": cpu.get(proc.pid, 0.0),
            "cpu_worker_max": max(workers, default=0.0),
            "cpu_workers": sum(workers)}  # fmt: skip


# ----------------------------------------------------------------------------------------
# sections


def compile_bytecode(folders: list[Path], opts: Any = None) -> None:
    """Compile the ``.py`` files under ``folders`` to their ``__pycache__`` (ignored by git),
    as ``pip install`` does for an installed package, unless ``opts.as_is``. The sessions
    on this machine run with ``PYTHONDONTWRITEBYTECODE=1``, under which Python never writes
    bytecode: every measured process compiled avic's ~70 modules from source, 0.1 s of the
    compare's serial start-up that no installed copy pays (docs/batch.md). Reading bytecode
    is allowed under that variable; a stale file is recompiled by Python (mtime check)."""
    if getattr(opts, "as_is", False) or not os.environ.get("PYTHONDONTWRITEBYTECODE"):
        return  # (without the variable the measured processes write it themselves)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([sys.executable, "-m", "compileall", "-q", *map(str, folders)], env=env,
                   stdout=subprocess.DEVNULL, check=True)  # fmt: skip


def package_folders(root: Path) -> list[Path]:
    """The folders of a source tree that pyproject maps into ``avic``."""
    import tomllib

    mapping = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-dir"
    ]
    return [root / f for f in dict.fromkeys(mapping.values())]


def _versions(opts: Any, tmp: Path) -> list[tuple[str, dict[str, str]]]:
    """(label, environment) of the code measured: the current one ("") and each
    ``opts.before`` revision (its tree imported first through ``PYTHONPATH``, as
    ``scripts/benchmark.py --before`` does), each with its bytecode compiled
    (:func:`compile_bytecode`)."""
    compile_bytecode(package_folders(ROOT), opts)
    out: list[tuple[str, dict[str, str]]] = [("", dict(os.environ))]
    for rev in getattr(opts, "before", ()) or ():
        from benchmark import import_root  # scripts/ is on sys.path (this script's folder)

        root = import_root(rev, tmp)
        # the subpackages are links into the archive's tree (compileall does not follow a
        # linked folder), the top-level modules linked files in root/avic
        compile_bytecode([root / "avic", *package_folders(tmp / f"src-{rev}")], opts)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(root), env.get("PYTHONPATH")]))
        out.append((rev, env))
    return out


def bench_compare(opts: Any = None) -> dict[str, Any]:
    """``avic compare --level arm`` with -j 1 and -j 2, interleaved, per-round ratios; with
    ``opts.before`` also on older revisions in the same rounds (keys ``...@REV``)."""
    fig = _figure_of(opts)
    quick = bool(getattr(opts, "quick", False))
    rounds = 1 if quick else int(getattr(opts, "compare_rounds", 3))
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        versions = _versions(opts, d)
        walls = {v: {1: [], 2: []} for v, _ in versions}
        cpus = {v: {1: [], 2: []} for v, _ in versions}
        ratios: dict[str, list[float]] = {v: [] for v, _ in versions}
        critical: dict[str, list[float]] = {v: [] for v, _ in versions}
        loads: list[float] = []
        for r in range(rounds):
            order = (1, 2) if r % 2 == 0 else (2, 1)
            vers = versions if r % 2 == 0 else versions[::-1]
            for v, env in vers:
                w: dict[int, float] = {}
                for j in order:
                    loads.append(load_average())
                    args = compare_args(d, quick, j, d / f"out{j}{v}")
                    res = run_tree(args, d, env=env)
                    w[j] = res["wall"]
                    walls[v][j].append(w[j])
                    cpus[v][j].append(res["cpu"])
                    if j == 2:  # the workers' share of 2 cores, or the busiest one
                        share = max(res["cpu_worker_max"], res["cpu_workers"] / 2)
                        critical[v].append(res["cpu_driver"] + share)
                loads.append(load_average())
                ratios[v].append(w[1] / w[2])
        what = "2 arm runs of 0.5 s (quick)" if quick else "48 arm runs, paper suite, plots on"
        for v, _ in versions:
            at = f"@{v}" if v else ""
            code = f"; code {v}" if v else ""

            def put(key: str, samples: list[float], note: str) -> None:
                out[key + at] = fig(samples, key, note + code, load=loads)  # noqa: B023

            put("compare_arm_j1_s", walls[v][1], f"-j 1; {what}")
            put("compare_arm_j2_s", walls[v][2], f"-j 2; {what}")
            put("compare_arm_cpu_j1_s", cpus[v][1], "user + system CPU of the tree, -j 1")
            put("compare_arm_cpu_j2_s", cpus[v][2], "user + system CPU of the tree, -j 2")
            put("compare_arm_speedup_est",
                [c1 / max(1e-9, c2) for c1, c2 in zip(cpus[v][1], critical[v], strict=True)],
                "-j 1 CPU over (-j 2 driver CPU + the larger of the busiest worker's CPU and "
                "the workers' CPU / 2): the ratio on an idle machine if CPU time were wall "
                "time (an estimate, not a measurement)")  # fmt: skip
            put("compare_arm_speedup", ratios[v],
                f"per-round -j1/-j2 wall, {rounds} rounds; meaningful at load < 2")  # fmt: skip
    return out


def bench_compare_memory(opts: Any = None) -> dict[str, Any]:
    """Peak memory of the process tree of ``avic compare --level arm -j 2``."""
    fig = _figure_of(opts)
    quick = bool(getattr(opts, "quick", False))
    keys = ("compare_arm_mem_mb", "compare_arm_rss_sum_mb")
    if not Path("/proc/self/smaps_rollup").exists():
        return {k: fig(None, k, "needs Linux /proc") for k in keys}
    compile_bytecode(package_folders(ROOT), opts)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        l0 = load_average()
        res = run_tree(compare_args(d, quick, 2, d / "out"), d, memory=True)
        rss, pss, wall = res["rss_mb"], res["pss_mb"], res["wall"]
        loads = [l0, load_average()]
    note = f"-j 2, {wall:.1f} s"
    return {
        keys[0]: fig(pss, keys[0], f"peak summed PSS of the tree; {note}", load=loads),
        keys[1]: fig(
            rss,
            keys[1],
            f"peak summed RSS of the tree (shared pages counted in each process); {note}",
            load=loads,
        ),
    }


def bench_phases(opts: Any = None) -> dict[str, Any]:
    """Where the time of ``avic compare --level arm -j 1`` goes, in this process."""
    import dataclasses

    fig = _figure_of(opts)
    quick = bool(getattr(opts, "quick", False))
    l0 = load_average()
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", "import avic.cli, avic.runner, avic.plots, "
                           "avic.envs.arm.run"], capture_output=True)  # fmt: skip
    t_import = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr.decode()[-800:])
    from avic import runner
    from avic.batch import load_suite, make_jobs, overlay_plots, paper_suite, run_dir_of
    from avic.batch.jobs import row_from_record
    from avic.batch.summary import draw_overlay, summary_markdown

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t0 = time.perf_counter()
        suite = (load_suite(_quick_suite(d)) if quick
                 else dataclasses.replace(paper_suite(), levels=("arm",)))  # fmt: skip
        jobs = make_jobs(suite)
        t_jobs = time.perf_counter() - t0
        t_run = t_write = 0.0
        rows = []
        for job in jobs:
            t0 = time.perf_counter()
            res = runner.run(job.scenario, check=False)
            t1 = time.perf_counter()
            run_dir = run_dir_of(job, d)
            runner.write_run(res, run_dir, plots=False)
            rows.append(row_from_record(runner.metrics_record(res),
                                        run_dir.relative_to(d).as_posix()))  # fmt: skip
            t_run, t_write = t_run + t1 - t0, t_write + time.perf_counter() - t1
        (d / "plots").mkdir()
        t0 = time.perf_counter()
        paths = [draw_overlay(p, d) for p in overlay_plots(rows)]
        t_plots = time.perf_counter() - t0
        t0 = time.perf_counter()
        summary_markdown(rows, plots=paths, out=d)
        t_summary = time.perf_counter() - t0
    loads = [l0, load_average()]
    n = f"{len(jobs)} runs, {len(paths)} plots"
    return {
        "compare_phase_import_s": fig(
            t_import,
            "compare_phase_import_s",
            "a fresh interpreter importing the CLI, runner, plots, arm loop",
            load=loads,
        ),
        "compare_phase_make_jobs_s": fig(
            t_jobs,
            "compare_phase_make_jobs_s",
            f"the suite and its checks (preflight); {n}",
            load=loads,
        ),
        "compare_phase_runs_s": fig(t_run, "compare_phase_runs_s", f"runner.run; {n}", load=loads),
        "compare_phase_write_s": fig(
            t_write,
            "compare_phase_write_s",
            "runner.write_run (trace, scenario, metrics, manifest)",
            load=loads,
        ),
        "compare_phase_plots_s": fig(t_plots, "compare_phase_plots_s", "overlay plots", load=loads),
        "compare_phase_summary_s": fig(
            t_summary, "compare_phase_summary_s", "summary.md text", load=loads
        ),
    }


def read_timeline(path: Path) -> list[dict[str, Any]]:
    """The events ``avic compare`` appended with ``AVIC_BATCH_TIMELINE`` set."""
    import json

    if not path.exists():
        return []
    return [json.loads(ln) for ln in path.read_text().splitlines() if ln.strip()]


def timeline_figures(events: list[dict[str, Any]], launch: float, exit_: float,
                     workers: int) -> dict[str, float]:  # fmt: skip
    """From one compare's events (wall times since the epoch): its wall time, the start-up
    (launch to the first job), the CPU of the jobs and of the plots, the summary, the idle
    time of the ``workers`` processes between the first job's start and the last event's
    end (workers × span − their busy time), and the tail (the last job or plot to exit)."""
    work = [e for e in events if e["kind"] in ("job", "plot")]
    if not work:
        return {}
    first = min(e["start"] for e in work)
    last = max(e["end"] for e in work)
    busy = sum(e["end"] - e["start"] for e in work)
    summary = sum(e["end"] - e["start"] for e in events if e["name"] == "summary")
    return {"wall_s": exit_ - launch, "start_s": first - launch,
            "jobs_cpu_s": sum(e["cpu"] for e in work if e["kind"] == "job"),
            "plots_cpu_s": sum(e["cpu"] for e in work if e["kind"] == "plot"),
            "summary_s": summary, "idle_s": max(0.0, workers * (last - first) - busy),
            "tail_s": exit_ - last}  # fmt: skip


def timeline_chart(events: list[dict[str, Any]], launch: float, exit_: float,
                   width: int = 72) -> list[str]:  # fmt: skip
    """One text row per process: ``J`` a job, ``P`` a plot, ``d`` a driver phase, ``.``
    nothing recorded, in ``width`` columns from launch to exit."""
    span = max(1e-9, exit_ - launch)
    rows: dict[int, list[str]] = {}
    for e in sorted(events, key=lambda e: e["start"]):
        row = rows.setdefault(e["pid"], ["."] * width)
        c = {"job": "J", "plot": "P"}.get(e["kind"], "d")
        a = int((e["start"] - launch) / span * width)
        b = max(a + 1, round((e["end"] - launch) / span * width))
        for i in range(max(0, a), min(width, b)):
            row[i] = c if row[i] in ".d" or c != "d" else row[i]
    return [f"  pid {pid:>7} |{''.join(r)}|" for pid, r in rows.items()] + [
        f"  {'':11}0 s{'':{width - 8}}{span:.1f} s"
    ]


def bench_timeline(opts: Any = None) -> dict[str, Any]:
    """One ``avic compare --level arm`` with -j 1 and one with -j 2, each recording its
    timeline (``AVIC_BATCH_TIMELINE``): where the wall time goes, and the workers' idle time."""
    fig = _figure_of(opts)
    quick = bool(getattr(opts, "quick", False))
    out: dict[str, Any] = {}
    compile_bytecode(package_folders(ROOT), opts)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for j in (1, 2):
            path = d / f"timeline{j}.jsonl"
            l0 = load_average()
            env = {**os.environ, "AVIC_BATCH_TIMELINE": str(path)}
            launch = time.time()
            proc = subprocess.run(compare_args(d, quick, j, d / f"out{j}"), cwd=d, env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
            exit_ = time.time()
            if proc.returncode != 0:
                raise RuntimeError(proc.stderr.decode(errors="replace")[-800:])
            events = read_timeline(path)
            loads = [l0, load_average()]
            print(f"timeline -j {j} (J job, P plot, d driver; load {l0:.2f}):")
            print("\n".join(timeline_chart(events, launch, exit_)))
            for k, v in timeline_figures(events, launch, exit_, j).items():
                key = f"timeline_j{j}_{k}"
                out[key] = fig(v, key, f"-j {j}, one run", load=loads)
    return out


# ----------------------------------------------------------------------------------------
# the machine's own two-process scaling (the ceiling of the -j 1 / -j 2 ratio)

_SCALING_CHILD = r"""
import json, sys, time
what, n = sys.argv[1], int(sys.argv[2])
if what == "arm":
    from avic import runner
    from avic.batch.suite import PAPER_RAW_SUITE, make_jobs, resolve_suite
    jobs = make_jobs(resolve_suite(PAPER_RAW_SUITE).override(level="arm"))
    work = [jobs[(7 * k) % len(jobs)].scenario for k in range(n)]  # 7: every kind of run
    def one(k):
        runner.run(work[k], check=False)
    one(0)  # warm: the scene compiled, the model built, the code paths taken once
else:
    def one(k):  # pure Python, in the caches: the CPU alone
        x = 0
        for i in range(300_000):
            x = (x * 1103515245 + i) & 0xFFFFFFFF
print("ready", flush=True)
sys.stdin.readline()  # go: the processes of a round start together
w0, c0 = time.perf_counter(), time.thread_time()
for k in range(n):
    one(k)
print(json.dumps({"wall": time.perf_counter() - w0, "cpu": time.thread_time() - c0}))
"""


def _scaling_round(what: str, n: int, procs: int) -> list[dict[str, float]]:
    """``procs`` processes, each doing the same ``n`` pieces of ``what``, started together."""
    ps = [subprocess.Popen([sys.executable, "-c", _SCALING_CHILD, what, str(n)],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
          for _ in range(procs)]  # fmt: skip
    for p in ps:
        assert p.stdout is not None
        if p.stdout.readline().strip() != "ready":
            raise RuntimeError(f"scaling child ({what}) did not start")
    for p in ps:
        assert p.stdin is not None
        p.stdin.write("go\n")
        p.stdin.flush()
    out = []
    for p in ps:
        stdout, _ = p.communicate(timeout=600)
        if p.returncode != 0:
            raise RuntimeError(f"scaling child ({what}) failed")
        out.append(json.loads(stdout.splitlines()[-1]))
    return out


def bench_scaling(opts: Any = None) -> dict[str, Any]:
    """What this machine gives two processes doing the compare's own work at once, against
    one alone: the same arm runs (every kind of the paper suite, warm) in one process, and
    in each of two processes started together; likewise a pure-Python loop that stays in
    the caches. Per round: ``slowdown`` = a piece's wall time in two processes over alone
    (1 on two free cores), ``cpu_slowdown`` the same in thread CPU (what running beside
    another costs a process's own work), ``speedup`` = 2 / slowdown (what two workers can
    give at best).
    A -j 1 / -j 2 ratio of the compare is bounded by ``scaling_arm_speedup`` before any
    start-up or tail of its own. The rounds alternate which case goes first."""
    fig = _figure_of(opts)
    rounds = max(1, int(getattr(opts, "compare_rounds", 3)))
    n_of = {"arm": 2 if getattr(opts, "quick", False) else 8, "python": 40}
    out: dict[str, Any] = {}
    for what, n in n_of.items():
        slow: list[float] = []
        cpu_slow: list[float] = []
        l0 = load_average()
        for r in range(rounds):
            wall: dict[int, float] = {}
            cpu: dict[int, float] = {}
            for procs in (1, 2) if r % 2 == 0 else (2, 1):
                res = _scaling_round(what, n, procs)
                wall[procs] = max(x["wall"] for x in res)
                cpu[procs] = statistics.mean(x["cpu"] for x in res)
            slow.append(wall[2] / wall[1])
            cpu_slow.append(cpu[2] / cpu[1])
        loads = [l0, load_average()]
        note = f"{n} pieces per process, {rounds} rounds"
        out[f"scaling_{what}_slowdown"] = fig(slow, f"scaling_{what}_slowdown",
                                              f"two processes at once / one alone; {note}",
                                              load=loads)  # fmt: skip
        out[f"scaling_{what}_cpu_slowdown"] = fig(
            cpu_slow, f"scaling_{what}_cpu_slowdown",
            f"the same in thread CPU: what sharing the machine costs each process's own "
            f"work (caches, memory, the host), not the waiting; {note}", load=loads)  # fmt: skip
        out[f"scaling_{what}_speedup"] = fig([2.0 / s for s in slow], f"scaling_{what}_speedup",
                                             f"2 / slowdown: the most two workers give; {note}",
                                             load=loads)  # fmt: skip
    return out


SECTIONS: list[tuple[str, Callable[[Any], dict[str, Any]]]] = [
    ("compare", bench_compare),
    ("compare_memory", bench_compare_memory),
]
"""The sections ``scripts/benchmark.py`` runs after its own: (name, function(opts) ->
{figure key: record})."""


# ----------------------------------------------------------------------------------------
# output


def line(key: str, f: dict[str, Any]) -> str:
    """One figure: value, spread, target, reached, load, note."""

    def fmt(v: float | None) -> str:
        return "-" if v is None else f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"

    unit = f" {f['unit']}" if f["unit"] else ""
    tgt = f"target {f['op']} {fmt(f['target'])}{unit}" if f["target"] is not None else "no target"
    reached = {True: "reached", False: "NOT REACHED", None: "-"}[f["reached"]]
    spread = f" ({fmt(f['min'])}–{fmt(f['max'])})" if len(f["samples"]) > 1 else ""
    lo, hi = f["load"]
    return (f"{key}: {fmt(f['median'])}{unit}{spread}; {tgt}: {reached}; load "
            f"{lo:.2f}–{hi:.2f}; {f['note']}")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smoke run (not comparable)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    parser.add_argument(
        "--before",
        default="",
        metavar="REV[,REV...]",
        help="also measure these git revisions in the same rounds (compare)",
    )
    parser.add_argument("--as-is", action="store_true",
                        help="measure without compiling the trees' bytecode first (under "
                             "PYTHONDONTWRITEBYTECODE every process compiles avic from source)")  # fmt: skip
    parser.add_argument("--only", action="append",
                        choices=("compare", "memory", "phases", "timeline", "scaling"),
                        help="run only these sections (repeatable)")  # fmt: skip
    args = parser.parse_args(argv)
    opts = argparse.Namespace(quick=args.quick, compare_rounds=max(1, args.rounds),
                              before=tuple(r for r in args.before.split(",") if r),
                              as_is=args.as_is)  # fmt: skip
    sections = {"compare": bench_compare, "memory": bench_compare_memory, "phases": bench_phases,
                "timeline": bench_timeline, "scaling": bench_scaling}  # fmt: skip
    unwritten = bool(os.environ.get("PYTHONDONTWRITEBYTECODE"))
    cache = ("as is: every process compiles avic from source (PYTHONDONTWRITEBYTECODE)"
             if unwritten and args.as_is else
             "compiled first (PYTHONDONTWRITEBYTECODE is set: as installed)" if unwritten
             else "as Python writes it")  # fmt: skip
    print(f"avic-sim batch benchmark: {os.cpu_count()} CPUs, load {load_average():.2f}; "
          f"bytecode {cache}")  # fmt: skip
    for name, fn in sections.items():
        if args.only and name not in args.only:
            continue
        if not args.only and name in ("phases", "timeline", "scaling"):
            continue
        for key, f in fn(opts).items():
            print(line(key, f), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
