"""Level-aware defaults and the one rule that maps a paper controller to the arm."""

from __future__ import annotations

import numpy as np
import pytest
from avic.batch import make_jobs, paper_suite, resolve_suite
from avic.controllers import CONFIG_KINDS
from avic.envs.arm.defaults import (
    ARM_DERIVATIVE_CUTOFF,
    ARM_MAX_RATE,
    arm_controller,
    arm_scenario,
    max_derivative_gain,
)
from avic.runner import run
from avic.scenario import ARM_PID_P_AVIC, load, resolve


def test_a_minimal_arm_file_gets_the_arm_default_controller(tmp_path) -> None:
    p = tmp_path / "min.toml"
    p.write_text('level = "arm"\nduration = 1.6\n')
    scn = load(p)
    assert scn.controller == ARM_PID_P_AVIC
    res = run(scn)
    # the 1-D paper gains chattered here for 2 s (peak 47.8 N); the arm's defaults do not
    assert res.health.verdict == "healthy", res.health.reasons
    assert res.metrics_true.peak_force < 25.0
    # an explicit [controller] table is taken as written
    p.write_text('level = "arm"\n[controller]\nkind = "aic"\n')
    assert load(p).controller == CONFIG_KINDS["aic"]()
    # and a 1-D file keeps the paper's gains
    p.write_text('level = "1d"\n')
    assert load(p).controller == CONFIG_KINDS["pid_p_avic"]()


def test_derivative_bound_puts_the_slow_pole_at_a_fifth_of_the_servo_bandwidth() -> None:
    cfg = CONFIG_KINDS["pid_p_avic"]()
    k_e, w_s = 10000.0, 100.0
    k_d = max_derivative_gain(cfg, k_e, w_s)
    # by hand: (k + k_e k_p) / (b + k_e k_d) = w_s / 5
    assert (cfg.k + k_e * cfg.k_p) / (cfg.b + k_e * k_d) == pytest.approx(w_s / 5, rel=1e-12)
    assert k_d == pytest.approx(((800.0 + 40000.0) / 20.0 - 120.0) / 1e4)  # 0.192 s


@pytest.mark.parametrize("kind", ["aic", "avic", "pid_p_avic", "pid_p_anfis_avic", "impedance"])
def test_the_rule_is_the_same_for_every_controller(kind) -> None:
    cfg = CONFIG_KINDS[kind]()
    out = arm_controller(cfg, 10000.0, 100.0)
    assert out.max_rate == ARM_MAX_RATE
    assert out.derivative_cutoff == ARM_DERIVATIVE_CUTOFF
    assert out.k_d == min(cfg.k_d, max_derivative_gain(cfg, 10000.0, 100.0))
    # every other gain as in Table 1
    for name in ("m", "b", "k", "k_p", "k_i"):
        assert getattr(out, name) == getattr(cfg, name)
    # settings a controller already has are kept
    mine = cfg.replace(max_rate=0.05, derivative_cutoff=10.0)
    kept = arm_controller(mine, 10000.0, 100.0)
    assert (kept.max_rate, kept.derivative_cutoff) == (0.05, 10.0)


def test_compare_on_the_arm_maps_every_paper_controller_and_paper_raw_does_not() -> None:
    mapped = make_jobs(paper_suite().override(level="arm"))
    raw = make_jobs(resolve_suite("paper-raw"))
    assert len(mapped) == len(raw) == 48
    for a, b in zip(mapped, raw, strict=True):
        ca, cb = a.scenario.controller, b.scenario.controller
        assert a.scenario.level == b.scenario.level == "arm"
        assert ca.KIND == cb.KIND
        k_e = float(max(a.scenario.stiffness.values))
        assert ca == arm_controller(cb, k_e, a.scenario.arm.servo_bandwidth)
        assert cb.max_rate == 0.0  # raw: Table 1 as published
    assert resolve_suite("paper-raw").name == "paper-raw"
    # an arm scenario already has arm gains: not mapped again
    arm = resolve("arm-plane")
    assert arm_scenario(arm) is arm


def test_the_four_mapped_controllers_are_distinct_and_healthy_on_the_plane() -> None:
    scn = resolve("plane-constant")
    traces = {}
    for kind in ("aic", "avic", "pid_p_avic", "pid_p_anfis_avic"):
        s = arm_scenario(scn.with_controller(kind)).replace(duration=1.2)
        res = run(s)
        assert res.health.verdict == "healthy", (kind, res.health.reasons)
        traces[kind] = res.trace.f_true
    kinds = list(traces)
    for i, a in enumerate(kinds):
        for b in kinds[i + 1 :]:
            # 0.05 N RMS: far above rounding, far below what the controllers differ by
            assert np.sqrt(np.mean((traces[a] - traces[b]) ** 2)) > 0.05, (a, b)


def test_a_mapped_paper_case_starts_its_path_where_contact_is_made() -> None:
    """Rule part 5: the capped approach needs (10 mm gap + 20 N / 10 000 N/m) / 20 mm/s =
    0.6 s (by hand) before it presses f_d; the path waits for it and starts from rest. With
    the path from t = 0 the first 7 cm were wiped in the air (0.69 of the path in
    tolerance); the raw suite keeps the paper's path."""
    base = resolve("plane-constant")
    scn = arm_scenario(base)
    assert scn.path.wipe_start == pytest.approx(0.6)
    assert scn.path.time_law == "smooth"
    assert arm_scenario(base, rule=False).path == base.path
    res = run(scn)
    tr = res.trace
    assert tr.t[int(np.argmax(tr.contact))] < scn.path.wipe_start
    cleaning = res.cleaning
    assert cleaning is not None
    assert cleaning.path_fraction >= 0.97
    assert res.health.verdict == "healthy", res.health.reasons
