"""Jang's hybrid learning (avic.anfis.train), the parts tests/test_anfis.py leaves open: the
premise step's length and direction in both units (written out from the gradient), the
jittered start, snapshot selection, the history record, the least-squares pieces against
numpy's closed forms, and the argument checks naming their field."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from avic.anfis import Anfis, GridInit, TrainConfig, fit_consequents, premise_gradient, train
from avic.anfis.train import (
    TrainHistory,
    bounded_consequents,
    design_matrix,
    solve_consequents,
)
from avic.core.errors import ConfigError

T = importlib.import_module("avic.anfis.train")  # the module (avic.anfis.train is the function)

RANGES = [(0.0, 1.0), (0.0, 10.0)]  # spans 1 and 10: the two step units differ


def _data(n: int = 200, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 10, n)])
    y = np.sin(3.0 * X[:, 0]) + 0.1 * X[:, 1] ** 1.5
    return X, y


def _model() -> Anfis:
    return Anfis.grid(RANGES, (2, 3), "gaussian")


@pytest.mark.parametrize("units", ["absolute", "span"])
def test_one_premise_step_has_the_configured_length_along_the_gradient(units: str) -> None:
    """Δθ = −ss · g / ‖g‖ (absolute) or −ss · u ⊙ g̃ / ‖g̃‖ with g̃ = u ⊙ g (span), g the
    gradient at the first epoch's LSE snapshot; the last epoch's snapshot carries it."""
    X, y = _data()
    m0 = _model()
    ss = 0.02
    cfg = TrainConfig(epochs=2, initial_step=ss, step_increase=1.0, step_decrease=1.0,
                      step_units=units, select="last")  # fmt: skip
    out, hist = train(m0, X, y, cfg)
    g = premise_gradient(fit_consequents(m0, X, y), X, y)
    u = np.r_[[1.0] * 4, [10.0] * 6]  # gaussian: 2 centres + 2 widths (span 1), 3 + 3 (span 10)
    if units == "absolute":
        want = -ss * g / np.linalg.norm(g)
    else:
        gs = u * g
        want = -ss * u * gs / np.linalg.norm(gs)
    step = out.premise_params() - m0.premise_params()
    # rtol 1e-6: the same gradient, one path through the training loop's buffers
    np.testing.assert_allclose(step, want, rtol=1e-6, atol=1e-12)
    assert np.linalg.norm(step / (u if units == "span" else 1.0)) == pytest.approx(ss, rel=1e-9)
    assert hist.best_epoch == 1
    assert hist.step_size == (ss, ss)
    assert hist.select == "last"
    # the returned snapshot's consequents are the LSE on its own premise
    np.testing.assert_allclose(
        out.consequents, fit_consequents(out, X, y).consequents, rtol=1e-6, atol=1e-9
    )


def test_a_zero_step_trains_the_consequents_only() -> None:
    X, y = _data()
    m0 = _model()
    out, hist = train(m0, X, y, TrainConfig(epochs=3, initial_step=0.0))
    np.testing.assert_array_equal(out.premise_params(), m0.premise_params())
    assert hist.epochs == 3
    assert len(set(hist.train_rmse)) == 1  # the same LSE every epoch


def test_jitter_moves_the_start_by_its_seeded_draw() -> None:
    X, y = _data()
    m0 = _model()
    u = np.r_[[1.0] * 4, [10.0] * 6]
    out, _ = train(m0, X, y, TrainConfig(epochs=1, jitter=0.05, seed=5))
    theta = m0.premise_params() + 0.05 * u * np.random.default_rng(5).standard_normal(u.size)
    want = m0.with_premise_params(theta, project=True).premise_params()
    np.testing.assert_allclose(out.premise_params(), want, rtol=1e-12)
    other, _ = train(m0, X, y, TrainConfig(epochs=1, jitter=0.05, seed=6))
    assert not np.allclose(other.premise_params(), want)
    same, _ = train(m0, X, y, TrainConfig(epochs=1))
    np.testing.assert_array_equal(same.premise_params(), m0.premise_params())


def test_select_train_returns_the_first_lowest_training_error() -> None:
    X, y = _data()
    cfg = TrainConfig(epochs=12, initial_step=0.2, step_increase=1.0, step_decrease=1.0)
    out, hist = train(_model(), X, y, cfg)
    errs = np.asarray(hist.train_rmse)
    assert hist.best_epoch == int(np.argmin(errs))
    assert hist.best_rmse == errs.min()
    # the returned model is that snapshot: its training RMSE is the recorded one
    assert float(np.sqrt(np.mean((out.predict(X) - y) ** 2))) == pytest.approx(errs.min(), rel=1e-9)
    assert hist.stop_reason == "epochs"
    assert hist.seconds > 0.0
    assert hist.val_rmse is None


def test_history_record() -> None:
    h = TrainHistory((0.3, 0.2, 0.25), (0.5, 0.1, 0.4), (0.01, 0.011, 0.012), best_epoch=1,
                     stop_reason="epochs", seconds=1.5, select="validation")  # fmt: skip
    assert h.epochs == 3
    assert h.best_rmse == 0.1  # validation error of the chosen epoch
    assert TrainHistory((0.3, 0.2), (0.5, 0.1), (0.01, 0.01), 0, "epochs", 1.0).best_rmse == 0.3
    assert (
        TrainHistory((0.3, 0.2), None, (0.01, 0.01), 1, "epochs", 1.0, "validation").best_rmse
        == 0.2
    )
    d = h.to_dict()
    assert d == {"train_rmse": [0.3, 0.2, 0.25], "val_rmse": [0.5, 0.1, 0.4],
                 "step_size": [0.01, 0.011, 0.012], "best_epoch": 1, "stop_reason": "epochs",
                 "seconds": 1.5, "select": "validation"}  # fmt: skip
    assert TrainHistory((0.3,), None, (0.01,), 0, "error_goal", 1.0).to_dict()["val_rmse"] is None


def test_training_checks_name_their_field() -> None:
    X, y = _data(20)
    m = _model()
    cases = [
        (lambda: train(m, X, y, {"epochs": 3}), "config", "expected a TrainConfig, got dict"),
        (lambda: train("grid", X, y), "model_or_init", "expected an Anfis or a GridInit, got str"),
        (lambda: train(m, X[:0], y[:0]), "X", "need at least one sample and finite values"),
        (lambda: train(m, np.where(X > 5, np.nan, X), y), "X", "finite values"),
        (lambda: train(m, X, np.where(y > 0.5, np.inf, y)), "y", "values must be finite"),
        (lambda: train(m, X, y, y_val=y), "X_val", "give both X_val and y_val, or neither"),
        (lambda: train(m, X, y, TrainConfig(select="validation")), "select",
         "needs validation data"),
        (lambda: train(m, X, y, X_val=X[:5], y_val=y[:4]), "y_val", r"expected shape \(5,\)"),
        (lambda: GridInit().build(X[:, 0]), "X", r"expected shape \(n_samples, n_inputs\)"),
        (lambda: GridInit().build(np.column_stack([X[:, 0], np.ones(20)])), "X",
         "input 1 is constant in the data; give GridInit.ranges"),
        (lambda: solve_consequents(np.eye(3), np.ones(3), solver="qr"), "solver",
         "got 'qr'; allowed 'normal', 'lstsq'"),
        (lambda: bounded_consequents(np.eye(3), np.ones(3), np.zeros((1, 2, 2)), (1.0, 1.0)),
         "bounds", "expected lo < hi"),
    ]  # fmt: skip
    for call, field, message in cases:
        with pytest.raises(ConfigError, match=message) as e:
            call()
        assert e.value.field == field, message
    # a column vector of targets is the same as a flat one
    a, _ = train(m, X, y, TrainConfig(epochs=2))
    b, _ = train(m, X, y[:, None], TrainConfig(epochs=2))
    np.testing.assert_array_equal(a.consequents, b.consequents)


def test_grid_init_ranges_and_counts() -> None:
    X, _ = _data(30)
    given = GridInit(n_mfs=(3,), ranges=((-1.0, 2.0), (0.0, 20.0))).build(X)
    assert given.input_ranges == ((-1.0, 2.0), (0.0, 20.0))
    assert given.n_mfs == (3, 3)  # one count for every input
    fitted = GridInit(n_mfs=(2, 4), mf="bell", input_names=("a", "b"),
                      output_bounds=(0.0, 1.0)).build(X)  # fmt: skip
    assert fitted.n_mfs == (2, 4)
    assert fitted.input_ranges == ((X[:, 0].min(), X[:, 0].max()), (X[:, 1].min(), X[:, 1].max()))
    assert fitted.input_names == ("a", "b")
    assert fitted.output_bounds == (0.0, 1.0)


def test_design_matrix_layout_and_reused_buffer() -> None:
    wbar = np.array([[0.25, 0.75], [1.0, 0.0]])
    X = np.array([[2.0], [-3.0]])
    want = np.array([[0.5, 0.25, 1.5, 0.75], [-3.0, 1.0, 0.0, 0.0]])  # w̄_j · [x, 1]
    np.testing.assert_array_equal(design_matrix(wbar, X), want)
    buf = np.full((2, 4), np.nan)
    out = design_matrix(wbar, X, out=buf)
    assert out is buf
    np.testing.assert_array_equal(buf, want)


def _closed_form(A: np.ndarray, y: np.ndarray, ridge: float) -> np.ndarray:
    return np.linalg.solve(A.T @ A + ridge * np.eye(A.shape[1]), A.T @ y)


@pytest.mark.parametrize("solver", ["normal", "lstsq"])
def test_least_squares_against_the_closed_form(solver: str) -> None:
    rng = np.random.default_rng(3)
    A, y = rng.normal(size=(50, 6)), rng.normal(size=50)
    for ridge in (0.0, 0.7):
        # rtol 1e-9: normal equations or QR against numpy's solve of the same system
        np.testing.assert_allclose(solve_consequents(A, y, ridge, solver),
                                   _closed_form(A, y, ridge), rtol=1e-9)  # fmt: skip


def test_normal_equations_fall_back_when_singular_or_ill_conditioned() -> None:
    rng = np.random.default_rng(4)
    A, y = rng.normal(size=(40, 4)), rng.normal(size=40)
    zero = A.copy()
    zero[:, 2] = 0.0  # a rule no sample fires
    theta = solve_consequents(zero, y)
    assert np.all(np.isfinite(theta))
    ref = np.linalg.lstsq(zero, y, rcond=None)[0]
    np.testing.assert_allclose(zero @ theta, zero @ ref, atol=1e-10)  # the least-squares fit
    assert T._solve_normal(zero, y, 0.0) is None
    near = A.copy()
    near[:, 3] = near[:, 0] + 1e-9 * rng.normal(size=40)  # condition ~1e18: pivot < 1e-6
    assert T._solve_normal(near, y, 0.0) is None
    np.testing.assert_allclose(near @ solve_consequents(near, y),
                               near @ np.linalg.lstsq(near, y, rcond=None)[0], atol=1e-8)  # fmt: skip
    # with a ridge the zero column is regular again: the closed form
    np.testing.assert_allclose(T._solve_normal(zero, y, 0.5), _closed_form(zero, y, 0.5), rtol=1e-9)


def test_blas_threads_zero_leaves_the_process_setting_alone(monkeypatch) -> None:
    def refuse(**kw):
        raise AssertionError("threadpool_limits called")

    monkeypatch.setattr(T, "threadpool_limits", refuse)
    X, y = _data(30)
    train(_model(), X, y, TrainConfig(epochs=1, blas_threads=0))
    with pytest.raises(AssertionError, match="threadpool_limits"):
        train(_model(), X, y, TrainConfig(epochs=1))
