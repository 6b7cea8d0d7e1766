"""Benchmark of the anfis package: one-sample evaluation, batch predict and training time.

Usage::

    python scripts/bench_anfis.py [--json PATH] [--repeats N] [--blas-threads N]

Prints one row per figure beside its target:

* one-sample evaluation of a 2-input 7×7 Gaussian model (``Anfis.evaluate`` and the bare
  ``Anfis.evaluator()`` function), median and inter-quartile range of the per-call time
  over blocks of calls [µs] (target ≤ 10 µs);
* batch ``predict`` throughput on 100 000 samples [samples/s];
* training time of the same 7×7 model on 10 000 samples × 100 epochs [s] (target ≤ 10 s),
  median over ``--repeats`` runs.

``--blas-threads N`` (default 1; 0 leaves the environment alone) sets
``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` before numpy is imported: on a loaded 2-core
machine multi-threaded OpenBLAS can be several times slower than one thread (measured
19.4 s against 3.7 s for the training figure at load average 3-5), while on an idle one it
gains little; the load average is printed beside the figures. Runs in well under two
minutes.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

EVAL_TARGET_US = 10.0  # one-sample evaluation, median [µs]
TRAIN_TARGET_S = 10.0  # 10 000 samples × 100 epochs, 7×7 rules [s]
N_TRAIN = 10_000
N_EPOCHS = 100
N_BATCH = 100_000
BLOCK = 50  # calls per timed block of the one-sample benchmark
N_BLOCKS = 400


def _quartiles(values: list[float]) -> tuple[float, float, float]:
    q1, med, q3 = statistics.quantiles(values, n=4, method="inclusive")
    return q1, med, q3


def _model_and_data(seed: int = 0) -> tuple[Any, Any, Any]:
    import numpy as np
    from avic.anfis import Anfis

    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, (N_TRAIN, 2))  # (n_samples, 2)
    y = (
        0.25
        + 0.2 * np.sin(2.5 * X[:, 0]) * np.cos(1.5 * X[:, 1])
        + 0.02 * rng.standard_normal(N_TRAIN)
    )
    init = Anfis.grid([(-1.0, 1.0), (-1.0, 1.0)], (7, 7), "gaussian", output_bounds=(0.0, 0.5))
    return init, X, y


def bench_evaluate(model: Any) -> dict[str, dict[str, float]]:
    """Per-call time [µs] of ``evaluate`` and of the bare evaluator, over blocks of calls."""
    import numpy as np

    rng = np.random.default_rng(1)
    points = rng.uniform(-1.0, 1.0, (N_BLOCKS, BLOCK, 2)).tolist()
    out = {}
    for name, fn in (("evaluate", model.evaluate), ("evaluator", model.evaluator())):
        for x1, x2 in points[0]:  # warm up
            fn(x1, x2)
        per_call = []
        clock = time.perf_counter_ns
        for block in points:
            t0 = clock()
            for x1, x2 in block:
                fn(x1, x2)
            per_call.append((clock() - t0) / BLOCK / 1e3)
        q1, med, q3 = _quartiles(per_call)
        out[name] = {"median_us": med, "iqr_us": q3 - q1, "q1_us": q1, "q3_us": q3}
    return out


def bench_predict(model: Any) -> dict[str, float]:
    """Batch predict throughput on N_BATCH samples [samples/s] (best of 5)."""
    import numpy as np

    X = np.random.default_rng(2).uniform(-1.0, 1.0, (N_BATCH, 2))
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        model.predict(X)
        times.append(time.perf_counter() - t0)
    one = []
    row = X[:1]
    for _ in range(200):
        t0 = time.perf_counter_ns()
        model.predict(row)
        one.append((time.perf_counter_ns() - t0) / 1e3)
    return {
        "samples_per_s": N_BATCH / min(times),
        "seconds": min(times),
        "n_samples": N_BATCH,
        "one_row_median_us": statistics.median(one),
    }


def bench_train(init: Any, X: Any, y: Any, repeats: int) -> dict[str, Any]:
    """Wall time of ``train`` for N_TRAIN samples × N_EPOCHS epochs [s]."""
    from avic.anfis import TrainConfig, train

    cfg = TrainConfig(epochs=N_EPOCHS, error_goal=0.0)
    times, rmse = [], 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        _, hist = train(init, X, y, cfg)
        times.append(time.perf_counter() - t0)
        rmse = hist.best_rmse
    return {
        "median_s": statistics.median(times),
        "all_s": times,
        "repeats": repeats,
        "n_samples": N_TRAIN,
        "epochs": N_EPOCHS,
        "final_rmse": rmse,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    parser.add_argument("--repeats", type=int, default=3, help="training runs (median; >= 1)")
    parser.add_argument(
        "--blas-threads",
        type=int,
        default=1,
        help="OPENBLAS_NUM_THREADS for this run (default 1; 0: leave the environment alone)",
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    if args.blas_threads < 0:
        parser.error("--blas-threads must be >= 0")
    if args.blas_threads > 0:
        if "numpy" in sys.modules:
            parser.error("--blas-threads must be set before numpy is imported")
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)

    import numpy as np
    from avic.anfis import TrainConfig, train
    from avic.core.io import write_json

    init, X, y = _model_and_data()
    model, _ = train(init, X, y, TrainConfig(epochs=5))  # a realistic, non-trivial model
    load0 = os.getloadavg()
    ev = bench_evaluate(model)
    pr = bench_predict(model)
    tr = bench_train(init, X, y, args.repeats)
    load1 = os.getloadavg()

    ok_eval = ev["evaluate"]["median_us"] <= EVAL_TARGET_US
    ok_train = tr["median_s"] <= TRAIN_TARGET_S
    rows = [
        (
            "evaluate(x1, x2), 7×7 Gaussian",
            f"{ev['evaluate']['median_us']:.2f} µs (IQR {ev['evaluate']['iqr_us']:.2f})",
            f"≤ {EVAL_TARGET_US:g} µs",
            "ok" if ok_eval else "MISSED",
        ),
        (
            "evaluator()(x1, x2), bare function",
            f"{ev['evaluator']['median_us']:.2f} µs (IQR {ev['evaluator']['iqr_us']:.2f})",
            f"≤ {EVAL_TARGET_US:g} µs",
            "ok" if ev["evaluator"]["median_us"] <= EVAL_TARGET_US else "MISSED",
        ),
        (
            f"predict, batch of {N_BATCH:,}",
            f"{pr['samples_per_s'] / 1e6:.2f} M samples/s",
            "-",
            "",
        ),
        ("predict, one row", f"{pr['one_row_median_us']:.1f} µs", "-", ""),
        (
            f"train {N_TRAIN:,} × {N_EPOCHS} epochs, 7×7",
            f"{tr['median_s']:.2f} s (median of {tr['repeats']})",
            f"≤ {TRAIN_TARGET_S:g} s",
            "ok" if ok_train else "MISSED",
        ),
    ]
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    print(
        f"anfis benchmark — Python {platform.python_version()}, numpy {np.__version__}, "
        f"{os.cpu_count()} CPUs, OpenBLAS threads: {threads}, "
        f"load average {load0[0]:.2f} → {load1[0]:.2f}"
    )
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    header = ("figure", "measured", "target", "")
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    print(f"(training RMSE after {N_EPOCHS} epochs: {tr['final_rmse']:.4f})")

    if args.json is not None:
        write_json(
            args.json,
            {
                "evaluate": ev["evaluate"],
                "evaluator": ev["evaluator"],
                "predict": pr,
                "train": tr,
                "targets": {"evaluate_us": EVAL_TARGET_US, "train_s": TRAIN_TARGET_S},
                "met": {"evaluate": ok_eval, "train": ok_train},
                "environment": {
                    "python": platform.python_version(),
                    "numpy": np.__version__,
                    "cpus": os.cpu_count(),
                    "openblas_threads": threads,
                    "load_average": [load0[0], load1[0]],
                },
            },
        )
        print(f"figures written to {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
