"""Surfaces to clean: configs, analytic geometry (ground truth) and their MuJoCo build.

Every surface lives in a *local frame*: origin at ``(center_x, center_y, z0)`` in the world,
``u`` along ``direction`` (an azimuth in the xy plane), ``v`` across it, z up. Its height is
``z = z0 + f(u, v)`` and it covers the rectangle ``|u| <= size[0]/2, |v| <= size[1]/2``.

==========  ======================================================================
kind        f(u, v)
==========  ======================================================================
plane       0
slope       tan(angle) · u                        (steepest ascent along ``direction``)
sinusoid    A sin(2π u/λ + φ)                     (crests across ``direction``)
complex     tan(angle) · u + A1 sin(2π u/λ1 + φ1) + A2 sin(2π u/λ2 + φ2)
freeform    Σ_i a_i cos(k_i · (u, v) + φ_i) - mean   (seeded, Gaussian-correlated,
            RMS height ``rms_height`` over the patch, correlation length ``ℓ``)
==========  ======================================================================

:class:`Surface` answers ``height(x, y)`` and ``normal(x, y)`` in the world frame,
vectorised. :func:`avic.envs.arm.surface_mount.add_to_spec` builds it into an ``MjSpec`` on a
spring mount: plane and slope as a (tilted) box, the others as a height field sampled from
``f``, whose resolution is checked here by :func:`check_hfield_resolution` (no MuJoCo needed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from avic.core.config import Config, param
from avic.core.errors import ConfigError, SurfaceError
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

MAX_CONTACTS_PER_PAIR: int = 50
"""MuJoCo's cap ``mjMAXCONPAIR`` on contacts between one height field and one geom (50 since
MuJoCo 2; contacts beyond it are dropped silently). A constant here so that the geometry
needs no MuJoCo; ``tests/test_surfaces.py`` checks it against the installed MuJoCo."""

MAX_HFIELD_SAMPLES: int = 4_000_000
"""Largest height field accepted (nrow × ncol)."""


# ----------------------------------------------------------------------------------------
# configs


@dataclass(frozen=True, kw_only=True)
class SurfaceConfig(Config):
    """Fields shared by every surface kind."""

    KIND: ClassVar[str] = ""
    HFIELD: ClassVar[bool] = False

    z0: float = param(0.0, lo=-10.0, hi=10.0, unit="m", doc="nominal height at the centre")
    size: tuple[float, float] = param(
        (0.6, 0.4), lo=0.01, hi=20.0, unit="m", doc="extent along and across the direction"
    )


@dataclass(frozen=True, kw_only=True)
class _HFieldConfig(SurfaceConfig):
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


@dataclass(frozen=True, kw_only=True)
class PlaneSurface(SurfaceConfig):
    """A horizontal plane at height ``z0``."""

    KIND: ClassVar[str] = "plane"


@dataclass(frozen=True, kw_only=True)
class SlopeSurface(SurfaceConfig):
    """A plane rising at ``angle`` towards ``direction``."""

    KIND: ClassVar[str] = "slope"

    angle: float = param(10.0, lo=-45.0, hi=45.0, unit="deg", doc="inclination")
    direction: float = param(
        0.0, lo=-360.0, hi=360.0, unit="deg", doc="azimuth of steepest ascent (0 = +x)"
    )


@dataclass(frozen=True, kw_only=True)
class SinusoidSurface(_HFieldConfig):
    """Parallel waves ``A sin(2π u/λ + φ)`` travelling along ``direction``."""

    KIND: ClassVar[str] = "sinusoid"

    amplitude: float = param(0.005, lo=0.0, lo_open=True, hi=0.1, unit="m", doc="A")
    wavelength: float = param(0.1, lo=0.005, hi=20.0, unit="m", doc="λ")
    phase: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="φ (0: f = 0 at the centre)")
    direction: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="azimuth of u (0 = +x)")


@dataclass(frozen=True, kw_only=True)
class ComplexSurface(_HFieldConfig):
    """The "complex" profile: a slope carrying two sinusoids along ``direction``.

    ``f(u) = tan(angle) u + A1 sin(2π u/λ1 + φ1) + A2 sin(2π u/λ2 + φ2)``; see
    :meth:`from_time_profile` for the map from the 1-D time profile
    ``x_e(t) = gap + rate t + a1 sin(2π f1 t) + a2 sin(2π f2 t)``.
    """

    KIND: ClassVar[str] = "complex"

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


@dataclass(frozen=True, kw_only=True)
class FreeformSurface(_HFieldConfig):
    """A smooth random terrain: ``n_modes`` Fourier modes with Gaussian-distributed wave
    vectors (covariance ``exp(-r²/ℓ²)``), scaled to ``rms_height`` over the patch."""

    KIND: ClassVar[str] = "freeform"

    rms_height: float = param(0.002, lo=0.0, lo_open=True, hi=0.05, unit="m", doc="RMS height")
    correlation_length: float = param(0.08, lo=0.005, hi=20.0, unit="m", doc="ℓ")
    n_modes: int = param(64, lo=1, hi=4096, doc="number of Fourier modes")
    seed: int = param(0, lo=0, hi=2**63 - 1, doc="random seed of the modes")


SurfaceKind = PlaneSurface | SlopeSurface | SinusoidSurface | ComplexSurface | FreeformSurface
"""Type of a scenario's ``[surface]`` table (chosen by ``kind``)."""

SURFACE_KINDS: dict[str, type[SurfaceConfig]] = {
    c.KIND: c
    for c in (PlaneSurface, SlopeSurface, SinusoidSurface, ComplexSurface, FreeformSurface)
}


@dataclass(frozen=True, kw_only=True)
class HFieldRule(Config):
    """Acceptance rule for height-field resolutions (see :func:`check_hfield_resolution`)."""

    max_penetration: float = param(
        5e-4, lo=1e-6, hi=0.01, unit="m", doc="design tool penetration for the contact count"
    )
    max_interp_error: float = param(
        1e-4, lo=1e-7, hi=0.01, unit="m", doc="allowed height error of the piecewise-linear field"
    )


# ----------------------------------------------------------------------------------------
# pure profile math


def sine_terms(
    u: Array, amplitude: float, wavelength: float, phase_deg: float
) -> tuple[Array, Array, Array]:
    """``A sin(k u + φ)`` and its first and second derivatives in u."""
    k = 2.0 * math.pi / wavelength
    arg = k * u + math.radians(phase_deg)
    s, c = np.sin(arg), np.cos(arg)
    return amplitude * s, amplitude * k * c, -amplitude * k * k * s


@dataclass(frozen=True)
class FreeformModes:
    """Fourier modes of a freeform surface: ``f = Σ a cos(kx u + ky v + φ) - offset``."""

    kx: Array
    ky: Array
    phase: Array
    amplitude: Array
    offset: float


def freeform_modes(cfg: FreeformSurface) -> FreeformModes:
    """Draw the modes of ``cfg`` (deterministic in ``seed``) and scale them so the surface
    has zero mean and RMS ``rms_height`` on a 129 × 129 grid over the patch.

    Wave vectors ~ N(0, (2/ℓ²) I) give the covariance ``exp(-r²/ℓ²)``; vectors longer than
    ``3 √2/ℓ`` are redrawn, so no feature is shorter than about 1.5 ℓ.
    """
    rng = np.random.default_rng(cfg.seed)
    n = cfg.n_modes
    s = math.sqrt(2.0) / cfg.correlation_length
    k = rng.normal(0.0, s, size=(n, 2))
    for _ in range(1000):
        bad = np.hypot(k[:, 0], k[:, 1]) > 3.0 * s
        if not bad.any():
            break
        k[bad] = rng.normal(0.0, s, size=(int(bad.sum()), 2))
    phase = rng.uniform(0.0, 2.0 * math.pi, size=n)
    a0 = np.full(n, math.sqrt(2.0 / n))
    lu, lv = cfg.size
    u = np.linspace(-lu / 2, lu / 2, 129)
    v = np.linspace(-lv / 2, lv / 2, 129)
    U, V = np.meshgrid(u, v)
    raw = _modes_sum(U, V, k[:, 0], k[:, 1], phase, a0)[0]
    mean = float(raw.mean())
    rms = float(np.sqrt(np.mean((raw - mean) ** 2)))
    if not rms > 0.0:
        raise SurfaceError("the random modes are flat over the patch", field="correlation_length")
    scale = cfg.rms_height / rms
    return FreeformModes(k[:, 0].copy(), k[:, 1].copy(), phase, a0 * scale, mean * scale)


def _modes_sum(
    u: Array, v: Array, kx: Array, ky: Array, phase: Array, amp: Array, *, hessian: bool = False
) -> tuple[Array, ...]:
    """Σ a cos(kx u + ky v + φ) with gradient (and Hessian), chunked over modes."""
    shape = np.shape(u)
    uf = np.ravel(u)[:, None]
    vf = np.ravel(v)[:, None]
    f = np.zeros(uf.shape[0])
    fu = np.zeros_like(f)
    fv = np.zeros_like(f)
    huu = np.zeros_like(f) if hessian else None
    huv = np.zeros_like(f) if hessian else None
    hvv = np.zeros_like(f) if hessian else None
    step = max(1, 2_000_000 // max(1, uf.shape[0]))
    for j in range(0, len(kx), step):
        sl = slice(j, j + step)
        arg = uf * kx[sl] + vf * ky[sl] + phase[sl]
        c, s = np.cos(arg), np.sin(arg)
        f += c @ amp[sl]
        fu -= s @ (amp[sl] * kx[sl])
        fv -= s @ (amp[sl] * ky[sl])
        if hessian:
            huu -= c @ (amp[sl] * kx[sl] ** 2)  # type: ignore[operator]
            huv -= c @ (amp[sl] * kx[sl] * ky[sl])  # type: ignore[operator]
            hvv -= c @ (amp[sl] * ky[sl] ** 2)  # type: ignore[operator]
    out = (f.reshape(shape), fu.reshape(shape), fv.reshape(shape))
    if hessian:
        return (*out, huu.reshape(shape), huv.reshape(shape), hvv.reshape(shape))  # type: ignore[union-attr]
    return out


# ----------------------------------------------------------------------------------------
# geometry


class Surface:
    """World-frame geometry of a surface config placed at ``center_xy`` (ground truth).

    All methods take arrays of any (broadcastable) shape and are pure.
    """

    def __init__(self, config: SurfaceConfig, center_xy: ArrayLike = (0.0, 0.0)) -> None:
        c = np.asarray(center_xy, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ConfigError(f"expected two finite numbers, got {center_xy!r}", field="center_xy")
        self.config = config
        self.center_xy: tuple[float, float] = (float(c[0]), float(c[1]))
        self.yaw = math.radians(float(getattr(config, "direction", 0.0)))
        self._cos, self._sin = math.cos(self.yaw), math.sin(self.yaw)
        self.modes = freeform_modes(config) if isinstance(config, FreeformSurface) else None
        self._curvature: tuple[float, float] | None = None
        self._init_scalar()

    def _init_scalar(self) -> None:
        """Precompute the coefficients of :meth:`height_normal_at` (plain floats)."""
        cfg = self.config
        self._z0 = float(cfg.z0)
        self._code = 0  # plane
        self._t = 0.0  # tan(angle) of a slope / the complex surface's mean slope
        self._waves: tuple[tuple[float, float, float, float], ...] = ()  # (k, φ, A, A k)
        waves: tuple[tuple[float, float, float], ...]
        if isinstance(cfg, SlopeSurface):
            self._code = 1
            self._t = math.tan(math.radians(cfg.angle))
        elif isinstance(cfg, SinusoidSurface | ComplexSurface):
            self._code = 2
            if isinstance(cfg, SinusoidSurface):
                waves = ((cfg.amplitude, cfg.wavelength, cfg.phase),)
            else:
                self._t = math.tan(math.radians(cfg.angle))
                waves = (
                    (cfg.amplitude1, cfg.wavelength1, cfg.phase1),
                    (cfg.amplitude2, cfg.wavelength2, cfg.phase2),
                )
            out = []
            for a, lam, ph in waves:
                k = 2.0 * math.pi / lam
                out.append((k, math.radians(ph), a, a * k))
            self._waves = tuple(out)
        elif isinstance(cfg, FreeformSurface):
            self._code = 3
            m = self.modes
            assert m is not None
            n = len(m.kx)
            # arg = [kx ky φ] @ (u, v, 1): one matrix-vector product per query
            self._ff_k = np.ascontiguousarray(np.column_stack([m.kx, m.ky, m.phase]))
            self._ff_uv: Array = np.ones(3)
            # [cos | sin] (2n,) @ W (2n, 3) = (f + offset, f_u, f_v)
            w = np.zeros((2 * n, 3))
            w[:n, 0] = m.amplitude
            w[n:, 1] = -(m.amplitude * m.kx)
            w[n:, 2] = -(m.amplitude * m.ky)
            self._ff_w = w
            self._ff_arg: Array = np.empty(n)
            self._ff_cs: Array = np.empty(2 * n)
            self._ff_offset = float(m.offset)
        if self._code <= 1:
            # plane and slope: constant normal, height linear in u; one call per query
            self._n_const = Surface.height_normal_at(self, *self.center_xy)[1:]
            self.height_normal_at = self._height_normal_flat  # type: ignore[method-assign]

    def _height_normal_flat(self, x: float, y: float) -> tuple[float, float, float, float]:
        """:meth:`height_normal_at` of a plane or slope (f = t u, constant normal)."""
        u = self._cos * (x - self.center_xy[0]) + self._sin * (y - self.center_xy[1])
        nx, ny, nz = self._n_const
        return self._z0 + self._t * u, nx, ny, nz

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in [k for k in state if k.startswith("_ff_") or k == "height_normal_at"]:
            del state[key]  # scratch buffers, views, bound methods: rebuilt on unpickling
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
        angle = getattr(self.config, "angle", 0.0)
        th = math.radians(angle)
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

    # ------------------------------------------------------------------ local profile

    def local_height(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        """``f(u, v)`` [m] and its gradient ``(f_u, f_v)`` in the local frame."""
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        u, v = np.broadcast_arrays(u, v)
        cfg = self.config
        zero = np.zeros(u.shape)
        if isinstance(cfg, PlaneSurface):
            return zero, zero.copy(), zero.copy()
        if isinstance(cfg, SlopeSurface):
            t = math.tan(math.radians(cfg.angle))
            return t * u, np.full(u.shape, t), zero
        if isinstance(cfg, SinusoidSurface):
            f, fu, _ = sine_terms(u, cfg.amplitude, cfg.wavelength, cfg.phase)
            return f, fu, zero
        if isinstance(cfg, ComplexSurface):
            t = math.tan(math.radians(cfg.angle))
            f1, d1, _ = sine_terms(u, cfg.amplitude1, cfg.wavelength1, cfg.phase1)
            f2, d2, _ = sine_terms(u, cfg.amplitude2, cfg.wavelength2, cfg.phase2)
            return t * u + f1 + f2, t + d1 + d2, zero
        if isinstance(cfg, FreeformSurface):
            m = self.modes
            assert m is not None  # set in __init__ for this kind
            f, fu, fv = _modes_sum(u, v, m.kx, m.ky, m.phase, m.amplitude)
            return f - m.offset, fu, fv
        raise SurfaceError(f"unknown surface kind {cfg.KIND!r}", field="kind")

    def local_hessian(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        """Second derivatives ``(f_uu, f_uv, f_vv)`` [1/m] in the local frame."""
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        u, v = np.broadcast_arrays(u, v)
        cfg = self.config
        zero = np.zeros(u.shape)
        if isinstance(cfg, SinusoidSurface):
            return sine_terms(u, cfg.amplitude, cfg.wavelength, cfg.phase)[2], zero, zero.copy()
        if isinstance(cfg, ComplexSurface):
            h1 = sine_terms(u, cfg.amplitude1, cfg.wavelength1, cfg.phase1)[2]
            h2 = sine_terms(u, cfg.amplitude2, cfg.wavelength2, cfg.phase2)[2]
            return h1 + h2, zero, zero.copy()
        if isinstance(cfg, FreeformSurface):
            m = self.modes
            assert m is not None
            _, _, _, huu, huv, hvv = _modes_sum(
                u, v, m.kx, m.ky, m.phase, m.amplitude, hessian=True
            )
            return huu, huv, hvv
        return zero, zero.copy(), zero.copy()

    def local_height_at(self, u: float, v: float) -> tuple[float, float, float]:
        """Scalar :meth:`local_height`: ``(f, f_u, f_v)`` at one local point (u, v) [m],
        plain floats (about 1 µs for the analytic kinds, a few µs for a freeform surface's
        modes; :meth:`local_height` costs ~20 µs on a scalar)."""
        code = self._code
        if code == 0:
            return 0.0, 0.0, 0.0
        if code == 1:
            t = self._t
            return t * u, t, 0.0
        if code == 2:
            t = self._t
            f = t * u
            fu = t
            for k, ph, a, ak in self._waves:
                arg = k * u + ph
                f += a * math.sin(arg)
                fu += ak * math.cos(arg)
            return f, fu, 0.0
        phase, cs, uv = self._ff_arg, self._ff_cs, self._ff_uv
        n = phase.shape[0]
        uv[0] = u
        uv[1] = v
        np.dot(self._ff_k, uv, out=phase)  # kx u + ky v + φ
        np.cos(phase, out=cs[:n])
        np.sin(phase, out=cs[n:])
        f, fu, fv = (cs @ self._ff_w).tolist()
        return f - self._ff_offset, fu, fv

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

    # ------------------------------------------------------------------ world frame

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

    def _curvature_bounds(self) -> tuple[float, float]:
        cfg = self.config
        if isinstance(cfg, SinusoidSurface):
            k = 2 * math.pi / cfg.wavelength
            m = cfg.amplitude * k * k
            return m, m
        if isinstance(cfg, ComplexSurface):
            k1 = 2 * math.pi / cfg.wavelength1
            k2 = 2 * math.pi / cfg.wavelength2
            m = cfg.amplitude1 * k1 * k1 + cfg.amplitude2 * k2 * k2
            return m, m
        if isinstance(cfg, FreeformSurface):
            lu, lv = cfg.size
            step = cfg.correlation_length / 12.0
            nu = int(min(801, max(33, math.ceil(lu / step) + 1)))
            nv = int(min(801, max(33, math.ceil(lv / step) + 1)))
            U, V = np.meshgrid(np.linspace(-lu / 2, lu / 2, nu), np.linspace(-lv / 2, lv / 2, nv))
            huu, huv, hvv = self.local_hessian(U, V)
            mid = 0.5 * (huu + hvv)
            rad = np.sqrt((0.5 * (huu - hvv)) ** 2 + huv**2)
            safety = 1.05  # peaks between grid points
            return (
                safety * float(np.max(np.abs(mid) + rad)),
                safety * max(0.0, float(np.max(mid + rad))),
            )
        return 0.0, 0.0


def make_surface(config: SurfaceConfig, center_xy: ArrayLike = (0.0, 0.0)) -> Surface:
    """The world-frame geometry of ``config`` with its local origin over ``center_xy``."""
    return Surface(config, center_xy)


# ----------------------------------------------------------------------------------------
# height-field resolution rule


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
        field = _shape_field(surface.config)
        raise SurfaceError(
            f"valleys with curvature up to {kappa:.3g} 1/m are sharper than the tool "
            f"(radius {tool_radius:g} m needs curvature < {1 / tool_radius:.3g} 1/m): "
            "the tool cannot follow this surface; use a smaller amplitude or a longer "
            "wavelength / correlation length",
            field=field,
        )
    r_eff = tool_radius / (1.0 - tool_radius * kappa)
    return math.sqrt(2.0 * r_eff * rule.max_penetration)


def _shape_field(cfg: SurfaceConfig) -> str:
    if isinstance(cfg, FreeformSurface):
        return "rms_height"
    if isinstance(cfg, ComplexSurface):
        return "amplitude2"
    return "amplitude"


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
    surface = config if isinstance(config, Surface) else Surface(config)
    rule = rule or HFieldRule()
    _check_radius(tool_radius)
    m_hess, _ = surface.curvature_bounds()
    a = _contact_radius(surface, tool_radius, rule)
    c_min = _min_cell(a)
    c_acc = math.sqrt(4.0 * rule.max_interp_error / m_hess) if m_hess > 0 else math.inf
    c = min(c_acc, tool_radius / 2.0)
    if c < c_min:
        field = _shape_field(surface.config)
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
    surface = config if isinstance(config, Surface) else Surface(config)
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
        raise SurfaceError(
            f"{nrow} x {ncol} samples exceed the limit of {MAX_HFIELD_SAMPLES}",
            field="resolution",
        )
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
    U, V = np.meshgrid(u, v)
    return u, v, surface.local_height(U, V)[0]
