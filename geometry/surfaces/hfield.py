"""The height-field resolution rule: which sampling of a height-field kind MuJoCo can
collide with correctly (contact cap) and accurately (interpolation error). No MuJoCo needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from avic.core.config import Config, param
from avic.core.errors import ConfigError, SurfaceError
from avic.geometry.surfaces.base import Array, Surface, SurfaceConfig, make_surface

MAX_CONTACTS_PER_PAIR: int = 50
"""MuJoCo's cap ``mjMAXCONPAIR`` on contacts between one height field and one geom (50 since
MuJoCo 2; contacts beyond it are dropped silently). A constant here so that the geometry
needs no MuJoCo; ``tests/test_surfaces.py`` checks it against the installed MuJoCo."""

MAX_HFIELD_SAMPLES: int = 4_000_000
"""Largest height field accepted (nrow × ncol)."""


@dataclass(frozen=True, kw_only=True)
class HFieldRule(Config):
    """Acceptance rule for height-field resolutions (see :func:`check_hfield_resolution`)."""

    max_penetration: float = param(
        5e-4, lo=1e-6, hi=0.01, unit="m", doc="design tool penetration for the contact count"
    )
    max_interp_error: float = param(
        1e-4, lo=1e-7, hi=0.01, unit="m", doc="allowed height error of the piecewise-linear field"
    )


@dataclass(frozen=True)
class HFieldPlan:
    """A checked height-field resolution.

    Attributes:
        nrow, ncol: samples across (v) and along (u) the direction.
        cell_u, cell_v: cell sizes [m].
        interp_error: bound on |field - analytic height| [m], ``M (cu² + cv²) / 8``.
        contacts_bound: prisms a tool pressed ``max_penetration`` deep can touch.
        prisms_tested: prisms in the tool's bounding box (collision cost per step).
    """

    nrow: int
    ncol: int
    cell_u: float
    cell_v: float
    interp_error: float
    contacts_bound: int
    prisms_tested: int


def _contact_radius(surface: Surface, tool_radius: float, rule: HFieldRule) -> float:
    """Radius of the contact patch [m] of the tool pressed ``max_penetration`` deep into the
    surface's sharpest valley; refuses valleys narrower than the tool."""
    _, kappa = surface.curvature_bounds()
    if tool_radius * kappa >= 1.0:
        field = surface.config.SHAPE_FIELD
        raise SurfaceError(
            f"valleys with curvature up to {kappa:.3g} 1/m are sharper than the tool "
            f"(radius {tool_radius:g} m needs curvature < {1 / tool_radius:.3g} 1/m): "
            "the tool cannot follow this surface; use a smaller amplitude or a longer "
            "wavelength / correlation length",
            field=field,
        )
    r_eff = tool_radius / (1.0 - tool_radius * kappa)
    return math.sqrt(2.0 * r_eff * rule.max_penetration)


def _plan(
    surface: Surface, nrow: int, ncol: int, tool_radius: float, rule: HFieldRule
) -> tuple[HFieldPlan, float]:
    lu, lv = surface.config.size
    cu, cv = lu / (ncol - 1), lv / (nrow - 1)
    m_hess, _ = surface.curvature_bounds()
    a = _contact_radius(surface, tool_radius, rule)

    def _span(length: float, cell: float) -> int:  # cells a segment can touch, less fuzz
        return math.ceil(length / cell - 1e-9) + 1

    contacts = 2 * _span(2 * a, cu) * _span(2 * a, cv)
    tested = 2 * _span(2 * tool_radius, cu) * _span(2 * tool_radius, cv)
    err = m_hess * (cu * cu + cv * cv) / 8.0
    return HFieldPlan(nrow, ncol, cu, cv, err, contacts, tested), a


def _min_cell(a: float) -> float:
    """Smallest cell [m] for which a contact patch of radius a stays under the cap."""
    side = math.isqrt(MAX_CONTACTS_PER_PAIR // 2)  # prisms per side: 2 side² <= cap
    return 2.0 * a / (side - 1)


def suggest_resolution(
    config: SurfaceConfig | Surface, *, tool_radius: float, rule: HFieldRule | None = None
) -> tuple[int, int]:
    """The automatic resolution ``(nrow, ncol)``: the coarsest square-ish grid whose
    interpolation error is within ``rule.max_interp_error``, with cells no larger than
    half the tool radius, and never finer than the contact cap allows.

    Raises:
        SurfaceError: no resolution satisfies both the accuracy and the contact cap.
    """
    surface = config if isinstance(config, Surface) else make_surface(config)
    rule = rule or HFieldRule()
    _check_radius(tool_radius)
    check_hfield_size(surface.config, tool_radius=tool_radius)
    m_hess, _ = surface.curvature_bounds()
    a = _contact_radius(surface, tool_radius, rule)
    c_min = _min_cell(a)
    c_acc = math.sqrt(4.0 * rule.max_interp_error / m_hess) if m_hess > 0 else math.inf
    c = min(c_acc, tool_radius / 2.0)
    if c < c_min:
        field = surface.config.SHAPE_FIELD
        raise SurfaceError(
            f"no height-field resolution fits: cells of {c * 1e3:.2f} mm or less are needed "
            f"for an interpolation error <= {rule.max_interp_error:g} m, but cells below "
            f"{c_min * 1e3:.2f} mm let a tool of radius {tool_radius:g} m touch more than "
            f"mjMAXCONPAIR = {MAX_CONTACTS_PER_PAIR} prisms; smooth the surface, or raise "
            "max_interp_error",
            field=field,
        )
    lu, lv = surface.config.size
    ncol = max(2, math.ceil(lu / c - 1e-9) + 1)
    nrow = max(2, math.ceil(lv / c - 1e-9) + 1)
    # rounding up the sample count shrinks the cells: keep them above the contact cap
    while ncol > 2 and lu / (ncol - 1) < c_min:
        ncol -= 1
    while nrow > 2 and lv / (nrow - 1) < c_min:
        nrow -= 1
    return nrow, ncol


def check_hfield_size(config: SurfaceConfig, *, tool_radius: float) -> None:
    """Refuse, before any curvature is computed, a patch whose automatic height field
    would exceed :data:`MAX_HFIELD_SAMPLES` at any shape: its cells are at most half the
    tool radius, so it has at least ``(⌊2 l_u / R⌋ + 1)(⌊2 l_v / R⌋ + 1)`` samples."""
    if tuple(getattr(config, "resolution", (0, 0))) != (0, 0):
        return
    _check_radius(tool_radius)
    lu, lv = config.size
    c = tool_radius / 2.0
    least = (math.floor(lu / c) + 1) * (math.floor(lv / c) + 1)
    if least > MAX_HFIELD_SAMPLES:
        raise SurfaceError(
            f"a {lu:g} × {lv:g} m height field needs cells of at most {c * 1e3:g} mm (half "
            f"the tool radius): at least {least} samples, above the limit of "
            f"{MAX_HFIELD_SAMPLES}; use a smaller size (at most about "
            f"{c * math.sqrt(MAX_HFIELD_SAMPLES):.3g} m square)",
            field="size",
        )


def _check_radius(tool_radius: float) -> None:
    if isinstance(tool_radius, bool) or not isinstance(tool_radius, (int, float)):
        raise ConfigError(f"expected a number, got {tool_radius!r}", field="tool_radius")
    if not (1e-4 <= float(tool_radius) <= 1.0):
        raise ConfigError(
            f"{tool_radius!r} is out of range; allowed [0.0001, 1] m", field="tool_radius"
        )


def check_hfield_resolution(
    config: SurfaceConfig | Surface,
    resolution: tuple[int, int] | None = None,
    *,
    tool_radius: float,
    rule: HFieldRule | None = None,
) -> HFieldPlan:
    """Check (or choose, for ``(0, 0)``/``None``) a height-field resolution.

    The rule, for a sphere of radius R pressed δ = ``rule.max_penetration`` into the
    sharpest valley (curvature κ, effective radius R' = R / (1 - Rκ)):

    1. the tool must fit the valleys: R κ < 1;
    2. contact cap: the patch of radius a = sqrt(2 R' δ) covers at most
       ``2 (⌈2a/c_u⌉ + 1)(⌈2a/c_v⌉ + 1)`` triangular prisms, which must not exceed
       ``mjMAXCONPAIR`` (extra contacts are dropped silently, so the force would be wrong);
    3. accuracy: the piecewise-linear field deviates from the analytic height by at most
       ``M (c_u² + c_v²) / 8`` (M: largest Hessian eigenvalue magnitude), which must not
       exceed ``rule.max_interp_error``.

    Raises:
        SurfaceError: naming ``resolution`` (or the shape field), the limit and a
            suggested resolution.
    """
    surface = config if isinstance(config, Surface) else make_surface(config)
    cfg = surface.config
    if not cfg.HFIELD:
        raise SurfaceError(f"a {cfg.KIND!r} surface is not a height field", field="kind")
    rule = rule or HFieldRule()
    _check_radius(tool_radius)
    res = resolution if resolution is not None else cfg.resolution  # type: ignore[attr-defined]
    if tuple(res) == (0, 0):
        res = suggest_resolution(surface, tool_radius=tool_radius, rule=rule)
    nrow, ncol = int(res[0]), int(res[1])
    if min(nrow, ncol) < 2:
        raise SurfaceError(f"needs at least 2 samples per axis, got {res}", field="resolution")
    if nrow * ncol > MAX_HFIELD_SAMPLES:
        auto = tuple(res) != tuple(cfg.resolution)  # type: ignore[attr-defined]
        raise SurfaceError(
            f"{nrow} x {ncol} samples exceed the limit of {MAX_HFIELD_SAMPLES}"
            + ("; they are the automatic resolution of this shape: use a smaller size or a "
               "smoother shape" if auto else ""),
            field="size" if auto else "resolution",
        )  # fmt: skip
    plan, a = _plan(surface, nrow, ncol, tool_radius, rule)

    def _suggestion() -> str:
        try:
            return f"; try resolution = {list(suggest_resolution(surface, tool_radius=tool_radius, rule=rule))}"
        except SurfaceError as e:
            return f"; and no resolution fits ({e})"

    if plan.contacts_bound > MAX_CONTACTS_PER_PAIR:
        raise SurfaceError(
            f"{nrow} x {ncol} samples give {plan.cell_u * 1e3:.2f} x {plan.cell_v * 1e3:.2f} mm "
            f"cells, too fine for the tool: a sphere of radius {tool_radius:g} m pressed "
            f"{rule.max_penetration:g} m deep (contact radius {a * 1e3:.2f} mm) can touch "
            f"{plan.contacts_bound} prisms, above MuJoCo's cap of mjMAXCONPAIR = "
            f"{MAX_CONTACTS_PER_PAIR} contacts per geom pair (cells must be >= "
            f"{_min_cell(a) * 1e3:.2f} mm){_suggestion()}",
            field="resolution",
        )
    if plan.interp_error > rule.max_interp_error:
        raise SurfaceError(
            f"{nrow} x {ncol} samples give {plan.cell_u * 1e3:.2f} x {plan.cell_v * 1e3:.2f} mm "
            f"cells, too coarse for the shape: the height field can be off by "
            f"{plan.interp_error:.3g} m, above max_interp_error = {rule.max_interp_error:g} m"
            f"{_suggestion()}",
            field="resolution",
        )
    return plan


def hfield_samples(surface: Surface, nrow: int, ncol: int) -> tuple[Array, Array, Array]:
    """Local grid ``u (ncol,)``, ``v (nrow,)`` and heights ``f (nrow, ncol)`` [m]: row r at
    ``v = -size[1]/2 + r c_v`` (bottom to top, MuJoCo's mjModel/mjsHField order), column c
    at ``u = -size[0]/2 + c c_u``."""
    lu, lv = surface.config.size
    u = np.linspace(-lu / 2, lu / 2, ncol)
    v = np.linspace(-lv / 2, lv / 2, nrow)
    return u, v, surface.local_height_grid(u, v)
