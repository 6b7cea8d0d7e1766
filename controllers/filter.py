"""The position-based impedance filter m ê̈ + b ê̇ + k ê = u, discretised exactly.

Choice (docs/equations.md section 8 hint): **exact zero-order-hold** discretisation. Over one
loop period dt the input u [N] is held, and the state (ê [m], ê̇ [m/s]) is advanced by the
matrix exponential of the continuous system, computed once per configuration with scipy.
The update is exact for any dt, so it is stable for every positive m, b, k and every dt
(the discrete poles are exp(s dt) of stable continuous poles). Sub-stepping an explicit
scheme would cost a loop over substeps on every tick and still only approximate it.

The adaptive parts of the paper's law (Δb ê̇ + Δk ê) do not enter the filter matrix: by
the paper's own expansion (Eq. 6) they are the compensation force b Γ_b + k Γ_k, which is
held with the input. So the filter stays linear time-invariant and its matrices are
computed once.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg


def zoh_matrices(m: float, b: float, k: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of m ê̈ + b ê̇ + k ê = u (cached: a batch builds many
    controllers of a few configurations, and scipy's expm costs milliseconds here).

    Args:
        m: mass [kg] (> 0); b: damping [N s/m] (>= 0); k: stiffness [N/m] (>= 0);
        dt: hold period [s] (> 0).

    Returns:
        (Ad, Bd): Ad (2, 2) and Bd (2,) with x[n+1] = Ad x[n] + Bd u[n], x = (ê, ê̇).
    """
    Ad, Bd = _zoh(float(m), float(b), float(k), float(dt))
    return np.array(Ad), np.array(Bd)


@functools.lru_cache(maxsize=256)
def _zoh(
    m: float, b: float, k: float, dt: float
) -> tuple[tuple[tuple[float, ...], ...], tuple[float, ...]]:
    A = np.array([[0.0, 1.0], [-k / m, -b / m]])  # (2, 2)
    B = np.array([0.0, 1.0 / m])  # (2,)
    M = np.zeros((3, 3))
    M[:2, :2] = A
    M[:2, 2] = B
    E = scipy.linalg.expm(M * dt)  # (3, 3)
    return tuple(map(tuple, E[:2, :2].tolist())), tuple(E[:2, 2].tolist())


@functools.lru_cache(maxsize=256)
def _zoh_floats(m: float, b: float, k: float, dt: float) -> tuple[float, ...]:
    """``(a11, a12, a21, a22, b1, b2)`` of :func:`zoh_matrices`, once per (m, b, k, dt):
    ``expm`` costs about a millisecond, and every run builds its filter again."""
    Ad, Bd = zoh_matrices(m, b, k, dt)
    return (float(Ad[0, 0]), float(Ad[0, 1]), float(Ad[1, 0]), float(Ad[1, 1]), float(Bd[0]),
            float(Bd[1]))  # fmt: skip


class ImpedanceFilter:
    """State (ê, ê̇) of the impedance filter, advanced with precomputed ZOH matrices.

    Plain floats on purpose: this runs once per control tick, where numpy's per-call
    overhead on 2-vectors costs more than the arithmetic.
    """

    __slots__ = ("a11", "a12", "a21", "a22", "b1", "b2", "e", "e_dot")

    def __init__(self, m: float, b: float, k: float, dt: float) -> None:
        (self.a11, self.a12, self.a21, self.a22, self.b1, self.b2) = _zoh_floats(
            float(m), float(b), float(k), float(dt)
        )
        self.e = 0.0
        self.e_dot = 0.0

    def reset(self, e: float = 0.0, e_dot: float = 0.0) -> None:
        """Set the state: position correction ê [m] and its rate [m/s]."""
        self.e, self.e_dot = e, e_dot

    def step(self, u: float) -> float:
        """Hold ``u`` [N] for one period; return the new ê [m]."""
        e, v = self.e, self.e_dot
        self.e = self.a11 * e + self.a12 * v + self.b1 * u
        self.e_dot = self.a21 * e + self.a22 * v + self.b2 * u
        return self.e
