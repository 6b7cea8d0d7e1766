"""An integral force controller, as a plug-in of avic-sim (``docs/python-api.md``).

The commanded position moves at a speed proportional to the force error,

    dê/dt = clip(k_f Δf, −v_max, v_max),    Δf = f_d − f_e [N],

so ê integrates the force error: against a spring k_e [N/m] the force settles with the
time constant 1 / (k_e k_f) and no steady-state error at constant f_d. ``v_max`` [m/s]
caps the approach speed before contact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from avic.controllers.registry import ControllerConfig, ControllerSpec
from avic.core.config import param


@dataclass(frozen=True, kw_only=True)
class IntegralForceConfig(ControllerConfig):
    """Integral force control: dê/dt = k_f Δf, capped at v_max (an example plug-in)."""

    KIND: ClassVar[str] = "integral_force"

    k_f: float = param(0.002, lo=0.0, lo_open=True, hi=1.0, unit="m/(N s)", doc="gain k_f")
    v_max: float = param(0.02, lo=0.0, lo_open=True, hi=10.0, unit="m/s", doc="speed cap")
    dt: float = param(5e-5, lo=1e-7, hi=1.0, unit="s", doc="loop period (set by the level)")


class IntegralForceController:
    """The controller object: ``reset(e0)``, ``step(f_d, f_e) -> ê`` every ``dt``."""

    RECORD_FIELDS: ClassVar[tuple[str, ...]] = ("delta_f", "velocity")

    def __init__(self, config: IntegralForceConfig) -> None:
        self.config = config
        self.reset()

    @property
    def dt(self) -> float:
        """The period [s] the loop must step this controller at."""
        return self.config.dt

    def reset(self, e0: float = 0.0) -> None:
        """Start with the tool ``e0`` [m] from the estimated surface (negative: above)."""
        self.e = e0
        self.delta_f = 0.0
        self.velocity = 0.0

    def step(self, f_d: float, f_e: float) -> float:
        """Desired and measured normal force [N] -> ê [m]."""
        c = self.config
        self.delta_f = f_d - f_e
        self.velocity = max(-c.v_max, min(c.v_max, c.k_f * self.delta_f))
        self.e += self.velocity * c.dt
        return self.e


SPEC = ControllerSpec(
    kind=IntegralForceConfig.KIND,
    config=IntegralForceConfig,
    factory=IntegralForceController,
)
