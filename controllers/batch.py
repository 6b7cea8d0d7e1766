"""N controllers stepped as one: the batch side of the one implementation of each law.

The lockstep engine (:mod:`avic.envs.arm.lockstep`) steps N runs together and calls its
controllers once per tick with (N,) arrays. :func:`stack` turns N built controllers (one
per run, as the single-run loop would use them) into groups, each a
:class:`BatchController` over some of the rows:

* controllers whose class offers ``batch_of(controllers) -> BatchController | None``
  (ours: :class:`avic.controllers.impedance.ImpedanceController`, whose batch is
  :class:`avic.controllers.impedance.ImpedanceBatch`) and agree on
  ``batch_key()`` are stepped by that class's batch, whose arithmetic is the scalar law's
  own code run on (N,) arrays (:mod:`avic.controllers.arith`);
* every other controller (a plug-in without batch support, a subclass that overrides
  ``step``) is stepped on its own, row by row (:class:`PerRun`): same result, no speed-up.

A :class:`BatchController` has ``rows`` (indices into the engine's N), ``RECORD_FIELDS``,
``reset(e0)``, ``step(f_d, f_e) -> ê`` on arrays of its rows, and ``record(out=None) ->
(len(rows), len(RECORD_FIELDS))``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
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

    def record(self, out: Rows | None = None) -> Rows:
        """The ``RECORD_FIELDS`` after the last step, (n, len(RECORD_FIELDS)) (written into
        ``out`` if given, and returned)."""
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

    def record(self, out: Rows | None = None) -> Rows:
        names = self.RECORD_FIELDS
        a = np.array([[float(getattr(c, k)) for k in names] for c in self.controllers],
                     dtype=float).reshape(len(self.controllers), len(names))  # fmt: skip
        if out is None:
            return a
        out[:] = a
        return out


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
