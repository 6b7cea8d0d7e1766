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
    Finding,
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


# ----------------------------------------------------------------------------------------
# every figure as a run reports it: value, threshold, unit and line, by hand


def _finding(tr: Trace, level: str, check: str) -> Finding:
    return {x.check: x for x in assess(tr, level).findings}[check]


def test_each_finding_is_recorded_as_computed_by_hand() -> None:
    """Each check on a trace with one known defect: the figure, its threshold and unit, the
    verdict and the line `avic run`, metrics.json and summary.md show (what a user reads)."""
    tr = _trace()
    c, f = tr.contact.copy(), tr.f_true.copy()
    c[1000:1089], f[1000:1089] = False, 0.0  # 89 of the 1780 samples after the impact window
    x = _finding(_f(tr, contact=c, f_true=f), "1d", "contact_loss")
    assert (x.value, x.limit, x.unit, x.suspect) == (pytest.approx(0.05), 0.001, "fraction", True)
    assert x.text == "contact lost 5.00 % of the time after first contact (> 0.1 %)"
    f = tr.f_true.copy()
    f[1000] += 5.0
    x = _finding(_f(tr, f_true=f), "arm", "spikes")
    assert (x.value, x.limit, x.unit, x.suspect) == (1.0, 0.0, "samples", True)
    assert x.text == ("1 force spike samples (largest departure 5.0 N from the 20 ms moving "
                      "median, threshold max(2 N, 10 % of f_d))")  # fmt: skip
    meas = tr.f_meas.copy()
    meas[800:807] = np.nan
    x = _finding(_f(tr, f_meas=meas), "arm", "sensor_blind")
    assert (x.value, x.limit, x.unit, x.suspect) == (pytest.approx(0.007), 0.005, "s", True)
    assert x.text == "sensor blind (NaN or older than 5 ms) for 7 ms (> 5 ms)"
    ref = tr.p_ref.copy()
    ref[1200:1300, 0] += 0.003
    x = _finding(_f(tr, p_ref=ref), "arm", "saturation")
    assert (x.value, x.limit, x.unit, x.suspect) == (pytest.approx(0.003), 0.002, "m", True)
    assert x.text == ("IK or servo saturation: the tool was 3.0 mm from its target along the "
                      "surface (> 2 mm)")  # fmt: skip
    x = _finding(_f(tr, arm_clearance=0.003), "arm", "arm_clearance")
    assert (x.value, x.limit, x.unit, x.suspect) == (0.003, 0.005, "m", True)
    assert x.text == ("an arm link came within 3.0 mm of the surface (< 5 mm; the tool's force "
                      "is not all the surface carried)")  # fmt: skip
    f = tr.f_true.copy()
    f[300:340] = 20.0 + 13.0 * np.sin(np.linspace(0, np.pi, 40))
    x = _finding(_f(tr, f_true=f), "1d", "peak")
    assert (x.unit, x.limit, x.suspect) == ("f_d", 1.6, True)
    assert (
        x.text
        == f"peak true force {f.max():.1f} N is {f.max() / 20:.2f} x the largest f_d 20 N (> 1.6 x)"
    )
    assert x.text.startswith("peak true force 33.0 N is 1.65 x")
    g = tr.f_true + 1.0 * np.sin(2 * np.pi * 100.0 * tr.t) * tr.contact
    x = _finding(_f(tr, f_true=g), "1d", "chatter")
    assert (x.limit, x.unit, x.suspect) == (0.5, "N", True)  # max(0.5 N, 2.5 % of 20 N)
    assert x.text == f"chatter: {x.value:.2f} N RMS of the force above ~50 Hz (> 0.5 N)"


def test_each_check_at_its_threshold_is_healthy_and_just_beyond_it_is_not() -> None:
    """The thresholds are strict (a figure equal to its limit passes), built so that the
    figure equals the limit exactly in floating point."""
    # contact loss: 1000 samples after the impact window, 1 of them out: 0.001 = the limit
    tr = _trace(n=1220)
    c = tr.contact.copy()
    c[700] = False
    assert _finding(_f(tr, contact=c), "1d", "contact_loss").suspect is False
    c[701] = False
    assert _finding(_f(tr, contact=c), "1d", "contact_loss").suspect is True
    tr = _trace()
    # a departure of exactly max(2 N, 10 % of 20 N) = 2 N is no spike; 2.5 N is
    f = tr.f_true.copy()
    f[1000] = 22.0
    assert _finding(_f(tr, f_true=f), "arm", "spikes").value == 0.0
    # 5 ms blind is the limit; 6 ms is beyond it
    meas = tr.f_meas.copy()
    meas[800:805] = np.nan
    assert _finding(_f(tr, f_meas=meas), "arm", "sensor_blind").suspect is False
    meas[805] = np.nan
    assert _finding(_f(tr, f_meas=meas), "arm", "sensor_blind").suspect is True
    # the tool exactly 2 mm from its target along the surface (an exact 0.002)
    p = np.zeros((len(tr), 3))
    ref = p.copy()
    ref[1200:1300, 0] = 0.002
    x = _finding(_f(tr, p_tool=p, p_ref=ref), "arm", "saturation")
    assert (x.value, x.suspect) == (0.002, False)
    ref[1200, 0] = 0.0021
    assert _finding(_f(tr, p_tool=p, p_ref=ref), "arm", "saturation").suspect is True
    # an error within the first 50 ms (tracking_skip: the start-up) is not saturation
    ref = p.copy()
    ref[10:40, 0] = 0.01
    assert _finding(_f(tr, p_tool=p, p_ref=ref), "arm", "saturation").value == 0.0
    # a link exactly at the 5 mm clearance passes
    assert _finding(_f(tr, arm_clearance=0.005), "arm", "arm_clearance").suspect is False
    assert _finding(_f(tr, arm_clearance=0.0049), "arm", "arm_clearance").suspect is True
    # a peak of exactly 1.6 x f_d (32 N over 20 N) passes; 32.1 N does not
    f = tr.f_true.copy()
    f[500] = 32.0
    x = _finding(_f(tr, f_true=f), "1d", "peak")
    assert (x.value, x.suspect) == (1.6, False)
    f[500] = 32.1
    assert _finding(_f(tr, f_true=f), "1d", "peak").suspect is True


def test_checks_without_a_figure_say_so() -> None:
    """A run that never touches, a zero f_d, an arm trace without tool poses: the figure is
    NaN (not measurable) and not suspect, not a made-up 0 or a false alarm; a small but
    positive f_d is a figure."""
    never = _trace(contact=np.zeros(2000, dtype=bool), f_true=np.zeros(2000))
    x = _finding(never, "1d", "contact_loss")
    assert np.isnan(x.value) and x.suspect is False  # noqa: PT018
    zero = _trace(f_d=0.0)
    x = _finding(zero, "1d", "peak")
    assert (np.isnan(x.value), x.limit, x.unit, x.suspect, x.text) == (True, 1.6, "f_d", False, "")
    small = _trace(f_d=0.5)  # 0.5 N: the peak is 1 x f_d
    assert _finding(small, "1d", "peak").value == 1.0
    bare = _trace(arm=False)
    x = _finding(bare, "arm", "saturation")
    assert (np.isnan(x.value), x.limit, x.unit, x.suspect, x.text) == (True, 0.002, "m", False, "")
    x = _finding(bare, "arm", "arm_clearance")  # not measured
    assert np.isnan(x.value) and x.suspect is False  # noqa: PT018


def test_the_verdict_line_and_record() -> None:
    """`avic run`'s line and metrics.json's record of a healthy and a suspect run."""
    tr = _trace()
    h = assess(tr, "arm")
    assert h.line() == "health: healthy"
    assert h.as_dict()["verdict"] == "healthy"
    assert h.as_dict()["reasons"] == []
    meas = tr.f_meas.copy()
    meas[800:807] = np.nan
    h = assess(_f(tr, f_meas=meas, arm_clearance=0.003), "arm")
    lines = ["sensor blind (NaN or older than 5 ms) for 7 ms (> 5 ms)",
             "an arm link came within 3.0 mm of the surface (< 5 mm; the tool's force is not "
             "all the surface carried)"]  # fmt: skip
    assert h.line() == "health: suspect: " + "; ".join(lines)
    rec = h.as_dict()
    assert rec["verdict"] == "suspect"
    assert rec["reasons"] == lines
    assert rec["figures"]["arm_clearance"] == {
        "check": "arm_clearance", "value": 0.003, "limit": 0.005, "unit": "m", "suspect": True,
        "text": lines[1]}  # fmt: skip


def test_verdict_text_uses_the_runners_stale_bound_for_a_slow_sensor() -> None:
    """The viewer's verdict (from the scenario as plain data) is the runner's: a 100 Hz
    sensor holds a reading 10 ms, so a reading counts stale only past 10 + 1 ms (one sensor
    and one control period), not past the default 5 ms. A 20 ms dropout (ages 0..19 ms) is
    then blind 8 ms; the defaults when the plain data leave the rates out are 1 kHz and 1 ms."""
    from avic.core.config import to_dict
    from avic.health import verdict_text
    from avic.runner import health_of

    tr = _trace()
    age = (np.arange(len(tr)) % 10) * DT  # a 100 Hz sensor's hold: 0..9 ms
    age[900:920] = np.arange(20) * DT
    tr = _f(tr, sensor_age=age)
    arm = arm_scenarios()["arm-plane"]
    slow = arm.replace(arm=arm.arm.replace(sensor=arm.arm.sensor.replace(rate_hz=100.0)))
    want = "health: suspect: sensor blind (NaN or older than 11 ms) for 8 ms (> 5 ms)"
    assert health_of(slow, tr).line() == want
    assert verdict_text(tr, to_dict(slow)) == want
    # the defaults (1 kHz, 1 ms): stale past 5 ms, so the 100 Hz hold itself is blind
    assert verdict_text(tr, {"level": "arm", "arm": {}}).startswith(
        "health: suspect: sensor blind (NaN or older than 5 ms) for "
    )
    assert verdict_text(tr, {"level": "arm"}) == verdict_text(tr, {"level": "arm", "arm": {}})
    # a 1-D run has no sensor check at all; "1d" is the default level
    assert verdict_text(_trace(arm=False), {}) == "health: healthy"
    one = _trace(arm=False, contact=np.r_[np.zeros(200, bool), np.ones(1800, bool)])
    c = one.contact.copy()
    c[1000:1089] = False
    assert verdict_text(_f(one, contact=c), {}).startswith("health: suspect: contact lost")


def test_the_array_helpers_by_hand() -> None:
    from avic.health import _odd_window, moving_average

    # an odd window of at least one sample
    assert [_odd_window(w, 0.001) for w in (0.0001, 0.002, 0.0205, 0.021)] == [1, 3, 21, 21]
    # empty input, a one-sample window
    assert moving_median(np.array([]), 5).size == 0
    assert moving_average(np.array([]), 5).size == 0
    f = np.array([1.0, 2.0, 4.0, 8.0, 16.0])
    np.testing.assert_array_equal(moving_average(f, 1), f)
    # centred 3-sample mean with the edges padded: (1+1+2)/3, (1+2+4)/3, ...
    np.testing.assert_allclose(moving_average(f, 3), [4 / 3, 7 / 3, 14 / 3, 28 / 3, 40 / 3])
    # segments (times from 1 s, every 0.5 s; a sample belongs to the segment after a
    # switch when it comes more than half a step after it): a switch at 1.65 s cuts before
    # sample 2 (2.0 s), one at 1.8 s before sample 3, one at the first sample's time before
    # sample 1; each segment's 3-sample median padded at its own edges
    t = 1.0 + np.arange(6) * 0.5
    g = np.array([0.0, 9.0, 0.0, 9.0, 9.0, 0.0])
    np.testing.assert_array_equal(segment_median(g, t, (), 3), [0, 0, 9, 9, 9, 0])
    np.testing.assert_array_equal(segment_median(g, t, (1.65,), 3), [0, 9, 0, 9, 9, 0])
    np.testing.assert_array_equal(segment_median(g, t, (1.8,), 3), [0, 0, 0, 9, 9, 0])
    np.testing.assert_array_equal(segment_median(g, t, (1.0,), 3), [0, 9, 9, 9, 9, 0])


def test_assess_short_traces_and_a_late_start() -> None:
    """One sample: no figures; two: every check runs; a trace whose time starts at 10 s
    (a recorded tail) measures its step from the samples, not from zero."""
    tr = _trace()
    assert assess(_f(tr, **{k: v[:1] for k, v in _cols(tr).items()}), "arm").findings == ()
    two = assess(_f(tr, **{k: v[:2] for k, v in _cols(tr).items()}), "arm")
    assert [x.check for x in two.findings] == list(LEVEL_CHECKS["arm"])
    late = _f(tr, t=tr.t + 10.0)
    meas = late.f_meas.copy()
    meas[800:807] = np.nan
    x = _finding(_f(late, f_meas=meas), "arm", "sensor_blind")
    assert x.value == pytest.approx(0.007)


def _cols(tr: Trace) -> dict[str, np.ndarray]:
    import dataclasses

    return {f.name: getattr(tr, f.name) for f in dataclasses.fields(tr)
            if isinstance(getattr(tr, f.name), np.ndarray)}  # fmt: skip


def test_spike_thresholds_and_the_touch_down_window() -> None:
    """The spike threshold is max(2 N, 10 % of |f_d|): at f_d = 40 N a 3 N departure is
    within 4 N; a departure inside the 20 ms touch-down window is the impact's, not a spike;
    one after it is."""
    tr = _trace(f_d=40.0)
    f = tr.f_true.copy()
    f[1000] += 3.0
    assert _finding(_f(tr, f_true=f), "arm", "spikes").value == 0.0
    f[1000] += 1.5  # 4.5 N
    assert _finding(_f(tr, f_true=f), "arm", "spikes").value == 1.0
    g = _trace().f_true.copy()
    g[210] = 0.0  # 10 ms after first contact (sample 200)
    assert _finding(_f(_trace(), f_true=g), "arm", "spikes").value == 0.0
    g[225] = 0.0  # 25 ms after
    assert _finding(_f(_trace(), f_true=g), "arm", "spikes").value == 1.0


def test_saturation_needs_every_pose_column() -> None:
    tr = _trace()
    for missing in ("p_tool", "p_ref", "n_est"):
        x = _finding(_f(tr, **{missing: None}), "arm", "saturation")
        assert np.isnan(x.value), missing
        assert x.suspect is False


def test_verdict_text_reads_the_control_period() -> None:
    """With a 5 ms control period the stale bound of a 100 Hz sensor is 10 + 5 = 15 ms: a
    25 ms dropout (ages 0..24 ms) is blind 9 ms; the runner says the same."""
    from avic.core.config import to_dict
    from avic.health import verdict_text
    from avic.runner import health_of

    tr = _trace()
    age = (np.arange(len(tr)) % 10) * DT
    age[900:925] = np.arange(25) * DT
    tr = _f(tr, sensor_age=age)
    arm = arm_scenarios()["arm-plane"]
    scn = arm.replace(arm=arm.arm.replace(control_dt=0.005,
                                          sensor=arm.arm.sensor.replace(rate_hz=100.0)))  # fmt: skip
    want = "health: suspect: sensor blind (NaN or older than 15 ms) for 9 ms (> 5 ms)"
    assert health_of(scn, tr).line() == want
    assert verdict_text(tr, to_dict(scn)) == want
