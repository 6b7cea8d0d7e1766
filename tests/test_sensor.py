"""F/T sensor model (gravity compensation, bias, noise, filter, delay, rate, seeds), the
MuJoCo force-sensor sign convention, and the pure wrench transforms."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from avic.core.config import from_dict
from avic.core.errors import ConfigError
from avic.envs.arm import sensor as sensor_mod
from avic.envs.arm.contact import contact_normal_force
from avic.envs.arm.sensor import FTSensor, FTSensorConfig, normal_force
from avic.envs.arm.wrench import (
    STANDARD_GRAVITY,
    gravity_wrench,
    shift_wrench,
    wrench_adjoint,
    wrench_to_frame,
)

G = np.asarray(STANDARD_GRAVITY)


def _rot(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


# ----------------------------------------------------------------------------------------
# wrench algebra


def test_wrench_to_frame_preserves_power_and_matches_adjoint() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        R_b_a, p_b_a = _rot(rng), rng.normal(size=3)
        f_a, tau_a = rng.normal(size=3), rng.normal(size=3)
        f_b, tau_b = wrench_to_frame(f_a, tau_a, R_b_a, p_b_a)
        # a rigid twist given at B's origin, in B; the same twist at A's origin, in A
        v_b, w_b = rng.normal(size=3), rng.normal(size=3)
        v_a = R_b_a.T @ (v_b + np.cross(w_b, p_b_a))
        w_a = R_b_a.T @ w_b
        assert f_a @ v_a + tau_a @ w_a == pytest.approx(f_b @ v_b + tau_b @ w_b, abs=1e-12)
        X = wrench_adjoint(R_b_a, p_b_a)
        np.testing.assert_allclose(X @ np.r_[f_a, tau_a], np.r_[f_b, tau_b], atol=1e-12)


def test_wrench_transforms_compose_and_shift() -> None:
    rng = np.random.default_rng(1)
    R_ba, p_ba, R_cb, p_cb = _rot(rng), rng.normal(size=3), _rot(rng), rng.normal(size=3)
    f, tau = rng.normal(size=3), rng.normal(size=3)
    two = wrench_to_frame(*wrench_to_frame(f, tau, R_ba, p_ba), R_cb, p_cb)
    one = wrench_to_frame(f, tau, R_cb @ R_ba, R_cb @ p_ba + p_cb)
    np.testing.assert_allclose(np.r_[two], np.r_[one], atol=1e-12)
    # shift: a pure force through point P has no torque about P
    p = rng.normal(size=3)
    _, tau_s = shift_wrench(f, np.cross(p, f), p)
    np.testing.assert_allclose(tau_s, 2 * np.cross(p, f), atol=1e-12)
    np.testing.assert_allclose(shift_wrench(f, np.cross(p, f), -p)[1], 0.0, atol=1e-12)


def test_gravity_wrench_is_minus_gradient_of_potential() -> None:
    """Finite differences: τ·δθ = -δU for small rotations of the tool about the sensor."""
    rng = np.random.default_rng(2)
    m, c = 0.8, np.array([0.01, -0.02, 0.09])
    R = _rot(rng)
    f, tau = gravity_wrench(m, c, R, G)
    np.testing.assert_allclose(f, m * R.T @ G, atol=1e-15)

    def potential(Rw: np.ndarray) -> float:
        return -m * G @ (Rw @ c)

    h = 1e-6
    for k in range(3):
        dtheta = np.zeros(3)
        dtheta[k] = h
        # rotation about sensor axis k (body-frame perturbation)
        dR = np.eye(3) + _skew(dtheta)
        grad = (potential(R @ dR) - potential(R @ dR.T)) / (2 * h)
        assert tau[k] == pytest.approx(-grad, abs=1e-8)


# ----------------------------------------------------------------------------------------
# MuJoCo sign convention


HANG_XML = """
<mujoco>
  <option gravity="0 0 -9.81" timestep="0.001"/>
  <worldbody>
    <body name="flange" pos="0 0 1">
      <geom type="box" size="0.03 0.03 0.01" mass="1"/>
      <body name="tool" pos="0 0 -0.05" euler="{euler}">
        <site name="ft_sensor"/>
        <geom type="capsule" fromto="0 0 0 0.0 0.0 0.06" size="0.005" mass="0.2"/>
        <geom type="sphere" size="0.02" pos="0.01 -0.02 0.08" mass="0.5"/>
      </body>
    </body>
  </worldbody>
  <sensor><force site="ft_sensor"/><torque site="ft_sensor"/></sensor>
</mujoco>"""


@pytest.mark.parametrize("euler", ["0 0 0", "3.14159 0 0", "0.3 -1.1 0.7", "1.5 0.2 -2.5"])
def test_mujoco_force_sensor_on_hanging_tool_and_exact_compensation(euler: str) -> None:
    """A static tool reads -m g (the parent's support, on the child) and c × (-m g); with
    the tool's mass and COM the compensated wrench is zero in every pose."""
    model = mujoco.MjModel.from_xml_string(HANG_XML.format(euler=euler))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tool = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "tool")
    mass = float(model.body_subtreemass[tool])
    R = data.site_xmat[0].reshape(3, 3)
    com_sensor = R.T @ (data.xipos[tool] - data.site_xpos[0])
    f, tau = data.sensordata[:3], data.sensordata[3:6]
    np.testing.assert_allclose(R @ f, [0.0, 0.0, mass * 9.81], atol=1e-9)  # points up
    np.testing.assert_allclose(tau, np.cross(com_sensor, -mass * R.T @ G), atol=1e-9)
    cfg = FTSensorConfig(tool_mass=mass, tool_com=tuple(com_sensor))
    np.testing.assert_allclose(FTSensor(cfg).update(0.0, f, tau, R), 0.0, atol=1e-9)


def test_end_to_end_sign_pressing_force_is_positive() -> None:
    """Tool on a slide joint pressed onto a box: compensated sensor force rotated to world,
    projected with ``normal_force``, equals MuJoCo's ground-truth contact force."""
    xml = """
    <mujoco><option timestep="0.001"/>
      <worldbody>
        <geom name="table" type="box" size="0.2 0.2 0.01" pos="0 0 -0.01"/>
        <body name="flange" pos="0 0 0.05">
          <joint name="z" type="slide" axis="0 0 1" damping="200"/>
          <geom type="box" size="0.02 0.02 0.005" mass="1" contype="0" conaffinity="0"/>
          <body name="tool" pos="0 0 -0.01" euler="0.2 0.1 0">
            <site name="ft_sensor"/>
            <geom name="tip" type="sphere" size="0.02" pos="0 0 -0.0101" mass="0.4"/>
          </body>
        </body>
      </worldbody>
      <actuator><motor joint="z"/></actuator>
      <sensor><force site="ft_sensor"/><torque site="ft_sensor"/></sensor>
    </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.ctrl[0] = -15.0
    for _ in range(1500):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    tool = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "tool")
    R = data.site_xmat[0].reshape(3, 3)
    com = R.T @ (data.xipos[tool] - data.site_xpos[0])
    sensor = FTSensor(FTSensorConfig(tool_mass=0.4, tool_com=tuple(com)))
    w = sensor.update(0.0, data.sensordata[:3], data.sensordata[3:], R)
    f_world = R @ w[:3]
    tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "tip")
    table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    truth = contact_normal_force(model, data, tip, [table])
    assert truth > 10.0
    assert f_world[2] < 0.0  # the tool pushes the table down
    assert normal_force(f_world, [0.0, 0.0, 1.0]) == pytest.approx(truth, rel=1e-6)


# ----------------------------------------------------------------------------------------
# the numpy pipeline


def test_gravity_compensation_exact_in_random_poses_with_contact_wrench() -> None:
    rng = np.random.default_rng(3)
    m, c = 1.3, (0.002, -0.004, 0.07)
    sensor = FTSensor(FTSensorConfig(tool_mass=m, tool_com=c))
    for k in range(30):
        R = _rot(rng)
        f_env, tau_env = rng.normal(size=3) * 10, rng.normal(size=3)  # on the tool
        w_f, w_tau = gravity_wrench(m, c, R, G)
        reading_f, reading_tau = -w_f - f_env, -w_tau - tau_env  # MuJoCo convention
        out = sensor.update(k * 1e-3, reading_f, reading_tau, R)
        np.testing.assert_allclose(out, np.r_[f_env, tau_env] * -1.0, atol=1e-12)


def test_bias_and_noise_statistics() -> None:
    cfg = FTSensorConfig(
        bias_force=(0.5, -1.0, 2.0),
        bias_torque=(0.01, 0.02, -0.03),
        noise_force_std=0.3,
        noise_torque_std=0.005,
        seed=11,
    )
    s = FTSensor(cfg)
    n = 20000
    out = np.array([s.update(i * 1e-3, np.zeros(3), np.zeros(3), np.eye(3)) for i in range(n)])
    bias = np.r_[cfg.bias_force, cfg.bias_torque]
    std = np.r_[[0.3] * 3, [0.005] * 3]
    assert np.all(np.abs(out.mean(0) - bias) < 4 * std / math.sqrt(n))
    np.testing.assert_allclose(out.std(0), std, rtol=0.03)
    # axes are independent
    corr = np.corrcoef(out.T)
    assert np.abs(corr - np.eye(6)).max() < 0.05


def test_delay_is_exactly_n_samples() -> None:
    for n_delay in (0, 1, 7):
        s = FTSensor(FTSensorConfig(delay_samples=n_delay))
        outs = []
        for k in range(30):
            f = np.array([0.0, 0.0, 1.0 if k >= 10 else 0.0])
            outs.append(s.update(k * 1e-3, f, np.zeros(3), np.eye(3))[2])
        first = int(np.flatnonzero(np.asarray(outs) > 0.5)[0])
        assert first == 10 + n_delay
        assert outs[first] == 1.0
        assert outs[first - 1] == 0.0


def test_filter_step_response_matches_closed_form() -> None:
    alpha = 0.2
    cfg = FTSensorConfig(filter_coefficient=alpha)
    s = FTSensor(cfg)
    s.update(0.0, np.zeros(3), np.zeros(3), np.eye(3))  # baseline sample: y = 0
    y = [s.update(k * 1e-3, [0.0, 4.0, 0.0], [0.0, 0.0, 2.0], np.eye(3)) for k in range(1, 40)]
    n = np.arange(1, 40)
    np.testing.assert_allclose([w[1] for w in y], 4.0 * (1 - (1 - alpha) ** n), atol=1e-12)
    np.testing.assert_allclose([w[5] for w in y], 2.0 * (1 - (1 - alpha) ** n), atol=1e-12)
    # the documented -3 dB frequency
    w = 2 * math.pi * cfg.cutoff_hz / cfg.rate_hz
    gain = abs(alpha / (1 - (1 - alpha) * np.exp(-1j * w)))
    assert gain == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert FTSensorConfig().cutoff_hz == math.inf


def test_sample_and_hold_at_the_sensor_rate() -> None:
    s = FTSensor(FTSensorConfig(rate_hz=250.0))
    outs, taken = [], []
    for k in range(40):  # 1 kHz calls, ramp input
        outs.append(s.update(k * 1e-3, [k * 1.0, 0, 0], np.zeros(3), np.eye(3))[0])
        taken.append(s.n_samples)
    assert outs == [4.0 * (k // 4) for k in range(40)]
    assert taken[-1] == 10
    assert s.last_sample_time == pytest.approx(36e-3)


def test_slow_calls_process_every_elapsed_sample() -> None:
    """Control at 200 Hz, sensor at 1 kHz: 5 samples per call, filter time in samples.
    Between calls the input is held, so the step comes right after a slow call."""
    alpha = 0.1
    slow = FTSensor(FTSensorConfig(filter_coefficient=alpha, delay_samples=3))
    fast = FTSensor(FTSensorConfig(filter_coefficient=alpha, delay_samples=3))
    for k in range(0, 200):
        f = [0.0, 0.0, 1.0 if k >= 51 else 0.0]
        out_fast = fast.update(k * 1e-3, f, np.zeros(3), np.eye(3))
        if k % 5 == 0:
            out_slow = slow.update(k * 1e-3, f, np.zeros(3), np.eye(3))
            np.testing.assert_allclose(out_slow, out_fast, atol=1e-12)
    assert (slow.n_samples, fast.n_samples) == (196, 200)
    # a long gap is fast-forwarded
    slow.update(1e4, [0.0, 0.0, 3.0], np.zeros(3), np.eye(3))
    assert slow.output[2] == pytest.approx(3.0, abs=1e-9)


def test_same_seed_same_samples_other_seed_different_reset_replays() -> None:
    cfg = FTSensorConfig(noise_force_std=1.0, noise_torque_std=0.1, seed=5)

    def run(s: FTSensor) -> np.ndarray:
        return np.array([s.update(k * 1e-3, np.ones(3), np.ones(3), np.eye(3)) for k in range(300)])

    a, b = FTSensor(cfg), FTSensor(cfg)
    ra = run(a)
    assert np.array_equal(ra, run(b))
    assert not np.allclose(ra, run(FTSensor(cfg.replace(seed=6))))
    a.reset()
    assert np.array_equal(ra, run(a))


@pytest.mark.parametrize("kept", [16, 2])
def test_noise_rows_are_the_seeds_stream_in_every_block(kept: int, monkeypatch) -> None:
    """Sample k gets row k of default_rng(seed).standard_normal((·, 6)) · std (what each
    sensor drew for itself before the shared streams), through new blocks, skips over whole
    blocks, the blocks past the kept ones (kept = 2: each sensor's own generator), and with
    two sensors of one seed taking turns (the stream's blocks are shared)."""
    monkeypatch.setattr(sensor_mod, "_STREAM_KEPT", kept)
    monkeypatch.setattr(sensor_mod, "_STREAMS", {})
    std = np.array([0.3, 0.3, 0.3, 0.01, 0.01, 0.01])
    cfg = FTSensorConfig(tool_mass=0.0, tool_com=(0.0, 0.0, 0.0), noise_force_std=0.3,
                         noise_torque_std=0.01, seed=11)  # fmt: skip
    rows = np.random.default_rng(11).standard_normal((9 * 1024, 6)) * std
    a, b = FTSensor(cfg), FTSensor(cfg)
    v = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] + [0.0] * 6  # R = I, no reading
    ks = [0, 1, 2, 1023, 1024, 1025, 1500, 2047, 2048, 4700, 4701, 7000, 9 * 1024 - 1]
    for k in ks:  # (k ms at 1 kHz: sample k)
        for s in (a, b):
            got = s.update_row(k * 1e-3, v)
            assert got == rows[k].tolist(), k
    assert a._block == b._block == (9 * 1024 - 1) // 1024


def test_noise_streams_made_on_several_threads_are_each_seeds_own() -> None:
    """Sensors of 40 seeds (more than the streams kept) made and sampled on four threads at
    once: each sample is its seed's own row (the registry and each stream's blocks are
    made under a lock)."""
    import threading

    std = np.array([0.2, 0.2, 0.2, 0.004, 0.004, 0.004])
    v = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] + [0.0] * 6
    bad: list[int] = []

    def work(seeds: range) -> None:
        for seed in seeds:
            cfg = FTSensorConfig(tool_mass=0.0, tool_com=(0.0, 0.0, 0.0), noise_force_std=0.2,
                                 noise_torque_std=0.004, seed=seed)  # fmt: skip
            rows = np.random.default_rng(seed).standard_normal((2 * 1024, 6)) * std
            s = FTSensor(cfg)
            for k in (0, 5, 1023, 1024, 2047):
                if s.update_row(k * 1e-3, v) != rows[k].tolist():
                    bad.append(seed)

    threads = [threading.Thread(target=work, args=(range(t, 40, 4),)) for t in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert bad == []


def test_compensation_without_the_zero_gravity_products_is_the_same_floats() -> None:
    """With g = (0, 0, g_z) the sensor leaves out the weight's products with g_x and g_y;
    against the full formula, written out here, on poses and readings full of exact zeros of
    both signs (repr tells -0.0 from 0.0): the same six floats, for +0.0, nonzero and -0.0
    biases (a bias of -0.0 keeps the full formula: a zero's sign would reach the output)."""
    rng = np.random.default_rng(4)
    picks = np.array([0.0, -0.0, 1.0, -1.0, 0.3, -0.7])
    for gravity in ((0.0, 0.0, -9.81), (-0.0, 0.0, -9.81), (0.0, -0.0, 3.0)):
        for bias in ((0.0,) * 6, (0.5, -0.2, 0.0, 0.01, 0.0, -0.03), (-0.0,) * 6):
            for m, com in ((0.37, (0.0, -0.0, 0.04)), (0.0, (0.01, 0.02, -0.0))):
                cfg = FTSensorConfig(tool_mass=m, tool_com=com, gravity=gravity,
                                     bias_force=bias[:3], bias_torque=bias[3:])  # fmt: skip
                s = FTSensor(cfg)
                assert s._g_z == (bias[0] != 0.0 or math.copysign(1.0, bias[0]) > 0.0)
                gx, gy, gz = gravity
                cx, cy, cz = com
                for k in range(400):
                    v = rng.choice(picks, 15).tolist() if k % 2 else (
                        np.where(rng.random(15) < 0.5, rng.choice(picks, 15), rng.normal(size=15))
                    ).tolist()  # fmt: skip
                    r0, r1, r2, r3, r4, r5, r6, r7, r8, f0, f1, f2, t0, t1, t2 = v
                    wx = m * (r0 * gx + r3 * gy + r6 * gz)
                    wy = m * (r1 * gx + r4 * gy + r7 * gz)
                    wz = m * (r2 * gx + r5 * gy + r8 * gz)
                    b0, b1, b2, b3, b4, b5 = bias
                    want = [f0 + wx + b0, f1 + wy + b1, f2 + wz + b2,
                            t0 + cy * wz - cz * wy + b3, t1 + cz * wx - cx * wz + b4,
                            t2 + cx * wy - cy * wx + b5]  # fmt: skip
                    got = s.update_row(k * 1e-3, v)
                    assert repr(got) == repr(want), (v, got, want)
    assert not FTSensor(FTSensorConfig(bias_torque=(0.0, -0.0, 0.0)))._g_z
    assert not FTSensor(FTSensorConfig(gravity=(0.1, 0.0, -9.81)))._g_z


def test_time_going_backwards_is_refused() -> None:
    s = FTSensor(FTSensorConfig())
    s.update(1.0, np.zeros(3), np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match="reset"):
        s.update(0.5, np.zeros(3), np.zeros(3), np.eye(3))


def test_config_validation_names_fields() -> None:
    for field, bad in [
        ("filter_coefficient", 0.0),
        ("filter_coefficient", 1.5),
        ("delay_samples", -1),
        ("rate_hz", 0.0),
        ("noise_force_std", -0.1),
        ("tool_mass", math.nan),
    ]:
        with pytest.raises(ConfigError) as e:
            FTSensorConfig(**{field: bad})
        assert e.value.field == field
    cfg = from_dict(FTSensorConfig, {"tool_com": [0, 0, 0.05], "delay_samples": 2})
    assert cfg.tool_com == (0.0, 0.0, 0.05)
    assert cfg.delay_samples == 2


def test_normal_force_sign_and_normalisation() -> None:
    assert normal_force([0.0, 0.0, -12.0], [0.0, 0.0, 1.0]) == pytest.approx(12.0)
    assert normal_force([0.0, 0.0, -12.0], [0.0, 0.0, 5.0]) == pytest.approx(12.0)
    assert normal_force([0.0, 0.0, 3.0], [0.0, 0.0, 1.0]) == pytest.approx(-3.0)  # pulling
    with pytest.raises(ValueError, match="non-zero"):
        normal_force([1.0, 0, 0], [0.0, 0.0, 0.0])
