"""Jang's Mackey–Glass benchmark with the avic.anfis library (docs/anfis.md).

    python examples/anfis/mackey_glass.py

Integrates the delay equation (no download), builds the 4-input prediction task, trains
16 rules (2 generalised bells per input) for 500 epochs and prints the check NDEI
(Jang 1993: 0.007; this library: about 0.012, in 1–3 s on one core).
"""

import time

from avic.anfis import GridInit, TrainConfig, train
from avic.anfis.datasets import mackey_glass_task, ndei


def main() -> None:
    task = mackey_glass_task()  # x(t-18), x(t-12), x(t-6), x(t) -> x(t+6); 500 + 500
    t0 = time.perf_counter()
    model, hist = train(
        GridInit(n_mfs=(2,), mf="gbell"),  # ranges from the training data, like genfis1
        task.X_train,
        task.y_train,
        TrainConfig(epochs=500),
        X_val=task.X_check,  # measured every epoch; chooses nothing (select="train")
        y_val=task.y_check,
    )
    wall = time.perf_counter() - t0
    print(f"{model!r}: trained in {wall:.1f} s, best epoch {hist.best_epoch}")
    print(f"train NDEI {ndei(model.evaluate(task.X_train), task.y_train):.4f}")
    print(f"check NDEI {ndei(model.evaluate(task.X_check), task.y_check):.4f}")


if __name__ == "__main__":
    main()
