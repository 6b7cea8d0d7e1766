"""The overlay plots' cost (docs/batch.md, "Overlay plots on the workers"): the 12 plots of
the arm paper suite drawn warm by ``avic.batch.summary.draw_overlay`` (read the traces,
draw, write the PNG), per plot, in fresh processes of this code and of older revisions
alternating round by round (the order swapped every round).

Usage::

    python scripts/bench_plots.py [--before REV,...] [--rounds N] [--traces DIR]

``--traces``: a compare folder of the arm paper suite (``avic compare --level arm``) to
draw from; default: one made first in a temporary folder (``--no-plots``, about 5 s).
Each process draws the 12 plots once (its kept figures, caches), then three times more; it
reports the median pass per plot in process CPU (all its threads: pyarrow's too) and in
thread CPU. Printed: each version's median (min-max) over the rounds, the per-round ratio
of each older revision to this code, and the load average.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def worker(traces: Path) -> None:
    """Draw the suite's plots warm; print one JSON line (ms a plot, median of 3 passes)."""
    import avic.plots
    from avic.batch.summary import draw_overlay, overlay_plots

    with open(traces / "results.csv", newline="") as f:
        plots = overlay_plots(list(csv.DictReader(f)))
    for p in plots:
        draw_overlay(p, traces)
    proc, thread = [], []
    for _ in range(3):
        c0, t0 = time.process_time(), time.thread_time()
        for p in plots:
            draw_overlay(p, traces)
        proc.append((time.process_time() - c0) / len(plots) * 1e3)
        thread.append((time.thread_time() - t0) / len(plots) * 1e3)
    print(json.dumps({"src": avic.plots.__file__, "plots": len(plots),
                      "process_ms": statistics.median(proc),
                      "thread_ms": statistics.median(thread)}))  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", default="", help="older revisions, comma-separated")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--traces", type=Path, default=None)
    ap.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        worker(args.worker)
        return
    sys.path.insert(0, str(ROOT / "scripts"))
    from benchmark import import_root

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        traces = args.traces
        if traces is None:
            traces = d / "suite"
            subprocess.run([sys.executable, "-m", "avic", "compare", "--level", "arm",
                            "--no-plots", "--quiet", "--out", str(traces)],
                           check=True)  # fmt: skip
        versions = [("this code", dict(os.environ))]
        for rev in (r for r in args.before.split(",") if r):
            root = import_root(rev, d)
            env = dict(os.environ)
            env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(root), env.get("PYTHONPATH")]))
            versions.append((rev, env))
        res: dict[str, list[dict[str, Any]]] = {v: [] for v, _ in versions}
        loads = []
        for r in range(args.rounds):
            for name, env in versions if r % 2 == 0 else versions[::-1]:
                loads.append(os.getloadavg()[0])
                out = subprocess.run([sys.executable, __file__, "--worker", str(traces)], env=env,
                                     capture_output=True, text=True, check=True)  # fmt: skip
                res[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
        for name, rows in res.items():
            for key in ("process_ms", "thread_ms"):
                xs = [row[key] for row in rows]
                print(f"{name:>10}: {key[:-3]} CPU {statistics.median(xs):6.1f} ms a plot "
                      f"({min(xs):.1f}-{max(xs):.1f}) over {len(xs)} rounds")  # fmt: skip
        for name, _ in versions[1:]:
            rat = [o["process_ms"] / n["process_ms"]
                   for o, n in zip(res[name], res["this code"], strict=True)]  # fmt: skip
            print(f"{name} / this code per round (process CPU): {statistics.median(rat):.3f} "
                  f"({min(rat):.3f}-{max(rat):.3f})")  # fmt: skip
        print(f"load average {min(loads):.2f}-{max(loads):.2f}")


if __name__ == "__main__":
    main()
