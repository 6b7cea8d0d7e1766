"""Metrics on synthetic signals with known answers."""

import math

import numpy as np
import pytest
from avic import metrics


def _t(n=1001, dt=1e-3):
    return np.arange(n) * dt


def test_second_order_step_overshoot_and_settling():
    # f = 20 (1 - e^{-ζωt}(cos ω_d t + ζ/√(1-ζ²) sin ω_d t)): overshoot 20 exp(-πζ/√(1-ζ²))
    t = _t(4001)
    z, wn = 0.3, 40.0
    wd = wn * math.sqrt(1 - z * z)
    f = 20 * (
        1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    )
    m = metrics.compute(t, np.full_like(t, 20.0), f, np.ones_like(t, dtype=bool))
    assert m.overshoot == pytest.approx(
        20 * math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-3
    )
    # 2 % band envelope: 20 e^{-ζωt}/√(1-ζ²) <= 0.4 bounds the settling time from above
    assert 0.0 < m.settling_time <= math.log(50 / math.sqrt(1 - z * z)) / (z * wn) + 1e-3
    assert m.ss_error < 1e-6


def test_constant_error_metrics():
    t = _t()
    fd = np.full_like(t, 10.0)
    f = fd - 0.5
    contact = t >= 0.2
    f[~contact] = 0.0
    m = metrics.compute(t, fd, f, contact)
    assert m.t_first_contact == pytest.approx(0.2)
    assert m.overshoot == 0.0
    assert m.ss_error == pytest.approx(0.5)
    assert m.ss_bias == pytest.approx(-0.5)
    assert m.rmse == pytest.approx(0.5)
    assert m.iae == pytest.approx(0.5 * (t[-1] + 1e-3 - 0.2), rel=1e-9)
    assert math.isnan(m.settling_time)  # never within 0.2 N of 10 N
    assert m.t_out_of_contact == 0.0


def test_out_of_contact_time_after_first_contact():
    t = _t()
    contact = (t >= 0.1) & ~((t >= 0.5) & (t < 0.6))
    m = metrics.compute(t, np.full_like(t, 5.0), np.where(contact, 5.0, 0.0), contact)
    assert m.t_out_of_contact == pytest.approx(0.1, abs=1.5e-3)


def test_overshoot_per_segment_in_the_step_direction():
    t = _t(3000)
    fd = np.where(t < 1.0, 20.0, np.where(t < 2.0, 35.0, 15.0))
    f = fd.copy()
    f[(t > 1.1) & (t < 1.2)] = 36.0  # 1 N above after the step up
    f[(t > 2.1) & (t < 2.2)] = 14.0  # 1 N below after the step down: an overshoot too
    f[(t >= 2.0) & (t < 2.05)] = 34.0  # still coming down: not an overshoot
    m = metrics.compute(t, fd, f, np.ones_like(t, dtype=bool), breakpoints=(1.0, 2.0))
    assert [s.overshoot for s in m.segments] == pytest.approx([0.0, 1.0, 1.0])
    assert m.overshoot == pytest.approx(1.0)


def test_noise_sigma_recovers_white_noise_and_ignores_smooth_signals():
    rng = np.random.default_rng(1)
    t = _t(2000)
    smooth = 20.0 + 5.0 * np.sin(2.0 * t)  # Table 1's sine force: no noise of its own
    assert metrics.noise_sigma(smooth) < 1e-4
    spiky = smooth.copy()
    spiky[[300, 900, 1500]] += 8.0  # three impacts: the median spread ignores them
    assert metrics.noise_sigma(spiky) < 1e-4
    # the generator's σ; 4 % tolerance: the MAD estimate of 2000 samples scatters ~2.5 %
    assert metrics.noise_sigma(smooth + rng.normal(0.0, 0.2, t.size)) == pytest.approx(
        0.2, rel=0.04
    )


def test_settling_band_widens_to_k_sigma_of_the_measured_noise():
    # f = 20 (1 - e^{-t/τ}) + noise n, σ = 0.2 N: band B = max(0.4, 0.1, 5 σ) ≈ 1.0 N. The last
    # exit from the band lies where 20 e^{-t/τ} is within max|n| of B, so between
    # τ ln(20 / (B + max|n|)) and τ ln(20 / (B − max|n|)). With the fixed 2 % band (0.4 N = 2 σ)
    # noise alone leaves the band every few samples and the run reads as "settled at the end".
    rng = np.random.default_rng(2)
    t, tau = _t(3000), 0.1
    fd = np.full_like(t, 20.0)
    noise = rng.normal(0.0, 0.2, t.size)
    f = 20.0 * (1.0 - np.exp(-t / tau)) + noise
    m = metrics.compute(t, fd, f, np.ones_like(t, dtype=bool))
    # 20 %: the MAD estimate from the 200 samples of the steady window scatters ~8 %
    assert m.segments[0].noise_sigma == pytest.approx(0.2, rel=0.2)
    assert m.settle_band == pytest.approx(metrics.SETTLE_NOISE_K * m.segments[0].noise_sigma)
    b, n_max = m.settle_band, float(np.abs(noise).max())
    assert b > n_max  # 5 σ: the noise alone never leaves the band
    assert tau * math.log(20.0 / (b + n_max)) <= m.settling_time
    assert m.settling_time <= tau * math.log(20.0 / (b - n_max)) + 1e-3
    assert m.settling_time < 1.0
    # without noise the band is the 2 % one
    clean = metrics.compute(t, fd, 20.0 * (1.0 - np.exp(-t / tau)), np.ones_like(t, dtype=bool))
    assert clean.settle_band == pytest.approx(0.4)
    assert clean.settling_time == pytest.approx(tau * math.log(20.0 / 0.4), abs=2e-3)


def test_segments_record_the_step_of_f_d_and_k_e_and_the_peak_time():
    t = _t(3000)
    fd = np.where(t < 1.0, 20.0, np.where(t < 2.0, 35.0, 15.0))
    k_e = np.where(t < 1.5, 1e4, 1.4e4)
    f = fd.copy()
    f[(t > 2.1) & (t < 2.2)] = 14.0
    m = metrics.compute(t, fd, f, np.ones_like(t, dtype=bool), (1.0, 1.5, 2.0), k_e=k_e)
    assert [s.f_d_step for s in m.segments] == pytest.approx([0.0, 15.0, 0.0, -20.0])
    assert [s.k_e_step for s in m.segments] == pytest.approx([0.0, 0.0, 4000.0, 0.0])
    # at 1.5 s the spring carries 35 N at 10 kN/m: 3.5 mm × 4 kN/m = 14 N more at once
    assert m.segments[2].k_e_kick == pytest.approx(14.0)
    assert 2.1 < m.segments[3].t_peak < 2.2
    assert math.isnan(m.segments[1].t_peak)  # no overshoot, no peak
