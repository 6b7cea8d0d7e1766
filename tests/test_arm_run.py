"""The arm level end to end: every scene runs clean, the issue's tracking checks, determinism."""

import numpy as np
import pytest
from avic.controllers import PIDPAVICConfig
from avic.core.errors import ConfigError
from avic.envs.arm.run import POLE_STEP_LIMIT, fastest_pole, loop_mass, simulate_arm
from avic.geometry.path import PathConfig
from avic.runner import run
from avic.scenario import ArmSettings, all_scenarios, arm_scenarios

ARM = arm_scenarios()


@pytest.fixture(scope="module")
def arm_runs():
    """Every built-in arm scenario, run once for its whole duration."""
    return {name: run(scn) for name, scn in ARM.items()}


def test_every_arm_scene_runs_its_whole_scenario_without_warnings(arm_runs):
    for name, res in arm_runs.items():
        assert res.trace.stop_reason == "", name  # warnings or NaN would stop the run
        assert res.trace.t[-1] == pytest.approx(res.scenario.duration - res.scenario.arm.control_dt)
        assert np.all(np.isfinite(res.trace.f_meas)), name


SURFACE_RUNS = (
    "arm-plane",
    "arm-slope",
    "arm-sinusoid",
    "arm-complex",
    "arm-freeform",
    "arm-raster",
)


def test_tool_stays_in_contact_after_first_contact_on_every_surface(arm_runs):
    for name in SURFACE_RUNS:
        res = arm_runs[name]
        m = res.metrics_true
        assert m.t_first_contact < 1.0, name
        assert m.t_out_of_contact == 0.0, name


def test_plane_pid_p_avic_with_noise_tracks_within_0_2_N(arm_runs):
    res = arm_runs["arm-plane"]
    assert res.scenario.arm.sensor.noise_force_std > 0.0
    tr = res.trace
    last = tr.t > tr.t[-1] - 1.0
    assert np.all(np.diff(tr.p_tool[last, 0]) > 0.0)  # wiping along +x during that second
    err = np.abs(tr.f_true[last] - tr.fd_raw[last]).mean()
    assert err <= 0.2
    # the measured force is the true one plus the sensor model's noise
    assert np.std(tr.f_meas[last] - tr.f_true[last]) == pytest.approx(0.2, rel=0.3)


def test_realised_stiffness_equals_k_e_during_wiping(arm_runs):
    tr = arm_runs["arm-plane"].trace
    late = tr.t > 2.0
    depth = (tr.x - tr.x_e)[late]  # tool tip below the rest surface [m]
    k_eff = tr.f_true[late].mean() / depth.mean()
    assert k_eff == pytest.approx(10000.0, rel=0.05)


def test_stiffness_schedule_changes_the_realised_stiffness(arm_runs):
    tr = arm_runs["arm-stiffness-change"].trace
    for t0, t1, k_e in ((1.2, 1.5, 1e4), (2.0, 2.2, 1.4e4), (2.8, 3.0, 1.8e4)):
        sel = (tr.t > t0) & (tr.t < t1)
        k_eff = tr.f_true[sel].mean() / (tr.x - tr.x_e)[sel].mean()
        assert k_eff == pytest.approx(k_e, rel=0.05)


def test_same_seed_same_trace_bitwise_other_seed_differs():
    scn = ARM["arm-plane"].replace(duration=1.0)
    a = simulate_arm(scn)
    b = simulate_arm(scn)
    c = simulate_arm(scn.replace(seed=1))
    assert a.equals(b)
    assert not np.array_equal(a.f_meas, c.f_meas)
    np.testing.assert_allclose(a.f_true, c.f_true, atol=2.0)  # the same physics, other noise


def test_free_motion_tracking_error_below_half_a_millimetre():
    # the surface 20 cm below: the tool only moves along the path, in free space
    scn = ARM["arm-plane"].replace(
        duration=1.5,
        arm=ARM["arm-plane"].arm.replace(gap=0.15),
        path=PathConfig(kind="line", speed=0.1, length=0.1, start=(-0.05, 0.0), wipe_start=0.2),
    )
    tr = simulate_arm(scn)
    assert not tr.contact.any()
    err = np.linalg.norm(tr.p_tool[1:] - tr.p_ref[:-1], axis=1)  # reached one period later
    moving = tr.t[:-1] > 0.3
    assert err[moving].max() <= 5e-4


def test_mass_rule_keeps_the_contact_pole_resolved():
    cfg = PIDPAVICConfig(dt=0.005)
    m = loop_mass(cfg, 1e4, 0.005)
    assert m > cfg.m
    assert fastest_pole(cfg, 1e4, m) * 0.005 == pytest.approx(POLE_STEP_LIMIT, rel=1e-6)
    m_bw = loop_mass(cfg, 1e4, 0.005, bandwidth=50.0)  # the servo is the tighter limit
    assert fastest_pole(cfg, 1e4, m_bw) == pytest.approx(50.0, rel=1e-6)
    slow = PIDPAVICConfig(dt=0.001, m=50.0, k_d=0.2)
    assert loop_mass(slow, 1e4, 0.001, bandwidth=100.0) == 50.0


def test_mass_rule_keep_refuses_an_unresolvable_mass():
    scn = all_scenarios()["plane-constant"].with_level("arm")
    scn = scn.replace(arm=ArmSettings(mass_rule="keep"), duration=0.1)
    with pytest.raises(ConfigError) as info:
        simulate_arm(scn)
    assert info.value.field == "controller.m"


def test_force_limit_retracts_and_stops_with_a_reason():
    scn = ARM["arm-plane"].replace(duration=2.0, arm=ARM["arm-plane"].arm.replace(force_limit=12.0))
    tr = simulate_arm(scn)
    assert "exceeded the limit 12 N" in tr.stop_reason
    assert tr.t[-1] < 1.9
    assert tr.f_true.max() <= 12.0 + 2.0  # stopped within a control period of the crossing


def test_pid_p_anfis_avic_on_the_arm_overshoots_less_than_the_fixed_rate(arm_runs):
    fixed = arm_runs["arm-plane"]
    anfis = run(ARM["arm-plane"].with_controller("pid_p_anfis_avic"))
    assert anfis.trace.stop_reason == ""
    assert anfis.metrics_true.overshoot < 0.5 * fixed.metrics_true.overshoot
    assert anfis.metrics_true.t_out_of_contact == 0.0
    tr = anfis.trace
    last = tr.t > tr.t[-1] - 1.0
    assert np.abs(tr.f_true[last] - tr.fd_raw[last]).mean() <= 0.2
