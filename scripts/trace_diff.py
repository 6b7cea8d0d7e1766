"""Do two revisions give the same runs? The arm built-ins and the lockstep paper suite, run
with this tree and with another revision's, compared array by array.

Usage::

    python scripts/trace_diff.py --before REV [--duration S] [--lockstep-duration S]

Runs every arm built-in at 200 Hz and 1 kHz control (``--duration`` s, default 1) through
``simulate_arm``, and the 48 arm paper runs (``--lockstep-duration`` s, default 0.5) through
``simulate_lockstep``, once in a process on this tree and once in a process on ``REV``'s
(assembled from ``git archive`` as ``scripts/benchmark.py --before`` does), and prints for
each recorded field (f_meas, f_true, e_hat, q; ``ctl``: a single run's controller fields,
Δb, Δk, Γ, σ, ...) how many arrays are the same bit for bit and
the largest difference of the others, and whether every stop reason is the same. Exit
status 0 when every array and stop reason is the same bit for bit, 1 otherwise.

A speed-up that keeps the floating-point operations in their order must give 0 here; one
that reorders them gives rounding-size differences, which this prints so that a change's
commit message can state them.
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
FIELDS_SINGLE = ("f_meas", "f_true", "e_hat", "q")
FIELDS_LOCK = ("f_meas", "f_true", "e_hat")


def collect(duration: float, lock_duration: float) -> dict[tuple[str, str, str], Any]:
    """The runs of this process's ``avic``: {(engine, scenario, variant): {field: array}}."""
    import numpy as np
    from avic.batch import make_jobs, paper_suite
    from avic.envs.arm.lockstep import simulate_lockstep
    from avic.envs.arm.run import simulate_arm
    from avic.scenario import arm_scenarios

    out: dict[tuple[str, str, str], Any] = {}
    for name, s in arm_scenarios().items():
        for dt in (0.005, 0.001):
            scn = s.replace(duration=duration, arm=s.arm.replace(control_dt=dt))
            tr = simulate_arm(scn)
            rec = {k: np.asarray(getattr(tr, k)).copy() for k in FIELDS_SINGLE}
            # the controller's recorded fields (Δb, Δk, Γ, σ, ...), one array of them a run
            ctl = tr.controller
            rec["ctl"] = np.stack([ctl[k] for k in sorted(ctl)]) if ctl else np.zeros(0)
            out[("single", name, f"{1 / dt:.0f} Hz")] = {**rec, "stop": tr.stop_reason}
    jobs = [j.scenario.replace(duration=lock_duration)
            for j in make_jobs(paper_suite().override(level="arm"))]  # fmt: skip
    for s, tr in zip(jobs, simulate_lockstep(jobs), strict=True):
        rec = {k: np.asarray(getattr(tr, k)).copy() for k in FIELDS_LOCK}
        out[("lockstep", s.name, s.controller.KIND)] = {**rec, "stop": tr.stop_reason}
    return out


def compare(a: dict, b: dict) -> tuple[bool, list[str]]:
    """(every array and stop reason the same bit for bit, the report's lines)."""
    import numpy as np

    lines: list[str] = []
    same_all = set(a) == set(b)
    if not same_all:
        lines.append(f"runs differ: {sorted(set(a) ^ set(b))}")
    stats: dict[tuple[str, str], list[float]] = {}
    stops = 0
    for key in sorted(set(a) & set(b)):
        for field, x in a[key].items():
            y = b[key][field]
            if field == "stop":
                if x != y:
                    same_all = False
                    stops += 1
                    lines.append(f"stop reason differs: {key}: {x!r} against {y!r}")
                continue
            s = stats.setdefault((key[0], field), [0, 0, 0.0])
            s[0] += 1
            if x.shape == y.shape and np.array_equal(x, y, equal_nan=True):
                s[1] += 1
            else:
                same_all = False
                d = float(np.nanmax(np.abs(x - y))) if x.shape == y.shape else float("inf")
                s[2] = max(s[2], d)
    for (engine, field), (n, same, worst) in sorted(stats.items()):
        tail = "" if same == n else f", largest difference {worst:.3g}"
        lines.append(f"{engine:9} {field:7} {same}/{n} the same bit for bit{tail}")
    lines.append(f"stop reasons: {'all the same' if not stops else f'{stops} differ'}")
    return same_all, lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", required=True, help="the git revision to compare with")
    ap.add_argument("--duration", type=float, default=1.0, help="single runs' length [s]")
    ap.add_argument("--lockstep-duration", type=float, default=0.5, help="lockstep runs [s]")
    ap.add_argument("--worker", metavar="OUT", help=argparse.SUPPRESS)
    opts = ap.parse_args()
    if opts.worker:
        with open(opts.worker, "wb") as f:
            pickle.dump(collect(opts.duration, opts.lockstep_duration), f)
        return 0
    sys.path.insert(0, str(ROOT / "scripts"))
    from benchmark import import_root

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        root = import_root(opts.before, d)
        res = {}
        for name, path in (("this tree", None), (opts.before, root)):
            env = dict(os.environ)
            if path is not None:
                env["PYTHONPATH"] = os.pathsep.join(
                    p for p in (str(path), env.get("PYTHONPATH")) if p
                )
            out = d / f"{len(res)}.pkl"
            args = [sys.executable, __file__, "--before", opts.before, "--duration",
                    repr(opts.duration), "--lockstep-duration", repr(opts.lockstep_duration),
                    "--worker", str(out)]  # fmt: skip
            subprocess.run(args, check=True, env=env, cwd=ROOT)
            with open(out, "rb") as f:
                res[name] = pickle.load(f)
        same, lines = compare(res["this tree"], res[opts.before])
    print(f"this tree against {opts.before}:")
    print("\n".join("  " + ln for ln in lines))
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
