"""Membership functions (MFs): pure math plus one small immutable class per MF family.

Every input of an ANFIS carries one *family* of MFs, all of the same type:

``GaussianMFs(c, sigma)``
    μ_k(x) = exp(-½ ((x - c_k) / σ_k)²), σ_k > 0. Trainable parameters, in this order:
    ``[c_0 … c_{m-1}, σ_0 … σ_{m-1}]``.

``BellMFs(a, b, c)`` (kind ``"gbell"``, MATLAB's ``gbellmf``; ``"bell"`` is an alias)
    The generalised bell μ_k(x) = 1 / (1 + |(x - c_k) / a_k|^{2 b_k}), a_k > 0, b_k > 0.
    Trainable parameters: ``[a_0 … a_{m-1}, b_0 … b_{m-1}, c_0 … c_{m-1}]``.

``TriangularPartition(vertices)``
    A *Ruspini* (strong fuzzy) partition by triangles with tied vertices
    v_0 < v_1 < … < v_{m-1}. MF k peaks (μ = 1) at v_k and falls linearly to 0 at its
    neighbours v_{k-1} and v_{k+1}; neighbouring triangles share their feet, so on every
    segment [v_k, v_{k+1}] exactly two MFs are non-zero and they sum to 1. The first and the
    last MF are shoulders (μ_0 = 1 for x ≤ v_0, μ_{m-1} = 1 for x ≥ v_{m-1}), so
    Σ_k μ_k(x) = 1 for *every* x, not only in range. The outer vertices v_0, v_{m-1} are the
    ends of the input range and stay fixed; only the m - 2 interior vertices are
    trainable. After a gradient step (:meth:`TriangularPartition.projected`) the interior
    vertices are sorted and pushed apart to a minimum spacing of
    ``MIN_GAP_FRACTION`` × (v_{m-1} - v_0) / (m - 1), so the partition keeps covering the
    range with sum-to-one memberships however the training moves it. Tying the vertices is
    the design choice that makes this hold; free (a, b, c) triangles as in MATLAB's
    ``trimf`` can open gaps where every MF is 0 and are not offered.

Each family gives its memberships ``membership(x) -> (n, m)``, the dense derivative
``jacobian(x) -> (n, m, P)`` of μ with respect to its P trainable parameters (analytic),
and the vector-Jacobian product ``vjp(x, G) -> (P,)`` = Σ_n Σ_k G[n, k] ∂μ_k(x_n)/∂θ used
by training. ``scalar_fn()`` returns a plain-Python function ``x -> list[float]`` for the
one-sample fast path.

The module-level functions (:func:`gaussian`, :func:`gaussian_grads`, :func:`bell`,
:func:`bell_grads`, :func:`ruspini`, :func:`ruspini_grads`) are the math itself, on arrays.
"""

from __future__ import annotations

import abc
import bisect
import math
from collections.abc import Callable
from typing import Any, ClassVar, Self

import numpy as np
from avic.core.errors import ConfigError
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Lower bound on a Gaussian σ or a bell a after a training step, as a fraction of the
#: input span (keeps every MF a bump of non-zero width).
MIN_WIDTH_FRACTION = 1e-3
#: Lower bound on the bell exponent b after a training step (μ stays a bump, 1/(1+|t|)).
MIN_BELL_B = 0.5
#: Minimum spacing of Ruspini vertices after a training step, as a fraction of the even
#: spacing span / (m - 1).
MIN_GAP_FRACTION = 0.01

MF_KINDS = ("gaussian", "gbell", "triangular")
#: Other accepted names of MF kinds (in code and in version-1 model files).
MF_ALIASES = {"bell": "gbell"}


# ----------------------------------------------------------------------------------------
# pure math (broadcasting over arrays)


def gaussian(x: ArrayLike, c: ArrayLike, sigma: ArrayLike) -> FloatArray:
    """μ = exp(-½ ((x - c)/σ)²), broadcast over ``x``, ``c``, ``sigma``."""
    t = (np.asarray(x, dtype=float) - np.asarray(c, dtype=float)) / np.asarray(sigma, dtype=float)
    return np.exp(-0.5 * t * t)


def gaussian_grads(
    x: ArrayLike, c: ArrayLike, sigma: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(μ, ∂μ/∂c, ∂μ/∂σ)`` of the Gaussian MF, broadcast like :func:`gaussian`."""
    sigma = np.asarray(sigma, dtype=float)
    t = (np.asarray(x, dtype=float) - c) / sigma
    mu = np.exp(-0.5 * t * t)
    return mu, mu * t / sigma, mu * t * t / sigma


def bell(x: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike) -> FloatArray:
    """Generalised bell μ = 1 / (1 + |(x - c)/a|^{2b}), broadcast over the arguments."""
    t = np.abs(
        (np.asarray(x, dtype=float) - np.asarray(c, dtype=float)) / np.asarray(a, dtype=float)
    )
    return 1.0 / (1.0 + t ** (2.0 * np.asarray(b, dtype=float)))


def bell_grads(
    x: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(μ, ∂μ/∂a, ∂μ/∂b, ∂μ/∂c)`` of the generalised bell.

    With t = (x - c)/a and u = |t|^{2b}: ∂μ/∂a = 2b u μ²/a, ∂μ/∂b = -2 ln|t| u μ²,
    ∂μ/∂c = 2b u μ² / (x - c). At x = c (t = 0) the last two are taken as 0 (their limit for
    b > ½; for b ≤ ½ the MF has a cusp there and 0 is a subgradient).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    d = np.asarray(x, dtype=float) - c
    t = np.abs(d / a)
    u = t ** (2.0 * b)
    mu = 1.0 / (1.0 + u)
    mu2u = mu * mu * u
    nz = t > 0.0
    safe_t = np.where(nz, t, 1.0)
    safe_d = np.where(nz, d, 1.0)
    dmu_da = 2.0 * b * mu2u / a
    dmu_db = np.where(nz, -2.0 * np.log(safe_t) * mu2u, 0.0)
    dmu_dc = np.where(nz, 2.0 * b * mu2u / safe_d, 0.0)
    return mu, dmu_da, dmu_db, dmu_dc


def _segments(x: FloatArray, v: FloatArray) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
    """Segment index ``k`` (x in [v_k, v_{k+1}]), position s ∈ [0, 1] in it, its width h."""
    m = v.shape[0]
    # (np.clip's ufunc without its wrapper: the same call, ~2 us less each on a few rows,
    # which the lockstep engine's σ rows evaluate every adaptation)
    k = _clip(np.searchsorted(v, x, side="right") - 1, 0, m - 2)
    vk = v[k]
    h = v[k + 1] - vk
    s = _clip((x - vk) / h, 0.0, 1.0)
    return k, s, h


_clip = (getattr(np, "_core", None) or np.core).umath.clip  # what np.clip calls here


def ruspini(x: ArrayLike, v: ArrayLike) -> FloatArray:
    """Memberships ``(n, m)`` of the triangular Ruspini partition with vertices ``v`` (m,).

    Rows sum to 1 for every x (shoulders outside [v_0, v_{m-1}]).
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    v = np.asarray(v, dtype=float)
    k, s, _ = _segments(x, v)
    n, m = x.shape[0], v.shape[0]
    mu = np.zeros((n, m))
    flat = mu.reshape(-1)  # (a view: flat indices cost less than (row, column) pairs)
    at = np.arange(0, n * m, m)
    at += k
    flat[at] = 1.0 - s
    at += 1
    flat[at] += s
    return mu


def ruspini_grads(x: ArrayLike, v: ArrayLike) -> FloatArray:
    """Dense ∂μ_k/∂v_j, shape ``(n, m, m)``, of the Ruspini partition (all vertices).

    In segment [v_i, v_{i+1}] of width h with s = (x - v_i)/h: μ_i = 1 - s, μ_{i+1} = s,
    ∂s/∂v_i = (s - 1)/h, ∂s/∂v_{i+1} = -s/h. Outside the range the shoulders are constant.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    v = np.asarray(v, dtype=float)
    n, m = x.shape[0], v.shape[0]
    k, s, h = _segments(x, v)
    inside = (x > v[0]) & (x < v[-1])
    ds_dlo = np.where(inside, (s - 1.0) / h, 0.0)
    ds_dhi = np.where(inside, -s / h, 0.0)
    jac = np.zeros((n, m, m))
    rows = np.arange(n)
    jac[rows, k + 1, k] += ds_dlo
    jac[rows, k, k] -= ds_dlo
    jac[rows, k + 1, k + 1] += ds_dhi
    jac[rows, k, k + 1] -= ds_dhi
    return jac


def _ruspini_vjp(x: FloatArray, v: FloatArray, g: FloatArray) -> FloatArray:
    """Σ_n Σ_k g[n, k] ∂μ_k(x_n)/∂v_j for every vertex j, shape ``(m,)``."""
    m = v.shape[0]
    k, s, h = _segments(x, v)
    inside = (x > v[0]) & (x < v[-1])
    rows = np.arange(x.shape[0])
    gd = np.where(inside, (g[rows, k + 1] - g[rows, k]) / h, 0.0)
    out: FloatArray = np.bincount(k, weights=gd * (s - 1.0), minlength=m).astype(float)
    out += np.bincount(k + 1, weights=-gd * s, minlength=m)
    return out


# ----------------------------------------------------------------------------------------
# families of MFs on one input


def _vector(value: ArrayLike, name: str, n: int | None = None) -> FloatArray:
    """A read-only finite 1-D float copy of ``value``; ConfigError naming ``name`` if not."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"expected a list of numbers, got {value!r}", field=name) from None
    if arr.ndim != 1 or arr.shape[0] == 0:
        raise ConfigError(
            f"expected a non-empty 1-D list of numbers, got shape {arr.shape}", field=name
        )
    if n is not None and arr.shape[0] != n:
        raise ConfigError(f"expected {n} values, got {arr.shape[0]}", field=name)
    if not np.all(np.isfinite(arr)):
        raise ConfigError("values must be finite (no NaN or inf)", field=name)
    arr.setflags(write=False)
    return arr


def _positive(arr: FloatArray, name: str) -> None:
    if np.any(arr <= 0.0):
        raise ConfigError(f"values must be > 0, got {arr.tolist()}", field=name)


class InputMFs(abc.ABC):
    """The MFs of one input: ``n_mfs`` functions of one type with ``n_params`` parameters.

    Instances are immutable; training builds new ones with :meth:`projected`.
    """

    kind: ClassVar[str]
    #: names of the parameter vectors, in the order of the flat parameter vector
    param_names: ClassVar[tuple[str, ...]]

    @property
    @abc.abstractmethod
    def n_mfs(self) -> int:
        """Number of MFs m."""

    @property
    def n_params(self) -> int:
        """Number of trainable parameters P."""
        return self.params().shape[0]

    @abc.abstractmethod
    def params(self) -> FloatArray:
        """The flat trainable parameter vector (P,), a fresh copy."""

    @abc.abstractmethod
    def with_params(self, theta: ArrayLike) -> Self:
        """The same family with trainable parameters ``theta`` (P,), validated exactly."""

    @abc.abstractmethod
    def projected(self, theta: ArrayLike, span: float) -> Self:
        """Like :meth:`with_params`, after moving ``theta`` into the feasible set.

        Used after a gradient step; ``span`` is the width of the input range [unit of x].
        """

    def param_scale(self, span: float) -> FloatArray:
        """Natural unit of each trainable parameter, shape ``(P,)``: ``span`` for positions
        and widths [unit of x]; bell exponents override this with 1 (dimensionless)."""
        return np.full(self.n_params, float(span))

    @abc.abstractmethod
    def membership(self, x: ArrayLike) -> FloatArray:
        """Memberships μ, shape ``(n, m)``, for inputs ``x`` (n,)."""

    @abc.abstractmethod
    def jacobian(self, x: ArrayLike) -> FloatArray:
        """Dense ∂μ_k(x_n)/∂θ_p, shape ``(n, m, P)``."""

    def vjp(self, x: ArrayLike, g: ArrayLike) -> FloatArray:
        """Σ_n Σ_k g[n, k] ∂μ_k(x_n)/∂θ, shape ``(P,)``; ``g`` is ∂E/∂μ, shape ``(n, m)``."""
        return np.einsum("nk,nkp->p", np.asarray(g, dtype=float), self.jacobian(x))

    @abc.abstractmethod
    def scalar_fn(self) -> Callable[[float], list[float]]:
        """A plain-Python ``x -> [μ_0, …, μ_{m-1}]`` for one float (fast path)."""

    @abc.abstractmethod
    def centres(self) -> FloatArray:
        """Where each MF peaks, shape ``(m,)`` (for ranges and plots)."""

    @abc.abstractmethod
    def half_width(self) -> FloatArray:
        """A typical half width of each MF, shape ``(m,)``."""

    @abc.abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """Plain-data form: ``{"kind": ..., <param name>: [floats], ...}``."""

    @classmethod
    @abc.abstractmethod
    def evenly(cls, lo: float, hi: float, n: int) -> Self:
        """``n`` MFs evenly spaced over [lo, hi] with genfis1-like overlap (μ = ½ midway)."""

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v}" for k, v in self.to_dict().items() if k != "kind")
        return f"{type(self).__name__}({body})"

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return bool(self.to_dict() == other.to_dict())

    def __hash__(self) -> int:
        return hash(repr(self))


def _check_even(lo: float, hi: float, n: int) -> None:
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(f"need finite lo < hi, got ({lo!r}, {hi!r})", field="range")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ConfigError(f"need an integer >= 2 MFs per input, got {n!r}", field="n_mfs")


class GaussianMFs(InputMFs):
    """Gaussian MFs μ_k = exp(-½((x - c_k)/σ_k)²) on one input.

    Args:
        c: centres (m,) [unit of x].
        sigma: standard deviations (m,), > 0 [unit of x].
    """

    kind: ClassVar[str] = "gaussian"
    param_names: ClassVar[tuple[str, ...]] = ("c", "sigma")
    __slots__ = ("c", "sigma")

    def __init__(self, c: ArrayLike, sigma: ArrayLike) -> None:
        self.c = _vector(c, "c")  # (m,)
        self.sigma = _vector(sigma, "sigma", self.c.shape[0])  # (m,)
        _positive(self.sigma, "sigma")

    @property
    def n_mfs(self) -> int:
        return self.c.shape[0]

    def params(self) -> FloatArray:
        return np.concatenate([self.c, self.sigma])

    def with_params(self, theta: ArrayLike) -> GaussianMFs:
        t = _vector(theta, "theta", 2 * self.n_mfs)
        m = self.n_mfs
        return GaussianMFs(t[:m], t[m:])

    def projected(self, theta: ArrayLike, span: float) -> GaussianMFs:
        t = np.array(theta, dtype=float)
        m = self.n_mfs
        t[m:] = np.maximum(t[m:], MIN_WIDTH_FRACTION * span)
        return self.with_params(t)

    def membership(self, x: ArrayLike) -> FloatArray:
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        return gaussian(x, self.c, self.sigma)

    def jacobian(self, x: ArrayLike) -> FloatArray:
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        n, m = x.shape[0], self.n_mfs
        _, dc, ds = gaussian_grads(x, self.c, self.sigma)
        jac = np.zeros((n, m, 2 * m))
        idx = np.arange(m)
        jac[:, idx, idx] = dc
        jac[:, idx, m + idx] = ds
        return jac

    def vjp(self, x: ArrayLike, g: ArrayLike) -> FloatArray:
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        _, dc, ds = gaussian_grads(x, self.c, self.sigma)
        g = np.asarray(g, dtype=float)
        return np.concatenate([(g * dc).sum(axis=0), (g * ds).sum(axis=0)])

    def scalar_fn(self) -> Callable[[float], list[float]]:
        pairs = [(float(c), -0.5 / float(s) ** 2) for c, s in zip(self.c, self.sigma, strict=True)]
        exp = math.exp

        def mu(x: float) -> list[float]:
            out = []  # an explicit loop is faster than a comprehension on CPython 3.11
            for c, k in pairs:
                t = x - c
                out.append(exp(k * t * t))
            return out

        return mu

    def centres(self) -> FloatArray:
        return self.c.copy()

    def half_width(self) -> FloatArray:
        return self.sigma * math.sqrt(2.0 * math.log(2.0))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "c": self.c.tolist(), "sigma": self.sigma.tolist()}

    @classmethod
    def evenly(cls, lo: float, hi: float, n: int) -> GaussianMFs:
        """genfis1: centres linspace(lo, hi, n), σ = (half spacing)/√(2 ln 2) for all."""
        _check_even(lo, hi, n)
        sigma = (hi - lo) / (2.0 * (n - 1)) / math.sqrt(2.0 * math.log(2.0))
        return cls(np.linspace(lo, hi, n), np.full(n, sigma))


class BellMFs(InputMFs):
    """Generalised bell MFs μ_k = 1 / (1 + |(x - c_k)/a_k|^{2 b_k}) on one input.

    Args:
        a: half widths (m,), > 0 [unit of x] (μ = ½ at c ± a).
        b: slope exponents (m,), > 0 [-].
        c: centres (m,) [unit of x].
    """

    kind: ClassVar[str] = "gbell"
    param_names: ClassVar[tuple[str, ...]] = ("a", "b", "c")
    __slots__ = ("a", "b", "c")

    def __init__(self, a: ArrayLike, b: ArrayLike, c: ArrayLike) -> None:
        self.a = _vector(a, "a")  # (m,)
        m = self.a.shape[0]
        self.b = _vector(b, "b", m)  # (m,)
        self.c = _vector(c, "c", m)  # (m,)
        _positive(self.a, "a")
        _positive(self.b, "b")

    @property
    def n_mfs(self) -> int:
        return self.a.shape[0]

    def params(self) -> FloatArray:
        return np.concatenate([self.a, self.b, self.c])

    def with_params(self, theta: ArrayLike) -> BellMFs:
        m = self.n_mfs
        t = _vector(theta, "theta", 3 * m)
        return BellMFs(t[:m], t[m : 2 * m], t[2 * m :])

    def projected(self, theta: ArrayLike, span: float) -> BellMFs:
        t = np.array(theta, dtype=float)
        m = self.n_mfs
        t[:m] = np.maximum(t[:m], MIN_WIDTH_FRACTION * span)
        t[m : 2 * m] = np.maximum(t[m : 2 * m], MIN_BELL_B)
        return self.with_params(t)

    def param_scale(self, span: float) -> FloatArray:
        m = self.n_mfs
        return np.concatenate([np.full(m, float(span)), np.ones(m), np.full(m, float(span))])

    def membership(self, x: ArrayLike) -> FloatArray:
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        return bell(x, self.a, self.b, self.c)

    def jacobian(self, x: ArrayLike) -> FloatArray:
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        n, m = x.shape[0], self.n_mfs
        _, da, db, dc = bell_grads(x, self.a, self.b, self.c)
        jac = np.zeros((n, m, 3 * m))
        idx = np.arange(m)
        jac[:, idx, idx] = da
        jac[:, idx, m + idx] = db
        jac[:, idx, 2 * m + idx] = dc
        return jac

    def vjp(self, x: ArrayLike, g: ArrayLike) -> FloatArray:
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        _, da, db, dc = bell_grads(x, self.a, self.b, self.c)
        g = np.asarray(g, dtype=float)
        return np.concatenate([(g * da).sum(axis=0), (g * db).sum(axis=0), (g * dc).sum(axis=0)])

    def scalar_fn(self) -> Callable[[float], list[float]]:
        triples = [
            (float(c), 1.0 / float(a), 2.0 * float(b))
            for a, b, c in zip(self.a, self.b, self.c, strict=True)
        ]

        def mu(x: float) -> list[float]:
            out = []
            for c, ia, e in triples:
                out.append(1.0 / (1.0 + abs((x - c) * ia) ** e))
            return out

        return mu

    def centres(self) -> FloatArray:
        return self.c.copy()

    def half_width(self) -> FloatArray:
        return self.a.copy()

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "a": self.a.tolist(), "b": self.b.tolist(), "c": self.c.tolist()}

    @classmethod
    def evenly(cls, lo: float, hi: float, n: int) -> BellMFs:
        """genfis1: centres linspace(lo, hi, n), a = half spacing, b = 2."""
        _check_even(lo, hi, n)
        a = (hi - lo) / (2.0 * (n - 1))
        return cls(np.full(n, a), np.full(n, 2.0), np.linspace(lo, hi, n))


class TriangularPartition(InputMFs):
    """Ruspini partition of [v_0, v_{m-1}] by m ≥ 2 triangles with tied vertices.

    Args:
        vertices: strictly increasing peaks v_0 < … < v_{m-1} (m,) [unit of x]; the outer
            two are the range ends and are not trained.
    """

    kind: ClassVar[str] = "triangular"
    param_names: ClassVar[tuple[str, ...]] = ("vertices",)
    __slots__ = ("vertices",)

    def __init__(self, vertices: ArrayLike) -> None:
        v = _vector(vertices, "vertices")  # (m,)
        if v.shape[0] < 2:
            raise ConfigError("a triangular partition needs at least 2 vertices", field="vertices")
        if np.any(np.diff(v) <= 0.0):
            raise ConfigError(
                f"vertices must be strictly increasing, got {v.tolist()}", field="vertices"
            )
        self.vertices = v

    @property
    def n_mfs(self) -> int:
        return self.vertices.shape[0]

    def params(self) -> FloatArray:
        return self.vertices[1:-1].copy()

    def with_params(self, theta: ArrayLike) -> TriangularPartition:
        m = self.n_mfs
        v = np.array(self.vertices)
        if m > 2:
            v[1:-1] = _vector(theta, "theta", m - 2)
        elif np.asarray(theta).size != 0:
            raise ConfigError("a 2-vertex partition has no trainable parameters", field="theta")
        return TriangularPartition(v)

    def projected(self, theta: ArrayLike, span: float) -> TriangularPartition:
        """Sort the interior vertices and keep them ``MIN_GAP_FRACTION`` of a spacing apart.

        ``span`` is ignored: the partition's own range v_{m-1} - v_0 is used.
        """
        m = self.n_mfs
        v = np.array(self.vertices)
        if m <= 2:
            return self
        lo, hi = v[0], v[-1]
        gap = MIN_GAP_FRACTION * (hi - lo) / (m - 1)
        v[1:-1] = np.sort(np.asarray(theta, dtype=float))
        for k in range(1, m - 1):  # forward: v_k >= v_{k-1} + gap
            v[k] = max(v[k], v[k - 1] + gap)
        for k in range(m - 2, 0, -1):  # backward: v_k <= v_{k+1} - gap
            v[k] = min(v[k], v[k + 1] - gap)
        return TriangularPartition(v)

    def membership(self, x: ArrayLike) -> FloatArray:
        return ruspini(x, self.vertices)

    def jacobian(self, x: ArrayLike) -> FloatArray:
        return ruspini_grads(x, self.vertices)[:, :, 1:-1]

    def vjp(self, x: ArrayLike, g: ArrayLike) -> FloatArray:
        x = np.asarray(x, dtype=float).reshape(-1)
        return _ruspini_vjp(x, self.vertices, np.asarray(g, dtype=float))[1:-1]

    def scalar_fn(self) -> Callable[[float], list[float]]:
        v = [float(t) for t in self.vertices]
        m = len(v)
        lo, hi = v[0], v[-1]
        zeros = [0.0] * m
        right = bisect.bisect_right

        def mu(x: float) -> list[float]:
            out = zeros.copy()
            if x <= lo:
                out[0] = 1.0
            elif x >= hi:
                out[-1] = 1.0
            else:
                k = right(v, x) - 1
                s = (x - v[k]) / (v[k + 1] - v[k])
                out[k] = 1.0 - s
                out[k + 1] += s
            return out

        return mu

    def centres(self) -> FloatArray:
        return np.array(self.vertices)

    def half_width(self) -> FloatArray:
        v = self.vertices
        gaps = np.diff(v)
        left = np.concatenate([[gaps[0]], gaps])
        right = np.concatenate([gaps, [gaps[-1]]])
        return 0.5 * (left + right) / 2.0

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "vertices": self.vertices.tolist()}

    @classmethod
    def evenly(cls, lo: float, hi: float, n: int) -> TriangularPartition:
        """genfis1 ``trimf``: peaks linspace(lo, hi, n), feet at the neighbouring peaks."""
        _check_even(lo, hi, n)
        return cls(np.linspace(lo, hi, n))


MF_CLASSES: dict[str, type[InputMFs]] = {
    cls.kind: cls for cls in (GaussianMFs, BellMFs, TriangularPartition)
}


def mf_kind(name: object) -> str | None:
    """The canonical MF kind for ``name`` (an alias resolves), or None if unknown."""
    if not isinstance(name, str):
        return None
    name = MF_ALIASES.get(name, name)
    return name if name in MF_CLASSES else None
