"""Kind ``slope``: a plane rising along ``direction``, ``f(u, v) = tan(angle) · u``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from avic.core.config import param
from avic.geometry.surfaces.base import LinearSurface, SurfaceConfig, register


@dataclass(frozen=True, kw_only=True)
class SlopeSurface(SurfaceConfig):
    """A plane rising at ``angle`` towards ``direction``."""

    KIND: ClassVar[str] = "slope"

    angle: float = param(10.0, lo=-45.0, hi=45.0, unit="deg", doc="inclination")
    direction: float = param(
        0.0, lo=-360.0, hi=360.0, unit="deg", doc="azimuth of steepest ascent (0 = +x)"
    )


@register
class Slope(LinearSurface):
    """Geometry of a :class:`SlopeSurface` (steepest ascent along ``direction``)."""

    CONFIG: ClassVar[type[SurfaceConfig]] = SlopeSurface
    config: SlopeSurface

    def mean_slope_deg(self) -> float:
        return self.config.angle
