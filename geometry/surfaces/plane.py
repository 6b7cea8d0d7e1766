"""Kind ``plane``: a horizontal plane, ``f(u, v) = 0``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from avic.geometry.surfaces.base import LinearSurface, SurfaceConfig, register


@dataclass(frozen=True, kw_only=True)
class PlaneSurface(SurfaceConfig):
    """A horizontal plane at height ``z0``."""

    KIND: ClassVar[str] = "plane"


@register
class Plane(LinearSurface):
    """Geometry of a :class:`PlaneSurface`."""

    CONFIG: ClassVar[type[SurfaceConfig]] = PlaneSurface
