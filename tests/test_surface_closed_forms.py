"""The wave family's heights, gradients and normals at world points, against the surfaces'
formulas evaluated by hand (docs/surfaces: ``f(u) = tan(angle) u + Σ A_i sin(2π u/λ_i + φ_i)``
along ``direction``), on patches turned and moved off the origin, where a sign or a swapped
term of the world-to-local rotation shows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.geometry.surfaces import Complex, ComplexSurface, Sinusoid, SinusoidSurface

CENTER = (0.13, -0.21)
POINTS = [(0.13, -0.21), (0.2, -0.1), (0.05, -0.3), (0.31, 0.02)]


def _hand(x: float, y: float, *, z0: float, slope_deg: float, waves: list[tuple[float, float, float]],
          direction_deg: float) -> tuple[float, float, float, np.ndarray]:  # fmt: skip
    """z, ∂z/∂x, ∂z/∂y and the unit upward normal of the formula at world (x, y)."""
    psi = math.radians(direction_deg)
    u = math.cos(psi) * (x - CENTER[0]) + math.sin(psi) * (y - CENTER[1])
    z = z0 + math.tan(math.radians(slope_deg)) * u
    dz = math.tan(math.radians(slope_deg))
    for a, lam, ph in waves:
        arg = 2 * math.pi * u / lam + math.radians(ph)
        z += a * math.sin(arg)
        dz += a * 2 * math.pi / lam * math.cos(arg)
    gx, gy = dz * math.cos(psi), dz * math.sin(psi)  # f depends on u only
    n = np.array([-gx, -gy, 1.0]) / math.sqrt(gx * gx + gy * gy + 1.0)
    return z, gx, gy, n


@pytest.mark.parametrize("direction", [0.0, 35.0, -120.0])
def test_sinusoid_height_gradient_normal_by_hand(direction: float) -> None:
    cfg = SinusoidSurface(z0=0.02, amplitude=0.004, wavelength=0.07, phase=25.0,
                          direction=direction)  # fmt: skip
    s = Sinusoid(cfg, center_xy=CENTER)
    for x, y in POINTS:
        z, gx, gy, n = _hand(x, y, z0=0.02, slope_deg=0.0, waves=[(0.004, 0.07, 25.0)],
                             direction_deg=direction)  # fmt: skip
        assert float(s.height(x, y)) == pytest.approx(z, abs=1e-14)
        got_g = s.gradient(x, y)
        assert (float(got_g[0]), float(got_g[1])) == pytest.approx((gx, gy), abs=1e-12)
        np.testing.assert_allclose(s.normal(x, y), n, atol=1e-12)
        zf, *nf = s.height_normal_at(x, y)  # the arm loop's scalar path
        assert zf == pytest.approx(z, abs=1e-14)
        np.testing.assert_allclose(nf, n, atol=1e-12)


@pytest.mark.parametrize("direction", [0.0, 35.0, 200.0])
def test_complex_surface_two_waves_on_a_slope_by_hand(direction: float) -> None:
    cfg = ComplexSurface(z0=-0.01, angle=4.0, amplitude1=0.003, wavelength1=0.2, phase1=-40.0,
                         amplitude2=0.0008, wavelength2=0.045, phase2=100.0, direction=direction)  # fmt: skip
    s = Complex(cfg, center_xy=CENTER)
    waves = [(0.003, 0.2, -40.0), (0.0008, 0.045, 100.0)]
    for x, y in POINTS:
        z, gx, gy, n = _hand(x, y, z0=-0.01, slope_deg=4.0, waves=waves, direction_deg=direction)
        assert float(s.height(x, y)) == pytest.approx(z, abs=1e-14)
        got_g = s.gradient(x, y)
        assert (float(got_g[0]), float(got_g[1])) == pytest.approx((gx, gy), abs=1e-12)
        np.testing.assert_allclose(s.normal(x, y), n, atol=1e-12)
        zf, *nf = s.height_normal_at(x, y)
        assert zf == pytest.approx(z, abs=1e-14)
        np.testing.assert_allclose(nf, n, atol=1e-12)
    # arrays of points: the same values
    xs, ys = np.array(POINTS).T
    want = [_hand(x, y, z0=-0.01, slope_deg=4.0, waves=waves, direction_deg=direction)[0]
            for x, y in POINTS]  # fmt: skip
    np.testing.assert_allclose(s.height(xs, ys), want, atol=1e-14)


@pytest.mark.parametrize(("angle", "direction"), [(10.0, 0.0), (-25.0, 60.0), (0.0, 30.0)])
def test_slope_and_plane_by_hand(angle: float, direction: float) -> None:
    """z = z0 + tan(angle) u along ``direction``; the normal is the same everywhere,
    (-tan α cos ψ, -tan α sin ψ, 1)/|.|, on both paths (the arm loop's constant normal)."""
    from avic.geometry.surfaces import Slope, SlopeSurface

    s = Slope(SlopeSurface(z0=0.03, angle=angle, direction=direction), center_xy=CENTER)
    for x, y in POINTS:
        z, _, _, n = _hand(x, y, z0=0.03, slope_deg=angle, waves=[], direction_deg=direction)
        assert float(s.height(x, y)) == pytest.approx(z, abs=1e-14)
        np.testing.assert_allclose(s.normal(x, y), n, atol=1e-14)
        zf, *nf = s.height_normal_at(x, y)
        assert zf == pytest.approx(z, abs=1e-14)
        np.testing.assert_allclose(nf, n, atol=1e-14)
