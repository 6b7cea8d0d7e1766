"""Han's nonlinear tracking differentiator (NTD), docs/equations.md section 2 (paper Eqs. 2-3).

The NTD smooths the desired force f_d [N] into v1 [N] and gives its derivative v2 [N/s].
It steps at the sample time T [s]; ``fhan`` is the time-optimal synthesis function of
Han (2007), written exactly as docs/equations.md gives it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from avic.controllers.arith import SCALAR, Ops
from avic.core.config import Config, param


def fsg(x: Any, d: Any, ops: Ops = SCALAR) -> Any:
    """(sign(x + d) - sign(x - d)) / 2: 1 inside (-d, d), 1/2 on its edge, 0 outside.

    Floats, or (N,) arrays with ``ops = avic.controllers.arith.ROWS``. Written as
    ``([|x| < d] + [|x| <= d]) / 2`` (``ops`` unused): for d > 0 the same values (x + d
    rounds to 0 only where x = -d, so sign(x + d) is x against -d, sign(x - d) x against d),
    0 for x = NaN (sign's NaN gives 0 in floats; in rows it gave NaN, which the NaN in a and
    y carries into fhan all the same) and for |x| = inf; no sign call (2 × 55 ns of a 200 Hz
    tick, where fhan runs every tick)."""
    ax = abs(x)
    return (ax < d) * 0.5 + (ax <= d) * 0.5


def fhan(x1: Any, x2: Any, r: Any, h: Any, ops: Ops = SCALAR) -> Any:
    """Han's fhan(x1, x2, r, h) [N/s^2 when x1 is in N].

    Args:
        x1: tracking error v1 - f_d.
        x2: derivative state v2.
        r: speed factor (> 0).
        h: filter factor [s] (> 0).
        ops: the arithmetic backend: floats (default) or (N,) rows (``arith.ROWS``).
    """
    sign = ops.sign
    d = r * h * h
    a0 = h * x2
    y = x1 + a0
    a1 = ops.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + sign(y) * (a1 - d) / 2.0
    sy = fsg(y, d, ops)
    a = (a0 + y) * sy + a2 * (1.0 - sy)
    sa = fsg(a, d, ops)
    return -r * (a / d) * sa - r * sign(a) * (1.0 - sa)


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

    The parameters and the state are floats, or (N,) arrays of N runs stepped together
    with ``ops = avic.controllers.arith.ROWS`` (the same code).
    """

    __slots__ = ("T", "h", "ops", "r", "v1", "v2")

    def __init__(self, r: Any, h: Any, T: Any, ops: Ops = SCALAR) -> None:
        self.r, self.h, self.T, self.ops = r, h, T, ops
        self.v1: Any = 0.0
        self.v2: Any = 0.0

    def reset(self, v1: Any = 0.0, v2: Any = 0.0) -> None:
        """Set the state: smoothed force v1 [N] and its rate v2 [N/s]."""
        self.v1, self.v2 = v1, v2

    def step(self, f_d: Any) -> tuple[Any, Any]:
        """Advance one sample with desired force ``f_d`` [N]; return (v1, v2) at sample k."""
        v1, v2 = self.v1, self.v2
        fh = fhan(v1 - f_d, v2, self.r, self.h, self.ops)
        self.v1 = v1 + self.T * v2
        self.v2 = v2 + self.T * fh
        return v1, v2
