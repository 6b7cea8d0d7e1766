"""What a force controller is to the loops: the :class:`ForceController` protocol.

Any object with these members runs on both levels (the 1-D model and the arm), from Python
(``simulate(config, controller)``, ``simulate_arm(scn, controller)``, ``runner.run(scn,
controller=...)``) or, once its config is registered (:mod:`avic.controllers.registry`),
from a scenario file and the CLI. No base class is needed (structural typing).

The loop calls, at its own period ``dt``:

* ``reset(e0)`` once before the run, with the tool ``e0`` [m] from the estimated surface
  along the normal into it (negative: above the surface);
* ``step(f_d, f_e) -> ê`` every ``dt``: desired force ``f_d`` [N], measured normal force
  ``f_e`` [N] (positive: pressing); ê [m] is the commanded position relative to the
  estimated surface along the normal into it, held for the next ``dt``.

After each step the loop records the attributes named in ``RECORD_FIELDS`` (floats) in the
trace's ``controller`` columns; a field ``fd_smooth`` (the smoothed desired force) also
fills the trace's ``fd_smooth``.

Optionally a controller offers ``oned_loop()`` (:class:`FusedOneD`): a function that runs
the whole 1-D model loop itself (the fast path of :func:`avic.envs.oned.simulate`), with
the same arithmetic as calling ``step``; the 1-D model never reads a controller's
internals.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


@runtime_checkable
class ForceController(Protocol):
    """A stateful force controller: ``reset(e0)``, then ``step(f_d, f_e) -> ê`` every ``dt``."""

    RECORD_FIELDS: ClassVar[tuple[str, ...]]
    """Names of float attributes recorded after every step (may be empty)."""

    @property
    def dt(self) -> float:
        """The period [s] at which ``step`` must be called (checked against the loop's)."""
        ...

    def reset(self, e0: float = 0.0) -> None:
        """Start a run with the tool ``e0`` [m] from the estimated surface (negative: above)."""
        ...

    def step(self, f_d: float, f_e: float) -> float:
        """One period: desired and measured normal force [N] -> ê [m]."""
        ...


@dataclass(frozen=True, eq=False)
class OneDPlan:
    """The 1-D model's run, as a controller's fused loop needs it (see :class:`FusedOneD`).

    Per step i (``0 <= i < n``): the tool at x [m] meets the spring surface x_e[i] of
    stiffness k_e[i] [N/m]: f_e = k_e[i] max(0, x − x_e[i]) [N]; the controller turns
    (f_d[i], f_e) into ê; the servo moves x += a_lag (x_ref[i + 1] + ê − x). Every
    ``every``-th step (i = 0, every, 2 every, ...) row j of the outputs gets f_e, x
    (before the move), ê and the ``RECORD_FIELDS`` after the step; the run stops with the
    reason ``"diverged at t = {t[i]:.4f} s (x = {x!r} m)"`` when x leaves (−10, 10) m
    (or is NaN) after a move.
    """

    n: int
    every: int
    x0: float  # [m] the tool's start position
    x_e: list[float]  # (n + 1,) [m] surface position
    x_ref: list[float]  # (n + 1,) [m] the controller's estimate of it
    k_e: list[float]  # (n + 1,) [N/m]
    f_d: list[float]  # (n + 1,) [N]
    a_lag: float  # fraction of the command error the servo closes per step
    t: NDArray[np.float64]  # (n + 1,) [s]
    fields: tuple[str, ...]  # the controller's RECORD_FIELDS
    f_rec: NDArray[np.float64]  # (m,) outputs: f_e [N]
    x_rec: NDArray[np.float64]  # (m,) x [m]
    e_rec: NDArray[np.float64]  # (m,) ê [m]
    ctl_rec: NDArray[np.float64]  # (m, len(fields))


OneDLoop = Callable[[OneDPlan], tuple[int, str]]
"""Runs a :class:`OneDPlan`; returns (rows recorded, stop reason or "")."""


@runtime_checkable
class FusedOneD(Protocol):
    """A controller that can run the 1-D model's loop itself (faster than ``step`` calls)."""

    def oned_loop(self) -> OneDLoop | None:
        """The fused loop for this controller's current law, or ``None`` to be stepped."""
        ...
