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
