"""F/T sensor model, the parts tests/test_sensor.py leaves open: gravity compensation with
an arbitrary gravity vector (``compensate`` and the loop's ``update``), the calibration
(``calibrated``: a mis-set tool mass is a force offset of Δm·g), the state before the first
sample, the start-up (filter and delay line full of the first sample), the noise stream
(sample k gets row k of the seeded Generator's stream, however the sensor is called) and
the fast-forward over long gaps between calls.

Expected values come from numpy written out here (m Rᵀg, c × m Rᵀg, the IIR recursion, the
seeded Generator), never from the sensor's own output.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.envs.arm.sensor import FTSensor, FTSensorConfig, normal_force

GRAVITY = (1.3, -2.1, -9.4)  # every component non-zero: a swapped or dropped term shows


def _rot(rng: np.random.Generator) -> np.ndarray:
    """A random rotation matrix (QR of a Gaussian matrix, sign-fixed to det +1)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _weight(m: float, c: np.ndarray, R: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The compensation term written out: (m Rᵀg, c × m Rᵀg) (6,)."""
    w = m * (R.T @ g)
    return np.r_[w, np.cross(c, w)]


def test_compensate_adds_the_tool_weight_in_the_sensor_frame_for_any_gravity() -> None:
    rng = np.random.default_rng(20)
    m, c, g = 0.9, np.array([0.03, -0.01, 0.08]), np.asarray(GRAVITY)
    sensor = FTSensor(FTSensorConfig(tool_mass=m, tool_com=tuple(c), gravity=GRAVITY))
    for _ in range(10):
        R = _rot(rng)
        f, tau = rng.normal(size=3) * 5.0, rng.normal(size=3)
        out = sensor.compensate(f, tau, R)
        assert out.shape == (6,)
        # atol 1e-12: the same sums, numpy's matrix product against the written-out terms
        np.testing.assert_allclose(out, np.r_[f, tau] + _weight(m, c, R, g), atol=1e-12)


def test_update_compensates_and_adds_bias_for_any_gravity() -> None:
    rng = np.random.default_rng(21)
    m, c, g = 1.7, np.array([-0.02, 0.04, 0.06]), np.asarray(GRAVITY)
    bias = np.array([0.4, -0.3, 1.1, 0.02, -0.05, 0.01])
    cfg = FTSensorConfig(tool_mass=m, tool_com=tuple(c), gravity=GRAVITY,
                         bias_force=tuple(bias[:3]), bias_torque=tuple(bias[3:]))  # fmt: skip
    sensor = FTSensor(cfg)
    for k in range(20):
        R = _rot(rng)
        f, tau = rng.normal(size=3) * 5.0, rng.normal(size=3)
        out = sensor.update(k * 1e-3, f, tau, R)
        want = np.r_[f, tau] + _weight(m, c, R, g) + bias
        np.testing.assert_allclose(out, want, atol=1e-12)  # as above: other summation order
        flat = sensor.update_values((k + 0.5) * 1e-3, f.tolist(), tau.tolist(), R.ravel().tolist())
        np.testing.assert_allclose(flat, want, atol=1e-12)  # held: no new sample at k + 0.5


def test_an_unset_com_compensates_the_force_only() -> None:
    """tool_mass set, tool_com unset: the weight acts at the sensor origin (no torque)."""
    rng = np.random.default_rng(22)
    sensor = FTSensor(FTSensorConfig(tool_mass=2.0, gravity=GRAVITY))
    R = _rot(rng)
    f, tau = rng.normal(size=3), rng.normal(size=3)
    out = sensor.compensate(f, tau, R)
    np.testing.assert_allclose(out[:3], f + 2.0 * R.T @ np.asarray(GRAVITY), atol=1e-12)
    np.testing.assert_array_equal(out[3:], tau)  # tau + 0·w: the same numbers
    # nothing set: nothing compensated
    np.testing.assert_array_equal(FTSensor(FTSensorConfig()).compensate(f, tau, R), np.r_[f, tau])


def test_calibrated_fills_only_the_unset_fields() -> None:
    ident_mass, ident_com = 1.25, (0.01, -0.02, 0.09)
    both = FTSensorConfig().calibrated(ident_mass, list(ident_com))
    assert both.tool_mass == 1.25
    assert both.tool_com == ident_com
    assert type(both.tool_mass) is float
    assert type(both.tool_com) is tuple
    assert FTSensorConfig().calibrated(2, [0, 0, 1]).tool_com == (0.0, 0.0, 1.0)
    kept = FTSensorConfig(tool_mass=1.5).calibrated(ident_mass, ident_com)
    assert kept.tool_mass == 1.5
    assert kept.tool_com == ident_com
    kept_com = FTSensorConfig(tool_com=(0.0, 0.0, 0.05)).calibrated(ident_mass, ident_com)
    assert kept_com.tool_mass == 1.25
    assert kept_com.tool_com == (0.0, 0.0, 0.05)
    other = FTSensorConfig(noise_force_std=0.2, delay_samples=3).calibrated(1.0, (0, 0, 0))
    assert (other.noise_force_std, other.delay_samples) == (0.2, 3)


def test_a_mis_set_tool_mass_reads_as_a_force_offset_of_delta_m_g() -> None:
    """A tool of 1.2 kg hangs at rest (reading -m Rᵀg, c × (-m Rᵀg)); the controller's
    calibration says 1.5 kg: the compensated force is +0.3 kg · g, along gravity."""
    rng = np.random.default_rng(23)
    m_true, m_set, c = 1.2, 1.5, np.array([0.0, 0.01, 0.07])
    g = np.asarray(GRAVITY)
    cfg = FTSensorConfig(gravity=GRAVITY, tool_mass=m_set).calibrated(m_true, tuple(c))
    for k in range(5):
        R = _rot(rng)
        reading = -_weight(m_true, c, R, g)
        out = FTSensor(cfg).update(k * 1e-3, reading[:3], reading[3:], R)
        np.testing.assert_allclose(R @ out[:3], (m_set - m_true) * g, atol=1e-12)
        np.testing.assert_allclose(out[3:], np.cross(c, (m_set - m_true) * R.T @ g), atol=1e-12)


def test_before_the_first_sample_and_after_reset() -> None:
    s = FTSensor(FTSensorConfig(delay_samples=2, filter_coefficient=0.5))
    for _ in range(2):
        out = s.output
        assert out.shape == (6,)
        assert out.dtype == np.float64
        np.testing.assert_array_equal(out, np.zeros(6))
        assert math.isnan(s.last_sample_time)
        assert s.n_samples == 0
        for k in range(5):
            s.update(k * 1e-3, [1.0, 2.0, 3.0], [0.1, 0.2, 0.3], np.eye(3))
        assert s.n_samples == 5
        assert s.last_sample_time == pytest.approx(4e-3)
        s.reset()


def test_filter_and_delay_line_start_full_of_the_first_sample() -> None:
    """No start-up transient: a constant input reads as itself from the first sample on."""
    x = np.array([3.0, -4.0, 12.0, 0.5, -0.25, 0.125])
    for alpha, delay in ((0.2, 3), (1.0, 5), (0.05, 0)):
        s = FTSensor(FTSensorConfig(filter_coefficient=alpha, delay_samples=delay))
        for k in range(12):
            out = s.update(k * 1e-3, x[:3], x[3:], np.eye(3))
            np.testing.assert_allclose(out, x, rtol=1e-12)  # y + α(x − y) with y = x: 1 ulp


@pytest.mark.parametrize("delay", [0, 3])
def test_without_filter_each_sample_passes_unchanged(delay: int) -> None:
    """α = 1 (the default) is no filter: the output is the input sample itself (delay_samples
    back), whatever the previous sample was (no y + (x − y) rounding)."""
    rng = np.random.default_rng(24)
    s = FTSensor(FTSensorConfig(delay_samples=delay))
    xs = [rng.normal(size=6) * 10.0 ** rng.integers(-3, 4, size=6) for _ in range(200)]
    for k, x in enumerate(xs):
        out = s.update(k * 1e-3, x[:3], x[3:], np.eye(3))
        # the same numbers: nothing computed on them (the first sample fills the line)
        np.testing.assert_array_equal(out, xs[max(k - delay, 0)])


@pytest.mark.parametrize("every", [1, 2, 3, 700])  # samples per call; 700: over the blocks
def test_sample_k_gets_row_k_of_the_seeded_noise_stream(every: int) -> None:
    """Noise of sample k = row k of default_rng(seed).standard_normal((n, 6)) · std, however
    often the sensor is called (the documented reproducibility: _skip_noise)."""
    std = np.r_[[0.3] * 3, [0.01] * 3]
    cfg = FTSensorConfig(noise_force_std=0.3, noise_torque_std=0.01, seed=7)
    n = 2200  # two block boundaries of the sensor's noise buffer (1024 rows)
    rows = np.random.default_rng(7).standard_normal((n, 6)) * std
    s = FTSensor(cfg)
    for k in range(0, n, every):
        out = s.update(k * 1e-3, np.zeros(3), np.zeros(3), np.eye(3))
        # delay 0, no filter: the output is sample k, 0 + noise; atol: the same product
        np.testing.assert_allclose(out, rows[k], rtol=0, atol=1e-15)


def _reference(cfg: FTSensorConfig, xs: np.ndarray) -> np.ndarray:
    """The pipeline written out over every sample: x + bias + noise row k, the IIR
    y += α (x − y) started at the first sample, then delay_samples back (n, 6)."""
    n = xs.shape[0]
    std = np.r_[[cfg.noise_force_std] * 3, [cfg.noise_torque_std] * 3]
    bias = np.r_[cfg.bias_force, cfg.bias_torque]
    v = xs + bias + np.random.default_rng(cfg.seed).standard_normal((n, 6)) * std
    y = np.empty_like(v)
    y[0] = v[0]
    for k in range(1, n):
        y[k] = y[k - 1] + cfg.filter_coefficient * (v[k] - y[k - 1])
    d = cfg.delay_samples
    return np.vstack([np.repeat(y[:1], d, axis=0), y[: n - d]]) if d else y


@pytest.mark.parametrize("alpha", [0.3, 1.0])
def test_calls_with_long_gaps_match_the_pipeline_sample_by_sample(alpha: float) -> None:
    """The sensor called now and then (the input held until the next call, as update()
    documents: the samples since the last call see the current input), across gaps far
    longer than the delay plus the filter's memory and than the noise buffer: its output
    at each call is the pipeline's at that sample."""
    cfg = FTSensorConfig(noise_force_std=0.3, noise_torque_std=0.02, filter_coefficient=alpha,
                         delay_samples=4, bias_force=(0.5, 0.0, -1.0), seed=3)  # fmt: skip
    calls = [0, 1, 2, 100, 101, 3500, 3600, 3601, 6000]  # sample index of each call
    rng = np.random.default_rng(25)
    inputs = rng.normal(size=(len(calls), 6)) * 4.0
    n = calls[-1] + 1
    xs = np.empty((n, 6))
    prev = -1
    for k, x in zip(calls, inputs, strict=True):
        xs[prev + 1 : k + 1] = x  # the samples in (prev, k] are taken with this call's input
        prev = k
    want = _reference(cfg, xs)
    s = FTSensor(cfg)
    for k, x in zip(calls, inputs, strict=True):
        out = s.update(k * 1e-3, x[:3], x[3:], np.eye(3))
        # atol 1e-9: after a gap the sensor restarts its filter from a sample whose
        # influence has decayed to 1e-12 (its documented memory), the rest is the same sums
        np.testing.assert_allclose(out, want[k], rtol=0, atol=1e-9)
    assert s.n_samples == n


def test_normal_force_of_a_normal_given_as_large_integers() -> None:
    """Any positive length: |n|² of 4e9 overflows int64, not float."""
    assert normal_force([0, 0, -12], [0, 0, 4_000_000_000]) == pytest.approx(12.0)
    assert normal_force(np.array([3, 0, 0]), np.array([-(2**40), 0, 0])) == pytest.approx(3.0)
