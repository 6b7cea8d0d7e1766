"""Two arithmetic backends for one control law: plain floats (one run) and numpy rows (N runs).

A control law in :mod:`avic.controllers` is written once, as a function of the controller's
state whose values are either Python floats (a batch of one: the single-run loops) or
numpy arrays of shape (N,) (a batch of many: :mod:`avic.controllers.batch`, the lockstep
engine). ``+ - * /``, comparisons, ``abs`` and ``|``/``&`` on booleans mean the same on
both; the few operations that do not (a branch, a clamp, a square root, a sign) go
through an ``Ops`` object: :data:`SCALAR` or :data:`ROWS`.

The scalar backend is the law's original arithmetic, operation for operation (``a if c
else b``, ``max(lo, min(hi, x))``, :func:`math.sqrt`), so a scalar controller's results
are those it had before the law was shared; the rows backend does the same IEEE
operations element-wise (``np.where``, ``np.clip``, ``np.sqrt``), so row i of a batch equals
the scalar run of row i to the last bit wherever no other operation order is involved.
"""

from __future__ import annotations

import math
from typing import Any, TypeAlias

import numpy as np


def _sign(x: float) -> float:
    return (x > 0.0) - (x < 0.0)


class ScalarOps:
    """Plain-float operations (the single-run hot path: no numpy call)."""

    __slots__ = ()

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        """``a`` where ``cond`` else ``b``."""
        return a if cond else b

    @staticmethod
    def clip(x: Any, lo: Any, hi: Any) -> Any:
        """``x`` clamped to [lo, hi]."""
        return max(lo, min(hi, x))

    any = bool  # true if x (any row of it) is non-zero / true
    sqrt = staticmethod(math.sqrt)
    sign = staticmethod(_sign)


def _any_rows(x: Any) -> bool:
    # the number of true rows (np.any's dispatch costs 4x the count; the C function without
    # np.count_nonzero's Python wrapper where numpy has it)
    return bool(_count_nonzero(x))


_count_nonzero = getattr(getattr(np, "_core", None), "_multiarray_umath", np).count_nonzero


_clip_ufunc = (getattr(np, "_core", None) or np.core).umath.clip  # np.clip without its wrapper


class RowOps:
    """Element-wise operations on (N,) arrays (one row per run); the calls are numpy's
    ufuncs where its wrapper functions cost several times the operation on small rows."""

    __slots__ = ()

    where = staticmethod(getattr(np.where, "_implementation", np.where))  # (no dispatch)
    clip = staticmethod(_clip_ufunc)  # min(max(x, lo), hi), as np.clip
    sqrt = staticmethod(np.sqrt)
    sign = staticmethod(np.sign)
    any = staticmethod(_any_rows)


Ops: TypeAlias = Any  # ScalarOps or RowOps (numpy's signatures do not unify with the floats')
SCALAR = ScalarOps()
"""The plain-float backend (a batch of one)."""
ROWS = RowOps()
"""The numpy backend over (N,) rows (a batch of many)."""
