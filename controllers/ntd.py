"""Han's nonlinear tracking differentiator (NTD), docs/equations.md section 2 (paper Eqs. 2-3).

The NTD smooths the desired force f_d [N] into v1 [N] and gives its derivative v2 [N/s].
It steps at the sample time T [s]; ``fhan`` is the time-optimal synthesis function of
Han (2007), written exactly as docs/equations.md gives it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from avic.core.config import Config, param


def _sign(x: float) -> float:
    return (x > 0.0) - (x < 0.0)


def fsg(x: float, d: float) -> float:
    """(sign(x + d) - sign(x - d)) / 2: 1 inside (-d, d), 1/2 on its edge, 0 outside."""
    return (_sign(x + d) - _sign(x - d)) / 2.0


def fhan(x1: float, x2: float, r: float, h: float) -> float:
    """Han's fhan(x1, x2, r, h) [N/s^2 when x1 is in N].

    Args:
        x1: tracking error v1 - f_d.
        x2: derivative state v2.
        r: speed factor (> 0).
        h: filter factor [s] (> 0).
    """
    d = r * h * h
    a0 = h * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + _sign(y) * (a1 - d) / 2.0
    sy = fsg(y, d)
    a = (a0 + y) * sy + a2 * (1.0 - sy)
    sa = fsg(a, d)
    return -r * (a / d) * sa - r * _sign(a) * (1.0 - sa)


@dataclass(frozen=True, kw_only=True)
class NTDConfig(Config):
    """Tracking-differentiator settings (Table 1: r = 3500, h = 0.007)."""

    enabled: bool = param(True, doc="smooth f_d with the NTD before the impedance law")
    r: float = param(3500.0, lo=0.0, lo_open=True, hi=1e9, unit="1/s^2", doc="speed factor r")
    h: float = param(0.007, lo=0.0, lo_open=True, hi=10.0, unit="s", doc="filter factor h")


class NTD:
    """Discrete NTD: v1(k+1) = v1(k) + T v2(k); v2(k+1) = v2(k) + T fhan(v1 - f_d, v2, r, h).

    v1 and v2 start at 0 (no force before contact). :meth:`step` returns the state at
    sample k (the smoothed force and its rate) and advances to k + 1.
    """

    __slots__ = ("T", "h", "r", "v1", "v2")

    def __init__(self, r: float, h: float, T: float) -> None:
        self.r, self.h, self.T = r, h, T
        self.v1 = 0.0
        self.v2 = 0.0

    def reset(self, v1: float = 0.0, v2: float = 0.0) -> None:
        """Set the state: smoothed force v1 [N] and its rate v2 [N/s]."""
        self.v1, self.v2 = v1, v2

    def step(self, f_d: float) -> tuple[float, float]:
        """Advance one sample with desired force ``f_d`` [N]; return (v1, v2) at sample k."""
        v1, v2 = self.v1, self.v2
        fh = fhan(v1 - f_d, v2, self.r, self.h)
        self.v1 = v1 + self.T * v2
        self.v2 = v2 + self.T * fh
        return v1, v2
