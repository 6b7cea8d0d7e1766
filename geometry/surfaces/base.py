"""The :class:`Surface` interface, the fields every surface kind shares, and the registry of kinds.

Every surface lives in a *local frame*: origin at ``(center_x, center_y, z0)`` in the world,
``u`` along ``direction`` (an azimuth in the xy plane), ``v`` across it, z up. Its height is
``z = z0 + f(u, v)`` and it covers the rectangle ``|u| <= size[0]/2, |v| <= size[1]/2``.

A kind is a config (a :class:`SurfaceConfig` with its ``KIND``) plus a geometry (a
:class:`Surface` subclass that implements ``f`` and its derivatives), registered together by
:func:`register`. :class:`Surface` itself is abstract; ``Surface(config, center_xy)`` returns
the registered geometry of ``config``'s kind.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
from avic.core.config import Config, param
from avic.core.errors import ConfigError, SurfaceError
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


# ----------------------------------------------------------------------------------------
# configs


@dataclass(frozen=True, kw_only=True)
class SurfaceConfig(Config):
    """Fields shared by every surface kind."""

    KIND: ClassVar[str] = ""
    HFIELD: ClassVar[bool] = False
    SHAPE_FIELD: ClassVar[str] = "kind"
    """The field to name when the shape is too sharp for the tool or the height field."""

    z0: float = param(0.0, lo=-10.0, hi=10.0, unit="m", doc="nominal height at the centre")
    size: tuple[float, float] = param(
        (0.6, 0.4), lo=0.01, hi=20.0, unit="m", doc="extent along and across the direction"
    )
    friction: float = param(
        0.3,
        lo=0.0,
        hi=2.0,
        doc="Coulomb friction coefficient μ of the tool on the surface (arm level); 0.3 = a "
        "wet microfibre pad on glass or laminate, 0 = frictionless",
    )


@dataclass(frozen=True, kw_only=True)
class HFieldConfig(SurfaceConfig):
    """Fields of the kinds built as a MuJoCo height field."""

    HFIELD: ClassVar[bool] = True

    resolution: tuple[int, int] = param(
        (0, 0), lo=0, hi=20000, doc="height-field samples (nrow across, ncol along); 0 0 = auto"
    )

    def check(self) -> None:
        nrow, ncol = self.resolution
        if (nrow, ncol) != (0, 0) and min(nrow, ncol) < 2:
            raise ConfigError(
                f"needs at least 2 samples per axis (or 0 0 for automatic), got {self.resolution}",
                field="resolution",
            )


# ----------------------------------------------------------------------------------------
# registry

SURFACE_KINDS: dict[str, type[SurfaceConfig]] = {}
"""Config class of each registered kind, by ``KIND`` (in registration order)."""

_GEOMETRIES: dict[str, type[Surface]] = {}

S = TypeVar("S", bound="type[Surface]")


def register(geometry: S) -> S:
    """Class decorator: register a :class:`Surface` subclass for its ``CONFIG.KIND``."""
    cfg = geometry.CONFIG
    kind = cfg.KIND
    if not kind:
        raise SurfaceError(f"{cfg.__name__} has no KIND", field="kind")
    old = _GEOMETRIES.get(kind)
    if old is not None and old is not geometry:
        raise SurfaceError(
            f"surface kind {kind!r} is registered twice ({old.__name__}, {geometry.__name__})",
            field="kind",
        )
    _GEOMETRIES[kind] = geometry
    SURFACE_KINDS[kind] = cfg
    return geometry


def geometry_class(config: SurfaceConfig) -> type[Surface]:
    """The registered :class:`Surface` subclass for ``config``'s kind."""
    if not isinstance(config, SurfaceConfig):
        raise ConfigError(f"expected a surface config, got {type(config).__name__}", field="kind")
    cls = _GEOMETRIES.get(config.KIND)
    if cls is None or not isinstance(config, cls.CONFIG):
        raise SurfaceError(f"unknown surface kind {config.KIND!r}", field="kind")
    return cls


# ----------------------------------------------------------------------------------------
# the interface


class Surface(ABC):
    """World-frame geometry of a surface config placed at ``center_xy`` (ground truth).

    All array methods take arrays of any (broadcastable) shape and are pure. A kind
    implements the local profile: :meth:`local_height`, :meth:`local_hessian`, the scalar
    :meth:`local_height_at` and :meth:`_curvature_bounds`; everything in the world frame
    is shared.
    """

    CONFIG: ClassVar[type[SurfaceConfig]] = SurfaceConfig

    def __new__(cls, config: SurfaceConfig | None = None, *args: Any, **kwargs: Any) -> Surface:
        if cls is Surface:  # the abstract interface: dispatch on the config's kind
            if config is None:
                raise ConfigError("Surface needs a surface config", field="kind")
            cls = geometry_class(config)
        return super().__new__(cls)

    def __init__(self, config: SurfaceConfig, center_xy: ArrayLike = (0.0, 0.0)) -> None:
        if not isinstance(config, self.CONFIG):
            raise ConfigError(
                f"{type(self).__name__} needs a {self.CONFIG.__name__}, got "
                f"{type(config).__name__}",
                field="kind",
            )
        c = np.asarray(center_xy, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ConfigError(f"expected two finite numbers, got {center_xy!r}", field="center_xy")
        self.config = config
        self.center_xy: tuple[float, float] = (float(c[0]), float(c[1]))
        self.yaw = math.radians(float(getattr(config, "direction", 0.0)))
        self._cos, self._sin = math.cos(self.yaw), math.sin(self.yaw)
        self._z0 = float(config.z0)
        self._curvature: tuple[float, float] | None = None
        self._setup()
        self._init_scalar()

    # ------------------------------------------------------------------ what a kind implements

    def _setup(self) -> None:
        """Derived data a kind keeps for its lifetime (pickled). Default: none."""
        return None

    def _init_scalar(self) -> None:
        """Precompute the scratch of :meth:`local_height_at` (not pickled: rebuilt on
        unpickling). Default: none."""
        return None

    def mean_slope_deg(self) -> float:
        """Mean inclination [deg] along u (the spring mount's axis tilts with it)."""
        return 0.0

    @abstractmethod
    def local_height(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        """``f(u, v)`` [m] and its gradient ``(f_u, f_v)`` in the local frame."""

    @abstractmethod
    def local_hessian(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        """Second derivatives ``(f_uu, f_uv, f_vv)`` [1/m] in the local frame."""

    def local_height_grid(self, u: Array, v: Array) -> Array:
        """``f`` [m] on the grid ``u (nu,) × v (nv,)``, shape ``(nv, nu)`` (row j at
        ``v[j]``, as ``np.meshgrid(u, v)``). A kind with a faster grid evaluation overrides
        it (freeform: separable sums, one matrix product)."""
        U, V = np.meshgrid(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
        return self.local_height(U, V)[0]

    @abstractmethod
    def local_height_at(self, u: float, v: float) -> tuple[float, float, float]:
        """Scalar :meth:`local_height`: ``(f, f_u, f_v)`` at one local point (u, v) [m],
        plain floats (about 1 µs for the analytic kinds, a few µs for a freeform surface's
        modes; :meth:`local_height` costs ~20 µs on a scalar)."""

    @abstractmethod
    def _curvature_bounds(self) -> tuple[float, float]:
        """See :meth:`curvature_bounds` (computed once)."""

    # ------------------------------------------------------------------ pickling

    _SCRATCH_PREFIX: ClassVar[str] = "_s_"

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in [k for k in state if k.startswith(self._SCRATCH_PREFIX)]:
            del state[key]  # scratch buffers, views: rebuilt on unpickling
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._init_scalar()

    # ------------------------------------------------------------------ frames

    @property
    def kind(self) -> str:
        return self.config.KIND

    @property
    def origin_world(self) -> tuple[float, float, float]:
        """Origin of the local frame in the world [m]."""
        return (self.center_xy[0], self.center_xy[1], self.config.z0)

    @property
    def quat_world_local(self) -> tuple[float, float, float, float]:
        """Orientation (w, x, y, z) of the local frame: a yaw by ``direction``."""
        return (math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2))

    @property
    def mount_axis_local(self) -> tuple[float, float, float]:
        """Direction of the spring mount in the local frame: the mean outward normal
        (the slope's normal for slope and complex, +z otherwise)."""
        th = math.radians(self.mean_slope_deg())
        return (-math.sin(th), 0.0, math.cos(th))

    @property
    def mount_axis_world(self) -> tuple[float, float, float]:
        a = self.mount_axis_local
        return (self._cos * a[0] - self._sin * a[1], self._sin * a[0] + self._cos * a[1], a[2])

    def to_local(self, x: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
        """World (x, y) [m] -> local (u, v) [m]."""
        dx = np.asarray(x, dtype=float) - self.center_xy[0]
        dy = np.asarray(y, dtype=float) - self.center_xy[1]
        return self._cos * dx + self._sin * dy, -self._sin * dx + self._cos * dy

    def contains(self, x: ArrayLike, y: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether (x, y) lies over the patch, at least ``margin`` [m] inside its edge."""
        u, v = self.to_local(x, y)
        lu, lv = self.config.size
        return (np.abs(u) <= lu / 2 - margin) & (np.abs(v) <= lv / 2 - margin)

    # ------------------------------------------------------------------ world frame

    def height_normal_at(self, x: float, y: float) -> tuple[float, float, float, float]:
        """Scalar fast path of :meth:`height` and :meth:`normal` at one world point.

        Args:
            x, y: world coordinates [m] (plain floats).

        Returns:
            ``(z [m], n_x, n_y, n_z)``: the height and the unit outward normal, plain floats,
            equal to ``height(x, y)`` and ``normal(x, y)`` to rounding.
        """
        c, s = self._cos, self._sin
        dx = x - self.center_xy[0]
        dy = y - self.center_xy[1]
        f, fu, fv = self.local_height_at(c * dx + s * dy, -s * dx + c * dy)
        gx = c * fu - s * fv
        gy = s * fu + c * fv
        inv = 1.0 / math.sqrt(1.0 + gx * gx + gy * gy)
        return self._z0 + f, -gx * inv, -gy * inv, inv

    def constant_height_normal(self) -> tuple[float, float, float, float] | None:
        """``(z, n_x, n_y, n_z)`` if :meth:`height_normal_at` gives these very floats at
        every finite point (a level plane), else None (the default: it depends on the point)."""
        return None

    def height(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Surface height z [m] at world (x, y) [m] (the analytic, undeflected surface)."""
        u, v = self.to_local(x, y)
        return self.config.z0 + self.local_height(u, v)[0]

    def displaced_height(self, x: ArrayLike, y: ArrayLike, displacement: float) -> Array:
        """Height [m] of the surface after its mount moved by ``displacement`` [m] along
        :attr:`mount_axis_world` (``surface_displacement`` in ``avic.envs.arm.mount``; negative
        when pressed in): the shape translated by ``displacement · axis``."""
        a = self.mount_axis_world
        q = float(displacement)
        x = np.asarray(x, dtype=float) - q * a[0]
        y = np.asarray(y, dtype=float) - q * a[1]
        return self.height(x, y) + q * a[2]

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
        """``(∂z/∂x, ∂z/∂y)`` in the world frame."""
        u, v = self.to_local(x, y)
        _, fu, fv = self.local_height(u, v)
        return self._cos * fu - self._sin * fv, self._sin * fu + self._cos * fv

    def normal(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Unit outward (upward) normal ``n_world`` at (x, y), shape ``(..., 3)``."""
        gx, gy = self.gradient(x, y)
        inv = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
        return np.stack((-gx * inv, -gy * inv, inv), axis=-1)

    def curvature_bounds(self) -> tuple[float, float]:
        """Upper bounds over the patch of ``(max |eig H|, max(0, max eig H))`` [1/m] of the
        height's Hessian H: the first bounds the linear-interpolation error, the second is
        the sharpest valley (concave-up curvature) the tool has to fit into."""
        if self._curvature is None:
            self._curvature = self._curvature_bounds()
        return self._curvature


def make_surface(config: SurfaceConfig, center_xy: ArrayLike = (0.0, 0.0)) -> Surface:
    """The world-frame geometry of ``config`` with its local origin over ``center_xy``."""
    return geometry_class(config)(config, center_xy)


# ----------------------------------------------------------------------------------------
# families shared by several kinds


def _arrays(u: ArrayLike, v: ArrayLike) -> tuple[Array, Array]:
    a, b = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
    return a, b


class LinearSurface(Surface):
    """A kind whose height is linear in u, ``f = t u`` (constant normal)."""

    def _tan(self) -> float:
        """``t = tan(mean slope)``."""
        return math.tan(math.radians(self.mean_slope_deg()))

    def _setup(self) -> None:
        self._t = self._tan()
        # constant normal: one call per query
        self._n_const = Surface.height_normal_at(self, *self.center_xy)[1:]

    def local_height(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        u, v = _arrays(u, v)
        t = self._t
        if t == 0.0:
            return np.zeros(u.shape), np.zeros(u.shape), np.zeros(u.shape)
        return t * u, np.full(u.shape, t), np.zeros(u.shape)

    def local_hessian(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        u, v = _arrays(u, v)
        return np.zeros(u.shape), np.zeros(u.shape), np.zeros(u.shape)

    def local_height_at(self, u: float, v: float) -> tuple[float, float, float]:
        t = self._t
        return t * u, t, 0.0

    def height_normal_at(self, x: float, y: float) -> tuple[float, float, float, float]:
        u = self._cos * (x - self.center_xy[0]) + self._sin * (y - self.center_xy[1])
        nx, ny, nz = self._n_const
        return self._z0 + self._t * u, nx, ny, nz

    def constant_height_normal(self) -> tuple[float, float, float, float] | None:
        # level (t = 0): z0 + 0·u is z0 for every finite u, but for z0 = -0.0 (+0.0 where
        # 0·u is +0.0): then not constant bit for bit
        z0 = self._z0
        if self._t != 0.0 or (z0 == 0.0 and math.copysign(1.0, z0) < 0.0):
            return None
        nx, ny, nz = self._n_const
        return z0, nx, ny, nz

    def _curvature_bounds(self) -> tuple[float, float]:
        return 0.0, 0.0


def sine_terms(
    u: Array, amplitude: float, wavelength: float, phase_deg: float
) -> tuple[Array, Array, Array]:
    """``A sin(k u + φ)`` and its first and second derivatives in u."""
    k = 2.0 * math.pi / wavelength
    arg = k * u + math.radians(phase_deg)
    s, c = np.sin(arg), np.cos(arg)
    return amplitude * s, amplitude * k * c, -amplitude * k * k * s


class WaveSurface(Surface):
    """A kind whose height is a mean slope plus sinusoids along u:
    ``f = t u + Σ A_i sin(2π u/λ_i + φ_i)``."""

    def waves(self) -> tuple[tuple[float, float, float], ...]:
        """``(A [m], λ [m], φ [deg])`` of each sinusoid."""
        return ()

    def _setup(self) -> None:
        self._t = math.tan(math.radians(self.mean_slope_deg()))
        out = []
        for a, lam, ph in self.waves():
            k = 2.0 * math.pi / lam
            out.append((k, math.radians(ph), a, a * k))
        self._waves: tuple[tuple[float, float, float, float], ...] = tuple(out)  # (k, φ, A, A k)

    def local_height(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        u, v = _arrays(u, v)
        f = self._t * u
        fu = np.full(u.shape, self._t)
        for a, lam, ph in self.waves():
            fi, di, _ = sine_terms(u, a, lam, ph)
            f = f + fi
            fu = fu + di
        return f, fu, np.zeros(u.shape)

    def local_hessian(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        u, v = _arrays(u, v)
        h = np.zeros(u.shape)
        for a, lam, ph in self.waves():
            h = h + sine_terms(u, a, lam, ph)[2]
        return h, np.zeros(u.shape), np.zeros(u.shape)

    def local_height_at(self, u: float, v: float) -> tuple[float, float, float]:
        t = self._t
        f = t * u
        fu = t
        for k, ph, a, ak in self._waves:
            arg = k * u + ph
            f += a * math.sin(arg)
            fu += ak * math.cos(arg)
        return f, fu, 0.0

    def _curvature_bounds(self) -> tuple[float, float]:
        m = 0.0
        for a, lam, _ in self.waves():
            k = 2 * math.pi / lam
            m += a * k * k
        return m, m
