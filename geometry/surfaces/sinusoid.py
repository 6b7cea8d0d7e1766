"""Kind ``sinusoid``: parallel waves, ``f(u, v) = A sin(2π u/λ + φ)`` (crests across
``direction``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from avic.core.config import param
from avic.geometry.surfaces.base import HFieldConfig, SurfaceConfig, WaveSurface, register


@dataclass(frozen=True, kw_only=True)
class SinusoidSurface(HFieldConfig):
    """Parallel waves ``A sin(2π u/λ + φ)`` travelling along ``direction``."""

    KIND: ClassVar[str] = "sinusoid"
    SHAPE_FIELD: ClassVar[str] = "amplitude"

    amplitude: float = param(0.005, lo=0.0, lo_open=True, hi=0.1, unit="m", doc="A")
    wavelength: float = param(0.1, lo=0.005, hi=20.0, unit="m", doc="λ")
    phase: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="φ (0: f = 0 at the centre)")
    direction: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="azimuth of u (0 = +x)")


@register
class Sinusoid(WaveSurface):
    """Geometry of a :class:`SinusoidSurface`."""

    CONFIG: ClassVar[type[SurfaceConfig]] = SinusoidSurface
    config: SinusoidSurface

    def waves(self) -> tuple[tuple[float, float, float], ...]:
        c = self.config
        return ((c.amplitude, c.wavelength, c.phase),)
