"""The first-order Takagi–Sugeno ANFIS model (grid partition) and its forward pass.

Layers as in Jang (1993), for inputs x = (x_1 … x_d) and rules j = 1 … R:

1. membership μ_{i,k}(x_i) of MF k on input i (:mod:`avic.anfis.mf`);
2. firing strength w_j = Π_i μ_{i,k_i(j)} (product T-norm) over the rule's MF indices;
3. normalisation w̄_j = w_j / Σ_l w_l;
4. consequent w̄_j f_j with f_j = p_j · x + r_j;
5. output y = Σ_j w̄_j f_j, clipped to ``output_bounds`` if the model has them.

Rules form a grid: every combination of one MF per input, R = Π_i m_i, numbered in
C order (the last input's MF index varies fastest, as MATLAB's ``genfis1``), so rule j has
MF indices ``np.unravel_index(j, n_mfs)``.

Normalisation is computed per input: for a grid, Σ_j w_j = Π_i S_i with S_i = Σ_k μ_{i,k},
so w̄_j = Π_i (μ_{i,k_i(j)} / S_i) exactly. Each S_i is guarded by ``SUM_EPS`` (1e-300):
if every MF of an input has underflowed to 0 (an input tens of widths outside every
Gaussian), w̄ = 0 and the output is 0 before clipping rather than NaN. Ruspini triangles
always have S_i = 1. The batch path (:meth:`Anfis.predict`) and the one-sample path
(:meth:`Anfis.evaluate`) compute the same sums and agree to round-off (≈1e-15).

The one-sample path is a closure built once per model from plain-Python MF functions and
small preallocated numpy buffers; it is *not* re-entrant (one model per thread).
"""

from __future__ import annotations

import math
import operator
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from avic.anfis import fileformat
from avic.anfis.mf import MF_ALIASES, MF_CLASSES, MF_KINDS, FloatArray, InputMFs, mf_kind
from avic.core.errors import ConfigError, ModelFileError
from numpy.typing import ArrayLike, NDArray

#: Guard on each per-input membership sum S_i (see the module docstring).
SUM_EPS = 1e-300


# ----------------------------------------------------------------------------------------
# pure forward math


def memberships(inputs: Sequence[InputMFs], X: FloatArray) -> list[FloatArray]:
    """μ of every input: list of ``(n, m_i)`` arrays for X ``(n, d)``."""
    return [mfs.membership(X[:, i]) for i, mfs in enumerate(inputs)]


def normalise(mus: Sequence[FloatArray]) -> tuple[list[FloatArray], list[FloatArray]]:
    """Per-input normalised memberships μ̄_i = μ_i / max(S_i, SUM_EPS) and the sums S_i (n,)."""
    bars, sums = [], []
    for mu in mus:
        s = mu.sum(axis=1)  # (n,)
        bars.append(mu / np.maximum(s, SUM_EPS)[:, None])
        sums.append(s)
    return bars, sums


def grid_product(factors: Sequence[FloatArray]) -> FloatArray:
    """Row-wise outer product over the grid: ``(n, Π m_i)`` with the last factor fastest."""
    w = factors[0]
    n = w.shape[0]
    for f in factors[1:]:
        w = (w[:, :, None] * f[:, None, :]).reshape(n, -1)
    return w


def rule_outputs(X: FloatArray, consequents: FloatArray) -> FloatArray:
    """f_j(x_n) = p_j · x_n + r_j, shape ``(n, R)``; consequents ``(R, d + 1)`` = [p | r]."""
    return X @ consequents[:, :-1].T + consequents[:, -1]


def tsk_output(wbar: FloatArray, f: FloatArray) -> FloatArray:
    """y_n = Σ_j w̄_nj f_nj, shape ``(n,)``."""
    return np.einsum("nj,nj->n", wbar, f)


# ----------------------------------------------------------------------------------------
# the model


def _as_float_pair(value: Any, name: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"expected (lo, hi), got {value!r}", field=name) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(f"expected finite lo < hi, got {value!r}", field=name)
    return lo, hi


def _per_input(value: Any, d: int, field: str, noun: str, scalar: tuple[type, ...]) -> list[Any]:
    """One value per input from a scalar, a sequence of one (broadcast) or of d."""
    if isinstance(value, scalar):
        return [value] * d
    try:
        items = list(value)
    except TypeError:
        raise ConfigError(f"expected one value or a sequence, got {value!r}", field=field) from None
    if len(items) == 1:
        return items * d
    if len(items) != d:
        allowed = "1" if d == 1 else f"1 (for all {d} inputs) or {d} (one per input)"
        raise ConfigError(f"expected {allowed} {noun}, got {len(items)}", field=field)
    return items


def _natural_range(mfs: InputMFs) -> tuple[float, float]:
    """Default input range of a family: outer vertices, or the span of the centres."""
    c = mfs.centres()
    lo, hi = float(c.min()), float(c.max())
    if hi > lo:
        return lo, hi
    w = float(mfs.half_width().max())
    return lo - w, hi + w


class Anfis:
    """A first-order TSK ANFIS on a grid partition. Immutable; cheap to copy-modify.

    Args:
        inputs: one MF family per input (:class:`~anfis.mf.GaussianMFs`,
            :class:`~anfis.mf.BellMFs`, :class:`~anfis.mf.TriangularPartition`).
        consequents: ``(n_rules, n_inputs + 1)`` rows [p_1 … p_d, r] of f_j = p_j·x + r_j;
            zeros if omitted.
        input_ranges: ``(lo, hi)`` per input [unit of the input]: the training domain, used
            to scale the minimum MF widths. Defaults to the outer vertices (triangles) or
            the span of the MF centres. For triangles it must equal the outer vertices.
        input_names: one unique non-empty name per input; default ``x1, x2, …``.
        output_name: name of the output (documentation only).
        output_bounds: optional ``(lo, hi)``: :meth:`predict` and :meth:`evaluate` clip the
            output to it.
    """

    __slots__ = (
        "_eval",
        "consequents",
        "input_names",
        "input_ranges",
        "inputs",
        "n_mfs",
        "output_bounds",
        "output_name",
    )

    def __init__(
        self,
        inputs: Sequence[InputMFs],
        consequents: ArrayLike | None = None,
        *,
        input_ranges: Sequence[tuple[float, float]] | None = None,
        input_names: Sequence[str] | None = None,
        output_name: str = "y",
        output_bounds: tuple[float, float] | None = None,
    ) -> None:
        inputs = tuple(inputs)
        if not inputs:
            raise ConfigError("an ANFIS needs at least one input", field="inputs")
        for i, mfs in enumerate(inputs):
            if not isinstance(mfs, InputMFs):
                raise ConfigError(
                    f"expected an MF family ({', '.join(MF_KINDS)}), got {type(mfs).__name__}",
                    field=f"inputs[{i}]",
                )
        self.inputs: tuple[InputMFs, ...] = inputs
        self.n_mfs: tuple[int, ...] = tuple(mfs.n_mfs for mfs in inputs)
        d, n_rules = len(inputs), math.prod(self.n_mfs)

        if consequents is None:
            cons = np.zeros((n_rules, d + 1))
        else:
            try:
                cons = np.array(consequents, dtype=float)
            except (TypeError, ValueError):
                raise ConfigError("expected an array of numbers", field="consequents") from None
        if cons.shape != (n_rules, d + 1):
            raise ConfigError(
                f"expected shape (n_rules, n_inputs + 1) = ({n_rules}, {d + 1}), got {cons.shape}",
                field="consequents",
            )
        if not np.all(np.isfinite(cons)):
            raise ConfigError("values must be finite", field="consequents")
        cons.setflags(write=False)
        self.consequents: FloatArray = cons  # (n_rules, n_inputs + 1)

        if input_ranges is None:
            ranges = tuple(_natural_range(mfs) for mfs in inputs)
        else:
            if len(input_ranges) != d:
                raise ConfigError(f"expected {d} (lo, hi) pairs", field="input_ranges")
            ranges = tuple(
                _as_float_pair(r, f"input_ranges[{i}]") for i, r in enumerate(input_ranges)
            )
        for i, (mfs, (lo, hi)) in enumerate(zip(inputs, ranges, strict=True)):
            if mfs.kind == "triangular":
                v = mfs.centres()
                if (v[0], v[-1]) != (lo, hi):
                    raise ConfigError(
                        f"must equal the triangular partition's outer vertices "
                        f"({v[0]!r}, {v[-1]!r}), got ({lo!r}, {hi!r})",
                        field=f"input_ranges[{i}]",
                    )
        self.input_ranges: tuple[tuple[float, float], ...] = ranges

        names = tuple(f"x{i + 1}" for i in range(d)) if input_names is None else tuple(input_names)
        if len(names) != d:
            raise ConfigError(f"expected {d} names, got {len(names)}", field="input_names")
        if any(not isinstance(s, str) or not s for s in names) or len(set(names)) != d:
            raise ConfigError(f"need unique non-empty strings, got {names!r}", field="input_names")
        self.input_names: tuple[str, ...] = names
        if not isinstance(output_name, str) or not output_name:
            raise ConfigError("expected a non-empty string", field="output_name")
        self.output_name: str = output_name

        self.output_bounds: tuple[float, float] | None = (
            None if output_bounds is None else _as_float_pair(output_bounds, "output_bounds")
        )
        self._eval: Callable[..., float] = _compile_evaluator(self)

    # ---- structure -----------------------------------------------------------------

    @classmethod
    def grid(
        cls,
        ranges: Sequence[tuple[float, float]],
        n_mfs: int | Sequence[int],
        mf: str | Sequence[str] = "gaussian",
        *,
        input_names: Sequence[str] | None = None,
        output_name: str = "y",
        output_bounds: tuple[float, float] | None = None,
    ) -> Anfis:
        """An initial grid model: MFs evenly spaced over each range, consequents zero.

        Overlap as MATLAB's ``genfis1``: neighbouring MFs cross at μ = ½ (Gaussian
        σ = half spacing/√(2 ln 2); bell a = half spacing, b = 2; Ruspini triangles).

        Args:
            ranges: ``(lo, hi)`` per input.
            n_mfs: MFs per input (≥ 2): one int (or a sequence of one) for all inputs, or
                one per input.
            mf: ``"gaussian"``, ``"gbell"`` (alias ``"bell"``) or ``"triangular"``: one for
                all inputs (a string or a sequence of one), or one per input.
        """
        d = len(ranges)
        if d == 0:
            raise ConfigError("need at least one (lo, hi) range", field="ranges")
        counts = _per_input(n_mfs, d, "n_mfs", "counts", (int, np.integer))
        kinds = _per_input(mf, d, "mf", "MF types", (str,))
        inputs = []
        for i in range(d):
            kind = mf_kind(kinds[i])
            if kind is None:
                allowed = ", ".join(repr(k) for k in (*MF_KINDS, *MF_ALIASES))
                raise ConfigError(
                    f"got {kinds[i]!r}; allowed {allowed}",
                    field=f"mf[{i}]" if not isinstance(mf, str) else "mf",
                )
            count = counts[i]
            if isinstance(count, bool) or not isinstance(count, (int, np.integer)):
                raise ConfigError(
                    f"expected an integer >= 2, got {count!r}",
                    field=f"n_mfs[{i}]" if not isinstance(n_mfs, (int, np.integer)) else "n_mfs",
                )
            lo, hi = _as_float_pair(ranges[i], f"ranges[{i}]")
            try:
                inputs.append(MF_CLASSES[kind].evenly(lo, hi, int(count)))
            except ConfigError as e:
                raise e.within(f"inputs[{i}]") from None
        return cls(
            inputs,
            input_ranges=[_as_float_pair(r, "ranges") for r in ranges],
            input_names=input_names,
            output_name=output_name,
            output_bounds=output_bounds,
        )

    @property
    def n_inputs(self) -> int:
        """Number of inputs d."""
        return len(self.inputs)

    @property
    def n_rules(self) -> int:
        """Number of rules R = Π_i m_i."""
        return self.consequents.shape[0]

    @property
    def n_premise_params(self) -> int:
        """Number of trainable MF parameters over all inputs."""
        return sum(mfs.n_params for mfs in self.inputs)

    def rule_mfs(self) -> NDArray[np.intp]:
        """MF index of each input for each rule, shape ``(n_rules, n_inputs)``."""
        return np.stack(np.unravel_index(np.arange(self.n_rules), self.n_mfs), axis=1)

    def premise_params(self) -> FloatArray:
        """All trainable MF parameters, input after input, shape ``(n_premise_params,)``."""
        return np.concatenate([mfs.params() for mfs in self.inputs])

    def _split(self, theta: ArrayLike) -> list[FloatArray]:
        theta = np.asarray(theta, dtype=float).reshape(-1)
        if theta.shape[0] != self.n_premise_params:
            raise ConfigError(
                f"expected {self.n_premise_params} premise parameters, got {theta.shape[0]}",
                field="theta",
            )
        bounds = np.cumsum([0] + [mfs.n_params for mfs in self.inputs])
        return [theta[bounds[i] : bounds[i + 1]] for i in range(self.n_inputs)]

    def with_premise_params(self, theta: ArrayLike, *, project: bool = False) -> Anfis:
        """A copy with premise parameters ``theta``; ``project`` moves them feasible first."""
        parts = self._split(theta)
        inputs = []
        for i, (mfs, t) in enumerate(zip(self.inputs, parts, strict=True)):
            try:
                if project:
                    lo, hi = self.input_ranges[i]
                    inputs.append(mfs.projected(t, hi - lo))
                else:
                    inputs.append(mfs.with_params(t))
            except ConfigError as e:
                raise e.within(f"inputs[{i}]") from None
        return self.replace(inputs=inputs)

    def with_consequents(self, consequents: ArrayLike) -> Anfis:
        """A copy with new consequents ``(n_rules, n_inputs + 1)``."""
        return self.replace(consequents=consequents)

    def replace(self, **changes: Any) -> Anfis:
        """A validated copy with some constructor arguments changed."""
        args: dict[str, Any] = {
            "inputs": self.inputs,
            "consequents": self.consequents,
            "input_ranges": self.input_ranges,
            "input_names": self.input_names,
            "output_name": self.output_name,
            "output_bounds": self.output_bounds,
        }
        unknown = set(changes) - set(args)
        if unknown:
            raise ConfigError(
                f"unknown argument; allowed: {', '.join(sorted(args))}", field=sorted(unknown)[0]
            )
        args.update(changes)
        inputs = args.pop("inputs")
        return Anfis(inputs, **args)

    # ---- evaluation ----------------------------------------------------------------

    def _check_X(self, X: ArrayLike, name: str = "X") -> FloatArray:
        arr = np.asarray(X, dtype=float)
        if arr.ndim == 1 and self.n_inputs == 1:
            arr = arr.reshape(-1, 1)
        if arr.ndim != 2 or arr.shape[1] != self.n_inputs:
            raise ConfigError(
                f"expected shape (n_samples, {self.n_inputs}), got {arr.shape}", field=name
            )
        return arr

    def memberships(self, X: ArrayLike) -> list[FloatArray]:
        """Raw memberships per input: list of ``(n, m_i)`` arrays."""
        return memberships(self.inputs, self._check_X(X))

    def firing_strengths(self, X: ArrayLike) -> FloatArray:
        """Normalised firing strengths w̄, shape ``(n, n_rules)``; rows sum to 1."""
        bars, _ = normalise(memberships(self.inputs, self._check_X(X)))
        return grid_product(bars)

    def predict(self, X: ArrayLike, *, clip: bool = True) -> FloatArray:
        """Outputs for a batch X ``(n, n_inputs)`` → ``(n,)``; ``clip`` applies output_bounds."""
        X = self._check_X(X)
        bars, _ = normalise(memberships(self.inputs, X))
        y = tsk_output(grid_product(bars), rule_outputs(X, self.consequents))
        if clip and self.output_bounds is not None:
            np.clip(y, self.output_bounds[0], self.output_bounds[1], out=y)
        return y

    def evaluate(self, *x: Any) -> Any:
        """Output for one sample, or for an array of samples (clipped).

        * ``model.evaluate(df, dr)``: ``n_inputs`` floats -> float, the fast path (about
          7 µs for 2 inputs × 7 Gaussians; not re-entrant, see :meth:`evaluator`);
        * ``model.evaluate(x)`` with ``x`` of shape ``(n_inputs,)`` -> float;
        * ``model.evaluate(X)`` with ``X`` of shape ``(n, n_inputs)`` -> ``(n,)`` array
          (:meth:`predict`); with one input, ``(n,)`` -> ``(n,)``;
        * ``model.evaluate(x1, x2)`` with arrays of one shape each -> an array of that
          shape (element-wise, broadcast).
        """
        d = len(self.inputs)
        if len(x) == d and all(isinstance(v, (float, int)) for v in x):
            return self._eval(*x)
        if len(x) == 1 and d > 1:
            arr = np.asarray(x[0], dtype=float)
            if arr.ndim == 1 and arr.shape[0] == d:
                return self._eval(*arr.tolist())
            if arr.ndim == 2 and arr.shape[1] == d:
                return self.predict(arr)
            if arr.ndim == 0:
                raise ConfigError(
                    f"expected {d} inputs (or one array of shape ({d},) or (n, {d})), got 1",
                    field="x",
                )
            raise ConfigError(
                f"expected an array of shape ({d},) or (n, {d}), got {arr.shape}", field="x"
            )
        if len(x) != d:
            raise ConfigError(f"expected {d} inputs, got {len(x)}", field="x")
        try:
            arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in x))
        except (TypeError, ValueError):
            raise ConfigError(f"expected {d} numbers or arrays of one shape", field="x") from None
        shape = arrays[0].shape
        if shape == ():
            return self._eval(*(float(a) for a in arrays))
        X = np.column_stack([a.reshape(-1) for a in arrays])
        return self.predict(X).reshape(shape)

    def evaluator(self) -> Callable[..., float]:
        """A fresh compiled one-sample function ``f(x_1, …, x_d) -> float`` (clipped).

        The fastest call (no argument check) with its own buffers: give each thread or
        controller its own. Equal to :meth:`predict` on one row to ~1e-15.
        """
        return _compile_evaluator(self)

    def evaluate_one(self, x: Sequence[float]) -> float:
        """:meth:`evaluate` for a sequence or 1-D array of ``n_inputs`` numbers."""
        return self.evaluate(*(float(v) for v in x))

    # ---- files ---------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The versioned plain-data form (see :mod:`avic.anfis.fileformat`)."""
        return fileformat.model_to_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Anfis:
        """Inverse of :meth:`to_dict`; :class:`~avic.core.errors.ModelFileError` if it does
        not fit."""
        inputs, cons, kwargs = fileformat.parse_model_dict(data)
        try:
            return cls(inputs, cons, **kwargs)
        except ConfigError as e:
            raise fileformat.constructor_error(e) from None

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model as JSON, atomically (floats at repr precision: exact round trip)."""
        fileformat.save(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Anfis:
        """Read a model written by :meth:`save`; ModelFileError names what is wrong."""
        data = fileformat.read_model_json(path)
        try:
            return cls.from_dict(data)
        except ModelFileError as e:
            raise ModelFileError(f"{path}: {e}") from None

    def __repr__(self) -> str:
        mfs = " × ".join(f"{m} {mf.kind}" for m, mf in zip(self.n_mfs, self.inputs, strict=True))
        return f"Anfis({mfs}; {self.n_rules} rules; inputs {self.input_names})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Anfis):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


# ----------------------------------------------------------------------------------------
# the one-sample fast path


def _compile_evaluator(model: Anfis) -> Callable[..., float]:
    """A closure ``f(x_1, …, x_d) -> float`` computing :meth:`Anfis.predict` for one sample.

    With M = Π_{i<d} m_i rules per MF of the last input, the consequents are rearranged
    once into K of shape ((d+1)·M, m_d) so that G = K · μ_d, h = [x, 1] · G (M,) and
    y = Σ_a (Π_{i<d} μ_i)_a h_a / Π_i S_i: two small BLAS-free dot products into
    preallocated buffers plus plain-Python MF evaluations.
    """
    d = model.n_inputs
    mu_fns = [mfs.scalar_fn() for mfs in model.inputs]
    m_last = model.n_mfs[-1]
    n_prefix = model.n_rules // m_last
    cons = model.consequents.reshape(n_prefix, m_last, d + 1)
    K = np.ascontiguousarray(cons.transpose(2, 0, 1).reshape((d + 1) * n_prefix, m_last))
    u = np.empty(m_last)  # μ of the last input
    G = np.empty((d + 1) * n_prefix)
    G2 = G.reshape(d + 1, n_prefix)
    xa = np.ones(d + 1)  # [x_1 … x_d, 1]
    h = np.empty(n_prefix)
    eps = SUM_EPS
    mul = operator.mul
    bounds = model.output_bounds
    lo, hi = bounds if bounds is not None else (-math.inf, math.inf)  # clip values
    clip = bounds is not None
    kdot = K.dot
    xdot = xa.dot

    if d == 1:
        (f1,) = mu_fns

        def ev1(x1: float) -> float:
            mu = f1(x1)
            u[:] = mu
            kdot(u, out=G)
            xa[0] = x1
            s = sum(mu)
            if s < eps:
                s = eps
            y = float(xdot(G2, out=h)[0]) / s
            if clip:
                if y < lo:
                    return lo
                if y > hi:
                    return hi
            return y

        return ev1

    if d == 2:
        f1, f2 = mu_fns

        def ev2(x1: float, x2: float) -> float:
            mu1 = f1(x1)
            mu2 = f2(x2)
            u[:] = mu2
            kdot(u, out=G)
            xa[0] = x1
            xa[1] = x2
            xdot(G2, out=h)
            s1 = sum(mu1)
            s2 = sum(mu2)
            if s1 < eps:
                s1 = eps
            if s2 < eps:
                s2 = eps
            y = sum(map(mul, mu1, h.tolist())) / (s1 * s2)
            if clip:
                if y < lo:
                    return lo
                if y > hi:
                    return hi
            return y

        return ev2

    def evd(*x: float) -> float:
        mus = [f(v) for f, v in zip(mu_fns, x, strict=True)]
        den = 1.0
        for mu in mus:
            s = sum(mu)
            den *= s if s >= eps else eps
        u[:] = mus[-1]
        kdot(u, out=G)
        xa[:d] = x
        xdot(G2, out=h)
        prefix = mus[0]
        for mu in mus[1:-1]:
            prefix = [a * b for a in prefix for b in mu]
        y = sum(map(mul, prefix, h.tolist())) / den
        if clip:
            if y < lo:
                return lo
            if y > hi:
                return hi
        return y

    return evd
