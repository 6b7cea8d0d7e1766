"""Throughput of the lockstep engine (avic.envs.arm.lockstep) against the single-run loop.

Usage::

    python scripts/bench_lockstep.py [--quick] [--rounds N] [--duration S] [--baseline FILE]

Workload: the arm paper suite (48 runs, 4 scenes; ``avic compare --level arm``), each run
``--duration`` s (default: the suite's 2 s). Per round, in one process and on one thread
(``time.thread_time``: the CPU time of this thread, which the other jobs on the shared
machine disturb far less than wall time), interleaved:

* single: every one of the 48 runs through ``simulate_arm`` (what ``avic compare`` runs per
  job: scene build, reset, loop), half of each scene's runs (every other one, alternating
  every round) before the lockstep and the other half after it (so that the load of the
  round is centred on both alike); the suite's single-run CPU time is their sum (measured,
  not estimated: the runs of a scene differ by controller and force profile, the
  PID-P-ANFIS-AVIC ones by ~10 µs a tick);
* lockstep: all 48 runs through one ``simulate_lockstep`` (one scene build per scene, 48
  resets, the batched loop: one physics batch per scene), ``nthread = 1``.

Warm-up: every scene compiled on both paths and one full lockstep call (and the
baseline's); each round's traces are held to the round's end on every path. The spread of
the rounds is mostly the host's speed drifting by ~±15 % on the time scale of one call
(docs/lockstep.md, session 2026-12-17): more rounds steady the median, not the min–max.

Figures (median and min–max over the rounds): ``lockstep_ratio`` = the aggregate
throughput per core (simulated run-seconds per CPU-second) of lockstep over single
(target >= 1.8); the two throughputs as real-time factors per core; ``lockstep_n1_cost``
= CPU time of a batch of one over the single run of the same scenario (the cost of the
shared code at N = 1); ``lockstep_dev_f_meas``: the largest |Δf_meas| [N] of a lockstep run
against its single run over the round's runs (target <= 1e-3 N, tests/test_lockstep.py's
reason). The load average is printed beside them.

``--profile`` prints instead the thread CPU per run and tick of each station of the lockstep
tick (``LockstepProfile``) at N = 4 (one run per scene), 8 (the plane scene), 24 (the
complex scene) and 48 (the suite); with ``--baseline FILE`` the stations at N = 48 of this
version and the baseline's side by side (medians of 6 alternating calls).

``--baseline FILE`` times another version of ``envs/arm/lockstep.py`` (e.g. ``git show
REV:envs/arm/lockstep.py > /tmp/old.py``) in the same rounds, between the single runs, the
order of the two swapped every round:
``baseline_ratio`` is its lockstep_ratio, ``after_over_before`` the CPU time of the baseline
over this version's (the before/after of a change, measured in one run).
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import time
from collections import defaultdict
from typing import Any

import numpy as np

TARGET_RATIO = 1.8


def _groups(duration: float | None) -> list[list[Any]]:
    from avic.batch import make_jobs, paper_suite
    from avic.envs.arm.lockstep import scene_key

    groups: dict[str, list[Any]] = defaultdict(list)
    for job in make_jobs(paper_suite().override(level="arm")):
        s = job.scenario if duration is None else job.scenario.replace(duration=duration)
        groups[scene_key(s)].append(s)
    return list(groups.values())


def _cpu(fn: Any) -> tuple[float, Any]:
    """CPU time of this thread for ``fn()`` [s], and its result; the garbage of earlier
    calls collected first (outside the timing): each timed call starts from a clean heap."""
    gc.collect()
    t0 = time.thread_time()
    out = fn()
    return time.thread_time() - t0, out


def _load_baseline(path: str) -> Any:
    """The ``simulate_lockstep`` of another version of envs/arm/lockstep.py (a file)."""
    import importlib.util
    import sys

    name = "avic.envs.arm._lockstep_baseline"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod.simulate_lockstep


def bench_lockstep(quick: bool = False, rounds: int | None = None,
                   duration: float | None = None, baseline: str | None = None) -> dict[str, Any]:  # fmt: skip
    """The figures of the module docstring: ``{name: {"median", "min", "max", "samples",
    "target", "reached", "unit"}}`` plus ``"load"`` (the 1/5/15-min load averages)."""
    from avic.envs.arm.lockstep import simulate_lockstep
    from avic.envs.arm.run import simulate_arm

    base = _load_baseline(baseline) if baseline else None

    if quick:
        rounds, duration = rounds or 1, duration or 0.2
    rounds = rounds or 3
    groups = _groups(duration)
    n_total = sum(len(g) for g in groups)
    ratio, rtf_l, rtf_s, n1, dev = [], [], [], [], []
    ratio_b, gain = [], []
    all_runs = [s for g in groups for s in g]
    # warm-up: imports, every scene compiled and its caches filled, on both paths; the
    # lockstep with every run (its first call of a size takes ~4x the later calls' page
    # faults: with 4 runs here, round 0 paid the rest, 9 568 against ~2 200 faults)
    simulate_lockstep(all_runs)
    if base is not None:
        base(all_runs)
    for g in groups:
        simulate_arm(g[0])
    for r in range(rounds):
        sim_s = sum(s.duration for g in groups for s in g)
        worst = 0.0
        singles_d: dict[tuple[str, str], Any] = {}
        locks: dict[tuple[str, str], Any] = {}
        singles = singles_d

        def single(half: int, singles: dict = singles_d) -> float:
            """Run every other run of each scene from ``half`` (0, 1): their CPU time [s]."""
            total = 0.0
            for g in groups:
                for s in g[half::2]:
                    c, tr = _cpu(lambda s=s: simulate_arm(s))
                    total += c
                    singles[s.name, s.controller.KIND] = tr
            return total

        def lock(locks: dict = locks) -> float:
            every = [s for g in groups for s in g]
            c, trs = _cpu(lambda: simulate_lockstep(every))
            for s, tr in zip(every, trs, strict=True):
                locks[s.name, s.controller.KIND] = tr
            return c

        # the single runs around the others (half of each scene's runs before, the other
        # half after: the load the round saw is centred on the lockstep's); the suite's
        # single-run CPU time is the sum over all of its runs
        first, out = r % 2, {}
        before = single(first)
        runs = {"lock": lock}
        kept: list[Any] = []  # the baseline's traces, held to the round's end as the lockstep's

        def base_call(kept: list[Any] = kept) -> float:
            c, trs = _cpu(lambda: base(all_runs))
            kept.append(trs)
            return c

        if base is not None:
            runs["base"] = base_call
        for name in ["lock", "base"] if r % 2 == 0 else ["base", "lock"]:
            if name in runs:
                out[name] = runs[name]()
        after = single(1 - first)
        cpu_single = before + after
        if len(singles) != n_total:
            raise RuntimeError(f"{len(singles)} single runs for {n_total} runs")
        cpu_lock = out["lock"]
        if base is not None:
            ratio_b.append(cpu_single / out["base"])
            gain.append(out["base"] / cpu_lock)
        for k, a in singles.items():
            b = locks[k]
            if len(a.f_meas) == len(b.f_meas):
                worst = max(worst, float(np.max(np.abs(a.f_meas - b.f_meas))))
            else:
                worst = float("inf")
        ratio.append(cpu_single / cpu_lock)
        rtf_l.append(sim_s / cpu_lock)
        rtf_s.append(sim_s / cpu_single)
        dev.append(worst)
        # the batch of one against the single run (the same scenario), interleaved
        s0 = groups[0][0]
        c1, _ = _cpu(lambda s0=s0: simulate_lockstep([s0]))
        c0, _ = _cpu(lambda s0=s0: simulate_arm(s0))
        n1.append(c1 / c0)

    def fig(
        samples: list[float], target: float | None, unit: str, higher: bool = True
    ) -> dict[str, Any]:
        med = statistics.median(samples)
        reached = None if target is None else (med >= target if higher else med <= target)
        return {"median": med, "min": min(samples), "max": max(samples), "samples": samples,
                "target": target, "reached": reached, "unit": unit}  # fmt: skip

    extra = {}
    if base is not None:
        extra = {"baseline_ratio": fig(ratio_b, None, "x"),
                 "after_over_before": fig(gain, None, "x")}  # fmt: skip
    return {
        **extra,
        "lockstep_ratio": fig(ratio, TARGET_RATIO, "x"),
        "lockstep_rtf_per_core": fig(rtf_l, None, "x real time"),
        "single_rtf_per_core": fig(rtf_s, None, "x real time"),
        "lockstep_n1_cost": fig(n1, None, "x single"),
        "lockstep_dev_f_meas": fig(dev, 1e-3, "N", higher=False),
        "load": os.getloadavg(),
        "runs": n_total,
        "scenes": [len(g) for g in groups],
    }


TARGETS: dict[str, tuple[str, str, float | None]] = {
    "lockstep_ratio": ("×", ">=", TARGET_RATIO),
    "lockstep_rtf_per_core": ("×", "", None),
    "single_rtf_per_core": ("×", "", None),
    "lockstep_n1_cost": ("×", "", None),
    "lockstep_dev_f_meas": ("N", "<=", 1e-3),
}
"""The figures of record in scripts/benchmark.py's table (unit, comparison, target)."""


def _section(opts: Any) -> dict[str, Any]:
    """scripts/benchmark.py's ``lockstep`` section (its hook: ``SECTIONS``)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        figs = bench_lockstep(opts.quick, 1 if opts.quick else 5)
    note = f"{figs['runs']} arm paper runs, scenes {figs['scenes']}, thread CPU, interleaved"
    out = {}
    for key in TARGETS:
        src = next(f for k, f in figs.items() if k.startswith(key) and isinstance(f, dict))
        out[key] = opts.figure(src["samples"], key, note)
    return out


SECTIONS = [("lockstep", _section)]
"""(name, function(opts) -> {figure: record}) for scripts/benchmark.py."""


def print_profile_ab(duration: float | None, baseline: str, calls: int = 6) -> None:
    """The stations at N = 48 of this version and ``baseline``'s (another version of
    envs/arm/lockstep.py), medians of ``calls`` alternating calls each, in this process."""
    import sys

    from avic.envs.arm.lockstep import LockstepProfile, simulate_lockstep

    base = _load_baseline(baseline)
    base_profile = sys.modules["avic.envs.arm._lockstep_baseline"].LockstepProfile
    runs = [s for g in _groups(duration or 1.0) for s in g]
    simulate_lockstep(runs[:2])
    base(runs[:2])
    res: dict[str, list[dict[str, float]]] = {"baseline": [], "this": []}
    for i in range(calls):
        for name in ("this", "baseline") if i % 2 else ("baseline", "this"):
            prof = LockstepProfile() if name == "this" else base_profile()
            (simulate_lockstep if name == "this" else base)(runs, profile=prof)
            us = prof.per_run_tick_us()
            us["setup+finish"] = (prof.setup + prof.finish) / max(1, prof.ticks * prof.runs) * 1e6
            res[name].append(us)
    print(f"lockstep stations at N = {len(runs)} [µs per run and tick], medians of {calls} "
          f"alternating calls, thread CPU, load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")  # fmt: skip
    print(f"{'station':>14} {'baseline':>9} {'this':>9}")
    for k in res["this"][0]:
        b = statistics.median(r[k] for r in res["baseline"])
        a = statistics.median(r[k] for r in res["this"])
        print(f"{k:>14} {b:9.2f} {a:9.2f}")


def print_profile(duration: float | None) -> None:
    """The stations of the lockstep tick [µs per run and tick] at a few batch sizes."""
    from avic.envs.arm.lockstep import LockstepProfile, simulate_lockstep

    groups = _groups(duration or 1.0)
    cases = [("4 (one per scene)", [g[0] for g in groups]), ("8 (plane)", groups[0]),
             ("24 (complex)", groups[-1]), ("48 (suite)", [s for g in groups for s in g])]  # fmt: skip
    simulate_lockstep(groups[0][:2])
    print(f"lockstep stations [µs per run and tick], thread CPU, load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")  # fmt: skip
    print("N".ljust(18) + "".join(f"{k:>11}" for k in LockstepProfile.STATIONS) + "       tick")
    for name, scns in cases:
        prof = LockstepProfile()
        simulate_lockstep(scns, profile=prof)
        us = prof.per_run_tick_us()
        print(name.ljust(18) + "".join(f"{us[k]:11.2f}" for k in LockstepProfile.STATIONS)
              + f"{us['tick']:11.2f}")  # fmt: skip


def print_figures(figs: dict[str, Any]) -> None:
    """One line per figure: median, min–max, target, reached / not reached."""
    print(f"lockstep: {figs['runs']} arm runs in {len(figs['scenes'])} scenes {figs['scenes']}, "
          f"load average {' '.join(f'{v:.2f}' for v in figs['load'])}")  # fmt: skip
    for name, f in figs.items():
        if not isinstance(f, dict):
            continue
        tgt = "" if f["target"] is None else f"target {f['target']:g}"
        verdict = "" if f["reached"] is None else ("reached" if f["reached"] else "NOT reached")
        print(f"  {name:<26} {f['median']:10.4g} {f['unit']:<12} (min {f['min']:.4g}, max "
              f"{f['max']:.4g}) {tgt} {verdict}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a smoke run (0.2 s runs, 1 round)")
    ap.add_argument("--rounds", type=int, default=None, help="rounds (default 3)")
    ap.add_argument("--duration", type=float, default=None, help="seconds per run (default 2)")
    ap.add_argument("--baseline", default=None, metavar="FILE",
                    help="another version of envs/arm/lockstep.py to time in the same rounds")  # fmt: skip
    ap.add_argument("--profile", action="store_true", help="the tick's stations at N = 4 .. 48")
    a = ap.parse_args()
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):  # one core: no BLAS pool in the batched solves
        if a.profile and a.baseline:
            print_profile_ab(a.duration, a.baseline)
            return
        if a.profile:
            print_profile(a.duration)
            return
        print_figures(bench_lockstep(a.quick, a.rounds, a.duration, a.baseline))


if __name__ == "__main__":
    main()
