"""What a simulation loop tells an observer (a live viewer, a recorder) while it runs.

The loops (:mod:`avic.envs.oned`, the arm) import this module only; it imports nothing heavy
(no rerun, no MuJoCo), so a run without a viewer costs nothing. An observer is any object
with the three methods of :class:`RunObserver` (duck typing; no base class needed). The
loop calls them with plain data:

* :meth:`RunObserver.start` once, before the first step, with a :class:`RunInfo`;
* :meth:`RunObserver.update` every ~0.1 s of simulated time with the trace being filled
  (arrays preallocated to the full run length) and the half-open row range ``[i0, i1)``
  of new rows; only rows ``< i1`` are valid, later ones are garbage (zeros or NaN). Chunks
  are contiguous and in order: the next call's ``i0`` is this call's ``i1``;
* :meth:`RunObserver.finish` once, with the final trace (possibly shorter than the
  preallocated one if the run stopped early; ``trace.stop_reason`` then says why).

An observer must not modify the trace.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, Protocol, runtime_checkable

if TYPE_CHECKING:
    from avic.core.trace import Trace

Level = Literal["1d", "arm"]
LEVELS: tuple[str, ...] = ("1d", "arm")


@dataclass(frozen=True)
class RunInfo:
    """What an observer learns about a run before it starts.

    Attributes:
        name: a short name of the run (scenario and controller), shown by viewers.
        level: ``"1d"`` (the 1-D contact model) or ``"arm"`` (the MuJoCo Panda).
        model: the compiled ``mujoco.MjModel`` of the arm scene, or ``None`` for a 1-D run.
            Observers must treat it as read-only (use their own ``MjData``).
        scenario: the run's scenario as plain data (JSON-like dicts, lists, numbers, strings).
        dt_record: time between two trace rows [s].
    """

    name: str
    level: Level
    model: Any
    scenario: Mapping[str, Any]
    dt_record: float

    def __post_init__(self) -> None:
        if self.level not in LEVELS:
            raise ValueError(f"RunInfo.level must be one of {LEVELS}, got {self.level!r}")
        if not self.dt_record > 0.0:
            raise ValueError(f"RunInfo.dt_record must be > 0 s, got {self.dt_record!r}")
        if self.level == "arm" and self.model is None:
            raise ValueError("RunInfo.model is required for an arm run")


@runtime_checkable
class RunObserver(Protocol):
    """Watches a run; see the module docstring for the calling protocol."""

    def start(self, info: RunInfo) -> None:
        """Called once, before the loop."""
        ...

    def update(self, trace: Trace, i0: int, i1: int) -> None:
        """Rows ``[i0, i1)`` of ``trace`` are new and valid (rows ``>= i1`` are not)."""
        ...

    def finish(self, trace: Trace) -> None:
        """Called once, with the final (possibly truncated) trace."""
        ...
