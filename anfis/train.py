"""Jang's hybrid learning for :class:`~anfis.model.Anfis`, with MATLAB ``anfis`` semantics.

Every epoch, on the whole training set (batch / off-line learning):

1. **Forward pass** (premise fixed): the output is linear in the consequents,
   y = A θ with A[n, (j, q)] = w̄_nj · [x_n, 1]_q, so θ is the least-squares solution
   min ‖A θ - y‖² + ridge · ‖θ‖² (:func:`solve_consequents`: by default the scaled normal
   equations with one refinement step, falling back to QR when they are singular or
   ill-conditioned; ``solver="lstsq"`` always uses QR). The training RMSE of the epoch
   is measured here.
2. **Backward pass** (consequents fixed): gradient g = ∂E/∂θ_premise of
   E = Σ_n (y_n - ŷ_n)² through the analytic MF derivatives, and a step of *length* equal
   to the step size: Δθ = -ss · g / ‖g‖ (as MATLAB; no step if g = 0). With
   ``step_units="span"`` the same is done in parameters divided by their natural scale
   u_p (input span; 1 for bell exponents): Δθ = -ss · u ⊙ g̃ / ‖g̃‖ with g̃ = u ⊙ g.
   MF parameters are then projected back to valid shapes
   (:meth:`avic.anfis.mf.InputMFs.projected`).
3. **Step-size rule** (MATLAB / Jang 1993): ss ← ss · ``step_increase`` after four
   consecutive reductions of the training error, ss ← ss · ``step_decrease`` after two
   consecutive oscillations (error up, down, up, down over the last five epochs); each
   rule waits at least four epochs after its own last change, and a decrease pre-empts an
   increase. ``step_increase = step_decrease = 1`` gives a fixed step size.

The returned model is the *snapshot* (premise of epoch k with its LSE consequents) chosen by
``TrainConfig.select``: ``"train"`` (default, MATLAB's ``fis``) the lowest training RMSE,
``"validation"`` (MATLAB's ``chkFIS``) the lowest RMSE on ``X_val, y_val`` (required then),
``"last"`` the final epoch. Validation data given with another ``select`` are only
measured (``TrainHistory.val_rmse``), never used to choose. Reported RMSEs are of the output as
:meth:`Anfis.predict` returns it (clipped to ``output_bounds`` if the model has any); the
LSE and the gradient use the unclipped output. Training stops early once the training
RMSE is ≤ ``error_goal``.

BLAS threads: the epoch is a few large matrix products on a thin design matrix, which
multi-threaded OpenBLAS runs many times *slower* on a busy machine (docs/anfis.md), so
:func:`train` limits BLAS to ``TrainConfig.blas_threads`` threads (default 1) for its
duration with ``threadpoolctl``; ``blas_threads=0`` leaves the process setting alone.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from avic.anfis.mf import MF_ALIASES, MF_KINDS, FloatArray, InputMFs
from avic.anfis.model import SUM_EPS, Anfis, grid_product, memberships, normalise, rule_outputs
from avic.core.config import Config, param
from avic.core.errors import ConfigError
from numpy.typing import ArrayLike
from threadpoolctl import threadpool_limits


@dataclass(frozen=True, kw_only=True)
class TrainConfig(Config):
    """Options of :func:`train`; the step-size defaults are MATLAB's ``anfis`` defaults.

    ``step_units="span"`` measures the step length in units of each parameter's natural
    scale (the input span for centres, widths and vertices, 1 for the bell exponent b):
    inputs of very different ranges then train alike, and the result depends much less on
    ``initial_step`` (see docs/anfis.md). ``"absolute"`` is MATLAB's rule.
    """

    epochs: int = param(100, lo=1, doc="number of epochs (LSE forward pass + gradient step)")
    error_goal: float = param(0.0, lo=0.0, doc="stop once the training RMSE is <= this")
    initial_step: float = param(
        0.01, lo=0.0, doc="initial step size: length of the premise-parameter step; 0 = LSE only"
    )
    step_increase: float = param(1.1, lo=1.0, doc="step factor after four error reductions")
    step_decrease: float = param(
        0.9, lo=0.0, lo_open=True, hi=1.0, doc="step factor after two error oscillations"
    )
    ridge: float = param(0.0, lo=0.0, doc="ridge term of the consequent least squares")
    solver: str = param(
        "normal",
        choices=("normal", "lstsq"),
        doc="consequent LSE: normal equations (fast, QR fallback) or QR (lstsq)",
    )
    step_units: str = param(
        "absolute",
        choices=("absolute", "span"),
        doc="step length in parameter units (MATLAB) or in units of each input's span",
    )
    jitter: float = param(
        0.0,
        lo=0.0,
        doc="std of a random initial premise perturbation, in units of each input's span",
    )
    seed: int = param(0, lo=0, doc="seed of the random generator (used by jitter)")
    select: str = param(
        "train",
        choices=("train", "validation", "last"),
        doc="which epoch's snapshot is returned: lowest training RMSE, lowest validation "
        "RMSE (needs X_val, y_val), or the last",
    )
    blas_threads: int = param(
        1, lo=0, doc="BLAS threads while training (threadpoolctl); 0 leaves them alone"
    )
    consequent_bounds: tuple[float, float] | None = param(
        None,
        doc="(lo, hi): the returned snapshot's consequents are refitted under lo <= f_j <= hi "
        "at every corner of the input box, so the output stays in [lo, hi] on the whole box "
        "(fit_consequents(bounds=...)); None: unconstrained",
    )
    consequent_pins: tuple[tuple[float, ...], ...] = param(
        (),
        doc="points (x_1, ..., x_d, y) where the returned snapshot's output must equal y: "
        "equality constraints of the final consequent refit (fit_consequents(pins=...); "
        "needs consequent_bounds)",
    )

    def check(self) -> None:
        if self.consequent_pins and self.consequent_bounds is None:
            raise ConfigError("pins are constraints of the bounded refit: set "
                              "consequent_bounds too", field="consequent_pins")  # fmt: skip
        if len({len(p) for p in self.consequent_pins}) > 1:
            raise ConfigError("every pin needs the same length (n_inputs + 1)",
                              field="consequent_pins")  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class GridInit(Config):
    """An initial grid model whose ranges may come from the training data (``genfis1``)."""

    n_mfs: tuple[int, ...] = param((2,), lo=2, doc="MFs per input: one value for all, or one each")
    mf: str = param("gaussian", choices=(*MF_KINDS, *MF_ALIASES), doc="MF type of every input")
    ranges: tuple[tuple[float, float], ...] | None = param(
        None, doc="(lo, hi) per input; None: min and max of each column of X"
    )
    input_names: tuple[str, ...] | None = param(None, doc="input names; default x1, x2, ...")
    output_bounds: tuple[float, float] | None = param(None, doc="clip the output to (lo, hi)")

    def build(self, X: ArrayLike) -> Anfis:
        """The initial model for training inputs X ``(n, n_inputs)``."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ConfigError(f"expected shape (n_samples, n_inputs), got {X.shape}", field="X")
        d = X.shape[1]
        if self.ranges is not None:
            ranges = list(self.ranges)
        else:
            lo, hi = X.min(axis=0), X.max(axis=0)
            bad = [i for i in range(d) if not hi[i] > lo[i]]
            if bad:
                raise ConfigError(
                    f"input {bad[0]} is constant in the data; give GridInit.ranges", field="X"
                )
            ranges = [(float(lo[i]), float(hi[i])) for i in range(d)]
        n_mfs = self.n_mfs if len(self.n_mfs) != 1 else self.n_mfs * d
        return Anfis.grid(
            ranges,
            n_mfs,
            self.mf,
            input_names=self.input_names,
            output_bounds=self.output_bounds,
        )


@dataclass(frozen=True)
class TrainHistory:
    """What happened in :func:`train`, one entry per epoch run."""

    train_rmse: tuple[float, ...]  # training RMSE after each epoch's LSE
    val_rmse: tuple[float, ...] | None  # validation RMSE of the same snapshot, if any
    step_size: tuple[float, ...]  # step size of each epoch's premise step
    best_epoch: int  # 0-based epoch of the returned snapshot
    stop_reason: str  # "epochs" or "error_goal"
    seconds: float  # wall time of the training loop [s]
    select: str = "train"  # how best_epoch was chosen (TrainConfig.select)

    @property
    def epochs(self) -> int:
        """Number of epochs run."""
        return len(self.train_rmse)

    @property
    def best_rmse(self) -> float:
        """RMSE of the returned snapshot on the data that chose it (validation RMSE with
        ``select="validation"``, else training RMSE)."""
        errors = self.val_rmse if self.select == "validation" and self.val_rmse else self.train_rmse
        return errors[self.best_epoch]

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists) for JSON."""
        out = dataclasses.asdict(self)
        for key in ("train_rmse", "val_rmse", "step_size"):
            out[key] = None if out[key] is None else list(out[key])
        return out


# ----------------------------------------------------------------------------------------
# pure pieces


def augmented(X: FloatArray) -> FloatArray:
    """[X | 1], shape ``(n, d + 1)``."""
    return np.hstack([X, np.ones((X.shape[0], 1))])


def design_matrix(wbar: FloatArray, X: FloatArray, out: FloatArray | None = None) -> FloatArray:
    """A[n, j·(d+1) + q] = w̄_nj · [x_n, 1]_q, shape ``(n, n_rules · (d + 1))``.

    ``out``: an optional preallocated C-contiguous result (reused across epochs).
    """
    n, r = wbar.shape
    xa = augmented(X)
    if out is None:
        out = np.empty((n, r * xa.shape[1]))
    np.multiply(wbar[:, :, None], xa[:, None, :], out=out.reshape(n, r, xa.shape[1]))
    return out


def solve_consequents(
    A: FloatArray, y: FloatArray, ridge: float = 0.0, solver: str = "normal"
) -> FloatArray:
    """θ = argmin ‖A θ - y‖² + ridge ‖θ‖², shape ``(A.shape[1],)``.

    ``"normal"``: Cholesky of the column-scaled AᵀA + ridge·I and one step of iterative
    refinement (about 6× faster than QR for 10 000 × 147); it falls back to ``"lstsq"``
    when a column is zero (a rule no sample fires, ridge = 0) or the scaled matrix is
    too ill-conditioned (a pivot below ``NORMAL_PIVOT_MIN``). ``"lstsq"``: LAPACK
    ``gelsy`` (QR with column pivoting) on A, augmented by √ridge·I if ridge > 0.
    """
    k = A.shape[1]
    if solver == "normal":
        theta = _solve_normal(A, y, ridge)
        if theta is not None:
            return theta
    elif solver != "lstsq":
        raise ConfigError(f"got {solver!r}; allowed 'normal', 'lstsq'", field="solver")
    if ridge > 0.0:
        A = np.vstack([A, math.sqrt(ridge) * np.eye(k)])
        y = np.concatenate([y, np.zeros(k)])
    theta, *_ = scipy.linalg.lstsq(A, y, lapack_driver="gelsy", check_finite=False)
    return theta


#: Smallest accepted Cholesky pivot of the unit-diagonal (scaled) normal matrix; below it
#: (condition number beyond ~1e12) :func:`solve_consequents` uses QR instead.
NORMAL_PIVOT_MIN = 1e-6


def _solve_normal(A: FloatArray, y: FloatArray, ridge: float) -> FloatArray | None:
    """Normal-equation solve with scaling and one refinement step; None if unreliable."""
    k = A.shape[1]
    M = A.T @ A  # (k, k)
    diag = np.diag_indices(k)
    M[diag] += ridge
    dg = np.sqrt(M[diag])
    if not np.all(dg > 0.0) or not np.all(np.isfinite(dg)):
        return None
    inv = 1.0 / dg
    S = M * inv[:, None] * inv[None, :]
    try:
        c, lower = scipy.linalg.cho_factor(S, check_finite=False)
    except np.linalg.LinAlgError:
        return None
    if np.min(np.abs(np.diag(c))) < NORMAL_PIVOT_MIN:
        return None

    def solve(rhs: FloatArray) -> FloatArray:
        return inv * scipy.linalg.cho_solve((c, lower), inv * rhs, check_finite=False)

    theta = solve(A.T @ y)
    theta += solve(A.T @ (y - A @ theta) - ridge * theta)  # refinement
    return theta if np.all(np.isfinite(theta)) else None


def _premise_grad(
    inputs: Sequence[InputMFs],
    X: FloatArray,
    bars: Sequence[FloatArray],
    sums: Sequence[FloatArray],
    f: FloatArray,
    dE_dy: FloatArray,
) -> FloatArray:
    """∂E/∂θ_premise given ∂E/∂ŷ (n,) and the rule outputs f (n, R) (chain rule).

    ŷ = Σ_j f_j Π_i μ̄_{i,k_i(j)}; ∂ŷ/∂μ̄_{i,k} contracts f over every other input;
    ∂μ̄_{i,k}/∂μ_{i,l} = (δ_kl - μ̄_{i,k}) / S_i.
    """
    n, d = X.shape
    n_mfs = [b.shape[1] for b in bars]
    T = (dE_dy[:, None] * f).reshape(n, *n_mfs)  # (n, m_1, ..., m_d)
    grads = []
    for i, mfs in enumerate(inputs):
        if mfs.n_params == 0:
            continue
        ops: list[Any] = [T, list(range(d + 1))]
        for j in range(d):
            if j != i:
                ops += [bars[j], [0, j + 1]]
        gbar = np.einsum(*ops, [0, i + 1], optimize=d > 2)  # ∂E/∂μ̄_i, (n, m_i)
        s = sums[i]
        inner = (gbar * bars[i]).sum(axis=1)
        g_mu = (gbar - inner[:, None]) / np.maximum(s, SUM_EPS)[:, None]
        guarded = s < SUM_EPS  # μ̄ = μ / SUM_EPS there: no quotient-rule term
        if np.any(guarded):
            g_mu[guarded] = gbar[guarded] / SUM_EPS
        grads.append(mfs.vjp(X[:, i], g_mu))
    return np.concatenate(grads) if grads else np.zeros(0)


def premise_gradient(model: Anfis, X: ArrayLike, y: ArrayLike) -> FloatArray:
    """∂E/∂θ of E = Σ_n (y_n - ŷ_n)² (unclipped ŷ) w.r.t. :meth:`Anfis.premise_params`."""
    X = model._check_X(X)
    y = _check_y(y, X.shape[0])
    bars, sums = normalise(memberships(model.inputs, X))
    f = rule_outputs(X, model.consequents)
    yhat = np.einsum("nj,nj->n", grid_product(bars), f)
    return _premise_grad(model.inputs, X, bars, sums, f, -2.0 * (y - yhat))


def fit_consequents(
    model: Anfis,
    X: ArrayLike,
    y: ArrayLike,
    *,
    ridge: float = 0.0,
    solver: str = "normal",
    bounds: tuple[float, float] | None = None,
    pins: tuple[ArrayLike, ArrayLike] | None = None,
) -> Anfis:
    """The model with consequents fitted by least squares, premise unchanged.

    ``bounds=(lo, hi)``: the least squares under the constraint lo ≤ f_j(x) ≤ hi for every
    rule j at every corner of the rule's support box (:func:`rule_boxes`: the input ranges,
    narrowed to the rule's triangle on triangular inputs). f_j is linear, so it then stays
    in [lo, hi] on its whole box, outside which its weight is 0; the output, a convex
    combination of the f_j (w̄ ≥ 0, Σ w̄ = 1), is then in [lo, hi] *by construction* for
    every input inside the ranges, whatever the MFs (:func:`bounded_consequents`).

    ``pins=(X_pin, y_pin)`` (``(k, d)``, ``(k,)``; needs ``bounds``): in addition the output
    equals y_pin at the points X_pin, equality constraints of the same quadratic programme
    (the output is linear in the consequents for a fixed premise). The pins must be
    reachable inside the bounds (e.g. one value inside them: the constant model meets it).
    """
    X = model._check_X(X)
    y = _check_y(y, X.shape[0])
    A = design_matrix(model.firing_strengths(X), X)
    if pins is not None and bounds is None:
        raise ConfigError("pins need bounds (they are constraints of the bounded fit)",
                          field="pins")  # fmt: skip
    if bounds is not None:
        eq = None
        if pins is not None:
            Xp = model._check_X(pins[0])
            eq = (design_matrix(model.firing_strengths(Xp), Xp), _check_y(pins[1], Xp.shape[0]))
        theta = bounded_consequents(A, y, rule_boxes(model), bounds, ridge, eq)
    else:
        theta = solve_consequents(A, y, ridge, solver)
    return model.with_consequents(theta.reshape(model.n_rules, model.n_inputs + 1))


def rule_boxes(model: Anfis) -> FloatArray:
    """Corners of each rule's support box, shape ``(n_rules, 2^d, d)``.

    On a triangular input MF k is 0 outside [v_{k-1}, v_{k+1}] (the range end for the
    shoulders); Gaussian and bell MFs are positive everywhere, so their interval is the whole
    input range (inputs are assumed inside the ranges: saturate them before evaluating).
    """
    per_input = []
    for mfs, (lo, hi) in zip(model.inputs, model.input_ranges, strict=True):
        if mfs.kind == "triangular":
            v = mfs.centres()
            m = v.size
            per_input.append([(v[max(k - 1, 0)], v[min(k + 1, m - 1)]) for k in range(m)])
        else:
            per_input.append([(lo, hi)] * mfs.n_mfs)
    boxes = []
    for idx in model.rule_mfs():
        ivs = [per_input[i][k] for i, k in enumerate(idx)]
        grids = np.meshgrid(*[np.array(r, dtype=float) for r in ivs], indexing="ij")
        boxes.append(np.stack([g.ravel() for g in grids], axis=1))
    return np.array(boxes)


def bounded_consequents(
    A: FloatArray,
    y: FloatArray,
    boxes: FloatArray,
    bounds: tuple[float, float],
    ridge: float = 0.0,
    eq: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray:
    """min ‖Aθ − y‖² + ridge‖θ‖² subject to lo ≤ [c, 1]·θ_j ≤ hi for every rule j and
    corner c of its box (``boxes``: ``(n_rules, n_corners, d)``); a convex QP solved by
    SciPy's SLSQP from the feasible start θ_j = [0, …, 0, mid]. ``eq = (P, v)``: also
    P θ = v (rows of the design matrix at pinned points and their values)."""

    lo, hi = float(bounds[0]), float(bounds[1])
    if not lo < hi:
        raise ConfigError(f"expected lo < hi, got {bounds!r}", field="bounds")
    n_rules, n_c, d = boxes.shape
    q = d + 1
    k = A.shape[1]
    G = np.zeros((n_rules * n_c, k))  # rule j at corner c: row j·n_c + c
    for j in range(n_rules):
        G[j * n_c : (j + 1) * n_c, j * q : (j + 1) * q] = augmented(boxes[j])
    H = A.T @ A + ridge * np.eye(k)
    g = A.T @ y
    scale = max(float(np.mean(np.diag(H))), 1e-300)  # keeps SLSQP's tolerances meaningful
    theta0 = np.zeros(k)
    theta0[q - 1 :: q] = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)

    def pull_inside(theta: FloatArray) -> FloatArray:
        # shrink towards theta0 (every corner value = mid) until every corner is in bounds
        v = G @ theta
        over = max(float(np.max(v - hi)), float(np.max(lo - v)), 0.0)
        return theta if over == 0.0 else theta0 + (half / (half + over)) * (theta - theta0)

    if eq is not None:
        return _pinned_consequents(H, g, G, (lo, hi), eq, scale, q)
    return _box_qp(H, g, G, (lo, hi), scale, pull_inside, theta0)


def _box_qp(H: FloatArray, g: FloatArray, G: FloatArray, bounds: tuple[Any, Any],
            scale: float, pull_inside: Callable[[FloatArray], FloatArray],
            fallback: FloatArray) -> FloatArray:  # fmt: skip
    """min ½ xᵀHx − gᵀx subject to lo ≤ G x ≤ hi (``bounds``: floats or rows), by SciPy's
    SLSQP from the unconstrained solution pulled inside (``fallback`` where H is singular);
    SLSQP meets the constraints to round-off, so the result is pulled inside exactly."""
    import scipy.optimize

    lo, hi = bounds
    try:  # warm start: the unconstrained solution, pulled inside
        start = pull_inside(scipy.linalg.solve(H + 1e-12 * np.eye(H.shape[0]), g, assume_a="pos"))
    except (np.linalg.LinAlgError, ValueError):
        start = fallback
    res = scipy.optimize.minimize(
        lambda t: (0.5 * t @ H @ t - g @ t) / scale,
        start,
        jac=lambda t: (H @ t - g) / scale,
        method="SLSQP",
        constraints=[
            {"type": "ineq", "fun": lambda t: G @ t - lo, "jac": lambda t: G},
            {"type": "ineq", "fun": lambda t: hi - G @ t, "jac": lambda t: -G},
        ],
        options={"maxiter": 500, "ftol": 1e-12},
    )
    return pull_inside(np.asarray(res.x, dtype=float))


def _pinned_consequents(H: FloatArray, g: FloatArray, G: FloatArray, bounds: tuple[float, float],
                        eq: tuple[FloatArray, FloatArray], scale: float,
                        q: int) -> FloatArray:  # fmt: skip
    """The bounded QP of :func:`bounded_consequents` with P θ = v as well, solved on the
    affine set of the pins: θ = θ_a + N z, N a basis of the null space of P (SVD; pinned
    points close together give nearly dependent rows, which SLSQP refuses as
    "incompatible"), θ_a a pinned model inside the bounds (the constant model if one meets
    the pins, else the least-norm solution). Only the bound constraints remain, for z."""

    lo, hi = bounds
    P, v = eq
    k = H.shape[0]
    # the constant model at the pins' mean value meets them when they share one value
    # (Σ w̄ = 1): every rule's row [0, …, 0, c], q parameters per rule
    theta_a = np.zeros(k)
    const = float(np.mean(v))
    theta_a[q - 1 :: q] = const
    if not np.allclose(P @ theta_a, v, rtol=0.0, atol=1e-12 * max(1.0, abs(const))):
        theta_a = np.asarray(np.linalg.lstsq(P, v, rcond=None)[0], dtype=float)
    va = G @ theta_a
    if np.any(va < lo - 1e-12) or np.any(va > hi + 1e-12):
        raise ConfigError(f"the pinned values are not reachable inside the bounds {bounds!r}",
                          field="pins")  # fmt: skip
    _, sv, Vt = np.linalg.svd(P, full_matrices=True)
    rank = int(np.sum(sv > sv[0] * 1e-10)) if sv.size else 0
    N = Vt[rank:].T  # (k, k − rank)
    Hz = N.T @ H @ N
    gz = N.T @ (g - H @ theta_a)
    Gz = G @ N

    def pull_inside(z: FloatArray) -> FloatArray:
        # shrink towards θ_a (z = 0), which is inside, until every corner is in bounds
        d = Gz @ z
        lam = 1.0
        up, dn = va + d > hi, va + d < lo
        if np.any(up):
            lam = min(lam, float(np.min((hi - va[up]) / d[up])))
        if np.any(dn):
            lam = min(lam, float(np.min((lo - va[dn]) / d[dn])))
        return z * max(lam, 0.0)

    # the bounds on the corners' values va + Gz z as bounds on Gz z (rows)
    z = _box_qp(Hz, gz, Gz, (lo - va, hi - va), scale, pull_inside, np.zeros(N.shape[1]))
    return theta_a + N @ z


class StepSizeRule:
    """MATLAB's step-size update (``anfisUpdateStepSize``), one call per epoch."""

    __slots__ = ("dec", "inc", "last_dec", "last_inc", "ss")

    def __init__(self, initial: float, increase: float, decrease: float) -> None:
        self.ss = float(initial)
        self.inc = float(increase)
        self.dec = float(decrease)
        self.last_inc = 0
        self.last_dec = 0

    def update(self, errors: Sequence[float]) -> float:
        """New step size after the epoch whose error is ``errors[-1]``."""
        i = len(errors) - 1
        if self.dec != 1.0 and i - self.last_dec >= 4 and _oscillates(errors, i):
            self.ss *= self.dec
            self.last_dec = i
            return self.ss
        if self.inc != 1.0 and i - self.last_inc >= 4 and _descends(errors, i):
            self.ss *= self.inc
            self.last_inc = i
        return self.ss


def _oscillates(e: Sequence[float], i: int) -> bool:
    """Errors went up, down, up, down over epochs i-4 … i (MATLAB ``anfisCheckDecreaseSs``)."""
    return e[i - 4] < e[i - 3] > e[i - 2] < e[i - 1] > e[i]


def _descends(e: Sequence[float], i: int) -> bool:
    """Errors fell four times in a row over epochs i-4 … i (``anfisCheckIncreaseSs``)."""
    return e[i - 4] > e[i - 3] > e[i - 2] > e[i - 1] > e[i]


def _rmse(a: FloatArray, b: FloatArray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def _check_y(y: ArrayLike, n: int, name: str = "y") -> FloatArray:
    arr = np.asarray(y, dtype=float)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.shape != (n,):
        raise ConfigError(f"expected shape ({n},) to match X, got {arr.shape}", field=name)
    if not np.all(np.isfinite(arr)):
        raise ConfigError("values must be finite", field=name)
    return arr


# ----------------------------------------------------------------------------------------
# the training loop


def train(
    model_or_init: Anfis | GridInit,
    X: ArrayLike,
    y: ArrayLike,
    config: TrainConfig | None = None,
    X_val: ArrayLike | None = None,
    y_val: ArrayLike | None = None,
) -> tuple[Anfis, TrainHistory]:
    """Train by Jang's hybrid rule; returns the best snapshot and the history.

    Args:
        model_or_init: an initial :class:`Anfis` or a :class:`GridInit` (built on X).
        X: training inputs ``(n, n_inputs)``; y: targets ``(n,)``.
        config: options (:class:`TrainConfig`; defaults if None).
        X_val, y_val: optional validation data, measured every epoch; they choose the
            returned snapshot only with ``config.select == "validation"``.
    """
    config = TrainConfig() if config is None else config
    if not isinstance(config, TrainConfig):
        raise ConfigError(f"expected a TrainConfig, got {type(config).__name__}", field="config")
    if config.blas_threads > 0:
        with threadpool_limits(limits=config.blas_threads, user_api="blas"):
            return _train(model_or_init, X, y, config, X_val, y_val)
    return _train(model_or_init, X, y, config, X_val, y_val)


def _train(
    model_or_init: Anfis | GridInit,
    X: ArrayLike,
    y: ArrayLike,
    config: TrainConfig,
    X_val: ArrayLike | None,
    y_val: ArrayLike | None,
) -> tuple[Anfis, TrainHistory]:
    X = np.asarray(X, dtype=float)
    if isinstance(model_or_init, GridInit):
        model = model_or_init.build(X)
    elif isinstance(model_or_init, Anfis):
        model = model_or_init
    else:
        raise ConfigError(
            f"expected an Anfis or a GridInit, got {type(model_or_init).__name__}",
            field="model_or_init",
        )
    X = model._check_X(X)
    if X.shape[0] == 0 or not np.all(np.isfinite(X)):
        raise ConfigError("need at least one sample and finite values", field="X")
    y = _check_y(y, X.shape[0])
    if (X_val is None) != (y_val is None):
        raise ConfigError("give both X_val and y_val, or neither", field="X_val")
    has_val = X_val is not None
    if config.select == "validation" and not has_val:
        raise ConfigError(
            'select="validation" needs validation data: give X_val and y_val', field="select"
        )
    Xv = yv = None
    if X_val is not None and y_val is not None:
        Xv = model._check_X(X_val, "X_val")
        yv = _check_y(y_val, Xv.shape[0], "y_val")

    spans = np.array([hi - lo for lo, hi in model.input_ranges])
    if config.jitter > 0.0 and model.n_premise_params:
        rng = np.random.default_rng(config.seed)
        unit = np.concatenate(
            [mfs.param_scale(s) for mfs, s in zip(model.inputs, spans, strict=True)]
        )
        theta = model.premise_params() + config.jitter * unit * rng.standard_normal(unit.size)
        model = model.with_premise_params(theta, project=True)

    scale = None
    if config.step_units == "span":
        scale = np.concatenate(
            [mfs.param_scale(s) for mfs, s in zip(model.inputs, spans, strict=True)]
        )
    bounds = model.output_bounds
    d, n_rules = model.n_inputs, model.n_rules
    rule = StepSizeRule(config.initial_step, config.step_increase, config.step_decrease)
    train_err: list[float] = []
    val_err: list[float] = []
    steps: list[float] = []
    best: Anfis | None = None
    best_err, best_epoch, stop = math.inf, 0, "epochs"
    A_buf = np.empty((X.shape[0], n_rules * (d + 1)))  # design matrix, reused every epoch
    t0 = time.perf_counter()
    for epoch in range(config.epochs):
        # forward pass: premise fixed, consequents by least squares
        bars, sums = normalise(memberships(model.inputs, X))
        A = design_matrix(grid_product(bars), X, out=A_buf)
        theta_c = solve_consequents(A, y, config.ridge, config.solver)
        y_raw = A @ theta_c
        cons = theta_c.reshape(n_rules, d + 1)
        snapshot = model.with_consequents(cons)
        y_out = y_raw if bounds is None else np.clip(y_raw, bounds[0], bounds[1])
        train_err.append(_rmse(y_out, y))
        score = train_err[-1]
        if Xv is not None and yv is not None:
            val_err.append(_rmse(snapshot.predict(Xv), yv))
            if config.select == "validation":
                score = val_err[-1]
        if config.select == "last":
            score = -float(epoch)  # every epoch beats the one before
        if score < best_err or best is None:
            best, best_err, best_epoch = snapshot, score, epoch
        steps.append(rule.ss)
        if train_err[-1] <= config.error_goal:
            stop = "error_goal"
            break
        if epoch == config.epochs - 1:
            break
        # backward pass: consequents fixed, premise by a normalised gradient step
        model = snapshot
        if rule.ss > 0.0 and model.n_premise_params:
            f = rule_outputs(X, cons)
            g = _premise_grad(model.inputs, X, bars, sums, f, -2.0 * (y - y_raw))
            if scale is not None:
                g = g * scale  # gradient w.r.t. the span-scaled parameters
            norm = float(np.linalg.norm(g))
            if norm > 0.0 and math.isfinite(norm):
                step = rule.ss * g / norm
                theta = model.premise_params() - (step if scale is None else step * scale)
                model = model.with_premise_params(theta, project=True)
        rule.update(train_err)
    assert best is not None  # epochs >= 1
    if config.consequent_bounds is not None:
        pins = None
        if config.consequent_pins:
            P = np.asarray(config.consequent_pins, dtype=float)  # (k, d + 1)
            pins = (P[:, :-1], P[:, -1])
        best = fit_consequents(best, X, y, ridge=config.ridge, bounds=config.consequent_bounds,
                               pins=pins)  # fmt: skip
    history = TrainHistory(
        train_rmse=tuple(train_err),
        val_rmse=tuple(val_err) if has_val else None,
        step_size=tuple(steps),
        best_epoch=best_epoch,
        stop_reason=stop,
        seconds=time.perf_counter() - t0,
        select=config.select,
    )
    return best, history
