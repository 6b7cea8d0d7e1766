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


def _qp_reference(A, y, G, lo, hi, ridge):
    """The same QP by another method (scipy's trust-constr, linear constraints)."""
    from scipy.optimize import LinearConstraint, minimize

    k = A.shape[1]
    H = A.T @ A + ridge * np.eye(k)
    g = A.T @ y
    res = minimize(lambda t: 0.5 * t @ H @ t - g @ t, np.zeros(k), jac=lambda t: H @ t - g,
                   hess=lambda t: H, method="trust-constr",
                   constraints=[LinearConstraint(G, lo, hi)],
                   options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000})  # fmt: skip
    return res.x


def _corner_matrix(boxes: np.ndarray) -> np.ndarray:
    n_rules, n_c, d = boxes.shape
    q = d + 1
    G = np.zeros((n_rules * n_c, n_rules * q))
    for j in range(n_rules):
        G[j * n_c : (j + 1) * n_c, j * q : (j + 1) * q] = np.hstack([boxes[j], np.ones((n_c, 1))])
    return G


def test_bounded_consequents_solve_the_constrained_least_squares() -> None:
    """A target above the bounds: every rule's consequent is the constant hi (the only way
    to reach the bound everywhere with positive weights); a steep target inside the bounds:
    the QP's optimum (by trust-constr, another method), with every corner value inside the
    bounds exactly, with and without a ridge."""
    from avic.anfis.train import bounded_consequents, design_matrix

    model = Anfis.grid([(0.0, 1.0), (-1.0, 1.0)], (2, 2), "gaussian")
    rng = np.random.default_rng(2)
    X = np.column_stack([rng.uniform(0, 1, 150), rng.uniform(-1, 1, 150)])
    A = design_matrix(model.firing_strengths(X), X)
    boxes = rule_boxes(model)
    G = _corner_matrix(boxes)
    high = bounded_consequents(A, np.full(150, 5.0), boxes, (0.0, 1.0))
    np.testing.assert_allclose(high.reshape(4, 3), [[0.0, 0.0, 1.0]] * 4, atol=1e-6)
    assert np.all(G @ high <= 1.0)
    assert np.all(G @ high >= 0.0)
    y = (X[:, 0] > 0.4).astype(float) + 0.3 * X[:, 1]  # a step: the free fit overshoots
    for ridge in (0.0, 2.0):
        theta = bounded_consequents(A, y, boxes, (0.0, 1.0), ridge)
        v = G @ theta
        assert v.max() <= 1.0  # exactly inside: no tolerance
        assert v.min() >= 0.0
        ref = _qp_reference(A, y, G, 0.0, 1.0, ridge)

        def loss(t: np.ndarray, r: float = ridge) -> float:
            return float(np.sum((A @ t - y) ** 2) + r * t @ t)

        # the optimum: no worse than the other method's (to its own tolerance), and close
        assert loss(theta) <= loss(ref) + 1e-7
        np.testing.assert_allclose(A @ theta, A @ ref, atol=2e-3)
