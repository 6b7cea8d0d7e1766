"""Metrics on short hand-made signals whose every value is computed here by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic import metrics

DT = 0.1


def _t(n: int) -> np.ndarray:
    return np.arange(n) * DT


def test_settling_time_edges() -> None:
    t = _t(6)
    # |err| > band at samples 0..2, inside from sample 3 on: settled at t[3] − t[0]
    err = np.array([5.0, -3.0, 0.5, 0.05, -0.05, 0.0])
    assert metrics.settling_time(t, err, 0.1) == pytest.approx(0.3)
    assert metrics.settling_time(t + 2.0, err, 0.1) == pytest.approx(0.3)  # from t[0]
    assert metrics.settling_time(t, np.zeros(6), 0.1) == 0.0  # always inside
    assert math.isnan(metrics.settling_time(t, err[::-1], 0.1))  # last sample outside
    assert math.isnan(metrics.settling_time(t[:0], err[:0], 0.1))  # no samples
    # the band edge counts as inside
    assert metrics.settling_time(t[:3], np.array([0.2, 0.1, -0.1]), 0.1) == pytest.approx(0.1)


def test_segment_metrics_by_hand() -> None:
    t = _t(10)  # 0.0 .. 0.9
    f_d = np.full(10, 10.0)
    f = np.array([0, 0, 4, 12, 11, 10.5, 10.05, 9.95, 10.0, 10.1])
    s = metrics.segment_metrics(t, f_d, f, 0.0, 1.0, after=0.2)
    assert s.t_start == 0.0
    assert s.t_end == 1.0
    assert s.overshoot == pytest.approx(2.0)  # 12 − 10
    # band max(2 % of 10, 0.1) = 0.2 N: inside from sample 6 (0.05) on
    assert s.settling_time == pytest.approx(0.6)
    # last 0.2 s: samples at t >= 0.7 (0.7, 0.8, 0.9): e = −0.05, 0, 0.1
    assert s.ss_error == pytest.approx((0.05 + 0.0 + 0.1) / 3)
    assert s.ss_bias == pytest.approx((-0.05 + 0.0 + 0.1) / 3)
    # overshoot only from `after` on, and in the step's direction
    early = metrics.segment_metrics(t, f_d, f, 0.0, 1.0, after=0.5)
    assert early.overshoot == pytest.approx(0.5)  # max over t >= 0.5: 10.5 − 10
    down = metrics.segment_metrics(t, f_d, f, 0.0, 1.0, after=0.2, direction=-1.0)
    assert down.overshoot == pytest.approx(10.0 - 4.0)  # from t = 0.2 on (0 N before)
    none = metrics.segment_metrics(t, f_d, f, 0.0, 1.0, after=5.0)
    assert none.overshoot == 0.0  # no sample after first contact
    # a later segment's settling time counts from its own start, t0, not its first sample
    late = metrics.segment_metrics(t, f_d, f, 0.25, 1.0, after=0.0)
    assert late.settling_time == pytest.approx(0.6 - 0.25)
    empty = metrics.segment_metrics(t, f_d, f, 2.0, 3.0)
    assert all(math.isnan(v) for v in (empty.overshoot, empty.settling_time, empty.ss_error,
                                       empty.ss_bias))  # fmt: skip
    assert (empty.t_start, empty.t_end) == (2.0, 3.0)


def test_settling_band_floor_and_relative_part() -> None:
    t = _t(5)
    small = metrics.segment_metrics(t, np.full(5, 2.0), np.array([0, 0, 2.15, 2.09, 2.0]), 0, 1)
    assert small.settling_time == pytest.approx(0.3)  # band 0.1 N (2 % of 2 N is 0.04)
    big = metrics.segment_metrics(t, np.full(5, 50.0), np.array([0, 0, 50.9, 50.95, 50.0]), 0, 1)
    assert big.settling_time == pytest.approx(0.2)  # band 1 N = 2 % of 50 N


def test_step_direction() -> None:
    t = _t(8)
    up = np.array([10, 10, 10, 10, 20, 20, 20, 20.0])
    down = up[::-1].copy()
    assert metrics._direction(t, up, 0.4) == 1.0
    assert metrics._direction(t, down, 0.4) == -1.0
    assert metrics._direction(t, down, 0.1) == 1.0  # too early to see a step
    assert metrics._direction(t, down, 5.0) == 1.0  # past the end
    # a smooth fall of 1 N per sample is drift, not a step: the jump must beat 10× drift
    smooth = np.array([20, 19, 18, 17, 16, 15, 14, 13.0])
    assert metrics._direction(t, smooth, 0.4) == 1.0
    steep = np.array([20, 19.9, 19.8, 19.7, 17.0, 16.9, 16.8, 16.7])
    assert metrics._direction(t, steep, 0.4) == -1.0  # 2.7 N > 10 × 0.1 N


def test_compute_by_hand() -> None:
    t = _t(10)
    f_d = np.array([10, 10, 10, 10, 10, 20, 20, 20, 20, 20.0])
    contact = np.array([0, 0, 1, 1, 1, 1, 0, 1, 1, 1], dtype=bool)
    f = np.array([0, 0, 9, 11, 10, 22, 0, 19, 21, 20.0])
    m = metrics.compute(t, f_d, f, contact, breakpoints=(0.5, 7.0))
    e = (f - f_d)[2:]  # from first contact (t = 0.2)
    assert m.t_first_contact == pytest.approx(0.2)
    assert m.rmse == pytest.approx(math.sqrt(np.mean(e**2)))
    assert m.iae == pytest.approx(np.sum(np.abs(e)) * DT)
    assert m.peak_force == 22.0
    assert m.t_out_of_contact == pytest.approx(0.1)  # one sample out after first contact
    assert len(m.segments) == 2  # 7.0 s is past the end: ignored
    assert [s.t_start for s in m.segments] == [0.0, 0.5]
    assert m.segments[1].t_end == pytest.approx(1.0)  # t[-1] + dt
    assert [s.overshoot for s in m.segments] == pytest.approx([1.0, 2.0])
    assert m.overshoot == pytest.approx(2.0)
    assert m.settling_time == m.segments[0].settling_time
    # whole-run steady state: the last 0.2 s (t >= 0.7): e = −1, 1, 0
    assert m.ss_error == pytest.approx(2.0 / 3)
    assert m.ss_bias == pytest.approx(0.0, abs=1e-12)
    d = m.as_dict("true_")
    assert d["true_overshoot"] == m.overshoot
    assert d["true_seg1_overshoot"] == pytest.approx(2.0)
    assert d["true_seg0_t_start"] == 0.0
    assert "true_segments" not in d
    assert metrics.compute(t, f_d, f, contact).as_dict()["seg0_t_end"] == pytest.approx(1.0)


def test_compute_without_contact() -> None:
    t = _t(5)
    m = metrics.compute(t, np.full(5, 10.0), np.zeros(5), np.zeros(5, dtype=bool))
    assert math.isnan(m.t_first_contact)
    assert math.isnan(m.rmse)
    assert math.isnan(m.iae)
    assert math.isnan(m.t_out_of_contact)
    assert m.overshoot == 0.0  # nothing counts before a first contact
    assert m.peak_force == 0.0
    assert m.ss_error == pytest.approx(10.0)


def test_noise_sigma_of_white_noise_and_of_smooth_signals() -> None:
    rng = np.random.default_rng(3)
    noise = 0.3 * rng.standard_normal(20000)
    # rel 3 %: the MAD estimate of σ from 20 000 samples (its spread is ~1 %)
    assert metrics.noise_sigma(20.0 + noise) == pytest.approx(0.3, rel=0.03)
    ramp = np.linspace(0.0, 50.0, 1000)
    assert metrics.noise_sigma(ramp) == pytest.approx(0.0, abs=1e-12)  # a line: d² = 0
    spiky = 20.0 + noise[:2000].copy()
    spiky[::100] += 50.0  # 1 % impacts barely move the median
    assert metrics.noise_sigma(spiky) == pytest.approx(0.3, rel=0.1)
    assert metrics.noise_sigma(np.array([1.0, 5.0, -3.0, 8.0])) == 0.0  # fewer than 5 samples
    # by hand: d² = (0, 1, 2, 3, 4), median 2, MAD 1 → σ = 1.4826 / √6 (normal MAD factor)
    f = np.array([0.0, 0.0, 0.0, 1.0, 4.0, 10.0, 20.0])
    assert metrics.noise_sigma(f) == pytest.approx(1.4826 / math.sqrt(6), rel=1e-4)
    assert metrics.noise_sigma(f[:5]) == pytest.approx(1.4826 * 1.0 / math.sqrt(6), rel=1e-4)


def test_settle_band_is_the_largest_of_its_three_parts() -> None:
    assert metrics.settle_band(np.full(4, 50.0), 0.0) == pytest.approx(1.0)  # 2 % of 50 N
    assert metrics.settle_band(np.full(4, -50.0), 0.0) == pytest.approx(1.0)  # of |f_d|
    assert metrics.settle_band(np.full(4, 2.0), 0.0) == pytest.approx(0.1)  # the floor
    assert metrics.settle_band(np.full(4, 2.0), 0.4) == pytest.approx(2.0)  # 5 σ
    assert metrics.settle_band(np.array([]), 0.0) == pytest.approx(0.1)


def test_segment_steps_peak_and_contact_loss() -> None:
    t = _t(10)
    f_d = np.array([10, 10, 10, 10, 10, 20, 20, 20, 20, 20.0])
    k_e = np.array([1e4] * 7 + [2e4] * 3)
    contact = np.array([0, 0, 1, 1, 1, 1, 0, 0, 1, 1], dtype=bool)
    f = np.array([0, 0, 9, 11, 10, 22, 0, 0, 21, 20.0])
    m = metrics.compute(t, f_d, f, contact, breakpoints=(0.5, 0.7), k_e=k_e)
    s0, s1, s2 = m.segments
    assert (s0.f_d_step, s1.f_d_step, s2.f_d_step) == (0.0, 10.0, 0.0)
    assert (s0.k_e_step, s1.k_e_step, s2.k_e_step) == (0.0, 0.0, 1e4)
    assert s0.t_peak == pytest.approx(0.3)  # 11 N at 0.3 s
    assert s1.t_peak == pytest.approx(0.5)
    assert s2.t_peak == pytest.approx(0.8)
    assert s1.t_out_of_contact == pytest.approx(0.1)
    assert s2.t_out_of_contact == pytest.approx(0.1)
    assert s0.t_out_of_contact == pytest.approx(0.0)  # the approach is not a loss
    assert math.isnan(metrics.compute(t, f_d, f, contact, breakpoints=(0.5,)).segments[1].k_e_step)
    below = metrics.compute(t, f_d, np.minimum(f, f_d), contact)
    assert below.overshoot == 0.0
    assert math.isnan(below.segments[0].t_peak)  # no overshoot, no peak time


def test_steady_window_includes_its_first_sample() -> None:
    # times chosen so that t[-1] − 0.2 is exactly a sample (1.2 − 0.2 == 1.0 in floats)
    t = np.array([0.6, 0.8, 1.0, 1.2])
    s = metrics.segment_metrics(t, np.zeros(4), np.array([9.0, 9.0, 3.0, 1.0]), 0.6, 1.4)
    assert s.ss_bias == pytest.approx(2.0)  # the samples at 1.0 and 1.2 s
    assert s.f_d_step == 0.0  # the defaults: no step
    assert math.isnan(s.k_e_step)  # unknown unless given
    assert math.isnan(s.t_out_of_contact)  # no contact flags given
    empty = metrics.segment_metrics(
        t, np.zeros(4), np.zeros(4), 5.0, 6.0, f_d_step=3.0, k_e_step=5.0
    )
    assert (empty.f_d_step, empty.k_e_step) == (3.0, 5.0)


def test_contact_loss_of_tiny_segments() -> None:
    one = metrics.segment_metrics(np.array([0.0]), np.ones(1), np.zeros(1), 0.0, 1.0,
                                  contact=np.array([False]))  # fmt: skip
    assert one.t_out_of_contact == 0.0  # one sample: no time step to count
    two = metrics.segment_metrics(np.array([0.0, 0.1]), np.ones(2), np.zeros(2), 0.0, 1.0,
                                  contact=np.array([False, False]))  # fmt: skip
    assert two.t_out_of_contact == pytest.approx(0.2)


def test_step_detection_by_hand() -> None:
    t = _t(8)
    at2 = np.array([10, 10, 20, 20, 20, 20, 20, 20.0])
    assert metrics._step(t, at2, 0.2) == pytest.approx(10.0)  # at the third sample: seen
    assert metrics._step(t, at2, 0.1) == 0.0  # too early to tell a step from drift
    steep = np.array([20, 19.9, 19.7, 17.5, 17.5, 17.5, 17.5, 17.5])
    # jump −2.2 N against a drift of 0.2 N per sample: a step (−2.2 > 10 × 0.2)
    assert metrics._step(t, steep, 0.3) == pytest.approx(-2.2)
    assert metrics._direction(t, steep, 0.3) == -1.0
    edge = np.array([0, 0, 1.0, 1.1, 2.15, 2.15, 2.15, 2.15])
    # jump 1.05 N against a drift of 0.1 N: between 10× and 11× the drift: still a step
    assert metrics._step(t, edge, 0.4) == pytest.approx(1.05)
    tiny = np.array([5, 5, 5, 5, 5.5, 5.5, 5.5, 5.5])
    assert metrics._step(t, tiny, 0.4) == pytest.approx(0.5)  # no drift: any jump is a step
    assert metrics._step(t, tiny, 9.0) == 0.0  # past the end


def test_stiffness_step_by_hand() -> None:
    t = _t(5)
    k_e = np.array([1e4, 2e4, 2.5e4, 2.5e4, 2.5e4])
    f = np.full(5, 10.0)  # [N] before each switch: the kick is f Δk_e / k_e⁻
    assert metrics._k_e_change(t, k_e, f, 0.1) == pytest.approx((1e4, 10.0))  # second sample
    assert metrics._k_e_change(t, k_e, f, 0.2) == pytest.approx((5e3, 2.5))  # vs the one before
    assert metrics._k_e_change(t, k_e, f, 0.0) == (0.0, 0.0)
    assert metrics._k_e_change(t, k_e, f, 0.5) == (0.0, 0.0)  # past the end
    assert metrics._k_e_change(t, k_e, f, 7.0) == (0.0, 0.0)
    assert all(math.isnan(v) for v in metrics._k_e_change(t, None, f, 0.1))


def test_compute_on_degenerate_runs_without_warnings() -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "mean of empty slice" on the way
        empty = metrics.compute(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool))
        one = metrics.compute(np.array([0.0]), np.array([5.0]), np.array([6.0]), np.array([True]))
        two = metrics.compute(np.array([0.0, 0.5]), np.array([5.0, 5.0]), np.array([6.0, 5.5]),
                              np.array([True, True]))  # fmt: skip
    assert math.isnan(empty.overshoot)
    assert math.isnan(empty.peak_force)
    assert math.isnan(empty.rmse)
    assert empty.segments[0].t_end == 0.0
    assert one.iae == 0.0  # no time step
    assert one.peak_force == 6.0
    assert math.isnan(one.overshoot)  # one sample spans no time: an empty segment
    assert two.iae == pytest.approx((1.0 + 0.5) * 0.5)
    assert two.segments[0].t_end == pytest.approx(1.0)


def test_compute_edges_and_a_run_not_starting_at_zero() -> None:
    t = 5.0 + _t(10)  # a run recorded from 5 s on
    fd = np.full(10, 10.0)
    f = np.full(10, 10.5)
    m = metrics.compute(t, fd, f, np.ones(10, dtype=bool))
    assert m.iae == pytest.approx(0.5 * 10 * DT)  # dt is t[1] − t[0], not t[1] + t[0]
    t = _t(10)
    # a breakpoint at 0 or at the end opens no empty segment
    m = metrics.compute(t, fd, f, np.ones(10, dtype=bool), breakpoints=(0.0, 0.5, 1.0))
    assert [(s.t_start, round(s.t_end, 9)) for s in m.segments] == [(0.0, 0.5), (0.5, 1.0)]
    # contact flags as 0/1 numbers are flags
    m = metrics.compute(t, fd, f, [0, 0, 1, 1, 1, 1, 1, 1, 1, 1])
    assert m.t_out_of_contact == 0.0
    assert m.t_first_contact == pytest.approx(0.2)
    assert m.noise_sigma == metrics.noise_sigma(f[t >= t[-1] - metrics.SS_WINDOW])
