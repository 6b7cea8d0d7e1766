"""The initial grid's MF kind (GridInit.build) and the support boxes of the rules
(rule_boxes), the corners at which bounded consequents are constrained: written out here."""

from __future__ import annotations

import numpy as np
from avic.anfis import Anfis, GridInit
from avic.anfis.train import rule_boxes


def test_grid_init_builds_the_named_mf_kind() -> None:
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0, 1, 30), rng.uniform(0, 10, 30)])
    bell = GridInit(n_mfs=(2, 4), mf="bell").build(X)
    assert [mfs.kind for mfs in bell.inputs] == ["gbell", "gbell"]  # "bell" is gbell
    tri = GridInit(n_mfs=(3,), mf="triangular").build(X)
    assert [mfs.kind for mfs in tri.inputs] == ["triangular", "triangular"]


def test_rule_boxes_narrow_triangles_to_their_support() -> None:
    """Triangle k of vertices v is 0 outside [v_{k-1}, v_{k+1}] (shoulders: the range end);
    a Gaussian input keeps its whole range. Rules: the last input fastest."""
    model = Anfis.grid([(0.0, 1.0), (-2.0, 2.0)], (3, 2), ("triangular", "gaussian"))
    boxes = rule_boxes(model)
    assert boxes.shape == (6, 4, 2)
    tri = [(0.0, 0.5), (0.0, 1.0), (0.5, 1.0)]  # vertices 0, 0.5, 1
    for j in range(6):
        lo, hi = tri[j // 2]
        want = np.array([[lo, -2.0], [lo, 2.0], [hi, -2.0], [hi, 2.0]])
        np.testing.assert_allclose(boxes[j], want, atol=1e-15)  # the vertices as built
    four = rule_boxes(Anfis.grid([(0.0, 3.0)], 4, "triangular"))
    np.testing.assert_allclose(four[:, :, 0], [[0, 1], [0, 2], [1, 3], [2, 3]], atol=1e-15)


def test_bounded_consequents_with_loose_bounds_are_the_plain_least_squares() -> None:
    """Bounds that never bind: the QP's minimum is the unconstrained one (no ridge by
    default), θ = (AᵀA)⁻¹ Aᵀy."""
    from avic.anfis.train import bounded_consequents, design_matrix

    model = Anfis.grid([(0.0, 1.0)], 3, "gaussian")  # full rank (Ruspini triangles are not)
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (80, 1))
    y = 0.3 + 0.2 * np.sin(4.0 * X[:, 0])
    A = design_matrix(model.firing_strengths(X), X)
    theta = bounded_consequents(A, y, rule_boxes(model), (-100.0, 100.0))
    want = np.linalg.solve(A.T @ A, A.T @ y)
    np.testing.assert_allclose(theta, want, rtol=1e-5, atol=1e-7)  # SLSQP's tolerance
