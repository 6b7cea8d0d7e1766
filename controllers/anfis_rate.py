"""The update rate σ from an ANFIS: PID-P-ANFIS-AVIC (paper section 3.3).

The ANFIS maps the force error Δf [N] and its rate Δr [N/s] to σ. Inputs are saturated to
the model's input ranges (the training domain); the output is clipped to
[max(0, σ_lo), min(σ_max, σ_hi)] where (σ_lo, σ_hi) are the Routh-Hurwitz bounds of the
controller's gains at ``k_e_design`` — so the ANFIS can never choose an unstable rate.

Δr is the backward difference of Δf over the adaptation period T:
Δr(t) = (Δf(t) − Δf(t − T)) / T, computed by the controller (``delta_r``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import ClassVar

from avic.anfis import Anfis
from avic.controllers.impedance import PIDPAVICConfig
from avic.controllers.rate import RateSource
from avic.core.config import param

BUILTIN = "builtin"  # trained on the paper's 1-D loop (Table 1 gains)
BUILTIN_ARM = "builtin-arm"  # trained on the arm's loop (docs/anfis-training.md)
BUILTIN_FILES = {BUILTIN: "sigma_anfis.json", BUILTIN_ARM: "sigma_anfis_arm.json"}


def builtin_model_path(name: str = BUILTIN) -> Path:
    """Path of a trained 7 × 7 model shipped with the package."""
    return Path(str(resources.files("avic.controllers") / "data" / BUILTIN_FILES[name]))


@functools.lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int) -> Anfis:
    return Anfis.load(path)


def load_model(path: str) -> Anfis:
    """Load (and cache by path and modification time) an ANFIS model file."""
    p = builtin_model_path(path) if path in BUILTIN_FILES else Path(path)
    return _load(str(p), p.stat().st_mtime_ns if p.exists() else 0)


class AnfisRate:
    """σ(Δf, Δr) from a two-input ANFIS, inputs saturated, output clipped."""

    __slots__ = ("_dr_hi", "_dr_lo", "_eval", "_f_hi", "_f_lo", "hi", "lo", "model")

    def __init__(self, model: Anfis, lo: float, hi: float) -> None:
        if model.n_inputs != 2:
            from avic.core.errors import ModelFileError

            raise ModelFileError(
                f"the σ model needs 2 inputs (Δf, Δr), this one has {model.n_inputs}"
            )
        self.model = model
        (self._f_lo, self._f_hi), (self._dr_lo, self._dr_hi) = model.input_ranges
        self.lo, self.hi = lo, hi
        self._eval = model.evaluate

    def reset(self) -> None:
        """Stateless."""

    def __call__(self, delta_f: float, delta_r: float) -> float:
        f = min(max(delta_f, self._f_lo), self._f_hi)
        r = min(max(delta_r, self._dr_lo), self._dr_hi)
        s = self._eval(f, r)
        return min(max(s, self.lo), self.hi)


@dataclass(frozen=True, kw_only=True)
class PIDPANFISAVICConfig(PIDPAVICConfig):
    """PID-P-ANFIS-AVIC: PID-P-AVIC with σ from a trained ANFIS (7 × 7, 49 rules)."""

    KIND: ClassVar[str] = "pid_p_anfis_avic"

    model: str = param(
        BUILTIN,
        doc='ANFIS model file, or "builtin" (trained on the paper\'s 1-D loop; on the arm it '
        'means "builtin-arm", trained on the arm\'s loop)',
    )
    sigma_max: float = param(
        0.5, lo=0.0, hi=10.0, doc="upper clip of σ (also clipped to the Routh bound)"
    )

    def check(self) -> None:
        super().check()
        if self.model not in BUILTIN_FILES and not Path(self.model).is_file():
            from avic.core.errors import ConfigError

            raise ConfigError(f"no such file: {self.model}", field="model")

    def rate_source(self) -> RateSource:
        bnd = self.bounds(self.k_e_design)
        lo = max(0.0, bnd.lo)
        hi = min(self.sigma_max, bnd.hi * (1.0 - 1e-9))
        return AnfisRate(load_model(self.model), lo, hi)
