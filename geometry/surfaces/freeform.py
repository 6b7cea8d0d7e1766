"""Kind ``freeform``: a smooth random terrain,
``f(u, v) = Σ_i a_i cos(k_i · (u, v) + φ_i) - mean`` (seeded, Gaussian-correlated, RMS height
``rms_height`` over the patch, correlation length ``ℓ``)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from avic.core.config import param
from avic.core.errors import SurfaceError
from avic.geometry.surfaces.base import (
    Array,
    HFieldConfig,
    Surface,
    SurfaceConfig,
    _arrays,
    register,
)
from numpy.typing import ArrayLike
from threadpoolctl import threadpool_limits


@dataclass(frozen=True, kw_only=True)
class FreeformSurface(HFieldConfig):
    """A smooth random terrain: ``n_modes`` Fourier modes with Gaussian-distributed wave
    vectors (covariance ``exp(-r²/ℓ²)``), scaled to ``rms_height`` over the patch."""

    KIND: ClassVar[str] = "freeform"
    SHAPE_FIELD: ClassVar[str] = "rms_height"

    rms_height: float = param(0.002, lo=0.0, lo_open=True, hi=0.05, unit="m", doc="RMS height")
    correlation_length: float = param(0.08, lo=0.005, hi=20.0, unit="m", doc="ℓ")
    n_modes: int = param(64, lo=1, hi=4096, doc="number of Fourier modes")
    seed: int = param(0, lo=0, hi=2**63 - 1, doc="random seed of the modes")


@dataclass(frozen=True)
class FreeformModes:
    """Fourier modes of a freeform surface: ``f = Σ a cos(kx u + ky v + φ) - offset``."""

    kx: Array
    ky: Array
    phase: Array
    amplitude: Array
    offset: float


NORM_GRID = 129
"""Samples per axis of the grid over which a freeform surface is scaled to zero mean and RMS
``rms_height``."""


@functools.lru_cache(maxsize=16)
def freeform_modes(cfg: FreeformSurface) -> FreeformModes:
    """Draw the modes of ``cfg`` (deterministic in ``seed``) and scale them so the surface
    has zero mean and RMS ``rms_height`` on a 129 × 129 grid over the patch.

    Wave vectors ~ N(0, (2/ℓ²) I) give the covariance ``exp(-r²/ℓ²)``; vectors longer than
    ``3 √2/ℓ`` are redrawn, so no feature is shorter than about 1.5 ℓ. Cached per config
    (the arrays are read-only): the load-time checks, the scene and the run share one draw.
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
    u = np.linspace(-lu / 2, lu / 2, NORM_GRID)
    v = np.linspace(-lv / 2, lv / 2, NORM_GRID)
    kx, ky = k[:, 0].copy(), k[:, 1].copy()
    raw = grid_sums(u, v, kx, ky, phase, a0[None, :])[0][0]
    mean = float(raw.mean())
    rms = float(np.sqrt(np.mean((raw - mean) ** 2)))
    if not rms > 0.0:
        raise SurfaceError("the random modes are flat over the patch", field="correlation_length")
    scale = cfg.rms_height / rms
    arrays = (kx, ky, phase, a0 * scale)
    for a in arrays:
        a.setflags(write=False)
    return FreeformModes(*arrays, mean * scale)


def grid_sums(
    u: Array,
    v: Array,
    kx: Array,
    ky: Array,
    phase: Array,
    w_cos: Array,
    w_sin: Array | None = None,
) -> tuple[Array, Array]:
    """``Σ_m w[i, m] cos(kx_m u + ky_m v + φ_m)`` for each row i of ``w_cos (q, n)``, and the
    same with sin for ``w_sin (p, n)``, on the grid ``u (nu,) × v (nv,)``: arrays
    ``(q, nv, nu)`` and ``(p, nv, nu)`` (row j at ``v[j]``, as ``np.meshgrid(u, v)``).

    Separable: cos(A + B) = cos A cos B − sin A sin B with A = kx u + φ (per column) and
    B = ky v (per row), so each sum is two matrix products, ``(q nv, n) @ (n, nu)``: about
    2 q multiply-adds per point and mode in BLAS instead of a cos and a sin per point and
    mode. Chunked over modes (temporaries of a few tens of MB).
    """
    u = np.asarray(u, dtype=float).ravel()
    v = np.asarray(v, dtype=float).ravel()
    wc = np.asarray(w_cos, dtype=float).reshape(-1, len(kx))
    ws = np.zeros((0, len(kx))) if w_sin is None else np.asarray(w_sin, dtype=float)
    ws = ws.reshape(-1, len(kx))
    nu, nv, q, p = len(u), len(v), wc.shape[0], ws.shape[0]
    out_c = np.zeros((q * nv, nu))
    out_s = np.zeros((p * nv, nu))
    step = max(1, 2_000_000 // (nu + nv * max(q, p, 1)))
    # one BLAS thread: on shared cores threaded BLAS is slower and erratic (2-40× per call)
    with threadpool_limits(limits=1, user_api="blas"):
        _grid_chunks(u, v, kx, ky, phase, wc, ws, out_c, out_s, step)
    return out_c.reshape(q, nv, nu), out_s.reshape(p, nv, nu)


def _grid_chunks(u: Array, v: Array, kx: Array, ky: Array, phase: Array, wc: Array, ws: Array,
                 out_c: Array, out_s: Array, step: int) -> None:  # fmt: skip
    nv, q, p = len(v), wc.shape[0], ws.shape[0]
    for j in range(0, len(kx), step):
        sl = slice(j, j + step)
        a = np.multiply.outer(u, kx[sl])
        a += phase[sl]  # (nu, c)
        b = np.multiply.outer(v, ky[sl])  # (nv, c)
        cu, su = np.cos(a), np.sin(a)
        cv, sv = np.cos(b), np.sin(b)
        if q:
            lc = (cv[None] * wc[:, None, sl]).reshape(q * nv, -1)
            ls = (sv[None] * wc[:, None, sl]).reshape(q * nv, -1)
            out_c += lc @ cu.T
            out_c -= ls @ su.T
        if p:
            lc = (cv[None] * ws[:, None, sl]).reshape(p * nv, -1)
            ls = (sv[None] * ws[:, None, sl]).reshape(p * nv, -1)
            out_s += lc @ su.T
            out_s += ls @ cu.T


def curvature_grid(cfg: FreeformSurface) -> tuple[int, int]:
    """Samples ``(nu, nv)`` of the grid the curvature bounds are computed on: spacing at
    most ℓ/12 and at least 33 samples per axis."""
    lu, lv = cfg.size
    step = cfg.correlation_length / 12.0
    return max(33, math.ceil(lu / step) + 1), max(33, math.ceil(lv / step) + 1)


def check_cost(cfg: FreeformSurface) -> int:
    """Multiply-adds of BLAS work the load-time checks of ``cfg`` cost before its height
    field is sampled: the scaling grid (2 per point and mode) and the curvature grid (6)."""
    nu, nv = curvature_grid(cfg)
    return cfg.n_modes * (2 * NORM_GRID * NORM_GRID + 6 * nu * nv)


@functools.lru_cache(maxsize=16)
def _curvature(cfg: FreeformSurface) -> tuple[float, float]:
    """Rigorous upper bounds of ``(max |eig H|, max(0, max eig H))`` over the patch.

    H is evaluated on the :func:`curvature_grid`; between grid points, for any unit
    direction e, g = eᵀ H e exceeds the bilinear interpolant of its corner values (which
    is at most their maximum) by at most (h_u² max|g_uu| + h_v² max|g_vv|) / 8, and
    |g_uu| ≤ Σ |a| (k·e)² k_u² ≤ Σ |a| |k|² k_u² (likewise g_vv): so every eigenvalue
    between the grid points is within R = Σ |a| |k|² (h_u² k_u² + h_v² k_v²) / 8 of the
    grid's extremes. The bound is ``max(grid + R, 1.05 × grid)`` (the 5 % of the earlier
    rule kept where it is the larger, so that no height field gets coarser).
    """
    m = freeform_modes(cfg)
    lu, lv = cfg.size
    nu, nv = curvature_grid(cfg)
    u, v = np.linspace(-lu / 2, lu / 2, nu), np.linspace(-lv / 2, lv / 2, nv)
    w = -np.stack([m.amplitude * m.kx**2, m.amplitude * m.kx * m.ky, m.amplitude * m.ky**2])
    g_abs = g_max = 0.0
    rows = max(1, 200_000 // nu)  # blocks of rows: memory bounded for any grid
    for j in range(0, nv, rows):
        huu, huv, hvv = grid_sums(u, v[j : j + rows], m.kx, m.ky, m.phase, w)[0]
        mid = 0.5 * (huu + hvv)
        rad = np.sqrt((0.5 * (huu - hvv)) ** 2 + huv**2)
        g_abs = max(g_abs, float(np.max(np.abs(mid) + rad)))
        g_max = max(g_max, float(np.max(mid + rad)))
    hu, hv = lu / (nu - 1), lv / (nv - 1)
    k2 = m.kx**2 + m.ky**2
    rem = float(np.sum(np.abs(m.amplitude) * k2 * (hu**2 * m.kx**2 + hv**2 * m.ky**2)) / 8.0)
    return max(g_abs + rem, 1.05 * g_abs), max(g_max + rem, 1.05 * g_max)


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
    block = 65_536  # points per block: temporaries stay small for long 1-D paths
    for i in range(0, uf.shape[0], block):
        pts = slice(i, i + block)
        ub, vb = uf[pts], vf[pts]
        step = max(1, 2_000_000 // max(1, ub.shape[0]))
        for j in range(0, len(kx), step):
            sl = slice(j, j + step)
            arg = ub * kx[sl] + vb * ky[sl] + phase[sl]
            c, s = np.cos(arg), np.sin(arg)
            f[pts] += c @ amp[sl]
            fu[pts] -= s @ (amp[sl] * kx[sl])
            fv[pts] -= s @ (amp[sl] * ky[sl])
            if hessian:
                huu[pts] -= c @ (amp[sl] * kx[sl] ** 2)  # type: ignore[index]
                huv[pts] -= c @ (amp[sl] * kx[sl] * ky[sl])  # type: ignore[index]
                hvv[pts] -= c @ (amp[sl] * ky[sl] ** 2)  # type: ignore[index]
    out = (f.reshape(shape), fu.reshape(shape), fv.reshape(shape))
    if hessian:
        return (*out, huu.reshape(shape), huv.reshape(shape), hvv.reshape(shape))  # type: ignore[union-attr]
    return out


@register
class Freeform(Surface):
    """Geometry of a :class:`FreeformSurface` (its modes drawn once, in :meth:`_setup`)."""

    CONFIG: ClassVar[type[SurfaceConfig]] = FreeformSurface
    config: FreeformSurface

    def _setup(self) -> None:
        self.modes = freeform_modes(self.config)

    def _init_scalar(self) -> None:
        m = self.modes
        n = len(m.kx)
        # arg = [kx ky φ] @ (u, v, 1): one matrix-vector product per query
        self._s_k = np.ascontiguousarray(np.column_stack([m.kx, m.ky, m.phase]))
        self._s_uv = np.ones(3)
        # [cos | sin] (2n,) @ W (2n, 3) = (f + offset, f_u, f_v)
        w = np.zeros((2 * n, 3))
        w[:n, 0] = m.amplitude
        w[n:, 1] = -(m.amplitude * m.kx)
        w[n:, 2] = -(m.amplitude * m.ky)
        self._s_w = w
        self._s_arg = np.empty(n)
        self._s_cs = np.empty(2 * n)

    def local_height(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        u, v = _arrays(u, v)
        m = self.modes
        f, fu, fv = _modes_sum(u, v, m.kx, m.ky, m.phase, m.amplitude)
        return f - m.offset, fu, fv

    def local_hessian(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array, Array]:
        u, v = _arrays(u, v)
        m = self.modes
        _, _, _, huu, huv, hvv = _modes_sum(u, v, m.kx, m.ky, m.phase, m.amplitude, hessian=True)
        return huu, huv, hvv

    def local_height_at(self, u: float, v: float) -> tuple[float, float, float]:
        arg, cs, uv = self._s_arg, self._s_cs, self._s_uv
        n = arg.shape[0]
        uv[0] = u
        uv[1] = v
        np.dot(self._s_k, uv, out=arg)  # kx u + ky v + φ
        np.cos(arg, out=cs[:n])
        np.sin(arg, out=cs[n:])
        f, fu, fv = (cs @ self._s_w).tolist()
        return f - self.modes.offset, fu, fv

    def local_height_grid(self, u: Array, v: Array) -> Array:
        m = self.modes
        f = grid_sums(u, v, m.kx, m.ky, m.phase, m.amplitude[None, :])[0][0]
        return f - m.offset

    def _curvature_bounds(self) -> tuple[float, float]:
        return _curvature(self.config)
