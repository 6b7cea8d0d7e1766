"""The surface-kind interface: ``Surface(config)`` dispatches on the registered kind, and a
new kind is one class pair (config + geometry) that the shared machinery (world frame,
height-field rule) serves without any edit elsewhere."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from avic.core.config import param
from avic.core.errors import SurfaceError
from avic.geometry.surfaces import (
    SURFACE_KINDS,
    HFieldConfig,
    PlaneSurface,
    SinusoidSurface,
    Surface,
    SurfaceConfig,
    check_hfield_resolution,
    make_surface,
    register,
)
from avic.geometry.surfaces import base as surfaces_base
from numpy.typing import ArrayLike


@dataclass(frozen=True, kw_only=True)
class BowlSurface(HFieldConfig):
    """A test kind: the paraboloid ``f = c (u² + v²)``."""

    KIND: ClassVar[str] = "bowl-test"
    SHAPE_FIELD: ClassVar[str] = "c"
    c: float = param(1.0, lo=0.0, hi=100.0, unit="1/m", doc="curvature / 2")


class Bowl(Surface):
    CONFIG: ClassVar[type[SurfaceConfig]] = BowlSurface
    config: BowlSurface

    def local_height(self, u: ArrayLike, v: ArrayLike):  # type: ignore[no-untyped-def]
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        c = self.config.c
        return c * (u * u + v * v), 2 * c * u, 2 * c * v

    def local_hessian(self, u: ArrayLike, v: ArrayLike):  # type: ignore[no-untyped-def]
        u, _ = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        c = self.config.c
        return np.full(u.shape, 2 * c), np.zeros(u.shape), np.full(u.shape, 2 * c)

    def local_height_at(self, u: float, v: float) -> tuple[float, float, float]:
        c = self.config.c
        return c * (u * u + v * v), 2 * c * u, 2 * c * v

    def _curvature_bounds(self) -> tuple[float, float]:
        return 2 * self.config.c, 2 * self.config.c


@pytest.fixture
def bowl_kind():
    register(Bowl)
    try:
        yield BowlSurface
    finally:  # leave the global registry as it was
        del surfaces_base._GEOMETRIES[BowlSurface.KIND]
        del SURFACE_KINDS[BowlSurface.KIND]


def test_surface_dispatches_on_the_kind() -> None:
    for kind, cfg_cls in SURFACE_KINDS.items():
        s = Surface(cfg_cls(), (0.1, 0.2))
        assert type(s) is not Surface
        assert isinstance(s, Surface)
        assert type(s).CONFIG is cfg_cls
        assert s.kind == kind
        assert type(make_surface(cfg_cls())) is type(s)
    assert list(SURFACE_KINDS)[:5] == ["plane", "slope", "sinusoid", "complex", "freeform"]


def test_a_geometry_refuses_another_kinds_config() -> None:
    plane_cls = type(Surface(PlaneSurface()))
    with pytest.raises(Exception, match="needs a PlaneSurface"):
        plane_cls(SinusoidSurface())


def test_unregistered_kind_is_an_error() -> None:
    @dataclass(frozen=True, kw_only=True)
    class Orphan(SurfaceConfig):
        KIND: ClassVar[str] = "orphan-test"

    with pytest.raises(SurfaceError, match="unknown surface kind 'orphan-test'"):
        Surface(Orphan())


def test_a_new_kind_is_served_by_the_shared_machinery(bowl_kind) -> None:
    cfg = bowl_kind(c=2.0, z0=0.1, size=(0.3, 0.3))
    s = Surface(cfg, (0.5, 0.0))
    assert isinstance(s, Bowl)
    # closed form: z = z0 + c r², n ∝ (-2cu, -2cv, 1)
    x, y = 0.55, 0.03
    u, v = x - 0.5, y
    assert s.height(x, y) == pytest.approx(0.1 + 2.0 * (u * u + v * v), abs=1e-12)
    n = np.array([-4.0 * u, -4.0 * v, 1.0])
    np.testing.assert_allclose(s.normal(x, y), n / np.linalg.norm(n), atol=1e-12)
    np.testing.assert_allclose(
        s.height_normal_at(x, y), [s.height(x, y), *s.normal(x, y)], atol=1e-12
    )
    # the height-field rule uses the kind's curvature bound: M (cu² + cv²)/8 by hand
    plan = check_hfield_resolution(cfg, (31, 31), tool_radius=0.02)
    cell = 0.3 / 30
    assert plan.interp_error == pytest.approx(4.0 * 2 * cell * cell / 8.0, rel=1e-12)

    # a kind registered twice under one name is refused
    class Bowl2(Bowl):
        pass

    with pytest.raises(SurfaceError, match="registered twice"):
        register(Bowl2)
    assert math.isfinite(s.curvature_bounds()[0])
