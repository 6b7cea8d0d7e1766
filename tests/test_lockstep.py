"""The lockstep engine (avic.envs.arm.lockstep) against the single-run loop, run by run.

The expected traces are the single-run loop's (simulate_arm), the reference the engine
reimplements on rows; the runs mix scenes (plane, slope, a height field with its contact
proxy), controllers (all four arm kinds, NTD on and off, ANFIS σ), a stiffness change and
a run that stops at the force limit.
"""

from __future__ import annotations

import numpy as np
import pytest
from avic.batch import make_jobs, paper_suite
from avic.core.errors import ConfigError
from avic.envs.arm.lockstep import refusal, simulate_lockstep
from avic.envs.arm.run import simulate_arm

# Rounding differences (numpy's batched LU and einsum in the IK against LeanDLS's Cholesky
# and MuJoCo's dot products: ~1e-16 relative in the joint commands) are amplified by the
# hard tool contact (~1e7 N/m) and friction: measured <= 6e-5 N over the 48 paper runs of 2 s,
# <= 1e-7 N over these short ones. 1e-4 N is 5e-6 of the 20 N set point.
ATOL_FORCE = 1e-4  # [N]
ATOL_POS = 1e-8  # [m] (the same differences before the contact stiffness amplifies them)
ATOL_CTL = 1e-3  # controller fields [N, N/s, N s, m/s ...], and relative:
RTOL_CTL = 1e-4  # Δb = bΓ_b/(ê̇ + λ), Δk = kΓ_k/(ê + λ) divide by small rates (measured 3e-6)


def _paper(name: str, kind: str, duration: float):
    for job in make_jobs(paper_suite().override(level="arm")):
        s = job.scenario
        if s.name == name and kind == s.controller.KIND:
            return s.replace(duration=duration)
    raise LookupError(name)


@pytest.fixture(scope="module")
def runs():
    scns = [
        _paper("plane-constant", "aic", 0.8),
        _paper("plane-sine", "pid_p_avic", 0.8),
        _paper("slope-constant", "pid_p_anfis_avic", 0.8),
        _paper("sinusoid-constant", "avic", 0.8),  # a height field: the contact proxy
        _paper("stiffness-change-constant", "pid_p_avic", 0.8),  # k_e: 10 -> 14 kN/m at 0.7 s
    ]
    low = _paper("plane-constant", "pid_p_avic", 0.8)
    scns.append(low.replace(arm=low.arm.replace(force_limit=5.0)))  # stops: 20 N > 5 N
    return scns, simulate_lockstep(scns), [simulate_arm(s) for s in scns]


def test_every_run_equals_its_single_run(runs) -> None:
    scns, lock, single = runs
    for s, a, b in zip(scns, lock, single, strict=True):
        where = f"{s.name}/{s.controller.KIND}"
        assert a.stop_reason == b.stop_reason, where
        assert len(a.t) == len(b.t), where
        np.testing.assert_array_equal(a.t, b.t)
        for name in ("f_meas", "f_true", "fd_smooth", "fd_raw", "k_e"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0,
                                       atol=ATOL_FORCE, err_msg=f"{where} {name}")  # fmt: skip
        for name in ("x", "x_e", "x_ref", "e_hat", "q", "p_tool", "p_ref"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0,
                                       atol=ATOL_POS, err_msg=f"{where} {name}")  # fmt: skip
        np.testing.assert_allclose(a.f_sensor, b.f_sensor, rtol=0, atol=ATOL_FORCE)
        np.testing.assert_allclose(a.f_contact, b.f_contact, rtol=0, atol=ATOL_FORCE)
        np.testing.assert_allclose(a.sensor_age, b.sensor_age, rtol=0, atol=1e-12)
        assert np.mean(a.contact != b.contact) < 0.01, (
            where
        )  # touch-down instants may differ by a tick
        assert a.arm_clearance == pytest.approx(
            b.arm_clearance, abs=ATOL_POS
        )  # the collision guard
        assert set(a.controller) == set(b.controller)
        for k in b.controller:
            np.testing.assert_allclose(a.controller[k], b.controller[k], rtol=RTOL_CTL,
                                       atol=ATOL_CTL, err_msg=f"{where} {k}")  # fmt: skip


def test_the_runs_did_what_they_were_chosen_for(runs) -> None:
    """The comparison covers contact, a stiffness change and a stopped run."""
    _scns, lock, _ = runs
    assert all(tr.f_true.max() > 10.0 for tr in lock[:5])  # in contact, pressing
    assert set(np.unique(lock[4].k_e)) == {10000.0, 14000.0}
    assert "exceeded the limit 5 N" in lock[5].stop_reason
    assert 0 < len(lock[5].t) < len(lock[1].t)


def test_a_broken_engine_differs(runs, monkeypatch) -> None:
    """The comparison can fail: a sensor compensation that forgets the bias term's sign
    (here: a 0.01 N bias the single run does not see) is caught."""
    scns, _, single = runs
    s = scns[0]
    biased = s.replace(arm=s.arm.replace(sensor=s.arm.sensor.replace(bias_force=(0.0, 0.0, 0.01))))
    tr = simulate_lockstep([biased])[0]
    assert np.max(np.abs(tr.f_meas - single[0].f_meas)) > ATOL_FORCE


def test_faults_are_refused() -> None:
    s = _paper("plane-constant", "aic", 0.2)
    faulty = s.replace(arm=s.arm.replace(faults=s.arm.faults.replace(dropout=((0.1, 0.15),))))
    assert refusal(faulty) == "faults are not vectorised"
    assert refusal(s) == ""
    with pytest.raises(ConfigError, match="cannot run in lockstep"):
        simulate_lockstep([s, faulty])


def test_compare_executor_runs_lockstep_and_falls_back(tmp_path, capsys) -> None:
    from avic.batch import Job, read_results_csv, run_suite

    s = _paper("plane-constant", "aic", 0.7)  # in contact from 0.5 s
    faulty = s.replace(
        name="faulty",
        duration=0.2,
        arm=s.arm.replace(faults=s.arm.faults.replace(dropout=((0.1, 0.15),))),
    )
    jobs = [Job.of(s), Job.of(_paper("slope-sine", "avic", 0.2)), Job.of(faulty)]
    res = run_suite(jobs, tmp_path / "cmp", executor="lockstep", plots=False)
    err = capsys.readouterr().err
    assert "2 runs in 2 scenes stepped together" in err
    assert "1 run on the normal path (faults are not vectorised)" in err
    rows = read_results_csv(tmp_path / "cmp" / "results.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "stopped"]  # the dropout blinds the sensor
    assert len(res.rows) == 3
    # the lockstep run's files are a normal run's: its metrics equal the single run's
    single = run_suite([Job.of(s)], tmp_path / "one", executor="local", workers=1, plots=False)
    a = next(r for r in res.rows if r["scenario"] == s.name)
    b = single.rows[0]
    assert a["true_peak_force"] > 5.0
    assert a["true_peak_force"] == pytest.approx(b["true_peak_force"], abs=ATOL_FORCE)
    assert a["meas_iae"] == pytest.approx(b["meas_iae"], rel=1e-6)
