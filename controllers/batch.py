"""N controllers stepped as one: the batch side of the one implementation of each law.

The lockstep engine (:mod:`avic.envs.arm.lockstep`) steps N runs together and calls its
controllers once per tick with (N,) arrays. :func:`stack` turns N built controllers (one
per run, as the single-run loop would use them) into groups, each a
:class:`BatchController` over some of the rows:

* controllers whose class offers ``batch_of(controllers) -> BatchController | None``
  (ours: :class:`avic.controllers.impedance.ImpedanceController`) and agree on
  ``batch_key()`` are stepped by that class's batch, whose arithmetic is the scalar law's
  own code run on (N,) arrays (:mod:`avic.controllers.arith`);
* every other controller (a plug-in without batch support, a subclass that overrides
  ``step``) is stepped on its own, row by row (:class:`PerRun`): same result, no speed-up.

A :class:`BatchController` has ``rows`` (indices into the engine's N), ``RECORD_FIELDS``,
``reset(e0)``, ``step(f_d, f_e) -> ê`` on arrays of its rows, and ``record() -> (len(rows),
len(RECORD_FIELDS))``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from avic.controllers.arith import ROWS
from avic.controllers.ntd import NTD, NTDConfig
from numpy.typing import NDArray

Rows = NDArray[np.float64]


@runtime_checkable
class BatchController(Protocol):
    """Several runs' controllers stepped as one on (n,) arrays (n = ``len(rows)``)."""

    rows: NDArray[np.intp]
    RECORD_FIELDS: tuple[str, ...]

    def reset(self, e0: Rows) -> None:
        """Start the runs, tool ``e0`` [m] (n,) from the estimated surface."""
        ...

    def step(self, f_d: Rows, f_e: Rows) -> Rows:
        """One period: desired and measured normal forces [N] (n,) -> ê [m] (n,)."""
        ...

    def record(self) -> Rows:
        """The ``RECORD_FIELDS`` after the last step, (n, len(RECORD_FIELDS))."""
        ...


class PerRun:
    """Controllers without batch support, stepped one by one (the fallback)."""

    def __init__(self, controllers: Sequence[Any], rows: Sequence[int]) -> None:
        self.controllers = list(controllers)
        self.rows = np.asarray(rows, dtype=np.intp)
        fields = {tuple(getattr(c, "RECORD_FIELDS", ())) for c in self.controllers}
        # rows of one trace layout only: stack() groups by RECORD_FIELDS
        self.RECORD_FIELDS: tuple[str, ...] = fields.pop() if len(fields) == 1 else ()
        self._steps = [c.step for c in self.controllers]

    def reset(self, e0: Rows) -> None:
        for c, e in zip(self.controllers, np.asarray(e0, dtype=float).tolist(), strict=True):
            c.reset(e0=e)

    def step(self, f_d: Rows, f_e: Rows) -> Rows:
        return np.array([s(a, b) for s, a, b in zip(self._steps, f_d.tolist(), f_e.tolist(),
                                                   strict=True)])  # fmt: skip

    def record(self) -> Rows:
        names = self.RECORD_FIELDS
        return np.array([[float(getattr(c, k)) for k in names] for c in self.controllers],
                        dtype=float).reshape(len(self.controllers), len(names))  # fmt: skip


def stack(controllers: Sequence[Any]) -> list[BatchController]:
    """Group N controllers into batches (see the module docstring); every row is in
    exactly one group, and a group's rows keep their order."""
    groups: dict[Any, list[int]] = {}
    for i, c in enumerate(controllers):
        batch_of = getattr(type(c), "batch_of", None)
        key_of = getattr(c, "batch_key", None)
        key: tuple[Any, Any] | None = None
        if batch_of is not None and key_of is not None:
            key = (type(c), key_of())
        if key is None or key[1] is None:
            key = ("per-run", tuple(getattr(c, "RECORD_FIELDS", ())))
        groups.setdefault(key, []).append(i)
    out: list[BatchController] = []
    for key, rows in groups.items():
        members = [controllers[i] for i in rows]
        batch = None
        if key[0] != "per-run":
            batch = key[0].batch_of(members, rows)
        out.append(batch if batch is not None else PerRun(members, rows))
    return out


class _FilterRows:
    """The impedance filter's ZOH coefficients and state, one row per run."""

    def __init__(self, filters: Sequence[Any]) -> None:
        for name in ("a11", "a12", "a21", "a22", "b1", "b2"):
            setattr(self, name, np.array([getattr(f, name) for f in filters], dtype=float))
        self.e: Any = np.zeros(len(filters))
        self.e_dot: Any = np.zeros(len(filters))


class ImpedanceBatch:
    """N :class:`~avic.controllers.impedance.ImpedanceController` s on (N,) rows.

    The state attributes have the controller's names and hold (N,) arrays; ``step`` is
    :func:`avic.controllers.impedance.impedance_step` with the rows backend, the same code
    the scalar controller runs. The rows share the adaptation period (T / dt steps: the
    batch key); gains, adapted terms, NTD on/off, speed cap and derivative filter may
    differ per row. σ comes from each run's own rate source (one call per row every T).
    """

    RECORD_FIELDS: ClassVar[tuple[str, ...]] = (
        "fd_smooth", "fd_dot", "delta_f", "sigma", "gamma_b", "gamma_k",
        "delta_b", "delta_k", "integral", "u",
    )  # fmt: skip
    # the state (reset_state), (N,) rows (a float 0.0 where a first step broadcasts)
    fd_smooth: Any
    fd_dot: Any
    delta_f: Any
    delta_r: Any
    sigma: Any
    gamma_b: Any
    gamma_k: Any
    compensation: Any
    integral: Any
    u: Any

    def __init__(self, controllers: Sequence[Any], rows: Sequence[int]) -> None:
        self.controllers = ctl = list(controllers)
        self.rows = np.asarray(rows, dtype=np.intp)
        ns = {c._n for c in ctl}
        if len(ns) != 1:
            raise ValueError("the rows of an ImpedanceBatch share T / dt")
        self._n = ns.pop()

        def arr(name: str) -> NDArray[np.float64]:
            return np.array([float(getattr(c, name)) for c in ctl], dtype=float)

        self._dt, self._inv_dt, self._T = arr("_dt"), arr("_inv_dt"), arr("_T")
        self._alpha, self._kp, self._ki, self._kd = (
            arr("_alpha"),
            arr("_kp"),
            arr("_ki"),
            arr("_kd"),
        )
        self._vmax = arr("_vmax")
        self._vmax_on = bool(np.any(self._vmax > 0.0))
        self._g_b, self._g_k, self._b, self._k = arr("_g_b"), arr("_g_k"), arr("_b"), arr("_k")
        self._filter = _FilterRows([c._filter for c in ctl])
        on = np.array([c._ntd is not None for c in ctl])
        default = NTDConfig()
        r = np.array([c._ntd.r if c._ntd is not None else default.r for c in ctl], dtype=float)
        h = np.array([c._ntd.h if c._ntd is not None else default.h for c in ctl], dtype=float)
        self._ntd = NTD(r, h, self._T, ROWS) if on.any() else None
        self._ntd_on: Any = True if on.all() else on
        self._rates = [c.rate for c in ctl]
        const = [getattr(rt, "sigma", None) if type(rt).__name__ == "ConstantRate" else None
                 for rt in self._rates]  # fmt: skip
        self._sigma_const = (
            np.array(const, dtype=float) if all(s is not None for s in const) else None
        )
        self.reset(np.zeros(len(ctl)))

    def reset(self, e0: Rows) -> None:
        from avic.controllers.impedance import reset_state

        n = len(self.controllers)
        self._filter.e = np.array(e0, dtype=float).reshape(n)
        self._filter.e_dot = np.zeros(n)
        if self._ntd is not None:
            self._ntd.reset(np.zeros(n), np.zeros(n))
        for rt in self._rates:
            rt.reset()
        reset_state(self, np.zeros(n), np.zeros(n, dtype=bool))

    def _rate_step(self, df: Rows, dr: Any) -> Rows:
        if self._sigma_const is not None:
            return self._sigma_const.copy()
        dr_rows = np.broadcast_to(dr, df.shape).tolist()
        return np.array([rt(a, b) for rt, a, b in zip(self._rates, df.tolist(), dr_rows,
                                                      strict=True)])  # fmt: skip

    def step(self, f_d: Rows, f_e: Rows) -> Rows:
        from avic.controllers.impedance import impedance_step

        return impedance_step(self, f_d, f_e, ROWS)

    @property
    def delta_b(self) -> Rows:
        from avic.controllers.impedance import LAMBDA

        return self._b * self.gamma_b / (self._filter.e_dot + LAMBDA)

    @property
    def delta_k(self) -> Rows:
        from avic.controllers.impedance import LAMBDA

        return self._k * self.gamma_k / (self._filter.e + LAMBDA)

    def record(self) -> Rows:
        n = len(self.controllers)
        out = np.empty((n, len(self.RECORD_FIELDS)))
        for j, name in enumerate(self.RECORD_FIELDS):
            out[:, j] = getattr(self, name)  # a float (the first steps) broadcasts
        return out
