"""The planned tool axis (avic.envs.arm.tool_axis) and the arm targets it serves: no force
spike on the complex surface at 10 cm/s, where following the normal exactly needs more
than the Panda's wrist can do (docs/arm.md, "Tool axis")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.envs.arm.run import simulate_arm
from avic.envs.arm.tool_axis import (
    gaussian_smoother,
    plan_tool_axis,
    tilt_rates,
    tip_targets,
)
from avic.health import segment_median
from avic.scenario import resolve

DT = 0.001


def _axes(theta: np.ndarray) -> np.ndarray:
    """Unit axes tilted by theta [rad] about y from -z: (k, 3)."""
    return np.column_stack([np.sin(theta), np.zeros_like(theta), -np.cos(theta)])


def test_tilt_rates_of_a_uniform_rotation() -> None:
    t = np.arange(1000) * DT
    z = _axes(1.5 * t)  # 1.5 rad/s by construction
    np.testing.assert_allclose(tilt_rates(z, DT), 1.5, rtol=1e-9)


def test_plan_keeps_an_axis_below_the_rate_and_smooths_one_above_it() -> None:
    t = np.arange(3000) * DT
    slow = _axes(0.1 * np.sin(2 * np.pi * 1.0 * t))  # peak rate 0.1 * 2π = 0.63 rad/s
    z, sigma = plan_tool_axis(slow, DT, 1.0)
    assert sigma == 0.0
    assert z is slow or np.array_equal(z, slow)
    # a 3 Hz ripple of 0.12 rad: peak rate 0.12 * 6π = 2.26 rad/s (the complex surface's
    # ripple at 15 cm/s)
    fast = _axes(0.05 + 0.12 * np.sin(2 * np.pi * 3.0 * t))
    z, sigma = plan_tool_axis(fast, DT, 1.0)
    assert tilt_rates(fast, DT).max() == pytest.approx(0.12 * 6 * math.pi, rel=1e-3)
    assert sigma > 0.0
    assert tilt_rates(z, DT).max() <= 1.0
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 1.0, atol=1e-12)
    # Gaussian smoothing keeps the mean tilt (0.05 rad) and shrinks the ripple by
    # exp(-(ω σ)² / 2) (the transfer function of a Gaussian of width σ)
    tilt = np.arctan2(z[:, 0], -z[:, 2])[500:-500]
    expected = 0.12 * math.exp(-((6 * math.pi * sigma) ** 2) / 2)
    assert (tilt.max() - tilt.min()) / 2 == pytest.approx(expected, rel=0.05)
    assert tilt.mean() == pytest.approx(0.05, abs=0.005)


def test_fft_smoother_is_scipys_gaussian_filter() -> None:
    """The FFT Gaussian against scipy.ndimage.gaussian_filter1d (mode "nearest"), on a
    sequence with a rest phase and a ripple: equal to 2e-5 (scipy truncates its kernel at
    4 sigma; the FFT's Gaussian is exact)."""
    from scipy.ndimage import gaussian_filter1d

    t = np.arange(3001) * DT
    z = _axes(0.05 + 0.12 * np.sin(2 * np.pi * 2.0 * t))
    z[:500] = z[500]
    smooth = gaussian_smoother(z, 1800)
    for sigma in (2.5, 40.0, 113.0, 450.0):
        ref = gaussian_filter1d(z, sigma, axis=0, mode="nearest", truncate=4.0)
        np.testing.assert_allclose(smooth(sigma), ref, rtol=0, atol=2e-5)


def test_tip_target_puts_the_sphere_centre_on_the_normal_whatever_the_tilt() -> None:
    R = 0.02
    p_s = np.array([[0.5, 0.1, 0.2]])
    n = np.array([[math.sin(0.2), 0.0, math.cos(0.2)]])  # a surface tilted by 0.2 rad
    for alpha in (0.0, 0.05, -0.3):  # the tool axis (into the surface) alpha off -n
        z = np.array([[-math.sin(0.2 + alpha), 0.0, -math.cos(0.2 + alpha)]])
        tip = tip_targets(p_s, n, z, R)
        centre = tip - R * z  # the sphere centre is R back along the tool axis from the tip
        np.testing.assert_allclose(centre, p_s + R * n, atol=1e-15)


def _complex_at(speed: float, **arm) -> tuple[float, float, float]:
    """(largest departure of the true force from its 20 ms median after touch-down [N],
    mean |error| over the last second [N], fraction of steps out of contact)."""
    scn = resolve("arm-complex")
    scn = scn.replace(path=scn.path.replace(speed=speed), arm=scn.arm.replace(**arm))
    tr = simulate_arm(scn)
    f = np.asarray(tr.f_true)
    i0 = int(np.argmax(tr.contact)) + 20
    dev = np.abs(f - segment_median(f, tr.t, (), 21))[i0:]
    last = tr.t >= tr.t[-1] - 1.0
    return (
        float(dev.max()),
        float(np.mean(np.abs(f[last] - tr.fd_raw[last]))),
        float(np.mean(~tr.contact[i0:])),
    )


def test_complex_surface_at_10_cm_s_has_no_force_spike() -> None:
    """Issue 12 item 3 at 10 cm/s with friction 0.3: within 2 N of the 20 ms median,
    ≤ 0.2 N mean error over the last second, no contact lost. With the axis following the
    normal exactly (``tilt_rate = 50``, the old behaviour) the wrist saturates and the
    force departs by about 10 N (measured: 10.3 N)."""
    dev, err, lost = _complex_at(0.10)
    assert dev <= 2.0
    assert err <= 0.2
    assert lost == 0.0


def test_following_the_normal_exactly_spikes_on_the_complex_surface() -> None:
    """The broken copy of the test above (the axis not planned): it must fail there."""
    dev, _, _ = _complex_at(0.10, tilt_rate=50.0)
    assert dev > 5.0
