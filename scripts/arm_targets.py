"""Issue 12's wiping targets on a grid of arm cases (docs/arm.md, "The targets on unseen cases").

Each case is a built-in ``arm-<kind>`` scenario (pid_p_avic with the arm's defaults, 0.2 N
sensor noise, a 20 cm line from 0.5 s, 3 s) with its speed, friction, stiffness and desired
force replaced. Per run: contact lost after first contact (health's figure, from 20 ms after
the touch-down), the largest departure of the true force from its 20 ms moving median (the
same window; the median is taken within each segment between scheduled switches), the mean
|true error| over the last second, the drag while sliding (mean |F_t| / mean F_n, μ > 0), the
peak over f_d, and the health verdict. A case misses when contact is lost in more than
0.1 % of the steps, the departure exceeds 2 N, the error exceeds 0.2 N,
the drag is more than 10 % off μ or the verdict is suspect. The error bound is the issue's
0.2 N (stated at 20 N) for every force: the sensor's 0.2 N noise, not f_d, sets the floor.

    python scripts/arm_targets.py                       # 5 kinds x 3 speeds x 2 μ x 3 cases
    python scripts/arm_targets.py --kinds complex --speeds 0.1 --mus 0.3 --cases 10000:20
    python scripts/arm_targets.py --jobs 2 --json out.jsonl

Exit status 1 when a case misses. About 1 s of CPU per run.
"""

from __future__ import annotations

import argparse
import itertools
import json
import multiprocessing as mp
import sys
import time
from typing import Any

import numpy as np
from avic import health
from avic.envs.arm.run import simulate_arm
from avic.envs.scenario import ForceProfile, StiffnessSchedule
from avic.scenario import resolve

KINDS = ("plane", "slope", "sinusoid", "complex", "freeform")
ERR_MAX = 0.2  # [N] mean |true error| over the last second


def run_case(case: tuple[str, float, float, float, float]) -> dict[str, Any]:
    """The figures of one case ``(kind, speed [m/s], μ, k_e [N/m], f_d [N])``."""
    kind, speed, mu, k_e, f_d = case
    scn = resolve(f"arm-{kind}")
    scn = scn.replace(
        path=scn.path.replace(speed=speed),
        surface=scn.surface.replace(friction=mu),
        force=ForceProfile(offset=(f_d,)),
        stiffness=StiffnessSchedule(values=(k_e,)),
    )
    tr = simulate_arm(scn)
    h = health.assess(tr, "arm")
    cfg = health.HealthConfig()
    t, f = np.asarray(tr.t), np.asarray(tr.f_true)
    dt = float(t[1] - t[0])
    j = health._impact_end(tr, cfg, health._first_contact(tr.contact), dt)
    med = health.segment_median(f, t, tr.breakpoints, health._odd_window(cfg.spike_window, dt))
    last = t >= t[-1] - 1.0
    fc = np.asarray(tr.f_contact)
    n = np.asarray(tr.n_est)
    fn = -(fc * n).sum(axis=1)
    ft = np.linalg.norm(fc + fn[:, None] * n, axis=1)
    v = np.linalg.norm(np.gradient(np.asarray(tr.p_tool)[:, :2], t, axis=0), axis=1)
    sliding = (v > 0.8 * speed) & tr.contact
    drag = (
        float(ft[sliding].mean() / fn[sliding].mean()) if mu > 0 and sliding.sum() > 100 else None
    )
    figures = h.figures()
    return {
        "kind": kind, "speed": speed, "mu": mu, "k_e": k_e, "f_d": f_d,
        "verdict": h.verdict, "suspect": list(h.suspect_checks),
        "contact_lost": figures["contact_loss"],
        "departure": float(np.abs(f - med)[j:].max()),
        "err_last_1s": float(np.mean(np.abs(f[last] - tr.fd_raw[last]))),
        "drag_over_mu": None if drag is None else drag / mu,
        "peak_over_fd": figures["peak"],
        "stop": tr.stop_reason,
    }  # fmt: skip


def misses(r: dict[str, Any]) -> list[str]:
    """The targets case ``r`` misses (empty: it meets them all)."""
    out = []
    if not r["contact_lost"] <= 0.001:
        out.append("contact")
    if not r["departure"] <= 2.0:
        out.append("departure")
    if not r["err_last_1s"] <= ERR_MAX:
        out.append("error")
    if r["drag_over_mu"] is not None and abs(r["drag_over_mu"] - 1.0) > 0.1:
        out.append("drag")
    if r["verdict"] != "healthy" or r["stop"]:
        out.append("health")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--speeds", default="0.02,0.05,0.1", help="m/s")
    ap.add_argument("--mus", default="0,0.3")
    ap.add_argument("--cases", default="3000:10,10000:20,30000:40", help="k_e:f_d pairs [N/m:N]")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", default="", help="write one JSON line per case here")
    a = ap.parse_args(argv)
    cases = [tuple(float(x) for x in c.split(":")) for c in a.cases.split(",")]
    grid = [
        (kind, float(s), float(m), k_e, f_d)
        for kind, s, m, (k_e, f_d) in itertools.product(
            a.kinds.split(","), a.speeds.split(","), a.mus.split(","), cases
        )
    ]
    t0 = time.perf_counter()
    if a.jobs > 1:
        with mp.Pool(a.jobs) as pool:
            rows = pool.map(run_case, grid)
    else:
        rows = [run_case(c) for c in grid]
    bad = 0
    for r in rows:
        miss = misses(r)
        bad += bool(miss)
        drag = "" if r["drag_over_mu"] is None else f" drag/μ={r['drag_over_mu']:.3f}"
        print(f"{'MISS ' + ','.join(miss) if miss else 'ok':<10s} {r['kind']:<9s} "
              f"v={r['speed']:.2f} μ={r['mu']:.1f} k_e={r['k_e']:>6.0f} f_d={r['f_d']:>3.0f}: "
              f"lost {100 * r['contact_lost']:.3f} %, departure {r['departure']:.2f} N, "
              f"error {r['err_last_1s']:.3f} N, peak {r['peak_over_fd']:.2f} f_d{drag}")  # fmt: skip
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in rows)
    worst = {
        "departure": max(r["departure"] for r in rows),
        "err_last_1s": max(r["err_last_1s"] for r in rows),
        "contact_lost": max(r["contact_lost"] for r in rows),
    }
    print(f"{len(rows)} cases, {bad} miss a target; worst: departure {worst['departure']:.2f} N, "
          f"error {worst['err_last_1s']:.3f} N, contact lost {100 * worst['contact_lost']:.3f} %; "
          f"{time.perf_counter() - t0:.0f} s")  # fmt: skip
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
