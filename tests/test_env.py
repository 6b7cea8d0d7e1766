"""The environment API: OneDEnv and ArmEnv against hand-written loops, the actions, the
observation record, and the gymnasium wrapper under gymnasium's own checker."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from avic.controllers import PIDPAVICConfig, build
from avic.core.errors import SimulationError
from avic.envs.arm.ik import DiffIK
from avic.envs.arm.run import ArmEnv, arm_controller_config, build_scene, simulate_arm
from avic.envs.env import NormalOffset, Obs, ToolTarget, make_obs
from avic.envs.oned import OneDConfig, OneDEnv, ServoConfig, simulate
from avic.geometry.profiles import ForceProfile, PlaneProfile, SinusoidProfile
from avic.scenario import all_scenarios


def test_make_obs_is_the_dataclass() -> None:
    vals = {f.name: float(i) for i, f in enumerate(dataclasses.fields(Obs))}
    vals.update(in_contact=True, sensor_valid=False, saturated=True, done=False, stop_reason="x",
                p_tool=(1.0, 2.0, 3.0), q=(0.5,) * 7)  # fmt: skip
    a, b = make_obs(**vals), Obs(**vals)
    assert a == b
    assert repr(a) == repr(b)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.t = 1.0  # type: ignore[misc]


def _reference_1d(cfg: OneDConfig, ctl) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 1-D model written from docs/equations.md section 1: f = k_e max(0, x − x_e),
    x_c = (1 + η) x_e + ê, x += (1 − exp(−dt/τ)) (x_c − x); every sample recorded."""
    n = round(cfg.duration / cfg.dt)
    t = np.arange(n + 1) * cfg.dt
    x_e = cfg.surface(t)
    k_e, f_d = cfg.stiffness(t), cfg.force(t)
    a = 1.0 - math.exp(-cfg.dt / cfg.servo.tau) if cfg.servo.kind == "lag" else 1.0
    x = cfg.x0
    ctl.reset(e0=x - (1.0 + cfg.eta) * x_e[0])
    fs, xs, es = [], [], []
    for i in range(n):
        f = float(k_e[i]) * max(0.0, x - float(x_e[i]))
        e = ctl.step(float(f_d[i]), f)
        fs.append(f)
        xs.append(x)
        es.append(e)
        x = x + a * ((1.0 + cfg.eta) * float(x_e[i + 1]) + e - x)
    return np.array(fs), np.array(xs), np.array(es)


@pytest.mark.parametrize("servo", ["ideal", "lag"])
def test_1d_env_loop_is_the_hand_written_loop(servo: str) -> None:
    cfg = OneDConfig(duration=0.3, dt=5e-5, surface=SinusoidProfile(), servo=ServoConfig(kind=servo),
                     force=ForceProfile(offset=(20.0,), amplitude=(5.0,), omega=(2.0,)))  # fmt: skip
    f, x, e = _reference_1d(cfg, build(PIDPAVICConfig(dt=cfg.dt)))
    for fused in (False, None):
        tr = simulate(cfg, build(PIDPAVICConfig(dt=cfg.dt)), fused=fused)
        # the same operations in another order of association (x_ref precomputed): 1e-12
        assert np.allclose(tr.f_true, f, rtol=0, atol=1e-9), fused
        assert np.allclose(tr.x, x, rtol=0, atol=1e-12), fused
        assert np.allclose(tr.e_hat, e, rtol=0, atol=1e-12), fused
    assert f.max() > 10.0  # it did touch and press


def test_1d_env_tool_target_and_done() -> None:
    # a plane at x_e = 0 (no gap), an exact estimate, the ideal servo
    cfg = OneDConfig(duration=0.01, dt=1e-3, eta=0.0, surface=PlaneProfile(gap=0.0))
    env = OneDEnv()
    obs = env.reset(cfg)
    assert obs.t == 0.0
    assert obs.f_true == 0.0
    assert not obs.in_contact
    assert env.e0 == obs.e
    obs = env.step(ToolTarget(0.002))  # press 2 mm into a 10 000 N/m spring: 20 N
    assert obs.f_meas == pytest.approx(20.0)
    assert obs.in_contact
    assert obs.x == pytest.approx(0.002)
    obs = env.step(NormalOffset(0.001))  # ê relative to the estimate (exact here): 10 N
    assert obs.f_true == pytest.approx(10.0)
    assert obs.e == pytest.approx(0.001)
    for _ in range(8):
        obs = env.step(0.001)
    assert obs.done
    assert obs.truncated
    assert not obs.terminated
    assert obs.t == pytest.approx(0.01)
    with pytest.raises(SimulationError):
        env.step(0.0)
    obs = env.reset(cfg)
    obs = env.step(math.inf)  # diverges: terminated with the reason
    assert obs.terminated
    assert "diverged" in obs.stop_reason


@pytest.fixture(scope="module")
def arm_short():
    scn = all_scenarios()["arm-plane"].replace(duration=0.6)
    return scn, build_scene(scn)


def test_arm_env_loop_is_the_hand_written_loop(arm_short, monkeypatch) -> None:
    scn, scene = arm_short
    targets: list[tuple[float, float, float]] = []  # what the run gave its IK: p_ref's rows
    step_fast = DiffIK.step_fast

    def seeing(self, q, px, py, pz, *rest, **kw):
        targets.append((px, py, pz))
        return step_fast(self, q, px, py, pz, *rest, **kw)

    monkeypatch.setattr(DiffIK, "step_fast", seeing)
    tr = simulate_arm(scn, scene=scene)
    monkeypatch.setattr(DiffIK, "step_fast", step_fast)
    assert np.array_equal(np.array(targets[-len(tr.t) :]), tr.p_ref)  # (before: the start posture)
    ctl = build(arm_controller_config(scn))
    env = ArmEnv(scene=scene)
    obs = env.reset(scn)
    ctl.reset(e0=env.e0)
    rows = []
    held = 0.0
    fields = ctl.RECORD_FIELDS
    while not obs.done:
        held = obs.f_meas if math.isfinite(obs.f_meas) else held
        e_hat = ctl.step(obs.f_d, held)
        rows.append((obs.t, obs.f_d, obs.k_e, obs.f_meas, obs.f_true, obs.x, obs.x_e, obs.x_ref,
                     e_hat, obs.in_contact, obs.sensor_age, *obs.q, *obs.p_tool, *obs.n_est,
                     *obs.f_sensor, *obs.tau_sensor, *obs.f_contact,
                     *(getattr(ctl, f) for f in fields)))  # fmt: skip
        obs = env.step(e_hat)
    assert obs.truncated
    assert env.tick == env.n == len(rows)
    r = np.array(rows)
    cols = ("t", "fd_raw", "k_e", "f_meas", "f_true", "x", "x_e", "x_ref", "e_hat", "contact",
            "sensor_age")  # fmt: skip
    for k, col in enumerate(cols):
        assert np.array_equal(r[:, k], getattr(tr, col)), col  # the same calls in the same order
    k = len(cols)
    for col, width in (("q", 7), ("p_tool", 3), ("n_est", 3), ("f_sensor", 3), ("tau_sensor", 3),
                       ("f_contact", 3)):  # fmt: skip
        assert np.array_equal(r[:, k : k + width], getattr(tr, col)), col
        k += width
    for name in fields:
        assert np.array_equal(r[:, k], tr.controller[name]), name
        k += 1
    assert np.array_equal(tr.fd_smooth, tr.controller["fd_smooth"])
    assert tr.f_true.max() > 5.0  # it touched


def test_arm_env_observes_the_estimate_and_takes_a_tool_target(arm_short) -> None:
    scn, scene = arm_short
    env = ArmEnv(scene=scene)
    obs = env.reset(scn, seed=3)
    # the tool starts gap above the plane, the estimate η·gap further in, along the normal
    assert obs.n_est == pytest.approx((0.0, 0.0, 1.0))
    gap, eta = scn.arm.gap, scn.eta
    assert obs.e == pytest.approx(-gap * (1 + eta), abs=2e-4)
    assert obs.e == pytest.approx(env.e0, abs=2e-4)
    start = np.array(obs.p_tool)
    for _ in range(200):  # hold the start point with the tool axis down: no contact
        obs = env.step(ToolTarget(tuple(start), axis=(0.0, 0.0, -1.0)))
    assert not obs.done
    assert not obs.in_contact
    assert obs.f_true == 0.0
    assert np.linalg.norm(np.array(obs.p_tool) - start) < 1e-3
    assert len(obs.q) == len(obs.qd) == 7
    obs = env.step(math.nan)
    assert obs.terminated
    assert "returned nan" in obs.stop_reason


def test_gym_wrapper_passes_gymnasiums_checker() -> None:
    gym = pytest.importorskip("gymnasium")
    from avic.envs.gym import ForceTrackingEnv
    from gymnasium.utils.env_checker import check_env

    scn = all_scenarios()["plane-constant"].replace(duration=0.05)
    env = ForceTrackingEnv(scn)
    check_env(env, skip_render_check=True)
    obs, _info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert obs[0] == pytest.approx(20.0)
    done = False
    steps = 0
    while not done:  # hold ê = 0: the tool rests on the estimated surface
        obs, reward, terminated, truncated, _info = env.step(np.zeros(1))
        done = terminated or truncated
        steps += 1
    assert truncated
    assert not terminated
    assert steps == round(0.05 / scn.oned.dt)
    assert reward == pytest.approx(-(((20.0 - obs[1]) / 20.0) ** 2))
    assert isinstance(env.action_space, gym.spaces.Box)


def test_gym_wrapper_on_the_arm(arm_short) -> None:
    pytest.importorskip("gymnasium")
    from avic.envs.gym import ForceTrackingEnv
    from gymnasium.utils.env_checker import check_env

    scn, _ = arm_short
    env = ForceTrackingEnv(scn.replace(duration=0.02))
    check_env(env, skip_render_check=True)
