"""The impedance filter's ZOH discretisation and the Routh-Hurwitz bounds."""

import math

import numpy as np
import pytest
import scipy.signal
from avic.controllers import ImpedanceFilter, PIDPAVICConfig, sigma_bounds, zoh_matrices


def test_zoh_matches_scipy_cont2discrete():
    m, b, k, dt = 1.0, 120.0, 800.0, 0.005
    A = np.array([[0.0, 1.0], [-k / m, -b / m]])
    B = np.array([[0.0], [1.0 / m]])
    Ad_ref, Bd_ref, *_ = scipy.signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), dt, "zoh")
    Ad, Bd = zoh_matrices(m, b, k, dt)
    np.testing.assert_allclose(Ad, Ad_ref, atol=1e-14)
    np.testing.assert_allclose(Bd, Bd_ref[:, 0], atol=1e-14)


def test_filter_step_response_is_exact():
    # m ë + b ė + k e = u: overdamped closed form with roots s1, s2
    m, b, k, u, dt = 1.0, 120.0, 800.0, 10.0, 0.005
    flt = ImpedanceFilter(m, b, k, dt)
    s1, s2 = np.roots([m, b, k])
    e_inf = u / k
    for n in range(1, 200):
        e = flt.step(u)
        t = n * dt
        exact = e_inf * (1 + (s2 * math.exp(s1 * t) - s1 * math.exp(s2 * t)) / (s1 - s2))
        assert e == pytest.approx(exact, abs=1e-12)


def test_filter_is_stable_where_explicit_euler_is_not():
    # Table 1 impedance with the derivative gain folded in: b + k_e k_d = 20 120 N s/m
    m, b, k, dt = 1.0, 120.0 + 10000.0 * 2.0, 800.0 + 10000.0 * 4.0, 0.005
    Ad, _ = zoh_matrices(m, b, k, dt)
    assert max(abs(np.linalg.eigvals(Ad))) < 1.0
    euler = np.eye(2) + dt * np.array([[0.0, 1.0], [-k / m, -b / m]])
    assert max(abs(np.linalg.eigvals(euler))) > 1.0  # the hint in docs/equations.md section 8


def test_routh_bounds_table1_by_hand():
    # Table 1: T = 0.005, m = 1, b = 120, k = 800, k_e = 10 000, k_p = 4, k_i = 0.01, k_d = 2
    T, m, b, k, ke, kp, ki, kd = 0.005, 1.0, 120.0, 800.0, 1e4, 4.0, 0.01, 2.0
    bnd = sigma_bounds(m=m, b=b, k=k, k_p=kp, k_i=ki, k_d=kd, k_e=ke, T=T)
    # lower: -k_i T / (2 k_p) = -0.01 * 0.005 / 8
    assert bnd.lo == pytest.approx(-6.25e-6, rel=1e-12)
    # upper: [0.005 * 20 120 * 40 800 - 0.005 * 100] / [80 000 * (1 + 0.6 + 100)]
    assert bnd.hi_routh == pytest.approx((4_104_480.0 - 0.5) / 8_128_000.0, rel=1e-12)
    assert bnd.hi_routh == pytest.approx(0.50498, abs=1e-5)
    # and 0.5 + k / (2 k_e k_p) = 0.51
    assert bnd.hi_a1 == pytest.approx(0.51, rel=1e-12)
    assert bnd.hi == bnd.hi_routh
    assert PIDPAVICConfig().bounds(ke).hi == pytest.approx(bnd.hi, rel=1e-15)


def test_routh_bound_separates_stable_from_unstable_characteristic_roots():
    # on either side of the bound the cubic's roots cross the imaginary axis
    T, m, b, k, ke, kp, ki, kd = 0.005, 1.0, 120.0, 800.0, 1e4, 4.0, 0.01, 2.0
    hi = sigma_bounds(m=m, b=b, k=k, k_p=kp, k_i=ki, k_d=kd, k_e=ke, T=T).hi

    def max_real(sigma: float) -> float:
        coeffs = [T * m, (b + ke * kd) * T, (ke * kp + k - 2 * sigma * ke * kp) * T,
                  T * ke * ki + 2 * sigma * ke * kp]  # fmt: skip
        return max(np.roots(coeffs).real)

    assert max_real(0.99 * hi) < 0.0
    assert max_real(1.01 * hi) > 0.0
