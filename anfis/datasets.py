"""Benchmark data sets for the ANFIS library, generated here (nothing is downloaded).

:func:`mackey_glass` integrates the Mackey–Glass delay differential equation

    dx/dt = a x(t − τ) / (1 + x(t − τ)^n) − b x(t),     a = 0.2, b = 0.1, n = 10, τ = 17,

from x(0) = 1.2 with x(t) = 0 for t < 0, the set-up of Jang (1993), section V-D (his data
came from a fourth-order Runge–Kutta integration with step 0.1). :func:`mackey_glass_task`
builds Jang's prediction task from it: inputs (x(t − 18), x(t − 12), x(t − 6), x(t)), output
x(t + 6), for t = 118 … 1117; the first 500 pairs train, the last 500 check. Jang's ANFIS
(2 generalised-bell MFs per input, 16 rules, 500 epochs) reaches a check NDEI of 0.007;
NDEI = RMSE / std(target).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from avic.anfis.mf import FloatArray


def mackey_glass(
    t_end: float = 1200.0,
    *,
    dt: float = 0.1,
    tau: float = 17.0,
    a: float = 0.2,
    b: float = 0.1,
    n: float = 10.0,
    x0: float = 1.2,
) -> tuple[FloatArray, FloatArray]:
    """Samples (t, x) of the Mackey–Glass series on t = 0, dt, …, ≤ t_end.

    Classical RK4 with step ``dt``; τ must be a multiple of dt so that the delayed value at
    the step points is a stored sample, and the half-step delayed value is the mean of its
    two neighbours (second-order interpolation error, below RK4's own for dt = 0.1).
    """
    lag = round(tau / dt)
    if abs(lag * dt - tau) > 1e-9 * tau or lag < 3:
        raise ValueError(f"tau = {tau} must be a multiple (>= 3) of dt = {dt}")
    steps = round(t_end / dt)
    x: FloatArray = np.zeros(steps + 1)  # (steps + 1,)
    x[0] = x0

    def f(xt: float, xd: float) -> float:
        return a * xd / (1.0 + xd**n) - b * xt

    def delayed(i: int) -> float:  # x(t_i − τ); zero before t = 0
        j = i - lag
        return float(x[j]) if j >= 0 else 0.0

    for i in range(steps):
        j = i - lag
        d0 = delayed(i)
        d1 = delayed(i + 1) if j + 1 > 0 else 0.0  # left limit: the jump at t = 0 comes later
        if j < 0:
            dh = 0.0  # t_i + dt/2 − τ < 0: the history
        elif j >= 1 and j + 2 <= i:
            dh = float(9.0 * (x[j] + x[j + 1]) - x[j - 1] - x[j + 2]) / 16.0
        else:
            dh = 0.5 * (d0 + d1)
        xi = float(x[i])
        k1 = f(xi, d0)
        k2 = f(xi + 0.5 * dt * k1, dh)
        k3 = f(xi + 0.5 * dt * k2, dh)
        k4 = f(xi + dt * k3, d1)
        x[i + 1] = xi + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    t: FloatArray = np.arange(steps + 1, dtype=float) * dt  # (steps + 1,)
    return t, x


@dataclass(frozen=True)
class PredictionTask:
    """A train/check split of a time-series prediction task."""

    X_train: FloatArray  # (n_train, d)
    y_train: FloatArray  # (n_train,)
    X_check: FloatArray  # (n_check, d)
    y_check: FloatArray  # (n_check,)


def mackey_glass_task(n_train: int = 500, n_check: int = 500) -> PredictionTask:
    """Jang's Mackey–Glass task: (x(t−18), x(t−12), x(t−6), x(t)) → x(t+6), t = 118 … 1117."""
    dt = 0.1
    t_last = 118 + n_train + n_check - 1
    _, x = mackey_glass(t_last + 6.0, dt=dt)
    at = lambda s: x[np.round(np.asarray(s) / dt).astype(int)]  # noqa: E731
    t = np.arange(118, t_last + 1, dtype=float)
    X = np.column_stack([at(t - 18), at(t - 12), at(t - 6), at(t)])  # (n, 4)
    y = at(t + 6)
    return PredictionTask(X[:n_train], y[:n_train], X[n_train:], y[n_train:])


def ndei(y_hat: FloatArray, y: FloatArray) -> float:
    """Non-dimensional error index: RMSE / standard deviation of the target."""
    return float(np.sqrt(np.mean((y_hat - y) ** 2)) / np.std(y))
