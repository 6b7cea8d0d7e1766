"""Surfaces to clean: configs, analytic geometry (ground truth) and the height-field rule.

==========  =======================================================================  ===========
kind        f(u, v)                                                                  module
==========  =======================================================================  ===========
plane       0                                                                        ``plane``
slope       tan(angle) · u                        (steepest ascent along ``direction``) ``slope``
sinusoid    A sin(2π u/λ + φ)                     (crests across ``direction``)       ``sinusoid``
complex     tan(angle) · u + A1 sin(2π u/λ1 + φ1) + A2 sin(2π u/λ2 + φ2)             ``complex``
freeform    Σ_i a_i cos(k_i · (u, v) + φ_i) - mean   (seeded, Gaussian-correlated)    ``freeform``
==========  =======================================================================  ===========

The interface :class:`Surface` (:mod:`.base`) answers ``height(x, y)`` and ``normal(x, y)``
in the world frame, vectorised; each kind is one module holding its config and its geometry
class, registered by ``KIND`` (:func:`register`). A new kind is one new module in this
package: it is imported here automatically and appears in :data:`SURFACE_KINDS` and the
scenario schema. :func:`avic.envs.arm.surface_mount.add_to_spec` builds a surface into an
``MjSpec`` on a spring mount: plane and slope as a (tilted) box, the others as a height field
sampled from ``f``, whose resolution is checked by :func:`check_hfield_resolution`
(:mod:`.hfield`, no MuJoCo needed).
"""

from __future__ import annotations

import functools
import importlib
import operator
import pkgutil
from typing import TYPE_CHECKING

from avic.geometry.surfaces.base import (
    SURFACE_KINDS,
    HFieldConfig,
    LinearSurface,
    Surface,
    SurfaceConfig,
    WaveSurface,
    geometry_class,
    make_surface,
    register,
    sine_terms,
)
from avic.geometry.surfaces.complex import Complex, ComplexSurface
from avic.geometry.surfaces.freeform import (
    Freeform,
    FreeformModes,
    FreeformSurface,
    _modes_sum,
    freeform_modes,
)
from avic.geometry.surfaces.hfield import (
    MAX_CONTACTS_PER_PAIR,
    MAX_HFIELD_SAMPLES,
    HFieldPlan,
    HFieldRule,
    _check_radius,
    check_hfield_resolution,
    hfield_samples,
    suggest_resolution,
)
from avic.geometry.surfaces.plane import Plane, PlaneSurface
from avic.geometry.surfaces.sinusoid import Sinusoid, SinusoidSurface
from avic.geometry.surfaces.slope import Slope, SlopeSurface

_HFieldConfig = HFieldConfig  # the name before the split

_INFRASTRUCTURE = {"base", "hfield"}
# further kinds: every other module of this package (registered on import, sorted by name)
for _m in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    if _m.name not in _INFRASTRUCTURE and not _m.name.startswith("_"):
        importlib.import_module(f"{__name__}.{_m.name}")

# the built-in kinds first, in the documented order (the schema docs and `avic list` follow it)
_ORDER = ("plane", "slope", "sinusoid", "complex", "freeform")
_kinds = sorted(
    SURFACE_KINDS.items(), key=lambda kv: _ORDER.index(kv[0]) if kv[0] in _ORDER else 99
)
SURFACE_KINDS.clear()
SURFACE_KINDS.update(_kinds)

if TYPE_CHECKING:
    SurfaceKind = PlaneSurface | SlopeSurface | SinusoidSurface | ComplexSurface | FreeformSurface
else:
    SurfaceKind = functools.reduce(operator.or_, SURFACE_KINDS.values())
"""Type of a scenario's ``[surface]`` table (chosen by ``kind``): every registered kind."""

__all__ = [
    "MAX_CONTACTS_PER_PAIR",
    "MAX_HFIELD_SAMPLES",
    "SURFACE_KINDS",
    "Complex",
    "ComplexSurface",
    "Freeform",
    "FreeformModes",
    "FreeformSurface",
    "HFieldConfig",
    "HFieldPlan",
    "HFieldRule",
    "LinearSurface",
    "Plane",
    "PlaneSurface",
    "Sinusoid",
    "SinusoidSurface",
    "Slope",
    "SlopeSurface",
    "Surface",
    "SurfaceConfig",
    "SurfaceKind",
    "WaveSurface",
    "_HFieldConfig",
    "_check_radius",
    "_modes_sum",
    "check_hfield_resolution",
    "freeform_modes",
    "geometry_class",
    "hfield_samples",
    "make_surface",
    "register",
    "sine_terms",
    "suggest_resolution",
]
