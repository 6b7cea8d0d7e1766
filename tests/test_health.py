"""The health verdict (avic.health): healthy runs, each suspect reason on a trace built
here with a known defect (expected figures by hand), and on real runs of both levels."""

from __future__ import annotations

import json

import numpy as np
import pytest
from avic.core.trace import Trace
from avic.envs.arm.faults import FaultConfig
from avic.health import (
    CHECKS,
    LEVEL_CHECKS,
    HealthConfig,
    assess,
    moving_median,
    segment_median,
)
from avic.runner import run, write_run
from avic.scenario import arm_scenarios, resolve

DT = 0.001


def _trace(n: int = 2000, f_d: float = 20.0, arm: bool = True, **cols) -> Trace:
    """A clean synthetic run: contact from sample 200, force = f_d, tool on its target."""
    t = np.arange(n) * DT
    f = np.where(t >= 0.2, f_d, 0.0)
    c = {
        "t": t, "fd_raw": np.full(n, f_d), "fd_smooth": np.full(n, f_d), "f_meas": f.copy(),
        "f_true": f.copy(), "x": np.zeros(n), "x_e": np.zeros(n), "x_ref": np.zeros(n),
        "e_hat": np.zeros(n), "k_e": np.full(n, 1e4), "contact": t >= 0.2,
    }  # fmt: skip
    if arm:
        p = np.column_stack([0.4 + 0.05 * t, np.zeros(n), np.full(n, 0.1)])
        c.update(q=np.zeros((n, 7)), p_tool=p, p_ref=p.copy(), n_est=np.tile([0, 0, 1.0], (n, 1)),
                 f_sensor=np.zeros((n, 3)), tau_sensor=np.zeros((n, 3)), sensor_age=np.zeros(n))  # fmt: skip
    c.update(cols)
    return Trace(**c)


def _f(tr: Trace, **changes) -> Trace:
    import dataclasses

    return dataclasses.replace(tr, **changes)


def test_a_clean_trace_is_healthy_on_both_levels() -> None:
    for level, arm in (("arm", True), ("1d", False)):
        h = assess(_trace(arm=arm), level)
        assert h.verdict == "healthy", h.reasons
        assert [f.check for f in h.findings] == list(LEVEL_CHECKS[level])
        assert h.reasons == ()
    assert LEVEL_CHECKS["1d"] == ("contact_loss", "peak", "chatter")
    assert set(LEVEL_CHECKS["arm"]) == set(CHECKS)


def test_contact_loss_after_first_contact() -> None:
    tr = _trace()
    c = tr.contact.copy()
    f = tr.f_true.copy()
    c[1000:1003] = False  # 3 of the 1800 samples after first contact: 0.17 % > 0.1 %
    f[1000:1003] = 0.0
    h = assess(_f(tr, contact=c, f_true=f), "1d")
    fl = {x.check: x for x in h.findings}["contact_loss"]
    assert fl.value == pytest.approx(3 / 1780)  # counted from 20 ms after first contact
    assert h.verdict == "suspect"
    assert "contact_loss" in h.suspect_checks
    assert "contact lost 0.17 %" in h.reasons[0]
    # a bounce at the touch-down (within the 20 ms impact window) is the approach's
    c2 = tr.contact.copy()
    c2[205:208] = False
    assert "contact_loss" not in assess(_f(tr, contact=c2), "1d").suspect_checks
    # one sample (0.056 %) is within the 0.1 % threshold
    c[1001:1003] = True
    assert "contact_loss" not in assess(_f(tr, contact=c), "1d").suspect_checks


def test_spikes_departure_from_the_moving_median() -> None:
    tr = _trace()
    f = tr.f_true.copy()
    f[1500] += 2.5  # a 2.5 N one-sample spike: beyond max(2 N, 10 % of 20 N) = 2 N
    h = assess(_f(tr, f_true=f), "arm")
    assert h.suspect_checks == ("spikes",)
    assert {x.check: x.value for x in h.findings}["spikes"] == 1.0
    f[1500] = 20.0 + 1.9  # below the threshold
    assert assess(_f(tr, f_true=f), "arm").verdict == "healthy"
    # a step is not a spike (the median follows it), nor a slow sine
    step = np.where(tr.t >= 1.0, 30.0, tr.f_true)
    sine = tr.f_true + 5.0 * np.sin(2 * np.pi * 2.0 * tr.t) * tr.contact
    for g, fd in ((step, np.where(tr.t >= 1.0, 30.0, 20.0)), (sine, tr.fd_raw)):
        assert "spikes" not in assess(_f(tr, f_true=g, fd_raw=fd), "arm").suspect_checks


def test_a_scheduled_step_that_decays_is_no_spike_but_a_drop_after_it_is() -> None:
    """A stiffness switch at 1.0 s: the force steps +8 N and the controller takes it back
    within ~10 ms (a monotone decay). Across the switch a centred 20 ms median lags that
    (departure ~6 N); within the new segment (avic.health.segment_median) a monotone curve
    is its own median. A one-sample drop 5 ms after the switch still is a spike."""
    tr = _trace()
    t = tr.t
    after = t > 1.0 + 1e-9
    f = np.where(after, 20.0 + 8.0 * np.exp(-(t - 1.0) / 0.005), tr.f_true)
    assert "spikes" in assess(_f(tr, f_true=f), "arm").suspect_checks  # no switch known
    stepped = _f(tr, f_true=f, breakpoints=(1.0,))
    assert "spikes" not in assess(stepped, "arm").suspect_checks
    g = f.copy()
    g[1005] = 0.0
    h = assess(_f(stepped, f_true=g), "arm")
    assert "spikes" in h.suspect_checks
    assert {x.check: x.value for x in h.findings}["spikes"] == 1.0


def test_segment_median_by_hand() -> None:
    f = np.array([0.0, 0.0, 9.0, 5.0, 5.0, 5.0, 0.0])
    t = np.arange(7) * 1.0
    # segments [0, 1, 2] and [3..6] (the sample at the switch time 2.0 is the old one's)
    np.testing.assert_array_equal(segment_median(f, t, (2.0,), 3), [0, 0, 9, 5, 5, 5, 0])
    np.testing.assert_array_equal(segment_median(f, t, (), 3), moving_median(f, 3))


def test_moving_median_by_hand() -> None:
    f = np.array([0.0, 0.0, 9.0, 0.0, 0.0, 1.0, 2.0])
    np.testing.assert_array_equal(moving_median(f, 3), [0, 0, 0, 0, 0, 1, 2])


def test_sensor_blind_nan_or_stale() -> None:
    tr = _trace()
    meas = tr.f_meas.copy()
    meas[800:807] = np.nan  # 7 ms of NaN > 5 ms
    h = assess(_f(tr, f_meas=meas), "arm")
    assert h.suspect_checks == ("sensor_blind",)
    assert {x.check: x.value for x in h.findings}["sensor_blind"] == pytest.approx(0.007)
    age = np.zeros(len(tr))
    age[900:920] = np.arange(20) * DT  # a 20 ms dropout: ages 0..19 ms, 14 of them > 5 ms
    h = assess(_f(tr, sensor_age=age), "arm")
    assert {x.check: x.value for x in h.findings}["sensor_blind"] == pytest.approx(0.014)
    assert h.verdict == "suspect"
    # a slow sensor's hold (age up to 3 ms) is not blindness
    assert assess(_f(tr, sensor_age=(np.arange(len(tr)) % 4) * DT), "arm").verdict == "healthy"


def test_saturation_is_the_tool_falling_behind_its_target_along_the_surface() -> None:
    tr = _trace()
    ref = tr.p_ref.copy()
    ref[1200:1300, 0] += 0.003  # 3 mm ahead along the surface > 2 mm
    h = assess(_f(tr, p_ref=ref), "arm")
    assert h.suspect_checks == ("saturation",)
    assert {x.check: x.value for x in h.findings}["saturation"] == pytest.approx(0.003)
    ref = tr.p_ref.copy()
    ref[1200:1300, 2] -= 0.01  # 10 mm *into* the surface: the impedance command, not an error
    assert assess(_f(tr, p_ref=ref), "arm").verdict == "healthy"


def test_peak_true_force_against_f_d() -> None:
    tr = _trace()
    f = tr.f_true.copy()
    f[300:340] = 20.0 + 13.0 * np.sin(np.linspace(0, np.pi, 40))  # a smooth 33 N overshoot
    h = assess(_f(tr, f_true=f), "1d")
    assert h.suspect_checks == ("peak",)
    assert {x.check: x.value for x in h.findings}["peak"] == pytest.approx(33.0 / 20.0, rel=1e-3)
    f[300:340] = 20.0 + 11.0 * np.sin(np.linspace(0, np.pi, 40))  # 1.55 x: within 1.6
    assert assess(_f(tr, f_true=f), "1d").verdict == "healthy"


def test_chatter_is_high_frequency_energy() -> None:
    tr = _trace()
    c = tr.contact
    # 100 Hz, 1 N amplitude. The centred 21-sample mean of sin(w k) is D sin(w k) with the
    # Dirichlet kernel D = sin(21 w / 2) / (21 sin(w / 2)), so the residual's RMS is
    # (1 - D) / sqrt(2)
    f = tr.f_true + 1.0 * np.sin(2 * np.pi * 100.0 * tr.t) * c
    h = assess(_f(tr, f_true=f), "1d")
    ch = {x.check: x for x in h.findings}["chatter"]
    w = 2 * np.pi * 100.0 * DT
    D = np.sin(21 * w / 2) / (21 * np.sin(w / 2))
    assert ch.value == pytest.approx((1 - D) / np.sqrt(2), rel=0.01)
    assert h.suspect_checks == ("chatter",)
    # the same amplitude at 2 Hz is tracking, not chatter
    f = tr.f_true + 1.0 * np.sin(2 * np.pi * 2.0 * tr.t) * c
    assert assess(_f(tr, f_true=f), "1d").verdict == "healthy"
    # and a decaying step response right after a switch is left out (settle window)
    g = tr.f_true + np.where(tr.t >= 1.0, 20.0 * np.exp(-(tr.t - 1.0) / 0.01)
                             * np.cos(2 * np.pi * 150 * (tr.t - 1.0)), 0.0)  # fmt: skip
    assert "chatter" not in assess(_f(tr, f_true=g, breakpoints=(1.0,)), "1d").suspect_checks
    assert "chatter" in assess(_f(tr, f_true=g), "1d").suspect_checks


def test_thresholds_are_validated_config() -> None:
    from avic.core.errors import ConfigError

    with pytest.raises(ConfigError) as e:
        HealthConfig(peak_ratio_max=0.5)
    assert e.value.field == "peak_ratio_max"


# ----------------------------------------------------------------------------------------
# real runs


def test_shipped_arm_run_is_healthy_and_the_verdict_is_in_metrics_json(tmp_path) -> None:
    res = run(arm_scenarios()["arm-plane"].replace(duration=1.5))
    assert res.health.verdict == "healthy", res.health.reasons
    write_run(res, tmp_path, plots=False)
    rec = json.loads((tmp_path / "metrics.json").read_text())
    assert rec["health"]["verdict"] == "healthy"
    assert set(rec["health"]["figures"]) == set(CHECKS)
    assert 0.0 < rec["cleaning"]["path_fraction"] <= 1.0


def test_a_blind_sensor_run_is_stopped_and_suspect() -> None:
    scn = arm_scenarios()["arm-plane"].replace(duration=1.0)
    scn = scn.replace(arm=scn.arm.replace(faults=FaultConfig(nan=((0.7, 0.715),))))
    res = run(scn)
    assert res.status == "ok"  # 15 ms < the 20 ms timeout: ridden through
    assert res.health.suspect_checks == ("sensor_blind",)


def test_paper_1d_run_is_healthy() -> None:
    res = run(resolve("plane-constant"))
    assert res.health.verdict == "healthy", res.health.reasons


def test_verdict_text_for_the_viewer_matches_the_runner() -> None:
    from avic.core.config import to_dict
    from avic.health import verdict_text

    scn = arm_scenarios()["arm-plane"].replace(duration=1.0)
    scn = scn.replace(arm=scn.arm.replace(faults=FaultConfig(nan=((0.7, 0.715),))))
    res = run(scn)
    assert verdict_text(res.trace, to_dict(scn)) == res.health.line()
    assert res.health.line().startswith("health: suspect: sensor blind")
