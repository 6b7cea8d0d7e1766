"""Every part of the F/T sensor model acts inside the arm loop as configured: gravity
compensation with the configured (believed) tool mass, bias, noise level, filter cut-off,
delay, rate and frame. Expected values are computed here independently (the tool's mass
from the robot's config, rotations from Pinocchio, the filter by hand in numpy), never
taken from the loop's own output.

Without contact friction the tool's force on the surface is f_true along -n, so in world
axes the compensated sensor force is ``-f_true n + (what the sensor model adds)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.envs.arm.kinematics import ArmKinematics
from avic.runner import run
from avic.scenario import arm_scenarios

G = 9.81


def _scn(surface: str = "plane", duration: float = 1.1, **sensor):
    scn = arm_scenarios()[f"arm-{surface}"].replace(duration=duration)
    s = scn.arm.sensor.replace(noise_force_std=0.0, noise_torque_std=0.0)
    return scn.replace(arm=scn.arm.replace(sensor=s.replace(**sensor)))


def _steady(tr, t0: float = 0.8):
    return (tr.t >= t0) & tr.contact


def _tool_mass(scn) -> float:
    """What hangs below the measuring face: the tool (stem + sphere), docs/arm.md."""
    return float(scn.arm.robot.tool_mass)


def _R_sensor(scn, q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations world <- sensor frame from the joint angles (Pinocchio)."""
    kin = ArmKinematics(scn.arm.robot)
    fid = kin.model.getFrameId("ft_sensor")
    return np.array([kin.frame_pose(qi, fid)[1] for qi in q])


def _force_on_surface(tr) -> np.ndarray:
    """(n, 3) the tool's true force on the surface, world axes: MuJoCo's contact force
    (normal and friction drag), recorded as ``f_contact``; frictionless it is -f_true n."""
    return tr.f_contact


@pytest.fixture(scope="module")
def plane():
    return run(_scn()).trace


def test_clean_sensor_reads_the_true_force_in_world_axes(plane) -> None:
    """Frame and identified calibration: f_sensor (world) = the force on the surface."""
    s = _steady(plane)
    np.testing.assert_allclose(plane.f_sensor[s], _force_on_surface(plane)[s], atol=0.05)
    np.testing.assert_allclose(plane.f_meas[s], plane.f_true[s], atol=0.05)


@pytest.mark.parametrize("believed", [0.0, 0.62])
@pytest.mark.parametrize("surface", ["plane", "slope"])
def test_mis_set_tool_mass_is_a_force_offset_along_gravity(surface, believed) -> None:
    """Compensating a mass m' for a tool of mass m leaves (m' - m) g in the reading, along
    gravity (world -z, on the slope too); the measured normal force sees its part along
    the normal."""
    scn = _scn(surface, tool_mass=believed)
    tr = run(scn).trace
    dm = believed - _tool_mass(scn)
    s = _steady(tr)
    offset = tr.f_sensor[s] - _force_on_surface(tr)[s]
    np.testing.assert_allclose(offset, np.tile([0.0, 0.0, -dm * G], (s.sum(), 1)), atol=0.05)
    n_z = tr.n_est[s, 2]
    np.testing.assert_allclose(tr.f_meas[s] - tr.f_true[s], dm * G * n_z, atol=0.05)


def test_mis_set_tool_mass_makes_the_arm_press_that_much_less() -> None:
    """As on a real robot: tracking the biased reading, the arm presses f_d - (m' - m) g."""
    scn = _scn(duration=2.2, tool_mass=0.62)
    tr = run(scn).trace
    dm = 0.62 - _tool_mass(scn)
    late = tr.t > 1.9
    assert float(np.mean(tr.f_true[late])) == pytest.approx(20.0 - dm * G, abs=0.15)


def test_bias_is_added_in_the_sensor_frame(plane) -> None:
    """A bias (sensor axes) appears in world axes rotated by the sensor's orientation."""
    bias = (1.5, -0.8, 3.0)
    scn = _scn(bias_force=bias)
    tr = run(scn).trace
    s = _steady(tr)
    R = _R_sensor(scn, tr.q[s])
    expected = R @ np.asarray(bias)  # (n, 3)
    np.testing.assert_allclose(tr.f_sensor[s] - _force_on_surface(tr)[s], expected, atol=0.05)
    # the tool axis points into the surface, so the z bias reads as extra pressing force
    assert float(np.mean(tr.f_meas[s] - tr.f_true[s])) == pytest.approx(bias[2], abs=0.05)


def test_noise_level_on_the_arm(plane) -> None:
    std = 0.5
    tr = run(_scn(noise_force_std=std, seed=3)).trace
    s = _steady(tr, 0.6)
    err = tr.f_meas[s] - tr.f_true[s]
    # 500 samples: the sample std is within ~3 % (1σ) of the true one; 10 % is > 3σ.
    # The noise-free sensor's own error (inertial forces) is < 0.05 N and adds in quadrature.
    assert float(np.std(err)) == pytest.approx(std, rel=0.1)
    assert abs(float(np.mean(err))) < 4 * std / math.sqrt(s.sum())


def test_filter_cut_off_on_the_arm(plane) -> None:
    """y += a (x - y) per sample, by hand over the true force, explains the measured one."""
    a = 0.05  # -3 dB at about 8.2 Hz at 1 kHz
    scn = _scn(filter_coefficient=a)
    assert scn.arm.sensor.cutoff_hz == pytest.approx(
        1000.0 / (2 * math.pi) * math.acos(1 - a * a / (2 * (1 - a))), rel=1e-12
    )
    tr = run(scn).trace
    y = np.empty_like(tr.f_true)
    y[0] = tr.f_meas[0]
    for k in range(1, len(y)):
        y[k] = y[k - 1] + a * (tr.f_true[k] - y[k - 1])
    c = tr.t >= tr.t[int(np.argmax(tr.contact))] + 0.05
    np.testing.assert_allclose(tr.f_meas[c], y[c], atol=0.1)
    # and it is a real lag: the unfiltered force differs by far more at the contact step
    assert float(np.max(np.abs(tr.f_meas - tr.f_true))) > 1.0


def test_sample_rate_holds_the_reading_between_samples(plane) -> None:
    rate = 250.0  # a sample every 4 control ticks
    tr = run(_scn(rate_hz=rate)).trace
    s = np.flatnonzero(_steady(tr, 0.7))
    s = s[(s % 4 == 0) & (s + 4 < len(tr))]
    blocks = np.stack([tr.f_meas[s + i] for i in range(4)])  # (4, n)
    # held in the sensor frame: within a block only the tool's tiny rotation changes it
    assert float(np.max(np.ptp(blocks, axis=0))) < 1e-3
    np.testing.assert_allclose(tr.f_meas[s], tr.f_true[s], atol=0.05)
    # the contact's step shows at the next sample instant (ticks 0, 4, 8, ...), not before
    k_c = int(np.argmax(tr.f_true > 1.0))
    assert int(np.argmax(tr.f_meas > 1.0)) == 4 * math.ceil(k_c / 4)


def test_mis_set_tool_com_is_a_torque_offset(plane) -> None:
    """A believed centre of mass c' for a tool at c leaves (c' - c) × m Rᵀg in the sensor
    frame, i.e. R(c' - c) × m g in world axes; the force (and so the run) is unchanged."""
    from avic.robot_assets import tool_geometry

    scn = _scn()
    # the tool's COM in the tool body (= sensor) frame, from the robot's tool geometry
    c_true = np.asarray(tool_geometry(scn.arm.robot).tool.com, dtype=float)
    dc = np.array([0.02, -0.01, 0.005])
    tr = run(_scn(tool_com=tuple(c_true + dc))).trace
    np.testing.assert_allclose(tr.f_meas, plane.f_meas, rtol=0, atol=1e-9)
    R = _R_sensor(scn, tr.q)
    m = _tool_mass(scn)
    expected = np.cross(R @ dc, m * np.array([0.0, 0.0, -G]))  # (n, 3)
    np.testing.assert_allclose(tr.tau_sensor - plane.tau_sensor, expected, atol=1e-6)
    assert np.abs(expected).max() > 1e-2  # a visible offset (0.12 kg at 2 cm: 0.024 N m)
