"""scripts/benchmark.py: the quick run completes and reports every figure (nothing timed).

Only what is stable on a loaded 2-core machine: the figures are measured, not compared to
their targets here.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "benchmark.py"

EXPECTED_FIGURES = (
    "arm_rtf_200hz", "arm_rtf_1khz", "bare_rtf", "bare_ratio_200hz", "bare_ratio_1khz",
    "bare_ratio_full_200hz", "bare_ratio_full_1khz", "bare_ratio_lean_200hz",
    "bare_ratio_lean_1khz", "floor_ratio_200hz", "floor_ratio_1khz", "floor_ik_ratio_200hz", "floor_ik_ratio_1khz", "floor_ctl_ratio_200hz",
    "floor_ctl_ratio_1khz", "rerun_ratio", "oned_suite_s", "anfis_eval_us", "anfis_train_s", "batch_jobs_per_s_1",
    "batch_jobs_per_s_2", "batch_speedup", "ray_overhead_ms", "ray_init_s", "mem_arm_run_mb",
    "mem_compare_small_mb", "mem_compare_large_mb", "mem_growth_mb", "trace_mb_per_min",
)  # fmt: skip


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--json", str(out)],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "figure" in proc.stdout
    assert "reached" in proc.stdout
    return json.loads(out.read_text())


def _keys() -> tuple[str, ...]:
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        import benchmark
    finally:
        sys.path.remove(str(SCRIPT.parent))
    return benchmark.FIGURE_KEYS


def test_quick_benchmark_writes_every_figure(quick: dict) -> None:
    figures = quick["figures"]
    # the figures docs/performance.md reports, written here (not read from the script), in
    # order; the figures of scripts/bench_batch.py's sections follow them
    assert tuple(figures)[: len(EXPECTED_FIGURES)] == EXPECTED_FIGURES == _keys()
    for key, f in figures.items():
        assert {"median", "min", "max", "samples", "unit", "target", "reached", "note",
                "load"} <= set(f)  # fmt: skip
        # Ray is optional
        if key.startswith("ray_") and f["median"] is None:
            assert f["note"], key
            continue
        assert f["median"] is not None, key
        assert f["min"] <= f["median"] <= f["max"], key
        if f["target"] is not None:
            assert f["reached"] in (True, False), key
    assert quick["quick"] is True


def test_bare_rate_replays_the_run_on_its_scene(quick: dict) -> None:
    """Bare stepping replays the loop's own run: same model, same final state bit for bit."""
    for label in ("200hz", "1khz"):
        case = quick["details"]["arm_cases"][label]
        assert case["replay_diff"] == 0.0
        assert case["links_off"]  # the run had the arm's links out of collisions ...
        assert case["replay_full_diff"] == 0.0  # ... and no link came near: the same run
        assert case["model"]["nq"] == 8  # seven arm joints and the surface's slide
        assert case["physics_steps"] == case["ticks"] * (5 if label == "200hz" else 1)
        f = quick["figures"][f"bare_ratio_{label}"]
        assert len(f["samples"]) == quick["rounds"]
        assert "replay identical" in f["note"]
        # the floor probe steps the replay's physics (the recorded controls) beside its work
        assert "the replay's bit for bit" in quick["figures"][f"floor_ratio_{label}"]["note"]
        # ... and its controller probe runs the run's controller sequence: the same ê
        assert "ê the run's bit for bit" in quick["figures"][f"floor_ctl_ratio_{label}"]["note"]


def test_station_profile_adds_up(quick: dict) -> None:
    from avic.envs.arm.run import LoopProfile

    for name in ("200hz", "1khz", "200hz_anfis"):
        st = quick["stations"][name]
        assert set(st) == {*LoopProfile.STATIONS, "total"}
        assert all(v["median"] >= 0.0 for v in st.values())


def test_trace_diff_tells_equal_runs_from_different_ones() -> None:
    """scripts/trace_diff.py's comparison: the same arrays and stops pass; one array one ulp
    off, a changed stop reason or a missing run each fail and are named."""
    import numpy as np

    sys.path.insert(0, str(SCRIPT.parent))
    try:
        import trace_diff
    finally:
        sys.path.remove(str(SCRIPT.parent))
    a = {("single", "arm-plane", "200 Hz"): {"f_meas": np.array([1.0, 2.0]), "stop": ""},
         ("lockstep", "plane-constant", "aic"): {"f_meas": np.array([3.0]), "stop": "x"}}  # fmt: skip
    same, lines = trace_diff.compare(a, {k: dict(v) for k, v in a.items()})
    assert same
    assert "single    f_meas  1/1 the same bit for bit" in lines
    b = {k: dict(v) for k, v in a.items()}
    b["single", "arm-plane", "200 Hz"]["f_meas"] = np.array([1.0, np.nextafter(2.0, 3.0)])
    same, lines = trace_diff.compare(a, b)
    assert not same
    assert "single    f_meas  0/1 the same bit for bit, largest difference 4.44e-16" in lines
    c = {k: dict(v) for k, v in a.items()}
    c["lockstep", "plane-constant", "aic"]["stop"] = "y"
    same, lines = trace_diff.compare(a, c)
    assert not same
    assert any(ln.startswith("stop reason differs") for ln in lines)
    same, lines = trace_diff.compare(
        a, {("single", "arm-plane", "200 Hz"): a["single", "arm-plane", "200 Hz"]}
    )
    assert not same
    assert lines[0].startswith("runs differ")
