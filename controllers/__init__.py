"""Force controllers. Nothing here imports a simulator.

A controller is built from a frozen config and driven by ``step(f_d, f_e) -> ê``::

    from avic.controllers import PIDPAVICConfig, build
    ctl = build(PIDPAVICConfig(sigma=0.01))
    ctl.reset(e0=-0.01)
    e_hat = ctl.step(20.0, 0.0)

What the loops need of a controller is :class:`ForceController`
(:mod:`avic.controllers.base`); the kinds a scenario can name, ours and other packages',
are in :mod:`avic.controllers.registry` (``CONFIG_KINDS`` is a live view of it).
"""

from __future__ import annotations

from avic.controllers import registry
from avic.controllers.anfis_rate import AnfisRate, PIDPANFISAVICConfig
from avic.controllers.base import ForceController, FusedOneD, OneDPlan
from avic.controllers.filter import ImpedanceFilter, zoh_matrices
from avic.controllers.impedance import (
    AICConfig,
    AVICConfig,
    ImpedanceConfig,
    ImpedanceController,
    PIDPAVICConfig,
)
from avic.controllers.ntd import NTD, NTDConfig, fhan, fsg
from avic.controllers.rate import ConstantRate, RateSource
from avic.controllers.registry import ControllerConfig, ControllerSpec, build, check_period
from avic.controllers.stability import SigmaBounds, sigma_bounds

for _cls in (ImpedanceConfig, AICConfig, AVICConfig, PIDPAVICConfig, PIDPANFISAVICConfig):
    registry.register(ControllerSpec(kind=_cls.KIND, config=_cls, factory=ImpedanceController))

CONFIG_KINDS = registry.ConfigKinds()
"""Every controller kind -> its config class (ours and the plug-ins'), a live view."""

__all__ = [
    "CONFIG_KINDS",
    "NTD",
    "AICConfig",
    "AVICConfig",
    "AnfisRate",
    "ConstantRate",
    "ControllerConfig",
    "ControllerSpec",
    "ForceController",
    "FusedOneD",
    "ImpedanceConfig",
    "ImpedanceController",
    "ImpedanceFilter",
    "NTDConfig",
    "OneDPlan",
    "PIDPANFISAVICConfig",
    "PIDPAVICConfig",
    "RateSource",
    "SigmaBounds",
    "build",
    "check_period",
    "fhan",
    "fsg",
    "sigma_bounds",
    "zoh_matrices",
]
