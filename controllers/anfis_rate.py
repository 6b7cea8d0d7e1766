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
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import ClassVar

import numpy as np
from avic.anfis import SUM_EPS, Anfis
from avic.controllers.impedance import PIDPAVICConfig
from avic.controllers.rate import RateSource
from avic.core.config import param
from numpy.typing import NDArray

Rows = NDArray[np.float64]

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

    @staticmethod
    def rows(rates: Sequence[AnfisRate]) -> Callable[[Rows, Rows], Rows] | None:
        """σ of several runs' sources at once (the lockstep engine's controller batches):
        ``f(delta_f, delta_r) -> σ``, (n,) rows, row i what ``rates[i](delta_f[i],
        delta_r[i])`` returns (to rounding: the same terms, summed by numpy); ``None`` if the
        sources do not share one two-input model. Each row keeps its own clip [lo, hi]."""
        model = rates[0].model if rates else None
        if model is None or model.n_inputs != 2 or any(r.model is not model for r in rates):
            return None
        (f_lo, f_hi), (r_lo, r_hi) = model.input_ranges
        lo = np.array([r.lo for r in rates], dtype=float)
        hi = np.array([r.hi for r in rates], dtype=float)
        mf1, mf2 = model.inputs
        m2 = model.n_mfs[1]
        n1 = model.n_rules // m2
        # _compile_evaluator's rearrangement: G = K μ2, (3 n1,), h = x1 G_0 + x2 G_1 + G_2
        cons = np.asarray(model.consequents, dtype=float).reshape(n1, m2, 3)
        KT = np.ascontiguousarray(cons.transpose(2, 0, 1).reshape(3 * n1, m2).T)  # (m2, 3 n1)
        bounds = model.output_bounds
        b_lo, b_hi = bounds if bounds is not None else (-math.inf, math.inf)
        eps = SUM_EPS
        add_rows = np.add.reduce

        def sigma(delta_f: Rows, delta_r: Rows) -> Rows:
            f = np.minimum(np.maximum(delta_f, f_lo), f_hi)
            r = np.minimum(np.maximum(delta_r, r_lo), r_hi)
            mu1 = mf1.membership(f)  # (n, n1)
            mu2 = mf2.membership(r)  # (n, m2)
            G = (mu2 @ KT).reshape(-1, 3, n1)
            h = G[:, 0] * f[:, None]
            h += G[:, 1] * r[:, None]
            h += G[:, 2]
            s1 = np.maximum(add_rows(mu1, 1), eps)  # (.sum(axis=1) without its wrapper)
            s2 = np.maximum(add_rows(mu2, 1), eps)
            y = add_rows(mu1 * h, 1) / (s1 * s2)
            y = np.minimum(np.maximum(y, b_lo), b_hi)
            return np.minimum(np.maximum(y, lo), hi)

        return sigma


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
