"""Performance benchmark of avic-sim: every figure of docs/performance.md beside its target.

Usage::

    python scripts/benchmark.py [--json PATH] [--quick] [--no-ray] [--blas-threads N]

Prints one table (figure, median, spread min–max over the repeats, target, reached) and,
with ``--json PATH``, writes every figure, its samples and the environment atomically
(``avic.core.io.write_json``). ``--quick`` shrinks every workload to a smoke run (about a
minute; ``tests/test_benchmark.py``): the figures are then not comparable to the targets.

Figures (arm: the built-in ``arm-plane`` scene, 1 kHz physics):

* ``arm_rtf_200hz``, ``arm_rtf_1khz``: real-time factor (simulated s / wall s) of
  ``avic.envs.arm.run.simulate_arm`` on a compiled scene, full stack (sensor model, controller,
  Pinocchio DiffIK, MuJoCo, trace), no viewer, control at 200 Hz and at 1 kHz;
* ``bare_rtf``: ``mj_step`` alone on the same scene and the same states (snapshots taken
  during a run of this process, each stepped as far as the run did), and
  ``bare_ratio_200hz`` / ``bare_ratio_1khz``: full-stack rate over bare rate;
* ``stations``: time per control tick by station (``simulate_arm(profile=...)``: the loop with
  ``perf_counter`` marks between its stations), at 200 Hz and 1 kHz, and with the PID-P-ANFIS-AVIC controller;
* ``env_step_ratio_200hz``, ``env_step_ratio_1khz``: the real-time factor through the
  environment API (``simulate_arm``, a thin loop over ``ArmEnv.step()``) over that of the
  pre-API fused loop (``scripts/reference_arm_loop.py``), on the same scene, measured
  interleaved (old/new alternating, the order swapped every round; process CPU time, which
  the other jobs on the machine disturb less than wall time): the median of the per-round
  ratios; the note says whether the two traces are still equal;
* ``rerun_ratio``: the 200 Hz run recording to an ``.rrd`` file, over the run without;
* ``oned_suite_s``: ``avic.reproduce.run_fig2()`` + ``run_tables()`` (every controller);
* ``anfis_eval_us``, ``anfis_train_s``: scripts/bench_anfis.py's figures (its functions);
* ``batch_jobs_per_s_1``, ``batch_jobs_per_s_2``, ``batch_speedup``: ``avic.batch.run_suite``
  on the paper suite's 1-D jobs with 1 and 2 local workers (files written, no plots);
* ``ray_overhead_ms``: per task, Ray executor (local instance, 1 CPU, started beforehand)
  against in-process, the same jobs; ``ray_init_s``: starting that instance;
* ``mem_arm_run_mb``, ``mem_compare_small_mb``, ``mem_compare_large_mb``,
  ``mem_growth_mb``: peak resident memory (``ru_maxrss`` of a child process) of
  ``avic run arm-plane`` and of ``avic compare -j 1`` with 10 and 200 1-D runs;
* ``trace_mb_per_min``: ``trace.parquet`` of a 60 s arm-plane run at ``control_dt`` 5 ms.

The machine has 2 cores shared with other jobs: every timed figure is a median of several
repeats with its min–max, and the load average is printed beside the table.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

ARM_SCENE = "arm-plane"
FIGURE_KEYS = (
    "arm_rtf_200hz", "arm_rtf_1khz", "bare_rtf", "bare_ratio_200hz", "bare_ratio_1khz",
    "env_step_ratio_200hz", "env_step_ratio_1khz", "rerun_ratio", "oned_suite_s", "anfis_eval_us", "anfis_train_s", "batch_jobs_per_s_1",
    "batch_jobs_per_s_2", "batch_speedup", "ray_overhead_ms", "ray_init_s", "mem_arm_run_mb",
    "mem_compare_small_mb", "mem_compare_large_mb", "mem_growth_mb", "trace_mb_per_min",
)  # fmt: skip
"""Every figure the benchmark reports (``tests/test_benchmark.py`` checks them all)."""

# figure -> (unit, comparison, target); comparison ">=", "<=" or "" (measured only)
TARGETS: dict[str, tuple[str, str, float | None]] = {
    "arm_rtf_200hz": ("×", ">=", 60.0),
    "arm_rtf_1khz": ("×", ">=", 30.0),
    "bare_rtf": ("×", "", None),
    "bare_ratio_200hz": ("", ">=", 0.6),
    "bare_ratio_1khz": ("", "", None),
    "env_step_ratio_200hz": ("", ">=", 0.9),
    "env_step_ratio_1khz": ("", ">=", 0.9),
    "rerun_ratio": ("", ">=", 0.5),
    "oned_suite_s": ("s", "<=", 5.0),
    "anfis_eval_us": ("µs", "<=", 10.0),
    "anfis_train_s": ("s", "<=", 10.0),
    "batch_jobs_per_s_1": ("runs/s", "", None),
    "batch_jobs_per_s_2": ("runs/s", "", None),
    "batch_speedup": ("×", ">=", 1.8),
    "ray_overhead_ms": ("ms", "", None),
    "ray_init_s": ("s", "", None),
    "mem_arm_run_mb": ("MB", "", None),
    "mem_compare_small_mb": ("MB", "", None),
    "mem_compare_large_mb": ("MB", "", None),
    "mem_growth_mb": ("MB", "<=", 10.0),
    "trace_mb_per_min": ("MB/min", "<=", 1.0),
}


# ----------------------------------------------------------------------------------------
# helpers


def figure(samples: list[float] | float | None, key: str, note: str = "") -> dict[str, Any]:
    """A figure record: median, min, max of ``samples``, its target and whether reached."""
    unit, op, target = TARGETS[key]
    if samples is None:
        vals: list[float] = []
    elif isinstance(samples, list):
        vals = [float(v) for v in samples]
    else:
        vals = [float(samples)]
    med = statistics.median(vals) if vals else None
    reached = None
    if med is not None and target is not None:
        reached = med >= target if op == ">=" else med <= target
    return {
        "median": med,
        "min": min(vals) if vals else None,
        "max": max(vals) if vals else None,
        "samples": vals,
        "unit": unit,
        "target": target,
        "op": op,
        "reached": reached,
        "note": note,
    }


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    """(wall seconds, result) of ``fn()``."""
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def scene_identity(model: Any) -> dict[str, int]:
    """What identifies a compiled MuJoCo scene: the object and its sizes."""
    return {
        "id": id(model),
        "nq": int(model.nq),
        "nv": int(model.nv),
        "ngeom": int(model.ngeom),
        "nbody": int(model.nbody),
    }


def arm_scenario(control_dt: float, duration: float, controller: str | None = None) -> Any:
    """The benchmark's arm scenario (``arm-plane``) at ``control_dt`` [s]."""
    from avic.scenario import arm_scenarios

    scn = arm_scenarios()[ARM_SCENE]
    scn = scn.replace(duration=duration, arm=scn.arm.replace(control_dt=control_dt))
    return scn.with_controller(controller) if controller else scn


class StateSnapshots:
    """A RunObserver that keeps MuJoCo's state (time, qpos, qvel, act, warm start, ctrl)
    at every observer update (every 0.1 s of simulated time): the states the bare-step
    figure steps from."""

    def __init__(self, model: Any, data: Any) -> None:
        import mujoco

        self.model, self.data = model, data
        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.size = mujoco.mj_stateSize(model, self.spec)
        self.states: list[Any] = []

    def _take(self) -> None:
        import mujoco
        import numpy as np

        s = np.empty(self.size)
        mujoco.mj_getState(self.model, self.data, s, self.spec)
        self.states.append(s)

    def start(self, info: Any) -> None:
        self._take()

    def update(self, trace: Any, i0: int, i1: int) -> None:
        self._take()

    def finish(self, trace: Any) -> None:
        pass


def bare_step_time(
    model: Any, data: Any, states: list[Any], steps: int, repeats: int
) -> list[float]:
    """Seconds per ``mj_step`` from each of ``states`` (``steps`` steps each, controls as
    in the state), one sample per repeat over all states."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    out = []
    for _ in range(repeats):
        total = 0.0
        for s in states:
            mujoco.mj_setState(model, data, s, spec)
            mujoco.mj_forward(model, data)
            t0 = time.perf_counter()
            mujoco.mj_step(model, data, nstep=steps)
            total += time.perf_counter() - t0
        out.append(total / (steps * len(states)))
    return out


_LAUNCHER = """
import os, subprocess, sys
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL)
_, status, usage = os.wait4(p.pid, 0)
print(os.waitstatus_to_exitcode(status), usage.ru_maxrss)
"""


def child_maxrss_mb(args: list[str], cwd: Path) -> float:
    """Peak resident memory [MB] of a child process running ``args`` (``ru_maxrss``).

    Linux counts in ``ru_maxrss`` what a forked child held before its ``exec`` (the parent's
    pages), so the command is started by a small launcher process, not by this one.
    """
    proc = subprocess.run([sys.executable, "-c", _LAUNCHER, *args], cwd=cwd,
                          capture_output=True, text=True)  # fmt: skip
    fields = proc.stdout.split()
    if proc.returncode != 0 or len(fields) != 2 or fields[0] != "0":
        raise RuntimeError(f"{' '.join(args[-6:])} failed: {proc.stdout} {proc.stderr[-500:]}")
    return int(fields[1]) / 1024.0  # kB on Linux


def avic_cmd(*args: str) -> list[str]:
    """A command line running ``avic ARGS`` with this interpreter."""
    return [sys.executable, "-c", "import sys; from avic.cli import main; sys.exit(main())",
            *args]  # fmt: skip


# ----------------------------------------------------------------------------------------
# the figures


def bench_arm(quick: bool, repeats: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Real-time factors, the bare-step rate on the same scene and states, the stations."""
    from avic.envs.arm.run import LoopProfile, build_scene, simulate_arm

    duration = 1.0 if quick else 3.0
    figs: dict[str, Any] = {}
    extra: dict[str, Any] = {"scene": {}, "stations": {}, "arm_duration_s": duration}
    rtf: dict[float, list[float]] = {}
    for control_dt, label in ((0.005, "200hz"), (0.001, "1khz")):
        scn = arm_scenario(control_dt, duration)
        build_s, scene = timed(lambda scn=scn: build_scene(scn))
        extra[f"scene_build_s_{label}"] = build_s
        simulate_arm(scn, scene=scene)  # warm up (imports, caches)
        walls = []
        for _ in range(repeats):
            w, tr = timed(lambda scn=scn, scene=scene: simulate_arm(scn, scene=scene))
            if tr.stop_reason:
                raise RuntimeError(f"{ARM_SCENE} stopped: {tr.stop_reason}")
            walls.append(w)
        rtf[control_dt] = [duration / w for w in walls]
        figs[f"arm_rtf_{label}"] = figure(rtf[control_dt], f"arm_rtf_{label}")
        extra["scene"][f"run_{label}"] = scene_identity(scene.model)
        # the states of a run, for the bare rate (a separate, observed pass)
        snaps = StateSnapshots(scene.model, scene.data)
        simulate_arm(scn, scene=scene, observer=snaps)
        steps = round(0.1 / scn.arm.physics_dt)
        per_step = bare_step_time(scene.model, scene.data, snaps.states, steps, repeats)
        extra["scene"][f"bare_{label}"] = scene_identity(scene.model)
        extra[f"bare_step_us_{label}"] = [s * 1e6 for s in per_step]
        bare = [scn.arm.physics_dt / s for s in per_step]
        if control_dt == 0.005:
            figs["bare_rtf"] = figure(bare, "bare_rtf", "mj_step alone, the run's states")
        bare_med = statistics.median(bare)
        figs[f"bare_ratio_{label}"] = figure(
            [r / bare_med for r in rtf[control_dt]], f"bare_ratio_{label}"
        )
        # stations
        for ctl in (None, "pid_p_anfis_avic"):
            if ctl and control_dt != 0.005:
                continue
            s2 = arm_scenario(control_dt, duration, ctl)
            runs = []
            for _ in range(max(2, repeats // 2)):
                prof = LoopProfile()
                simulate_arm(s2, scene=scene, profile=prof)
                runs.append(prof.per_tick_us())
            name = label + ("_anfis" if ctl else "")
            extra["stations"][name] = {
                k: {"median": statistics.median(r[k] for r in runs),
                    "min": min(r[k] for r in runs), "max": max(r[k] for r in runs)}
                for k in runs[0]
            }  # fmt: skip
    return figs, extra


def bench_env_step(quick: bool, repeats: int) -> dict[str, Any]:
    """The arm's real-time factor through ``ArmEnv.step()`` over the pre-API fused loop's."""
    from avic.envs.arm.run import build_scene, simulate_arm

    spec = importlib.util.spec_from_file_location(
        "reference_arm_loop", ROOT / "scripts" / "reference_arm_loop.py"
    )
    assert spec is not None
    assert spec.loader is not None
    ref = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = ref  # dataclasses look their module up
    spec.loader.exec_module(ref)
    # short runs, many rounds: the two runs of a round see the same load on a shared machine
    duration = 0.5 if quick else 1.0
    rounds = 2 if quick else max(21, 4 * repeats + 1)
    figs: dict[str, Any] = {}
    for control_dt, label in ((0.005, "200hz"), (0.001, "1khz")):
        scn = arm_scenario(control_dt, duration)
        scene = build_scene(scn)
        try:
            same = ref.simulate_fused(scn, scene).equals(simulate_arm(scn, scene=scene))
        except Exception as e:  # the reference no longer fits the loop's helpers
            figs[f"env_step_ratio_{label}"] = figure(
                None, f"env_step_ratio_{label}", f"reference loop broken: {type(e).__name__}: {e}"
            )
            continue

        def cpu(fn: Callable[[], Any]) -> float:
            t0 = time.process_time()
            fn()
            return time.process_time() - t0

        ratios = []
        best = [math.inf, math.inf]
        for r in range(rounds):
            old_new = [
                lambda scn=scn, scene=scene: ref.simulate_fused(scn, scene),
                lambda scn=scn, scene=scene: simulate_arm(scn, scene=scene),
            ]
            order = (0, 1) if r % 2 == 0 else (1, 0)
            t = {k: cpu(old_new[k]) for k in order}
            ratios.append(t[0] / t[1])  # RTF through step() over the fused loop's
            best = [min(best[k], t[k]) for k in (0, 1)]
        note = (
            "traces equal" if same else "traces differ: the loop has features the reference lacks"
        )
        note += f"; best-of-rounds ratio {best[0] / best[1]:.3f}"
        figs[f"env_step_ratio_{label}"] = figure(ratios, f"env_step_ratio_{label}", note)
    return figs


def bench_rerun(quick: bool, repeats: int) -> dict[str, Any]:
    """The 200 Hz arm run recording to an .rrd file, over the same run without."""
    from avic.envs.arm.run import build_scene, simulate_arm
    from avic.recorder import RerunRecorder

    duration = 1.0 if quick else 3.0
    scn = arm_scenario(0.005, duration)
    scene = build_scene(scn)
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        simulate_arm(scn, scene=scene)
        for k in range(max(2, repeats // 2)):
            w0, _ = timed(lambda: simulate_arm(scn, scene=scene))
            rec = RerunRecorder(f"save={tmp}/run{k}.rrd")
            w1, _ = timed(lambda rec=rec: simulate_arm(scn, scene=scene, observer=rec))
            ratios.append(w0 / w1)
    return {"rerun_ratio": figure(ratios, "rerun_ratio", "rate with / without, save=FILE")}


def bench_oned(quick: bool, repeats: int) -> dict[str, Any]:
    """Wall time of the 1-D paper suite: Figure 2 and Tables 2-7, every controller."""
    from avic.reproduce import run_fig2, run_tables

    def suite() -> None:
        run_fig2()
        run_tables(["pid_p_avic"] if quick else None)

    walls = [timed(suite)[0] for _ in range(1 if quick else max(3, repeats // 2))]
    note = "quick: Figure 2 + one controller" if quick else "Figure 2 + Tables 2-7, 4 controllers"
    return {"oned_suite_s": figure(walls, "oned_suite_s", note)}


def bench_anfis(quick: bool, repeats: int) -> dict[str, Any]:
    """scripts/bench_anfis.py's one-sample evaluation and training figures."""
    spec = importlib.util.spec_from_file_location(
        "bench_anfis", ROOT / "scripts" / "bench_anfis.py"
    )
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    if quick:
        mod.N_BLOCKS, mod.N_EPOCHS = 20, 2
    from avic.anfis import TrainConfig, train

    init, X, y = mod._model_and_data()
    model, _ = train(init, X, y, TrainConfig(epochs=5 if not quick else 1))
    ev = mod.bench_evaluate(model)["evaluate"]
    tr = mod.bench_train(init, X, y, 1 if quick else max(3, repeats // 2))
    f_ev = figure(ev["median_us"], "anfis_eval_us", "7×7 Gaussian, evaluate(x1, x2)")
    f_ev.update(min=ev["q1_us"], max=ev["q3_us"], spread="IQR")
    note = f"{mod.N_TRAIN} samples × {mod.N_EPOCHS} epochs"
    return {"anfis_eval_us": f_ev, "anfis_train_s": figure(tr["all_s"], "anfis_train_s", note)}


def bench_batch(quick: bool, ray: bool) -> dict[str, Any]:
    """Batch throughput with 1 and 2 local workers, and the Ray executor's overhead."""
    import dataclasses

    from avic.batch import make_jobs, paper_suite, run_suite

    suite = paper_suite()
    if not quick:  # 4 seeds: 192 jobs, ~15 s on one worker, so the pool start is amortised
        suite = dataclasses.replace(suite, seeds=(0, 1, 2, 3))
    jobs = make_jobs(suite)
    if quick:
        jobs = jobs[:6]
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        rate, walls = {}, {}
        for workers in (1, 2):
            res = run_suite(jobs, Path(tmp) / f"w{workers}", workers=workers, plots=False)
            if res.count("ok") != len(jobs):
                raise RuntimeError(f"batch with {workers} workers: {res.line()}")
            walls[workers] = res.wall
            rate[workers] = len(jobs) / res.wall
            out[f"batch_jobs_per_s_{workers}"] = figure(
                rate[workers], f"batch_jobs_per_s_{workers}", f"{len(jobs)} 1-D paper runs"
            )
        # the pool's start (forkserver, preloaded imports): two jobs on two workers, less one
        # job in this process
        w_pool = run_suite(jobs[:2], Path(tmp) / "start", workers=2, plots=False).wall
        w_one = run_suite(jobs[:1], Path(tmp) / "one", workers=1, plots=False).wall
        start = max(0.0, w_pool - w_one)
        steady = walls[1] / max(1e-9, walls[2] - start)
        out["batch_speedup"] = figure(
            rate[2] / rate[1], "batch_speedup",
            f"pool start ({start:.2f} s) included; without it {steady:.2f}×",
        )  # fmt: skip
        if not ray:
            out["ray_overhead_ms"] = figure(None, "ray_overhead_ms", "skipped (--no-ray)")
            out["ray_init_s"] = figure(None, "ray_init_s", "skipped (--no-ray)")
            return out
        try:
            import logging

            import ray as ray_mod
        except ImportError:
            out["ray_overhead_ms"] = figure(None, "ray_overhead_ms", "Ray not installed")
            out["ray_init_s"] = figure(None, "ray_init_s", "Ray not installed")
            return out
        n = min(len(jobs), 48) if not quick else 4
        sub = jobs[:n]
        owner = not ray_mod.is_initialized()  # an instance someone else started: use it
        try:
            t_init = None
            if owner:
                t_init, _ = timed(lambda: ray_mod.init(
                    num_cpus=1, include_dashboard=False, logging_level=logging.ERROR,
                    log_to_driver=False,
                ))  # fmt: skip
            run_suite(sub[:1], Path(tmp) / "ray_warm", executor="ray", workers=1, plots=False)
            walls_ray, walls_local = [], []
            for k in range(2):
                r = run_suite(sub, Path(tmp) / f"ray{k}", executor="ray", workers=1, plots=False)
                walls_ray.append(r.wall)
                r = run_suite(sub, Path(tmp) / f"loc{k}", workers=1, plots=False)
                walls_local.append(r.wall)
        except Exception as e:  # Ray is optional: a failure is reported, not fatal
            msg = f"failed: {type(e).__name__}: {e}"[:200]
            out["ray_overhead_ms"] = figure(None, "ray_overhead_ms", msg)
            out["ray_init_s"] = figure(None, "ray_init_s", msg)
            return out
        finally:
            if owner and ray_mod.is_initialized():
                ray_mod.shutdown()
        over = [(a - b) / n * 1e3 for a, b in zip(walls_ray, walls_local, strict=True)]
        out["ray_overhead_ms"] = figure(over, "ray_overhead_ms", f"{n} runs, 1 CPU, vs in-process")
        out["ray_init_s"] = figure(t_init, "ray_init_s", "ray.init, local instance"
                                   if owner else "an instance already running")  # fmt: skip
    return out


def bench_memory(quick: bool) -> dict[str, Any]:
    """Peak RSS of child processes: one arm run, and 1-D compares of two sizes (-j 1)."""
    from avic.scenario import all_scenarios, dumps

    small, large = (4, 20) if quick else (10, 200)
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        arm_args = ["run", ARM_SCENE, "--out", str(d / "arm"), "--no-plots"]
        if quick:
            arm_args += ["--set", "duration=0.5"]
        out["mem_arm_run_mb"] = figure(child_maxrss_mb(avic_cmd(*arm_args), d), "mem_arm_run_mb",
                                       "avic run arm-plane --no-plots")  # fmt: skip
        scn = all_scenarios()["plane-constant"].replace(name="mem-plane", duration=0.5)
        (d / "mem-plane.toml").write_text(dumps(scn), encoding="utf-8")
        rss = {}
        for n_runs in (small, large):
            suite = d / f"suite{n_runs}.toml"
            seeds = ", ".join(str(s) for s in range(n_runs // 2))
            suite.write_text(f'name = "mem{n_runs}"\nscenarios = ["mem-plane.toml"]\n'
                             f'controllers = ["pid_p_avic", "aic"]\nlevels = ["1d"]\n'
                             f"seeds = [{seeds}]\n", encoding="utf-8")  # fmt: skip
            args = avic_cmd("compare", "--suite", str(suite), "-j", "1", "--no-plots", "--quiet",
                            "--out", str(d / f"cmp{n_runs}"))  # fmt: skip
            rss[n_runs] = child_maxrss_mb(args, d)
        note = "avic compare -j 1 --no-plots, 0.5 s 1-D runs"
        out["mem_compare_small_mb"] = figure(rss[small], "mem_compare_small_mb",
                                             f"{small} runs; {note}")  # fmt: skip
        out["mem_compare_large_mb"] = figure(rss[large], "mem_compare_large_mb",
                                             f"{large} runs; {note}")  # fmt: skip
        out["mem_growth_mb"] = figure(rss[large] - rss[small], "mem_growth_mb",
                                      f"{large} runs less {small} runs")  # fmt: skip
    return out


def bench_trace_size(quick: bool) -> dict[str, Any]:
    """trace.parquet size of a 60 s arm-plane run at 200 Hz, per simulated minute."""
    from avic.runner import run, write_trace

    duration = 6.0 if quick else 60.0
    res = run(arm_scenario(0.005, duration))
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "trace.parquet"
        write_trace(p, res.trace)
        mb = p.stat().st_size / 1e6
    return {"trace_mb_per_min": figure(mb * 60.0 / duration, "trace_mb_per_min",
                                       f"{len(res.trace)} rows, {duration:g} s at 200 Hz")}  # fmt: skip


def run_benchmark(
    quick: bool = False, repeats: int | None = None, ray: bool = True
) -> dict[str, Any]:
    """Every figure (see the module docstring); ``{"figures": ..., "stations": ...,
    "scene": ..., "environment": ...}``."""
    import mujoco
    import numpy as np
    import pinocchio

    reps = repeats or (2 if quick else 7)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    figures: dict[str, Any] = {}
    arm_figs, extra = bench_arm(quick, reps)
    figures.update(arm_figs)
    figures.update(bench_env_step(quick, reps))
    figures.update(bench_rerun(quick, reps))
    figures.update(bench_oned(quick, reps))
    figures.update(bench_anfis(quick, reps))
    figures.update(bench_batch(quick, ray))
    figures.update(bench_memory(quick))
    figures.update(bench_trace_size(quick))
    missing = [k for k in FIGURE_KEYS if k not in figures]
    if missing:
        raise RuntimeError(f"figures not measured: {missing}")
    return {
        "figures": {k: figures[k] for k in FIGURE_KEYS},
        "stations": extra.pop("stations"),
        "scene": extra.pop("scene"),
        "details": extra,
        "quick": quick,
        "repeats": reps,
        "wall_s": time.perf_counter() - t0,
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "mujoco": mujoco.__version__,
            "pinocchio": pinocchio.__version__,
            "cpus": os.cpu_count(),
            "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
            "load_average": [load0[0], os.getloadavg()[0]],
        },
    }


# ----------------------------------------------------------------------------------------
# output


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    a = abs(v)
    return f"{v:.3g}" if a < 100 else f"{v:.0f}"


def table(result: dict[str, Any]) -> str:
    """The figures as a plain-text table."""
    rows = [("figure", "median", "spread (min–max)", "target", "reached", "note")]
    for key, f in result["figures"].items():
        unit = f" {f['unit']}" if f["unit"] else ""
        tgt = f"{f['op']} {_fmt(f['target'])}{unit}" if f["target"] is not None else "-"
        spread = f"{_fmt(f['min'])}–{_fmt(f['max'])}" if f["median"] is not None else "-"
        reached = {True: "yes", False: "NO", None: "-"}[f["reached"]]
        rows.append((key, f"{_fmt(f['median'])}{unit}", spread, tgt, reached, f["note"]))
    for name, st in result["stations"].items():
        parts = ", ".join(f"{k} {v['median']:.1f}" for k, v in st.items())
        rows.append((f"stations {name} [µs/tick]", "", "", "", "", parts))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = []
    for k, r in enumerate(rows):
        lines.append(
            "  ".join(c.ljust(w) for c, w in zip(r[:5], widths, strict=True)) + "  " + r[5]
        )
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    parser.add_argument(
        "--quick", action="store_true", help="short smoke run (figures not comparable)"
    )
    parser.add_argument(
        "--repeats", type=int, default=None, help="timed repeats (default 7; quick 2)"
    )
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray figures")
    parser.add_argument("--blas-threads", type=int, default=1,
                        help="OPENBLAS_NUM_THREADS (default 1, as bench_anfis; 0: leave it)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.repeats is not None and args.repeats < 1:
        parser.error("--repeats must be >= 1")
    if args.blas_threads > 0:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)
        with contextlib.suppress(ImportError):
            from threadpoolctl import threadpool_limits

            threadpool_limits(limits=args.blas_threads)
    result = run_benchmark(quick=args.quick, repeats=args.repeats, ray=not args.no_ray)
    env = result["environment"]
    print(
        f"avic-sim benchmark{' (quick: not comparable to the targets)' if args.quick else ''} — "
        f"Python {env['python']}, numpy {env['numpy']}, MuJoCo {env['mujoco']}, Pinocchio "
        f"{env['pinocchio']}, {env['cpus']} CPUs, load average {env['load_average'][0]:.2f} → "
        f"{env['load_average'][1]:.2f}, {result['repeats']} repeats, {result['wall_s']:.0f} s"
    )
    print(table(result))
    if args.json is not None:
        from avic.core.io import write_json

        write_json(args.json, result)
        print(f"figures written to {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
