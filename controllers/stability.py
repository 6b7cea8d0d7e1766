"""Routh-Hurwitz bounds on the update rate sigma (docs/equations.md section 4, paper Eqs. 19-25).

The characteristic equation of the sampled PID-P-AVIC loop, after e^{-Ts} ~ 1 - Ts, is

    T m s^3 + (b + k_e k_d) T s^2 + (k_e k_p + k - G) T s + T k_e k_i + G = 0,
    G = n_adapt * sigma * g * k_e,

where ``g`` is the gain inside the adaptive law (k_p for PID-P-AVIC, "P at the update
rate"; 1 for the AIC/AVIC baselines) and ``n_adapt`` counts the adapted terms (2 when both
damping and stiffness are adapted, 1 for damping only). For PID-P-AVIC, G = 2 sigma k_p k_e
and the bounds are exactly the paper's:

    -k_i T / (2 k_p) < sigma < [T (b + k_e k_d)(k_e k_p + k) - m T k_e k_i]
                                / [2 k_e k_p (m + T b + T k_e k_d)]
    sigma < (k_e k_p + k) / (2 k_e k_p)

The bound rests on the paper's approximations; the true stable region of the sampled,
contact-losing loop is for measurement (see ``scripts/`` and the reproduction report).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SigmaBounds:
    """Open interval (lo, hi) of stable update rates; ``hi = min(hi_routh, hi_a1)``."""

    lo: float
    hi: float
    hi_routh: float  # from the s^1 row of the Routh array
    hi_a1: float  # from positivity of the s coefficient

    def contains(self, sigma: float) -> bool:
        """True when lo < sigma < hi."""
        return self.lo < sigma < self.hi

    def __str__(self) -> str:
        return f"({self.lo:.6g}, {self.hi:.6g})"


def sigma_bounds(
    *,
    m: float,
    b: float,
    k: float,
    k_p: float,
    k_i: float,
    k_d: float,
    k_e: float,
    T: float,
    law_gain: float | None = None,
    n_adapt: int = 2,
) -> SigmaBounds:
    """Stability interval of sigma for the given gains and environment stiffness.

    Args:
        m [kg], b [N s/m], k [N/m]: impedance; k_p [-], k_i [1/s], k_d [s]: PID gains on the
        force error; k_e [N/m]: environment stiffness; T [s]: adaptation period.
        law_gain: gain inside the adaptive law (default k_p: the paper's PID-P form).
        n_adapt: number of adapted terms (2: damping and stiffness; 1: damping only).
    """
    g = k_p if law_gain is None else law_gain
    c = n_adapt * g * k_e  # G = c * sigma
    if c <= 0.0:
        inf = float("inf")
        return SigmaBounds(lo=-inf, hi=inf, hi_routh=inf, hi_a1=inf)
    big_b = b + k_e * k_d
    lo = -T * k_e * k_i / c
    hi_routh = (T * big_b * (k_e * k_p + k) - m * T * k_e * k_i) / (c * (m + T * big_b))
    hi_a1 = (k_e * k_p + k) / c
    return SigmaBounds(lo=lo, hi=min(hi_routh, hi_a1), hi_routh=hi_routh, hi_a1=hi_a1)
