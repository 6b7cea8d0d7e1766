"""avic.anfis: a small, fast first-order Takagi–Sugeno ANFIS (Jang 1993). No robot knowledge.

Build, train, use, save::

    from avic.anfis import Anfis, TrainConfig, train

    init = Anfis.grid(ranges=[(-1, 1), (-5, 5)], n_mfs=(7, 7), mf="gaussian",
                      input_names=("df", "dr"), output_bounds=(0.0, 0.5))
    model, history = train(init, X, y, TrainConfig(epochs=100), X_val=Xv, y_val=yv)
    sigma = model.evaluate(0.2, -1.0)      # one sample, a few µs
    y_hat = model.predict(X)               # batch (n, 2) -> (n,)
    model.save("sigma.anfis.json")
    same = Anfis.load("sigma.anfis.json")

Modules: :mod:`avic.anfis.mf` (membership functions and their derivatives), :mod:`avic.anfis.model`
(the network and its forward passes), :mod:`avic.anfis.train` (hybrid learning),
:mod:`avic.anfis.fileformat` (versioned JSON files).
"""

from avic.anfis.fileformat import SCHEMA, VERSION
from avic.anfis.mf import (
    MF_KINDS,
    BellMFs,
    GaussianMFs,
    InputMFs,
    TriangularPartition,
    bell,
    bell_grads,
    gaussian,
    gaussian_grads,
    ruspini,
    ruspini_grads,
)
from avic.anfis.model import SUM_EPS, Anfis
from avic.anfis.train import (
    GridInit,
    StepSizeRule,
    TrainConfig,
    TrainHistory,
    fit_consequents,
    premise_gradient,
    train,
)

__all__ = [
    "MF_KINDS",
    "SCHEMA",
    "SUM_EPS",
    "VERSION",
    "Anfis",
    "BellMFs",
    "GaussianMFs",
    "GridInit",
    "InputMFs",
    "StepSizeRule",
    "TrainConfig",
    "TrainHistory",
    "TriangularPartition",
    "bell",
    "bell_grads",
    "fit_consequents",
    "gaussian",
    "gaussian_grads",
    "premise_gradient",
    "ruspini",
    "ruspini_grads",
    "train",
]
