"""Kind ``complex``: a slope carrying two sinusoids along ``direction``,
``f(u, v) = tan(angle) · u + A1 sin(2π u/λ1 + φ1) + A2 sin(2π u/λ2 + φ2)``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from avic.core.config import param
from avic.core.errors import ConfigError
from avic.geometry.surfaces.base import HFieldConfig, SurfaceConfig, WaveSurface, register


@dataclass(frozen=True, kw_only=True)
class ComplexSurface(HFieldConfig):
    """The "complex" profile: a slope carrying two sinusoids along ``direction``.

    ``f(u) = tan(angle) u + A1 sin(2π u/λ1 + φ1) + A2 sin(2π u/λ2 + φ2)``; see
    :meth:`from_time_profile` for the map from the 1-D time profile
    ``x_e(t) = gap + rate t + a1 sin(2π f1 t) + a2 sin(2π f2 t)``.
    """

    KIND: ClassVar[str] = "complex"
    SHAPE_FIELD: ClassVar[str] = "amplitude2"

    angle: float = param(3.0, lo=-45.0, hi=45.0, unit="deg", doc="mean inclination")
    amplitude1: float = param(0.004, lo=0.0, hi=0.1, unit="m", doc="A1, long wave")
    wavelength1: float = param(0.2, lo=0.005, hi=20.0, unit="m", doc="λ1")
    phase1: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="φ1")
    amplitude2: float = param(0.001, lo=0.0, hi=0.1, unit="m", doc="A2, ripple")
    wavelength2: float = param(0.05, lo=0.005, hi=20.0, unit="m", doc="λ2")
    phase2: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="φ2")
    direction: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="azimuth of u (0 = +x)")

    @classmethod
    def from_time_profile(
        cls,
        *,
        rate: float,
        a1: float,
        f1: float,
        a2: float,
        f2: float,
        speed: float,
        u_start: float = 0.0,
        z_start: float = 0.0,
        **fields: object,
    ) -> ComplexSurface:
        """The surface a tool crossing it along +u at ``speed`` [m/s] sees as the 1-D profile
        ``x_e(t) = gap + rate t + a1 sin(2π f1 t) + a2 sin(2π f2 t)`` ([m], [m/s], [Hz]).

        ``x_e`` is measured *into* the surface (along the pressing direction, down), so the
        height is ``z(u) = z_start - (x_e(t) - gap)`` with ``t = (u - u_start)/speed``:
        ``tan(angle) = -rate/speed``, ``λi = speed/fi``, ``Ai = ai`` with phase
        ``φi = 180° - 360° u_start/λi``, and ``z0 = z_start + rate u_start/speed``.
        ``z_start`` is the height under the tool at t = 0; other fields pass through.
        """
        if not speed > 0.0:
            raise ConfigError(f"must be > 0, got {speed!r}", field="speed")
        for name, f in (("f1", f1), ("f2", f2)):
            if not f > 0.0:
                raise ConfigError(f"must be > 0 to map to a wavelength, got {f!r}", field=name)
        lam1, lam2 = speed / f1, speed / f2

        def _phase(lam: float) -> float:
            return (180.0 - 360.0 * u_start / lam + 180.0) % 360.0 - 180.0

        return cls(
            z0=z_start + rate * u_start / speed,
            angle=math.degrees(math.atan(-rate / speed)),
            amplitude1=a1,
            wavelength1=lam1,
            phase1=_phase(lam1),
            amplitude2=a2,
            wavelength2=lam2,
            phase2=_phase(lam2),
            **fields,  # type: ignore[arg-type]
        )


@register
class Complex(WaveSurface):
    """Geometry of a :class:`ComplexSurface`."""

    CONFIG: ClassVar[type[SurfaceConfig]] = ComplexSurface
    config: ComplexSurface

    def mean_slope_deg(self) -> float:
        return self.config.angle

    def waves(self) -> tuple[tuple[float, float, float], ...]:
        c = self.config
        return (
            (c.amplitude1, c.wavelength1, c.phase1),
            (c.amplitude2, c.wavelength2, c.phase2),
        )
