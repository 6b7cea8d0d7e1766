"""Kind ``freeform``: a smooth random terrain,
``f(u, v) = Σ_i a_i cos(k_i · (u, v) + φ_i) - mean`` (seeded, Gaussian-correlated, RMS height
``rms_height`` over the patch, correlation length ``ℓ``)."""

from __future__ import annotations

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

    def _curvature_bounds(self) -> tuple[float, float]:
        cfg = self.config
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
