"""Every fault kind of ``[arm.faults]`` (and the fault-like scenario settings: extra sensor
delay, a stiffness change, a desired force beyond the limit) acts where it is configured and
nowhere else: each faulted arm run is compared with the clean run of the same seed.

Expected values come from the fault's definition and the contact physics, not from the
code's own output: a held reading is the last clean one, a spike adds exactly its size, a
delay of d samples shifts the measured force by exactly d samples, a moved surface changes
the true force by k_e times the move (the spring mount: f_true = k_e (x - x_e)).
Before a fault acts, the faulted and the clean run are the same run (same code path, same
order of operations), so they agree to rounding; afterwards the closed loop reacts to the
fault and the runs differ, which is the point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.envs.arm.faults import FaultConfig
from avic.geometry.profiles import ForceProfile, StiffnessSchedule
from avic.runner import run
from avic.scenario import arm_scenarios

T0, T1 = 0.85, 0.86  # fault window [s]: in steady contact (first contact ~0.52 s)
SAME = 1e-9  # [N] the same run before the fault: agreement to rounding (same operations)


def _base():
    scn = arm_scenarios()["arm-plane"].replace(duration=1.1)
    arm = scn.arm
    return scn.replace(
        # frictionless, speed stepping at wipe_start (the runs these expectations were
        # measured on)
        surface=scn.surface.replace(friction=0.0),
        path=scn.path.replace(time_law="constant"),
        arm=arm.replace(sensor=arm.sensor.replace(noise_force_std=0.0, noise_torque_std=0.0)),
    )


def _with_faults(**kw):
    scn = _base()
    return scn.replace(arm=scn.arm.replace(faults=FaultConfig(**kw)))


@pytest.fixture(scope="module")
def clean():
    return run(_base()).trace


def _before(tr, t):
    return tr.t < t - 1e-9


def _idx(tr, t):
    return int(np.argmin(np.abs(tr.t - t)))


def test_clean_run_is_in_steady_contact_at_the_fault_window(clean) -> None:
    """The premise of the comparisons: contact from ~0.5 s, force near f_d at T0."""
    sel = (clean.t > T0 - 0.05) & (clean.t < T1 + 0.1)
    assert clean.contact[sel].all()
    assert abs(float(np.mean(clean.f_true[sel])) - 20.0) < 1.5
    assert np.all(np.isfinite(clean.f_meas))


def test_dropout_holds_the_last_reading_then_resumes(clean) -> None:
    tr = run(_with_faults(dropout=((T0, T1),))).trace
    b = _before(tr, T0)
    np.testing.assert_allclose(tr.f_meas[b], clean.f_meas[b], rtol=0, atol=SAME)
    inside = (tr.t >= T0) & (tr.t < T1)
    held = clean.f_meas[_idx(clean, T0) - 1]  # the last reading before the dropout
    # held in the sensor frame; the tool's orientation barely changes: 1e-3 N
    np.testing.assert_allclose(tr.f_meas[inside], held, atol=1e-3)
    # the true force keeps moving meanwhile (what the held reading hides)
    assert np.ptp(tr.f_true[inside]) > 10 * np.ptp(tr.f_meas[inside])
    # after it: fresh readings again (the measured force follows the true one)
    after = tr.t >= T1 + 0.002
    assert np.max(np.abs(tr.f_meas[after] - tr.f_true[after])) < 0.05
    assert not np.allclose(tr.f_meas[after][:20], held, atol=1e-3)


def test_nan_readings_exactly_in_the_window(clean) -> None:
    tr = run(_with_faults(nan=((T0, T1),))).trace
    b = _before(tr, T0)
    np.testing.assert_allclose(tr.f_meas[b], clean.f_meas[b], rtol=0, atol=SAME)
    inside = (tr.t >= T0 - 1e-9) & (tr.t < T1 - 1e-9)
    assert inside.sum() == round((T1 - T0) / 0.001)
    assert np.isnan(tr.f_meas[inside]).all()
    assert np.isfinite(tr.f_meas[~inside]).all()
    # the controller never sees NaN: its output stays finite
    assert np.isfinite(tr.e_hat).all()


def test_spike_adds_its_size_to_one_reading_only(clean) -> None:
    ts, size = 0.9, 37.0
    tr = run(_with_faults(spikes=(ts,), spike_force=size)).trace
    k = _idx(tr, ts)
    b = _before(tr, ts)
    np.testing.assert_allclose(tr.f_meas[b], clean.f_meas[b], rtol=0, atol=SAME)
    # along the tool axis = -n: the measured normal force grows by the spike (1e-3 N: the
    # tool axis is within a milliradian of -n, cos error < 1e-6)
    assert tr.f_meas[k] - clean.f_meas[k] == pytest.approx(size, abs=1e-3)
    # one reading: the next ones are the sensor's again
    # (2 N: the arm's reaction to the spike puts inertial forces of the tool on the sensor)
    nxt = slice(k + 1, k + 6)
    assert np.max(np.abs(tr.f_meas[nxt] - tr.f_true[nxt])) < 2.0


def test_bias_jump_offsets_the_reading_from_its_time_on(clean) -> None:
    tb, jump = 0.8, 4.0
    tr = run(_with_faults(bias_jump_time=tb, bias_jump_force=jump)).trace
    b = _before(tr, tb)
    np.testing.assert_allclose(tr.f_meas[b], clean.f_meas[b], rtol=0, atol=SAME)
    # the measured force is the true one plus the jump (noise-free sensor), once the arm's
    # reaction to the jump has died out (0.05 N: the tool's inertial forces while wiping)
    after = tr.t >= tb + 0.1
    np.testing.assert_allclose(tr.f_meas[after] - tr.f_true[after], jump, atol=0.05)
    # and right at the jump, before the arm could move: the full jump
    k = _idx(tr, tb)
    assert tr.f_meas[k] - clean.f_meas[k] == pytest.approx(jump, abs=1e-3)
    # and the controller, tracking the biased reading, presses f_d - jump for real
    late = tr.t > tb + 0.2
    assert float(np.mean(tr.f_true[late])) == pytest.approx(20.0 - jump, abs=0.4)


def _best_lag(tr, lags) -> int:
    """The shift L [samples] that best explains f_meas[k] by f_true[k - L] in contact."""
    k = np.flatnonzero(tr.contact)
    k = k[k >= k[0] + max(lags) + 5]
    err = [float(np.mean(np.abs(tr.f_meas[k] - tr.f_true[k - L]))) for L in lags]
    return lags[int(np.argmin(err))]


@pytest.mark.parametrize("d", [0, 3, 17])
def test_extra_sensor_delay_shifts_the_measured_force_by_exactly_d_samples(clean, d) -> None:
    """The contact's step in the true force (0 to ~3 N in one tick with a hard contact;
    the default soft first touch ramps it over a few ticks) shows in the measured force
    exactly d samples later, and f_true shifted by d explains f_meas best."""
    scn = _base()
    arm = scn.arm
    scn = scn.replace(arm=arm.replace(sensor=arm.sensor.replace(delay_samples=d),
                                      mount=arm.mount.replace(touch_impedance=arm.mount.contact_impedance)))  # fmt: skip
    tr = run(scn).trace
    k_true = int(np.argmax(tr.f_true > 1.0))
    assert k_true == int(np.argmax(tr.contact))
    assert int(np.argmax(tr.f_meas > 1.0)) == k_true + d
    # before the step arrives the reading is the air's (below 1 N)
    assert np.all(tr.f_meas[k_true : k_true + d] < 1.0)
    assert _best_lag(tr, list(range(0, 2 * d + 6))) == d


@pytest.mark.parametrize("dz", [0.002, -0.004])
def test_surface_shift_moves_the_surface_by_the_configured_amount(clean, dz) -> None:
    """A lifted section (dz > 0) or a gap (dz < 0): the surface's rest position moves by dz
    during the window. Measured through the physics: on the spring mount the true force is
    k_e (x - x_e) with x_e the rest position, so a surface that really moved changes the
    true force by about k_e dz, and x_e records the move."""
    t0, t1 = 0.8, 0.9
    tr = run(_with_faults(surface_shift=((t0, t1, dz),))).trace
    b = _before(tr, t0)
    np.testing.assert_allclose(tr.f_true[b], clean.f_true[b], rtol=0, atol=SAME)
    np.testing.assert_allclose(tr.x_e[b], clean.x_e[b], rtol=0, atol=1e-12)
    inside = (tr.t >= t0) & (tr.t < t1)
    # x_e grows into the surface: a lifted surface is -dz in x_e
    np.testing.assert_allclose(tr.x_e[inside] - clean.x_e[inside], -dz, atol=1e-9)
    outside = ~inside
    np.testing.assert_allclose(tr.x_e[outside], clean.x_e[outside], atol=1e-9)
    # the physics saw it: in contact the true force is k_e (x - x_e) with the moved x_e
    # (3 N: the mount's damping, 100 N s/m, times the surface's speed of up to the 20 mm/s
    # approach cap; a surface that did not move would be off by k_e |dz| = 20-40 N), once
    # the contact has settled (three of its 8 ms time constants)
    settled = inside & (tr.t >= t0 + 0.025)
    k0 = _idx(tr, t0)
    if dz > 0:
        c = settled & tr.contact
        assert c.sum() == settled.sum()
        np.testing.assert_allclose(tr.f_true[c], tr.k_e[c] * (tr.x[c] - tr.x_e[c]), atol=3.0)
        # a few ticks after the lift the force has jumped by about k_e dz (the arm's own
        # ~1.8e5 N/m stiffness in series takes 5 %, the arm's reaction some more)
        jump = tr.f_true[k0 + 3] - clean.f_true[k0 + 3]
        assert 0.7 * 10000.0 * dz < jump < 1.05 * 10000.0 * dz
    else:
        # a 4 mm drop is more than the tool's 2 mm preload: contact is lost, with the tool
        # above the lowered surface, until the controller has closed the gap
        lost = settled & ~tr.contact
        assert lost.sum() > 0.5 * settled.sum()
        assert np.all(tr.f_true[lost] == 0.0)
        assert np.all(tr.x[lost] < tr.x_e[lost])
    # after the window the surface is back where it was
    back = (tr.t >= t1 + 0.04) & tr.contact
    np.testing.assert_allclose(tr.f_true[back], tr.k_e[back] * (tr.x[back] - tr.x_e[back]),
                               atol=3.0)  # fmt: skip


def test_stiffness_change_changes_the_realised_stiffness_from_its_time() -> None:
    """The reference run has the same schedule with the change after its end: the mass
    rule sees the same highest k_e, so both runs have the same controller."""
    tk, k1 = 0.8, 25000.0
    scn = _base().replace(stiffness=StiffnessSchedule(values=(10000.0, k1), times=(tk,)))
    ref = run(scn.replace(stiffness=StiffnessSchedule(values=(10000.0, k1), times=(5.0,)))).trace
    tr = run(scn).trace
    b = _before(tr, tk)
    np.testing.assert_allclose(tr.f_true[b], ref.f_true[b], rtol=0, atol=SAME)
    # x - x_e is the spring's deflection plus the contact's own penetration (the soft first
    # touch: ~40 µm at 20 N, 4 % of the deflection at 25 000 N/m), measured on the
    # reference run at the same force and removed
    c = ref.contact & (ref.t > 0.6)
    pen = float(np.median((ref.x - ref.x_e)[c] - ref.f_true[c] / 10000.0))
    assert 0.0 <= pen < 1e-4
    k_ref = ref.f_true[c] / ((ref.x - ref.x_e)[c] - pen)
    assert float(np.median(k_ref)) == pytest.approx(10000.0, rel=0.01)
    after = (tr.t >= tk + 0.002) & tr.contact
    k_real = tr.f_true[after] / (tr.x[after] - tr.x_e[after] - pen)
    assert float(np.median(k_real)) == pytest.approx(k1, rel=0.03)


def test_desired_force_beyond_the_limit_is_capped_only_there(clean) -> None:
    tj, big = 0.8, 400.0
    scn = _base().replace(force=ForceProfile(offset=(20.0, big), times=(tj,)))
    limit = scn.arm.fd_limit
    assert big > limit
    tr = run(scn).trace
    b = _before(tr, tj)
    np.testing.assert_allclose(tr.fd_raw[b], 20.0, rtol=0, atol=0)  # not touched below it
    np.testing.assert_allclose(tr.f_true[b], clean.f_true[b], rtol=0, atol=SAME)
    assert np.all(tr.fd_raw[~b] == limit)  # exactly the limit, not the request
    assert math.isfinite(float(tr.f_true.max()))
    assert tr.f_true.max() <= scn.arm.force_limit


# ----------------------------------------------------------------------------------------
# a blind sensor stops the run safely


@pytest.mark.parametrize("kind", ["nan", "dropout"])
def test_a_sensor_blind_from_the_start_stops_the_run_before_it_pushes(kind) -> None:
    """A sensor that never gives a usable reading: without the stop the arm would push
    blind into the surface (143 N against 20 N); with it, the run stops after
    ``arm.sensor_timeout`` with the reason, having touched nothing."""
    scn = _with_faults(**{kind: ((0.0, 100.0),)})
    res = run(scn)
    tr = res.trace
    assert res.status == "stopped"
    assert "sensor blind" in tr.stop_reason
    timeout = scn.arm.sensor_timeout
    # the first tick whose reading is older than the timeout is the last one recorded
    assert tr.t[-1] == pytest.approx(timeout + 0.001, abs=1e-9)
    assert not tr.contact.any()
    assert tr.sensor_age[-1] > timeout
    if kind == "nan":
        assert np.isnan(tr.f_meas[1:]).all()


def test_blind_longer_than_the_timeout_mid_run_stops_with_bounded_force(clean) -> None:
    t0 = T0
    scn = _with_faults(dropout=((t0, t0 + 0.2),))
    tr = run(scn).trace
    assert "sensor blind" in tr.stop_reason
    # the last fresh sample was at t0 - 1 ms; the stop comes when its age passes the timeout
    # (one tick of slack: the comparison of two float times at the boundary)
    assert tr.t[-1] == pytest.approx(t0 - 0.001 + scn.arm.sensor_timeout, abs=1.5e-3)
    assert tr.f_true.max() < 30.0
    # the age of the reading grows one control period per tick during the dropout
    inside = (tr.t >= t0) & (tr.t < tr.t[-1])
    np.testing.assert_allclose(np.diff(tr.sensor_age[inside]), 0.001, atol=1e-9)


def test_sensor_timeout_is_configurable_and_shorter_blindness_is_ridden_through() -> None:
    scn = _with_faults(nan=((T0, T0 + 0.03),))
    assert "sensor blind" in run(scn).trace.stop_reason  # 30 ms > the 20 ms default
    longer = scn.replace(arm=scn.arm.replace(sensor_timeout=0.05))
    tr = run(longer).trace
    assert tr.stop_reason == ""
    assert float(np.max(tr.sensor_age)) == pytest.approx(0.03, abs=1.5e-3)


def test_sensor_timeout_must_exceed_the_sensor_period() -> None:
    from avic.core.errors import ConfigError

    scn = _base()
    with pytest.raises(ConfigError, match="sensor period") as e:
        scn.arm.replace(sensor=scn.arm.sensor.replace(rate_hz=40.0))
    assert e.value.field == "sensor_timeout"
