"""Force controllers. Nothing here imports a simulator.

A controller is built from a frozen config and driven by ``step(f_d, f_e) -> ê``::

    from avic.controllers import PIDPAVICConfig, build
    ctl = build(PIDPAVICConfig(sigma=0.01))
    ctl.reset(e0=-0.01)
    e_hat = ctl.step(20.0, 0.0)
"""

from __future__ import annotations

from avic.controllers.anfis_rate import AnfisRate, PIDPANFISAVICConfig
from avic.controllers.filter import ImpedanceFilter, zoh_matrices
from avic.controllers.impedance import (
    CONFIG_KINDS,
    AICConfig,
    AVICConfig,
    ImpedanceConfig,
    ImpedanceController,
    PIDPAVICConfig,
)
from avic.controllers.ntd import NTD, NTDConfig, fhan, fsg
from avic.controllers.rate import ConstantRate, RateSource
from avic.controllers.stability import SigmaBounds, sigma_bounds

CONFIG_KINDS[PIDPANFISAVICConfig.KIND] = PIDPANFISAVICConfig

__all__ = [
    "CONFIG_KINDS",
    "NTD",
    "AICConfig",
    "AVICConfig",
    "AnfisRate",
    "ConstantRate",
    "ImpedanceConfig",
    "ImpedanceController",
    "ImpedanceFilter",
    "NTDConfig",
    "PIDPANFISAVICConfig",
    "PIDPAVICConfig",
    "RateSource",
    "SigmaBounds",
    "build",
    "fhan",
    "fsg",
    "sigma_bounds",
    "zoh_matrices",
]


def build(config: ImpedanceConfig) -> ImpedanceController:
    """The controller for a config (its σ source comes from the config)."""
    return ImpedanceController(config)
