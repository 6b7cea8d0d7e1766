"""Sources of the update rate sigma: a constant now, the ANFIS in :mod:`avic.controllers.anfis_rate`.

A rate source is any object with ``reset()`` and ``__call__(delta_f, delta_r) -> sigma``,
called once per adaptation period T with the force error Δf [N] and its rate Δr [N/s].
"""

from __future__ import annotations

from typing import Protocol


class RateSource(Protocol):
    """Update-rate source sigma(Δf, Δr) [-]."""

    def reset(self) -> None:
        """Forget any internal state."""

    def __call__(self, delta_f: float, delta_r: float) -> float:
        """Update rate for force error ``delta_f`` [N] and its rate ``delta_r`` [N/s]."""
        ...


class ConstantRate:
    """sigma(Δf, Δr) = sigma, the fixed-rate variant (Table 1: 0.01)."""

    __slots__ = ("sigma",)

    def __init__(self, sigma: float) -> None:
        self.sigma = float(sigma)

    def reset(self) -> None:
        """Stateless."""

    def __call__(self, delta_f: float, delta_r: float) -> float:
        return self.sigma
