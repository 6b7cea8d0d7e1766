"""fhan and the NTD against the formula and closed-form behaviour (docs/equations.md section 2)."""

import math

import numpy as np
import pytest
from avic.controllers import NTD, fhan, fsg


def test_fsg_is_window():
    assert fsg(0.0, 1.0) == 1.0
    assert fsg(0.5, 1.0) == 1.0
    assert fsg(1.0, 1.0) == 0.5  # on the edge
    assert fsg(2.0, 1.0) == 0.0
    assert fsg(-2.0, 1.0) == 0.0


@pytest.mark.parametrize(
    ("x1", "x2", "r", "h", "expected"),
    [
        # d = 0.01, |y| = 1 > d: a = a2 = (sqrt(0.0801) - 0.01)/2 > d -> -r sign(a)
        (1.0, 0.0, 100.0, 0.01, -100.0),
        # |y| = 0.001 < d: a = a0 + y = 0.001 < d -> -r a / d = -10
        (0.001, 0.0, 100.0, 0.01, -10.0),
        # y on the window edge: fsg = 1/2, a = 0.5 (0.02) + 0.5 (0.02) = 0.02 > d -> -r
        (0.0, 1.0, 100.0, 0.01, -100.0),
        # d = 0.1, a0 = 0.2, y = -0.3: a1 = sqrt(0.1 * 2.5) = 0.5, a2 = 0.2 - 0.2 = 0 -> 0
        (-0.5, 2.0, 10.0, 0.1, 0.0),
        # symmetric: fhan is odd in (x1, x2)
        (-1.0, 0.0, 100.0, 0.01, 100.0),
    ],
)
def test_fhan_hand_computed(x1, x2, r, h, expected):
    assert fhan(x1, x2, r, h) == pytest.approx(expected, abs=1e-12)


def test_fhan_linear_region_matches_formula():
    # inside both windows fhan = -r (a0 + y) / d with a0 = h x2, y = x1 + a0
    r, h = 500.0, 0.02
    d = r * h * h
    for x1, x2 in [(0.01, 0.0), (-0.02, 0.3), (0.05, -1.0)]:
        a0 = h * x2
        y = x1 + a0
        assert abs(y) < d
        assert abs(a0 + y) < d
        assert fhan(x1, x2, r, h) == pytest.approx(-r * (a0 + y) / d, rel=1e-12)


def test_ntd_step_settles_without_overshoot():
    # h = 0.05 (Figure 2b): the smoothed step never passes the target
    ntd = NTD(r=3000.0, h=0.05, T=0.001)
    v1 = np.array([ntd.step(10.0)[0] for _ in range(2000)])
    assert v1.max() <= 10.0 + 1e-9
    assert abs(v1[-1] - 10.0) < 1e-3
    assert np.all(np.diff(v1) >= -1e-12)  # monotone


def test_ntd_starts_at_zero_and_tracks_derivative():
    ntd = NTD(r=3500.0, h=0.007, T=0.005)
    v1, v2 = ntd.step(20.0)
    assert (v1, v2) == (0.0, 0.0)
    samples = [ntd.step(20.0) for _ in range(400)]
    v1s = np.array([s[0] for s in samples])
    v2s = np.array([s[1] for s in samples])
    # v2 is the rate of v1 by construction: v1(k+1) - v1(k) = T v2(k)
    assert np.allclose(np.diff(v1s), 0.005 * v2s[:-1], atol=1e-12)
    assert math.isclose(v1s[-1], 20.0, abs_tol=1e-6)
