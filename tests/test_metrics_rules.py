"""The comparison rule of the σ ANFIS's held-out and validation checks (avic.metrics
no_worse / clearly_better): a tolerance of 1 % of the reference or 5 mN, whichever is larger.
Expected verdicts worked out by hand here: tolerance = max(0.01 |ref|, 0.005)."""

from __future__ import annotations

import pytest
from avic.metrics import clearly_better, no_worse

# (value, reference, no_worse, clearly_better); the tolerance by hand in the comment
CASES = [
    (10.0, 10.0, True, False),  # tol 0.1: equal
    (10.09, 10.0, True, False),  # within the 1 % above
    (10.11, 10.0, False, False),  # beyond it
    (9.91, 10.0, True, False),  # better, but within the tolerance
    (9.89, 10.0, True, True),  # better by more than 1 %
    (0.104, 0.1, True, False),  # tol 0.005 (the 5 mN floor, not 1 % = 0.001)
    (0.1055, 0.1, False, False),
    (0.0951, 0.1, True, False),
    (0.0949, 0.1, True, True),
    (-1.99, -2.0, True, False),  # tol 0.02: 1 % of |ref|
    (-1.97, -2.0, False, False),
    (-2.01, -2.0, True, False),
    (-2.03, -2.0, True, True),
    (0.005, 0.0, True, False),  # tol 0.005, exactly at it: still no worse
    (0.0051, 0.0, False, False),
    (-0.005, 0.0, True, False),  # exactly the tolerance below: not clearly better
    (-0.0051, 0.0, True, True),
]


@pytest.mark.parametrize(("value", "ref", "worse_ok", "better"), CASES)
def test_no_worse_and_clearly_better(value: float, ref: float, worse_ok: bool,
                                     better: bool) -> None:  # fmt: skip
    assert no_worse(value, ref) is worse_ok
    assert clearly_better(value, ref) is better
