"""Tests of the anfis package: MF math, the model, hybrid learning and the file format."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from avic.anfis import (
    SCHEMA,
    VERSION,
    Anfis,
    BellMFs,
    GaussianMFs,
    GridInit,
    StepSizeRule,
    TrainConfig,
    TriangularPartition,
    bell_grads,
    fit_consequents,
    gaussian_grads,
    premise_gradient,
    ruspini,
    ruspini_grads,
    train,
)
from avic.anfis.datasets import mackey_glass, mackey_glass_task, ndei
from avic.anfis.mf import MIN_GAP_FRACTION, bell, gaussian
from avic.anfis.train import rule_boxes
from avic.core.errors import ConfigError, ModelFileError
from hypothesis import given, settings
from hypothesis import strategies as st

KINDS = ("gaussian", "bell", "triangular")


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _random_model(kinds: tuple[str, ...], n_mfs: tuple[int, ...], seed: int = 0) -> Anfis:
    """A grid model with jittered premise and random consequents."""
    rng = _rng(seed)
    ranges = [(-1.0 - i, 2.0 + 0.5 * i) for i in range(len(kinds))]
    model = Anfis.grid(ranges, n_mfs, kinds)
    theta = model.premise_params()
    span = np.concatenate(
        [np.full(m.n_params, hi - lo) for m, (lo, hi) in zip(model.inputs, ranges, strict=True)]
    )
    model = model.with_premise_params(
        theta + 0.02 * span * rng.standard_normal(theta.size), project=True
    )
    return model.with_consequents(rng.normal(size=(model.n_rules, model.n_inputs + 1)))


def _samples(model: Anfis, n: int, seed: int = 1, margin: float = 0.2) -> np.ndarray:
    """(n, d) points over the input ranges widened by ``margin`` of the span each side."""
    rng = _rng(seed)
    cols = []
    for lo, hi in model.input_ranges:
        w = hi - lo
        cols.append(rng.uniform(lo - margin * w, hi + margin * w, n))
    return np.column_stack(cols)


# ---------------------------------------------------------------------------------------
# membership functions: analytic derivatives against central differences

H = 1e-6


def test_gaussian_grads_match_finite_differences() -> None:
    rng = _rng(2)
    x = rng.uniform(-3, 3, 200)
    c, s = 0.4, 0.9
    mu, dc, ds = gaussian_grads(x, c, s)
    np.testing.assert_allclose(mu, gaussian(x, c, s), rtol=0, atol=0)
    fd_c = (gaussian(x, c + H, s) - gaussian(x, c - H, s)) / (2 * H)
    fd_s = (gaussian(x, c, s + H) - gaussian(x, c, s - H)) / (2 * H)
    np.testing.assert_allclose(dc, fd_c, atol=1e-8)
    np.testing.assert_allclose(ds, fd_s, atol=1e-8)


@pytest.mark.parametrize("b", [0.7, 2.0, 3.5])
def test_bell_grads_match_finite_differences(b: float) -> None:
    rng = _rng(3)
    x = rng.uniform(-3, 3, 200)
    a, c = 0.8, -0.3
    mu, da, db, dc = bell_grads(x, a, b, c)
    np.testing.assert_allclose(mu, bell(x, a, b, c), rtol=0, atol=0)
    fd_a = (bell(x, a + H, b, c) - bell(x, a - H, b, c)) / (2 * H)
    fd_b = (bell(x, a, b + H, c) - bell(x, a, b - H, c)) / (2 * H)
    fd_c = (bell(x, a, b, c + H) - bell(x, a, b, c - H)) / (2 * H)
    np.testing.assert_allclose(da, fd_a, atol=1e-7)
    np.testing.assert_allclose(db, fd_b, atol=1e-7)
    np.testing.assert_allclose(dc, fd_c, atol=1e-7)


def test_bell_grads_at_the_centre_are_finite() -> None:
    mu, da, db, dc = bell_grads(np.array([0.5]), 1.0, 2.0, 0.5)
    assert mu[0] == 1.0
    assert np.all(np.isfinite([da[0], db[0], dc[0]]))
    assert db[0] == 0.0
    assert dc[0] == 0.0


def test_ruspini_grads_match_finite_differences() -> None:
    rng = _rng(4)
    v = np.array([-1.0, -0.2, 0.5, 1.3, 2.0])
    x = rng.uniform(-1.5, 2.5, 300)
    jac = ruspini_grads(x, v)  # (n, m, m)
    for j in range(v.size):
        e = np.zeros_like(v)
        e[j] = H
        fd = (ruspini(x, v + e) - ruspini(x, v - e)) / (2 * H)
        np.testing.assert_allclose(jac[:, :, j], fd, atol=1e-6)


@pytest.mark.parametrize("kind", KINDS)
def test_family_jacobian_and_vjp_match_finite_differences(kind: str) -> None:
    model = _random_model((kind,), (5,), seed=5)
    mfs = model.inputs[0]
    x = _samples(model, 150, seed=6)[:, 0]
    theta = mfs.params()
    jac = mfs.jacobian(x)
    assert jac.shape == (x.size, mfs.n_mfs, theta.size)
    for p in range(theta.size):
        e = np.zeros_like(theta)
        e[p] = H
        fd = (
            mfs.with_params(theta + e).membership(x) - mfs.with_params(theta - e).membership(x)
        ) / (2 * H)
        np.testing.assert_allclose(jac[:, :, p], fd, atol=1e-6, err_msg=f"parameter {p}")
    g = _rng(7).normal(size=(x.size, mfs.n_mfs))
    np.testing.assert_allclose(
        mfs.vjp(x, g), np.einsum("nk,nkp->p", g, jac), rtol=1e-12, atol=1e-12
    )


@pytest.mark.parametrize(
    ("kinds", "n_mfs"),
    [
        (("gaussian", "gaussian"), (3, 4)),
        (("bell", "bell"), (4, 3)),
        (("triangular", "triangular"), (4, 5)),
        (("gaussian", "bell", "triangular"), (3, 2, 4)),
        (("bell",), (5,)),
    ],
)
def test_model_premise_gradient_matches_finite_differences(
    kinds: tuple[str, ...], n_mfs: tuple[int, ...]
) -> None:
    model = _random_model(kinds, n_mfs, seed=8)
    X = _samples(model, 80, seed=9)
    y = np.sin(X.sum(axis=1))
    g = premise_gradient(model, X, y)
    theta = model.premise_params()

    def energy(t: np.ndarray) -> float:
        return float(np.sum((y - model.with_premise_params(t).predict(X)) ** 2))

    fd = np.empty_like(theta)
    for p in range(theta.size):
        e = np.zeros_like(theta)
        e[p] = H
        fd[p] = (energy(theta + e) - energy(theta - e)) / (2 * H)
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(fd).max()))


# ---------------------------------------------------------------------------------------
# forward pass


@pytest.mark.parametrize("kinds", [("gaussian", "gaussian"), ("bell", "triangular"), KINDS])
def test_normalised_firing_strengths_sum_to_one(kinds: tuple[str, ...]) -> None:
    model = _random_model(kinds, (3,) * len(kinds), seed=10)
    X = _samples(model, 500, seed=11, margin=0.5)
    w = model.firing_strengths(X)
    assert w.shape == (500, model.n_rules)
    assert np.all(w >= 0.0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=0, atol=1e-12)


def test_rules_are_a_grid_with_the_last_input_fastest() -> None:
    model = Anfis.grid([(0, 1), (0, 1), (0, 1)], (2, 3, 4), "gaussian")
    assert model.n_rules == 24
    idx = model.rule_mfs()
    assert idx[:5].tolist() == [[0, 0, 0], [0, 0, 1], [0, 0, 2], [0, 0, 3], [0, 1, 0]]
    X = _samples(model, 7)
    mus = model.memberships(X)
    w = model.firing_strengths(X)
    raw = mus[0][:, idx[:, 0]] * mus[1][:, idx[:, 1]] * mus[2][:, idx[:, 2]]
    np.testing.assert_allclose(w, raw / raw.sum(axis=1, keepdims=True), rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize(
    ("kinds", "n_mfs", "bounds"),
    [
        (("gaussian", "gaussian"), (7, 7), None),
        (("gaussian", "gaussian"), (7, 7), (-0.5, 0.5)),
        (("bell", "triangular"), (4, 5), None),
        (("triangular",), (6,), (-1.0, 1.0)),
        (("bell",), (3,), None),
        (KINDS, (3, 2, 4), None),
    ],
)
def test_batch_and_single_sample_paths_agree(
    kinds: tuple[str, ...], n_mfs: tuple[int, ...], bounds: tuple[float, float] | None
) -> None:
    model = _random_model(kinds, n_mfs, seed=12).replace(output_bounds=bounds)
    X = _samples(model, 400, seed=13, margin=0.3)
    batch = model.predict(X)
    single = np.array([model.evaluate(*row) for row in X.tolist()])
    fast = model.evaluator()
    fresh = np.array([fast(*row) for row in X.tolist()])
    seq = np.array([model.evaluate_one(row) for row in X])
    np.testing.assert_allclose(single, batch, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fresh, batch, rtol=0, atol=1e-12)
    np.testing.assert_allclose(seq, batch, rtol=0, atol=1e-12)
    if bounds is not None:
        assert batch.min() >= bounds[0]
        assert batch.max() <= bounds[1]
        raw = model.predict(X, clip=False)
        assert np.any((raw < bounds[0]) | (raw > bounds[1]))  # the clipping was exercised


def test_evaluate_checks_the_number_of_inputs() -> None:
    model = Anfis.grid([(0, 1), (0, 1)], 3)
    with pytest.raises(ConfigError, match="expected 2 inputs"):
        model.evaluate(0.5)
    with pytest.raises(ConfigError, match=r"X: expected shape \(n_samples, 2\)"):
        model.predict(np.zeros((4, 3)))


def test_all_memberships_underflowed_gives_zero_not_nan() -> None:
    model = _random_model(("gaussian", "gaussian"), (3, 3), seed=14)
    far = np.array([[1e6, 0.0]])
    assert model.predict(far)[0] == 0.0
    assert model.evaluate(1e6, 0.0) == 0.0
    assert np.all(np.isfinite(model.firing_strengths(far)))


@settings(max_examples=60, deadline=None)
@given(
    gaps=st.lists(st.floats(0.01, 10.0), min_size=1, max_size=8),
    start=st.floats(-100, 100),
    xs=st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=20),
)
def test_ruspini_partition_sums_to_one_everywhere(
    gaps: list[float], start: float, xs: list[float]
) -> None:
    v = start + np.concatenate([[0.0], np.cumsum(gaps)])
    part = TriangularPartition(v)
    mu = part.membership(np.array(xs))
    np.testing.assert_allclose(mu.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    fn = part.scalar_fn()
    for x, row in zip(xs, mu, strict=True):
        np.testing.assert_allclose(fn(x), row, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------
# least squares


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("solver", ["normal", "lstsq"])
def test_lse_recovers_a_known_linear_tsk_system(kind: str, solver: str) -> None:
    rng = _rng(15)
    true = _random_model((kind, kind), (3, 4), seed=16)
    X = _samples(true, 400, seed=17, margin=0.0)
    y = true.predict(X)
    fitted = fit_consequents(
        true.with_consequents(np.zeros_like(true.consequents)), X, y, solver=solver
    )
    np.testing.assert_allclose(fitted.predict(X), y, rtol=0, atol=1e-9)
    X_new = _samples(true, 100, seed=int(rng.integers(1000)), margin=0.0)
    np.testing.assert_allclose(fitted.predict(X_new), true.predict(X_new), rtol=0, atol=1e-9)
    if kind != "triangular":
        # Ruspini hat functions reproduce linear functions, so first-order consequents on
        # triangles are not unique (p = 1, r = -v_k adds 0); only the outputs are compared.
        np.testing.assert_allclose(fitted.consequents, true.consequents, rtol=0, atol=1e-9)


def test_ridge_shrinks_the_consequents() -> None:
    true = _random_model(("gaussian", "gaussian"), (3, 3), seed=18)
    X = _samples(true, 300, seed=19, margin=0.0)
    y = true.predict(X)
    base = fit_consequents(true, X, y)
    for solver in ("normal", "lstsq"):
        ridged = fit_consequents(true, X, y, ridge=10.0, solver=solver)
        assert np.linalg.norm(ridged.consequents) < np.linalg.norm(base.consequents)
    np.testing.assert_allclose(
        fit_consequents(true, X, y, ridge=10.0, solver="normal").consequents,
        fit_consequents(true, X, y, ridge=10.0, solver="lstsq").consequents,
        rtol=0,
        atol=1e-9,
    )


# ---------------------------------------------------------------------------------------
# hybrid learning


def test_step_size_rule_follows_matlab() -> None:
    rule = StepSizeRule(1.0, 1.1, 0.9)
    errors: list[float] = []
    sizes = []
    for e in [10, 9, 8, 7, 6, 5, 4, 3, 2, 1.9]:  # steady descent
        errors.append(e)
        sizes.append(rule.update(errors))
    # first increase after four reductions (epoch 4), the next only four epochs later
    assert sizes[:4] == [1.0] * 4
    assert sizes[4] == pytest.approx(1.1)
    assert sizes[7] == pytest.approx(1.1)
    assert sizes[8] == pytest.approx(1.21)
    rule = StepSizeRule(1.0, 1.1, 0.9)
    errors = []
    sizes = []
    for e in [5, 6, 4, 5, 3, 4, 2, 3, 1]:  # up, down, up, down, ...
        errors.append(e)
        sizes.append(rule.update(errors))
    assert sizes[3] == 1.0
    assert sizes[4] == pytest.approx(0.9)  # 5 < 6 > 4 < 5 > 3
    assert sizes[7] == pytest.approx(0.9)  # waits four epochs
    assert sizes[8] == pytest.approx(0.81)
    fixed = StepSizeRule(0.5, 1.0, 1.0)
    assert [fixed.update([5, 6, 4, 5, 3][: i + 1]) for i in range(5)] == [0.5] * 5


def _sinc_data() -> tuple[np.ndarray, np.ndarray]:
    g = np.linspace(-10.0, 10.0, 11)
    X = np.array([(a, b) for a in g for b in g])  # (121, 2)
    y = np.sinc(X[:, 0] / np.pi) * np.sinc(X[:, 1] / np.pi)  # sin(x)/x · sin(y)/y
    return X, y


def test_jang_1993_example_1_sinc() -> None:
    """16 bell rules on 121 grid points: ≤ 0.01 after 250 epochs, fixed step clearly worse.

    The step is measured in units of the input span (20): 0.03 × 20 = 0.6 for centres and
    widths. Measured: adaptive 0.0064, fixed 0.0173 (same initial step, rule disabled).
    """
    X, y = _sinc_data()
    init = Anfis.grid([(-10, 10), (-10, 10)], 4, "bell")
    assert init.n_rules == 16
    assert init.n_premise_params == 24
    cfg = TrainConfig(epochs=250, initial_step=0.03, step_units="span")
    model, hist = train(init, X, y, cfg)
    fixed, hist_fixed = train(init, X, y, cfg.replace(step_increase=1.0, step_decrease=1.0))
    adaptive_rmse = math.sqrt(np.mean((model.predict(X) - y) ** 2))
    fixed_rmse = math.sqrt(np.mean((fixed.predict(X) - y) ** 2))
    assert hist.epochs == 250
    assert adaptive_rmse == pytest.approx(hist.best_rmse, rel=1e-9)
    assert adaptive_rmse <= 0.01
    assert fixed_rmse > 2.0 * adaptive_rmse
    assert len(set(hist.step_size)) > 5
    assert set(hist_fixed.step_size) == {0.03}


def test_jang_sinc_with_matlab_default_step() -> None:
    """MATLAB's default initial step 0.01 (absolute): the fixed step stalls near 0.08."""
    X, y = _sinc_data()
    init = Anfis.grid([(-10, 10), (-10, 10)], 4, "bell")
    cfg = TrainConfig(epochs=250)
    _, hist = train(init, X, y, cfg)
    _, hist_fixed = train(init, X, y, cfg.replace(step_increase=1.0, step_decrease=1.0))
    assert hist_fixed.best_rmse > 0.08
    assert hist.best_rmse < 0.75 * hist_fixed.best_rmse


def test_validation_snapshot_is_the_lowest_validation_rmse() -> None:
    rng = _rng(20)
    X = rng.uniform(-1, 1, (300, 2))
    y = np.tanh(3 * X[:, 0]) * X[:, 1] + 0.3 * rng.standard_normal(300)
    Xv = rng.uniform(-1, 1, (200, 2))
    yv = np.tanh(3 * Xv[:, 0]) * Xv[:, 1]
    init = GridInit(n_mfs=(5,), mf="gaussian")
    cfg = TrainConfig(epochs=40, initial_step=0.01, select="validation")
    model, hist = train(init, X, y, cfg, Xv, yv)
    assert hist.val_rmse is not None
    assert len(hist.val_rmse) == hist.epochs == 40
    assert hist.best_epoch == int(np.argmin(hist.val_rmse))
    val = math.sqrt(np.mean((model.predict(Xv) - yv) ** 2))
    assert val == pytest.approx(min(hist.val_rmse), rel=1e-9)  # same sums, re-evaluated
    assert hist.best_rmse == min(hist.val_rmse)
    assert min(hist.train_rmse) < hist.train_rmse[0]
    json.dumps(hist.to_dict())  # plain data
    # validation data alone never choose: the default selects on the training error
    # (here the two disagree: noisy targets, validation best at epoch 1, training at 39)
    _m2, h2 = train(init, X, y, cfg.replace(select="train"), Xv, yv)
    assert h2.val_rmse == pytest.approx(hist.val_rmse, rel=1e-12)  # measured all the same
    assert h2.best_epoch == int(np.argmin(h2.train_rmse)) != hist.best_epoch
    assert h2.best_rmse == min(h2.train_rmse)
    _, h3 = train(init, X, y, cfg.replace(select="last"), Xv, yv)
    assert h3.best_epoch == 39
    with pytest.raises(ConfigError, match="select"):
        train(init, X, y, cfg)  # validation selection without validation data


def test_train_limits_blas_threads_by_default(monkeypatch: pytest.MonkeyPatch) -> None:
    from threadpoolctl import threadpool_info

    seen: list[int] = []
    import sys

    T = sys.modules["avic.anfis.train"]  # the package's `train` is the function

    real = T.solve_consequents

    def spy(*args: Any, **kwargs: Any) -> Any:
        seen.append(max((p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"),
                        default=1))  # fmt: skip
        return real(*args, **kwargs)

    monkeypatch.setattr(T, "solve_consequents", spy)
    X = _rng(3).uniform(-1, 1, (50, 2))
    train(Anfis.grid([(-1, 1), (-1, 1)], 2), X, X[:, 0], TrainConfig(epochs=2))
    assert seen
    assert max(seen) == 1
    seen.clear()
    train(Anfis.grid([(-1, 1), (-1, 1)], 2), X, X[:, 0], TrainConfig(epochs=1, blas_threads=2))
    assert seen
    assert max(seen) <= 2


def test_grid_accepts_one_count_or_type_for_all_inputs() -> None:
    for spec in (2, (2,), [2]):
        assert Anfis.grid([(0, 1)] * 4, spec).n_mfs == (2, 2, 2, 2)
    m = Anfis.grid([(0, 1), (0, 2)], (3, 4), ("triangular",))
    assert [i.kind for i in m.inputs] == ["triangular", "triangular"]
    with pytest.raises(
        ConfigError,
        match=r"n_mfs: expected 1 \(for all 4 inputs\) or 4 \(one per input\) counts, got 2",
    ):
        Anfis.grid([(0, 1)] * 4, (2, 3))
    with pytest.raises(ConfigError, match=r"mf: expected 1 \(for all 2 inputs\) or 2"):
        Anfis.grid([(0, 1)] * 2, 2, ("gaussian", "gbell", "gbell"))
    with pytest.raises(ConfigError, match=r"n_mfs\[1\]: expected an integer"):
        Anfis.grid([(0, 1)] * 2, (2, 2.5))


def test_gbell_is_the_generalised_bell_and_bell_an_alias(tmp_path: Path) -> None:
    a = Anfis.grid([(-1, 1)], 3, "gbell")
    b = Anfis.grid([(-1, 1)], 3, "bell")
    assert a == b
    assert a.inputs[0].kind == "gbell"
    x = np.linspace(-1, 1, 5)
    mu = a.inputs[0].membership(x)
    # genfis1 bells: a = half spacing (0.5), b = 2, centres -1, 0, 1; μ = ½ at c ± a
    np.testing.assert_allclose(mu[:, 1], 1.0 / (1.0 + np.abs(x / 0.5) ** 4), rtol=1e-14)
    # a version-1 file (kind "bell") still reads; the writer writes version 2 ("gbell")
    d = a.to_dict()
    assert d["version"] == 2
    assert d["inputs"][0]["mf"]["kind"] == "gbell"
    old = json.loads(json.dumps(d))
    old["version"] = 1
    old["inputs"][0]["mf"]["kind"] = "bell"
    assert Anfis.from_dict(old) == a
    old["inputs"][0]["mf"]["kind"] = "gbell"  # not a version-1 name
    with pytest.raises(ModelFileError, match=r"kind: got the string 'gbell'.*version 1 file"):
        Anfis.from_dict(old)


def test_evaluate_takes_scalars_or_arrays() -> None:
    model = _random_model(("gaussian", "triangular"), (3, 4), seed=30)
    X = _samples(model, 20, margin=0.1)
    ref = model.predict(X)
    np.testing.assert_allclose(model.evaluate(X), ref, rtol=0, atol=1e-12)  # same path
    # the scalar fast path sums in another order: round-off only
    np.testing.assert_allclose(
        [model.evaluate(*r) for r in X.tolist()], ref, rtol=1e-12, atol=1e-14
    )
    assert model.evaluate(X[3]) == model.evaluate(*X[3].tolist())
    grid = model.evaluate(X[:, 0].reshape(4, 5), X[:, 1].reshape(4, 5))
    assert grid.shape == (4, 5)
    np.testing.assert_allclose(grid.ravel(), ref, rtol=0, atol=1e-12)
    assert isinstance(model.evaluate(np.float64(X[0, 0]), 1), float)
    with pytest.raises(ConfigError, match=r"shape \(2,\) or \(n, 2\), got \(3,\)"):
        model.evaluate(np.zeros(3))
    one = _random_model(("gaussian",), (3,), seed=31)
    xs = np.linspace(-1, 1, 7)
    np.testing.assert_allclose(one.evaluate(xs), one.predict(xs[:, None]), rtol=0, atol=1e-12)


def test_mackey_glass_series_matches_an_independent_integration() -> None:
    # method of steps with scipy's adaptive RK45 on each delay interval, at tight tolerance
    from scipy.integrate import solve_ivp

    t, x = mackey_glass(150.0)
    tau, hist, y0, ref = 17.0, (lambda s: 0.0), 1.2, np.empty_like(x)
    for k in range(int(150.0 // tau) + 1):
        t0, t1 = k * tau, (k + 1) * tau
        sol = solve_ivp(lambda s, y, h=hist: [0.2 * h(s - tau) / (1 + h(s - tau) ** 10) - 0.1 * y[0]],
                        (t0, t1), [y0], rtol=1e-10, atol=1e-12, dense_output=True)  # fmt: skip
        sel = (t >= t0) & (t < t1)
        ref[sel] = sol.sol(t[sel])[0]
        hist, y0 = (lambda s, f=sol.sol: float(f(s)[0])), float(sol.y[0, -1])
    # RK4 at dt = 0.1 against a 1e-10 integrator; chaos amplifies the error slowly
    np.testing.assert_allclose(x, ref, rtol=0, atol=5e-5)


def test_mackey_glass_16_rules_reach_jangs_accuracy() -> None:
    # Jang (1993) V-D: 4 inputs x 2 bells = 16 rules, 500 epochs, 500 train / 500 check
    task = mackey_glass_task()
    assert task.X_train.shape == (500, 4)
    assert task.X_check.shape == (500, 4)
    np.testing.assert_array_equal(
        task.X_train[6:, 2], task.X_train[:-6, 3]
    )  # x(t-6) at t = x(t) at t-6
    model, _hist = train(GridInit(n_mfs=(2,), mf="gbell"), task.X_train, task.y_train,
                        TrainConfig(epochs=500))  # fmt: skip
    assert model.n_rules == 16
    check = ndei(model.predict(task.X_check), task.y_check)
    assert check <= 0.015
    # and far better than the trivial predictor x(t + 6) = x(t) (NDEI ~0.4)
    assert check < 0.1 * ndei(task.X_check[:, 3], task.y_check)


def test_error_goal_stops_early() -> None:
    true = _random_model(("gaussian", "gaussian"), (3, 3), seed=21)
    X = _samples(true, 200, margin=0.0)
    y = true.predict(X)
    _, hist = train(true, X, y, TrainConfig(epochs=50, error_goal=1e-6))
    assert hist.epochs == 1
    assert hist.stop_reason == "error_goal"


def test_output_bounds_are_kept_and_reported_rmse_is_clipped() -> None:
    rng = _rng(22)
    X = rng.uniform(-1, 1, (400, 2))
    y = np.clip(0.25 + 0.4 * X[:, 0] * X[:, 1] + 0.2 * X[:, 0], 0.0, 0.5)
    init = Anfis.grid([(-1, 1), (-1, 1)], (7, 7), "gaussian", output_bounds=(0.0, 0.5))
    model, hist = train(init, X, y, TrainConfig(epochs=15, initial_step=0.02))
    assert model.output_bounds == (0.0, 0.5)
    out = model.predict(_samples(model, 500, margin=1.0))
    assert out.min() >= 0.0
    assert out.max() <= 0.5
    assert hist.train_rmse[hist.best_epoch] == pytest.approx(
        math.sqrt(np.mean((model.predict(X) - y) ** 2)), rel=1e-9
    )


def test_ruspini_triangles_still_sum_to_one_after_training() -> None:
    rng = _rng(23)
    X = rng.uniform(0, 1, (400, 2))
    y = np.where(X[:, 0] > 0.3, 1.0, 0.0) + np.abs(X[:, 1] - 0.8)  # wants vertices bunched
    init = Anfis.grid([(0, 1), (0, 1)], (6, 5), "triangular")
    # ridge > 0: first-order consequents on triangles are not unique (see the LSE test)
    cfg = TrainConfig(
        epochs=60, initial_step=0.05, step_units="span", jitter=0.05, seed=3, ridge=1e-9
    )
    model, hist = train(init, X, y, cfg)
    assert hist.train_rmse[hist.best_epoch] < 0.5 * hist.train_rmse[0]
    for part, n in zip(model.inputs, (6, 5), strict=True):
        v = part.vertices
        assert part.n_mfs == n
        assert (v[0], v[-1]) == (0.0, 1.0)
        assert np.all(np.diff(v) >= MIN_GAP_FRACTION / (n - 1) * (1 - 1e-12))
    assert not np.array_equal(model.inputs[0].vertices, init.inputs[0].vertices)
    grid = np.column_stack([np.linspace(-0.5, 1.5, 2001)] * 2)
    np.testing.assert_allclose(model.firing_strengths(grid).sum(axis=1), 1.0, atol=1e-12)
    for part in model.inputs:
        np.testing.assert_allclose(part.membership(grid[:, 0]).sum(axis=1), 1.0, atol=1e-12)


def test_projection_repairs_crossed_vertices() -> None:
    part = TriangularPartition([0.0, 0.25, 0.5, 0.75, 1.0])
    fixed = part.projected([0.9, 0.1, 0.1000001], span=1.0)
    v = fixed.vertices
    assert (v[0], v[-1]) == (0.0, 1.0)
    assert np.all(np.diff(v) >= MIN_GAP_FRACTION * 0.25 - 1e-15)
    gauss = GaussianMFs([0.0, 1.0], [0.5, 0.5]).projected([0.0, 1.0, -3.0, 0.2], span=2.0)
    assert np.all(gauss.sigma > 0)
    bellmf = BellMFs([1.0], [2.0], [0.0]).projected([-1.0, -1.0, 0.0], span=1.0)
    assert bellmf.a[0] > 0
    assert bellmf.b[0] > 0


def test_training_on_a_grid_init_builds_ranges_from_the_data() -> None:
    rng = _rng(24)
    X = np.column_stack([rng.uniform(2, 4, 100), rng.uniform(-8, -6, 100)])
    y = X[:, 0] - X[:, 1]
    model, _ = train(GridInit(n_mfs=(2, 3), mf="bell"), X, y, TrainConfig(epochs=2))
    assert model.n_mfs == (2, 3)
    assert model.input_ranges == (
        (float(X[:, 0].min()), float(X[:, 0].max())),
        (float(X[:, 1].min()), float(X[:, 1].max())),
    )


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"epochs": 0}, "epochs"),
        ({"initial_step": -0.1}, "initial_step"),
        ({"step_increase": 0.9}, "step_increase"),
        ({"step_decrease": 1.5}, "step_decrease"),
        ({"ridge": math.nan}, "ridge"),
        ({"solver": "qr"}, "solver"),
        ({"step_units": "metres"}, "step_units"),
    ],
)
def test_train_config_refuses_bad_values(changes: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError) as info:
        TrainConfig(**changes)
    assert info.value.field == field


def test_bad_arguments_raise_config_errors() -> None:
    with pytest.raises(ConfigError, match="sigma"):
        GaussianMFs([0.0, 1.0], [0.5, -0.1])
    with pytest.raises(ConfigError, match="strictly increasing"):
        TriangularPartition([0.0, 0.5, 0.5, 1.0])
    with pytest.raises(ConfigError, match=r"consequents: expected shape .*\(4, 3\)"):
        Anfis.grid([(0, 1), (0, 1)], 2).with_consequents(np.zeros((4, 2)))
    with pytest.raises(ConfigError, match="mf: got 'cosine'"):
        Anfis.grid([(0, 1)], 3, "cosine")
    with pytest.raises(ConfigError, match="n_mfs"):
        Anfis.grid([(0, 1)], 1)
    with pytest.raises(ConfigError, match="output_bounds"):
        Anfis.grid([(0, 1)], 2, output_bounds=(1.0, 0.0))
    with pytest.raises(ConfigError, match="outer vertices"):
        Anfis([TriangularPartition([0, 1, 2])], input_ranges=[(0, 3)])
    model = Anfis.grid([(0, 1), (0, 1)], 2)
    with pytest.raises(ConfigError, match=r"y: expected shape \(3,\)"):
        train(model, np.zeros((3, 2)), np.zeros(4))
    with pytest.raises(ConfigError, match="X_val"):
        train(model, np.zeros((3, 2)), np.zeros(3), X_val=np.zeros((2, 2)))


# ---------------------------------------------------------------------------------------
# files


def _trained_model() -> Anfis:
    model = _random_model(KINDS, (3, 4, 5), seed=25).replace(
        input_names=("df", "dr", "z"), output_name="sigma", output_bounds=(0.0, 0.5)
    )
    return model


def test_json_round_trip_is_exact(tmp_path: Path) -> None:
    model = _trained_model()
    path = tmp_path / "sub" / "model.json"
    model.save(path)
    assert [p.name for p in path.parent.iterdir()] == ["model.json"]  # atomic, no temp left
    loaded = Anfis.load(path)
    assert loaded == model
    assert loaded.to_dict() == model.to_dict()
    assert np.array_equal(loaded.premise_params(), model.premise_params())
    assert np.array_equal(loaded.consequents, model.consequents)
    X = _samples(model, 300, margin=0.3)
    assert np.array_equal(loaded.predict(X), model.predict(X))
    assert loaded.evaluate(*X[0]) == model.evaluate(*X[0])
    assert loaded.input_names == ("df", "dr", "z")
    assert loaded.output_bounds == (0.0, 0.5)
    data = json.loads(path.read_text())
    assert data["schema"] == SCHEMA
    assert data["version"] == VERSION
    assert Anfis.from_dict(data) == model


def _corrupt(data: dict[str, Any], how: str) -> str:
    """Text of a corrupted model file."""
    good = json.dumps(data)
    if how == "not json":
        return "this is not a model"
    if how == "truncated":
        return good[: len(good) // 2]
    if how == "nan literal":
        return good.replace(str(data["consequents"][0][0]), "NaN", 1)
    if how == "empty":
        return ""
    d = json.loads(good)
    if how == "wrong version":
        d["version"] = 99
    elif how == "version string":
        d["version"] = "1"
    elif how == "wrong schema":
        d["schema"] = "matlab-fis"
    elif how == "missing consequents":
        del d["consequents"]
    elif how == "missing sigma":
        del d["inputs"][0]["mf"]["sigma"]
    elif how == "unknown key":
        d["inputs"][1]["colour"] = "red"
    elif how == "short sigma":
        d["inputs"][0]["mf"]["sigma"].pop()
    elif how == "rows":
        d["consequents"].pop()
    elif how == "row length":
        d["consequents"][2].append(0.0)
    elif how == "null number":
        d["inputs"][1]["mf"]["b"][0] = None
    elif how == "bool number":
        d["inputs"][1]["mf"]["a"][0] = True
    elif how == "negative sigma":
        d["inputs"][0]["mf"]["sigma"][1] = -1.0
    elif how == "unsorted vertices":
        v = d["inputs"][2]["mf"]["vertices"]
        v[1], v[2] = v[2], v[1]
    elif how == "unknown mf":
        d["inputs"][0]["mf"]["kind"] = "trapezoid"
    elif how == "range mismatch":
        d["inputs"][2]["range"] = [-5.0, 5.0]
    elif how == "bounds order":
        d["output"]["bounds"] = [1.0, 0.0]
    elif how == "top list":
        d = [d]  # type: ignore[assignment]
    return json.dumps(d)


@pytest.mark.parametrize(
    ("how", "message"),
    [
        ("not json", "not valid JSON"),
        ("truncated", r"not valid JSON \(file truncated\?\)"),
        ("empty", "not valid JSON"),
        ("nan literal", "non-finite number NaN"),
        ("wrong version", "version: unsupported version 99"),
        ("version string", "version: expected an integer version"),
        ("wrong schema", "schema: expected 'avic-anfis'"),
        ("missing consequents", "consequents: missing key"),
        ("missing sigma", r"inputs\[0\]\.mf\.sigma: missing key"),
        ("unknown key", r"inputs\[1\]\.colour: unknown key"),
        ("short sigma", r"inputs\[0\]\.mf\.sigma: expected 3 numbers \(one per MF, as c\), got 2"),
        ("rows", "consequents: expected 60 rows"),
        ("row length", r"consequents\[2\]: expected 4 numbers \(p_1 … p_d, r .*\), got 5"),
        ("null number", r"inputs\[1\]\.mf\.b\[0\]: expected a finite number, got null"),
        ("bool number", r"inputs\[1\]\.mf\.a\[0\]: expected a finite number, got a boolean"),
        ("negative sigma", r"inputs\[0\]\.mf\.sigma: values must be > 0"),
        ("unsorted vertices", r"inputs\[2\]\.mf\.vertices: vertices must be strictly increasing"),
        ("unknown mf", r"inputs\[0\]\.mf\.kind: got the string 'trapezoid'; allowed 'gaussian'"),
        ("range mismatch", r"inputs\[2\]\.range: must equal the triangular partition"),
        ("bounds order", "output.bounds: expected"),
        ("top list", "expected a JSON object at the top level"),
    ],
)
def test_corrupted_model_files_are_refused_clearly(tmp_path: Path, how: str, message: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(_corrupt(_trained_model().to_dict(), how), encoding="utf-8")
    with pytest.raises(ModelFileError, match=message) as info:
        Anfis.load(path)
    assert str(path) in str(info.value)


def test_missing_and_binary_files_are_model_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="no such model file"):
        Anfis.load(tmp_path / "absent.json")
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ModelFileError, match="not a UTF-8 text file"):
        Anfis.load(binary)
    with pytest.raises(ModelFileError, match="cannot read"):
        Anfis.load(tmp_path)  # a folder


def test_bounded_consequents_keep_the_output_in_bounds_on_the_whole_box() -> None:
    # a steep target that an unconstrained first-order fit overshoots: a step of 0 -> 1
    rng = _rng(40)
    X = np.column_stack([rng.uniform(-1, 1, 400), rng.uniform(-5, 5, 400)])
    y = (X[:, 0] > 0.1).astype(float)
    init = Anfis.grid([(-1, 1), (-5, 5)], (4, 3), ("gaussian", "triangular"))
    free = fit_consequents(init, X, y)
    F, R = np.meshgrid(np.linspace(-1, 1, 101), np.linspace(-5, 5, 101))
    G = np.column_stack([F.ravel(), R.ravel()])
    assert free.predict(G, clip=False).max() > 1.0 + 1e-3  # the broken (unbounded) fit
    bounded = fit_consequents(init, X, y, bounds=(0.0, 1.0))
    out = bounded.predict(G, clip=False)
    assert out.min() >= -1e-12
    assert out.max() <= 1.0 + 1e-12
    # every rule's linear consequent is in bounds at its support-box corners (the guarantee)
    boxes = rule_boxes(bounded)
    for j, corners in enumerate(boxes):
        v = corners @ bounded.consequents[j, :-1] + bounded.consequents[j, -1]
        assert v.min() >= -1e-12
        assert v.max() <= 1.0 + 1e-12
    # and it still fits: far better than the best constant
    err = np.mean((bounded.predict(X) - y) ** 2)
    assert err < 0.5 * np.var(y)
    # through train(): the returned snapshot carries the bound
    model, _ = train(init, X, y, TrainConfig(epochs=3, consequent_bounds=(0.0, 1.0)))
    assert model.predict(G, clip=False).max() <= 1.0 + 1e-12


def test_pinned_consequents_meet_the_pins_and_the_bounds() -> None:
    # the step target of the test above, pinned to 0.5 on a small box around the origin:
    # the unpinned bounded fit is near 1 at x1 = 0.2 (past the step at 0.1), the pinned one
    # must be 0.5 on the whole pinned box (to the solver's tolerance) and stay in bounds
    rng = _rng(41)
    X = np.column_stack([rng.uniform(-1, 1, 400), rng.uniform(-5, 5, 400)])
    y = (X[:, 0] > 0.1).astype(float)
    init = Anfis.grid([(-1, 1), (-5, 5)], (5, 5), ("gaussian", "triangular"))
    f, r = np.meshgrid(np.linspace(-0.3, 0.3, 7), np.linspace(-1.0, 1.0, 7))
    P = np.column_stack([f.ravel(), r.ravel()])
    free = fit_consequents(init, X, y, bounds=(0.0, 1.0))
    assert abs(free.predict(np.array([[0.3, 0.0]]), clip=False)[0] - 0.5) > 0.2  # unpinned
    pinned = fit_consequents(init, X, y, bounds=(0.0, 1.0), pins=(P, np.full(len(P), 0.5)))
    np.testing.assert_allclose(pinned.predict(P, clip=False), 0.5, atol=1e-9)
    F, R = np.meshgrid(np.linspace(-1, 1, 101), np.linspace(-5, 5, 101))
    G = np.column_stack([F.ravel(), R.ravel()])
    out = pinned.predict(G, clip=False)
    assert out.min() >= -1e-12
    assert out.max() <= 1.0 + 1e-12
    # away from the pins it still fits the step: far from the constant 0.5
    far = np.abs(X[:, 0]) > 0.6
    assert np.mean((pinned.predict(X[far]) - y[far]) ** 2) < 0.5 * np.mean((0.5 - y[far]) ** 2)
    # through train(): the returned snapshot is pinned
    pins = tuple((float(a), float(b), 0.5) for a, b in P)
    model, _ = train(init, X, y, TrainConfig(epochs=2, consequent_bounds=(0.0, 1.0),
                                             consequent_pins=pins))  # fmt: skip
    np.testing.assert_allclose(model.predict(P, clip=False), 0.5, atol=1e-9)
    # pins are constraints of the bounded fit, and must be reachable inside the bounds
    with pytest.raises(ConfigError, match="bounds"):
        fit_consequents(init, X, y, pins=(P, np.full(len(P), 0.5)))
    with pytest.raises(ConfigError, match="consequent_bounds"):
        TrainConfig(consequent_pins=pins)
    with pytest.raises(ConfigError, match="not reachable"):
        fit_consequents(init, X, y, bounds=(0.0, 1.0), pins=(P, np.full(len(P), 2.0)))
