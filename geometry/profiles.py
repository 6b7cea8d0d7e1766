"""Time profiles shared by both levels: desired force, environment stiffness, and the
1-D surface position x_e(t).

All are frozen configs with a vectorised ``__call__(t)`` over an array of times [s].
Piecewise profiles switch at ``times`` (segment i covers [times[i-1], times[i]));
the sinusoids use absolute time, as the paper's Eqs. 35-36 write them.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from avic.core.config import Config, param
from avic.core.errors import ConfigError


def _check_times(times: tuple[float, ...], n_values: int, what: str) -> None:
    if len(times) != n_values - 1:
        raise ConfigError(
            f"needs {n_values - 1} switching time(s) for {n_values} {what}, got {len(times)}",
            field="times",
        )
    if any(b <= a for a, b in itertools.pairwise(times)) or any(t <= 0 for t in times):
        raise ConfigError(f"must be positive and strictly increasing, got {times}", field="times")


def _segment(t: np.ndarray, times: tuple[float, ...]) -> np.ndarray:
    """Segment index of each time (int array, same shape as t)."""
    return np.searchsorted(np.asarray(times, dtype=float), t, side="right")


@dataclass(frozen=True, kw_only=True)
class ForceProfile(Config):
    """Desired normal force f_d(t) = offset_i + amplitude_i sin(omega_i t) on segment i [N].

    Constant 20 N: ``offset=(20,)``. Table 1 sinusoid: ``offset=(20,), amplitude=(5,),
    omega=(2,)``. Eq. 35: ``offset=(20, 35, 45), times=(0.8, 1.6)``.
    """

    offset: tuple[float, ...] = param((20.0,), lo=0.0, hi=500.0, unit="N", doc="offset per segment")
    amplitude: tuple[float, ...] = param(
        (), lo=0.0, hi=500.0, unit="N", doc="sine amplitude per segment (empty: 0)"
    )
    omega: tuple[float, ...] = param(
        (), lo=0.0, hi=1e4, unit="rad/s", doc="sine angular frequency per segment (empty: 0)"
    )
    times: tuple[float, ...] = param((), lo=0.0, unit="s", doc="switching times")  # fmt: skip

    def check(self) -> None:
        n = len(self.offset)
        if n == 0:
            raise ConfigError("needs at least one value", field="offset")
        for name in ("amplitude", "omega"):
            v = getattr(self, name)
            if len(v) not in (0, n):
                raise ConfigError(
                    f"needs 0 or {n} values (one per segment), got {len(v)}", field=name
                )
        _check_times(self.times, n, "segments")
        amp = self.amplitude or (0.0,) * n
        if any(o - a < 0.0 for o, a in zip(self.offset, amp, strict=True)):
            raise ConfigError(
                "offset - amplitude must stay >= 0 (a pulling force)", field="amplitude"
            )

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times where the profile switches [s]."""
        return self.times

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        i = _segment(t, self.times)
        n = len(self.offset)
        off = np.asarray(self.offset)[i]
        if not self.amplitude:
            return off.astype(float)
        amp = np.asarray(self.amplitude)[i]
        om = np.asarray(self.omega or (0.0,) * n)[i]
        return off + amp * np.sin(om * t)


@dataclass(frozen=True, kw_only=True)
class StiffnessSchedule(Config):
    """Environment stiffness k_e(t) [N/m], piecewise constant (Eq. 34: 10 000 / 14 000 /
    18 000 N/m switching at 0.7 s and 1.2 s)."""

    values: tuple[float, ...] = param(
        (10000.0,), lo=1.0, hi=1e7, unit="N/m", doc="stiffness per segment"
    )
    times: tuple[float, ...] = param((), lo=0.0, unit="s", doc="switching times")  # fmt: skip

    def check(self) -> None:
        if not self.values:
            raise ConfigError("needs at least one value", field="values")
        _check_times(self.times, len(self.values), "values")

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return self.times

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.asarray(self.values, dtype=float)[
            _segment(np.asarray(t, dtype=float), self.times)
        ]


# ----------------------------------------------------------------------------------------
# 1-D surface position x_e(t): where the surface is along the normal as the tool moves.


@dataclass(frozen=True, kw_only=True)
class PlaneProfile(Config):
    """x_e(t) = gap: a plane, ẋ_e = ẍ_e = 0."""

    KIND: ClassVar[str] = "plane"
    gap: float = param(0.01, lo=0.0, hi=1.0, unit="m", doc="initial distance to the surface")

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.full_like(np.asarray(t, dtype=float), self.gap)


@dataclass(frozen=True, kw_only=True)
class SlopeProfile(Config):
    """x_e(t) = gap + rate t: a slope crossed at constant speed, ẋ_e = rate, ẍ_e = 0."""

    KIND: ClassVar[str] = "slope"
    gap: float = param(0.01, lo=0.0, hi=1.0, unit="m", doc="initial distance to the surface")
    rate: float = param(0.005, lo=-1.0, hi=1.0, unit="m/s", doc="ẋ_e: wiping speed × tan(slope)")

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return self.gap + self.rate * np.asarray(t, dtype=float)


@dataclass(frozen=True, kw_only=True)
class SinusoidProfile(Config):
    """x_e(t) = gap + amplitude sin(2π frequency t): a wavy surface crossed at constant speed."""

    KIND: ClassVar[str] = "sinusoid"
    gap: float = param(0.01, lo=0.0, hi=1.0, unit="m", doc="initial distance to the surface")
    amplitude: float = param(0.002, lo=0.0, hi=0.1, unit="m", doc="surface amplitude")
    frequency: float = param(1.0, lo=0.0, hi=100.0, unit="Hz", doc="speed / wavelength")

    def __call__(self, t: np.ndarray) -> np.ndarray:
        w = 2.0 * np.pi * self.frequency
        return self.gap + self.amplitude * np.sin(w * np.asarray(t, dtype=float))


@dataclass(frozen=True, kw_only=True)
class ComplexProfile(Config):
    """The "complex" surface (the paper does not define it): a slope carrying two sinusoids,
    x_e(t) = gap + rate t + a1 sin(2π f1 t) + a2 sin(2π f2 t). Defaults: a gentle incline with
    a long wave and a short ripple, so ẋ_e and ẍ_e change sign and magnitude."""

    KIND: ClassVar[str] = "complex"
    gap: float = param(0.01, lo=0.0, hi=1.0, unit="m", doc="initial distance to the surface")
    rate: float = param(0.003, lo=-1.0, hi=1.0, unit="m/s", doc="mean slope rate")
    a1: float = param(0.002, lo=0.0, hi=0.1, unit="m", doc="long-wave amplitude")
    f1: float = param(0.5, lo=0.0, hi=100.0, unit="Hz", doc="long-wave frequency")
    a2: float = param(0.0005, lo=0.0, hi=0.1, unit="m", doc="ripple amplitude")
    f2: float = param(3.0, lo=0.0, hi=100.0, unit="Hz", doc="ripple frequency")

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return (
            self.gap
            + self.rate * t
            + self.a1 * np.sin(2.0 * np.pi * self.f1 * t)
            + self.a2 * np.sin(2.0 * np.pi * self.f2 * t)
        )


SurfaceProfile = PlaneProfile | SlopeProfile | SinusoidProfile | ComplexProfile
PROFILE_KINDS: dict[str, type] = {
    c.KIND: c for c in (PlaneProfile, SlopeProfile, SinusoidProfile, ComplexProfile)
}
