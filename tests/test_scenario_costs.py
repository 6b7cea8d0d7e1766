"""The scenario's cost checks (``avic.envs.scenario``): the freeform surface's check budget
and the run's memory message, from the rules their docstrings state.

The end-to-end refusals (a too-large patch, a too-long run) are in tests/test_robustness.py;
here the figures behind them: the multiply-adds a freeform surface's checks cost, the largest
patch that fits the budget (the table of docs/scenarios.md), and the sizes a user reads.
"""

from __future__ import annotations

import math

import pytest
from avic.core.errors import ConfigError
from avic.envs import scenario as S
from avic.geometry.surfaces import FreeformSurface, PlaneSurface
from avic.geometry.surfaces.freeform import NORM_GRID, curvature_grid


def test_the_check_cost_of_a_freeform_surface_is_its_rule():
    """SURFACE_CHECK_UNITS' rule: 2 per mode and point of the scaling grid (NORM_GRID²) and of
    the height field, 6 per mode and point of the curvature grid, and every point
    SURFACE_POINT_UNITS more."""
    cfg = FreeformSurface(n_modes=10, correlation_length=0.05, size=(0.3, 0.2))
    nu, nv = curvature_grid(cfg)
    for samples in (0, 1234):
        per_mode = 2 * NORM_GRID**2 + 6 * nu * nv + 2 * samples
        points = NORM_GRID**2 + nu * nv + samples
        assert S.surface_check_units(cfg, samples) == (
            10 * per_mode + S.SURFACE_POINT_UNITS * points,
            per_mode,
        )
    # any other surface: the height field's points only, nothing per mode
    assert S.surface_check_units(PlaneSurface(), 0) == (0, 0)
    assert S.surface_check_units(PlaneSurface(), 7) == (7 * S.SURFACE_POINT_UNITS, 0)


def test_the_largest_patch_is_the_edge_of_the_budget():
    """``largest_freeform_patch`` (docs/scenarios.md's table): the patch it returns passes the
    cost check at its coarsest height field (cells of half the tool radius), one centimetre
    more does not."""
    radius = 0.02

    def check(n_modes: int, ell: float, s: float) -> None:
        cfg = FreeformSurface(n_modes=n_modes, correlation_length=ell, size=(s, s))
        S._check_surface_cost(cfg, (math.floor(s / (radius / 2)) + 1) ** 2)

    for n_modes, ell in ((64, 0.08), (512, 0.05)):
        side = S.largest_freeform_patch(n_modes, ell, radius)
        assert side > 0.0
        assert side == round(side, 2)  # to the centimetre
        check(n_modes, ell, side)
        with pytest.raises(ConfigError, match="multiply-adds to check"):
            check(n_modes, ell, side + 0.01)
    # with a 20 µm tool, a 1 cm patch has 1001² height-field samples: 4096 modes of it cost
    # about 4096 · 2 · 10⁶ multiply-adds, above the budget, so no patch fits: 0
    assert S.largest_freeform_patch(4096, 0.005, 2e-5) == 0.0


@pytest.mark.parametrize(
    ("n", "text"),
    [
        (0, "0 MiB"),
        (5 << 20, "5 MiB"),
        ((1 << 28) - (1 << 20), "255 MiB"),  # below a quarter GiB: in MiB
        (1 << 28, "0.25 GiB"),  # from a quarter GiB on: in GiB
        (3 << 30, "3.00 GiB"),
        (int(4.5 * (1 << 30)), "4.50 GiB"),
    ],
)
def test_memory_sizes_as_a_user_reads_them(n, text):
    assert S._gib(n) == text
