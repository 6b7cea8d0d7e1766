"""Controllers anyone can plug in: the registry, the period checks, the fused 1-D loop, and
the example plug-in package (examples/plugin) installed and run through the CLI."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from avic import runner
from avic.controllers import (
    CONFIG_KINDS,
    ControllerConfig,
    ControllerSpec,
    ForceController,
    ImpedanceController,
    PIDPAVICConfig,
    build,
    registry,
)
from avic.core.config import param
from avic.core.errors import ConfigError, ScenarioError
from avic.envs.oned import OneDConfig, simulate
from avic.scenario import from_mapping, paper_scenarios

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True, kw_only=True)
class HoldConfig(ControllerConfig):
    """Test controller: ê = e0 + gain · t (moves at a constant speed)."""

    KIND: ClassVar[str] = "test_ramp"
    speed: float = param(0.01, lo=0.0, unit="m/s", doc="speed")
    dt: float = param(5e-5, lo=1e-7, hi=1.0, unit="s", doc="loop period")


class Ramp:
    RECORD_FIELDS: ClassVar[tuple[str, ...]] = ("f_seen",)

    def __init__(self, config: HoldConfig) -> None:
        self.config = config
        self.dt = config.dt
        self.reset()

    def reset(self, e0: float = 0.0) -> None:
        self.e = e0
        self.f_seen = 0.0

    def step(self, f_d: float, f_e: float) -> float:
        self.f_seen = f_e
        self.e += self.config.speed * self.dt
        return self.e


@pytest.fixture
def ramp_kind():
    spec = registry.register(ControllerSpec(kind="test_ramp", config=HoldConfig, factory=Ramp))
    yield spec
    registry.unregister("test_ramp")


def test_a_registered_kind_loads_from_a_scenario_table_and_runs(ramp_kind) -> None:
    assert "test_ramp" in CONFIG_KINDS
    scn = from_mapping(
        {
            "duration": 0.5,
            "eta": 0.0,
            "controller": {"kind": "test_ramp", "speed": 0.04},
            "oned": {"gap": 0.01, "record_every": 1},
        }
    )
    assert isinstance(scn.controller, HoldConfig)
    res = runner.run(scn)
    tr = res.trace
    # closed form: the tool starts 1 cm above the surface and moves at 4 cm/s (ideal
    # servo), so it touches at 0.25 s and then presses k_e (x − x_e) = 1e4 · 0.04 (t − 0.25)
    t = tr.t
    expect = np.where(t > 0.25, 1e4 * 0.04 * (t - 0.25), 0.0)
    assert np.allclose(tr.f_true, expect, atol=1e4 * 0.04 * 5e-5 * 1.01)  # one step of lag
    # the recorded field is what the controller saw: the same force
    assert np.array_equal(tr.controller["f_seen"], tr.f_meas)
    with pytest.raises(ConfigError, match=r"allowed.*test_ramp"):
        scn.with_controller("nope")
    assert isinstance(scn.with_controller("pid_p_avic").controller, PIDPAVICConfig)


def test_unknown_kind_names_every_kind(ramp_kind) -> None:
    with pytest.raises(
        ScenarioError, match=r"controller.kind: must be one of .*'pid_p_avic'.*'test_ramp'"
    ):
        from_mapping({"controller": {"kind": "mine"}})


def test_a_bad_spec_is_refused_in_one_line() -> None:
    @dataclass(frozen=True, kw_only=True)
    class NoDt(ControllerConfig):
        KIND: ClassVar[str] = "nodt"

    with pytest.raises(ConfigError, match="no field 'dt'"):
        ControllerSpec(kind="nodt", config=NoDt, factory=Ramp)
    with pytest.raises(ConfigError, match="KIND"):
        ControllerSpec(kind="other", config=HoldConfig, factory=Ramp)
    with pytest.raises(ConfigError, match="already registered"):
        registry.register(ControllerSpec(kind="aic", config=registry.get("aic").config,
                                         factory=Ramp))  # fmt: skip


def test_both_levels_refuse_a_controller_of_another_period() -> None:
    scn = paper_scenarios()["plane-constant"]  # 1-D loop at 50 µs
    wrong = build(PIDPAVICConfig(dt=1e-4, T=0.005))
    with pytest.raises(
        ConfigError, match=r"controller.dt: .*0.0001 s differs from the model's dt = 5e-05 s"
    ):
        runner.run(scn, controller=wrong)
    arm = scn.with_level("arm")  # control_dt 1 ms: refused before any model is built
    with pytest.raises(
        ConfigError, match=r"controller.dt: .*differs from the arm's control_dt = 0.001 s"
    ):
        runner.run(arm, controller=build(PIDPAVICConfig()))

    class NoPeriod:
        RECORD_FIELDS = ()

        def reset(self, e0: float = 0.0) -> None: ...
        def step(self, f_d: float, f_e: float) -> float:
            return 0.0

    assert len(simulate(OneDConfig(duration=0.01), NoPeriod())) == 200  # not checkable: run
    bad = NoPeriod()
    bad.dt = "fast"  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="not a number of seconds"):
        simulate(OneDConfig(duration=0.01), bad)


def test_runner_runs_a_supplied_controller() -> None:
    scn = paper_scenarios()["plane-constant"].replace(duration=0.3)
    ctl = build(PIDPAVICConfig(dt=scn.oned.dt, k_p=3.0))
    a = runner.run(scn, controller=ctl).trace
    b = runner.run(scn.replace(controller=PIDPAVICConfig(k_p=3.0))).trace
    assert a.allclose(b)  # the same law, built from Python or from the scenario
    assert not a.allclose(runner.run(scn).trace)  # (k_p = 4: a different run)


def test_the_fused_loop_is_the_controllers_offer() -> None:
    cfg = OneDConfig(duration=0.2, record_every=7)
    ctl = build(PIDPAVICConfig(dt=cfg.dt))
    assert isinstance(ctl, ForceController)
    assert ctl.oned_loop() is not None  # type: ignore[attr-defined]

    class Tweaked(ImpedanceController):  # a changed law is never fused
        def step(self, f_d: float, f_e: float) -> float:
            return super().step(f_d, f_e) + 1e-4

    tw = Tweaked(PIDPAVICConfig(dt=cfg.dt))
    assert tw.oned_loop() is None
    with pytest.raises(ConfigError, match="offers no fused 1-D loop"):
        simulate(cfg, tw, fused=True)
    stepped = simulate(cfg, tw)  # the default steps it: the offset shows
    plain = simulate(cfg, ctl)
    assert not stepped.allclose(plain)
    assert np.allclose(stepped.e_hat[1:] - 1e-4, simulate(cfg, ctl, fused=False).e_hat[1:],
                       atol=0.02)  # fmt: skip


# ----------------------------------------------------------------------------------------
# the example plug-in package, installed, through the CLI


def _cli(args: list[str], env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "avic.cli", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=300)  # fmt: skip


def test_the_example_plugin_installs_and_runs_through_the_cli(tmp_path: Path) -> None:
    src = tmp_path / "plugin"
    shutil.copytree(ROOT / "examples" / "plugin", src)  # build there, not in the repository
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", str(site), str(src)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = _cli(["list", "controllers"], env, tmp_path)
    assert out.returncode == 0, out.stderr
    assert "integral_force" in out.stdout
    assert "avic-integral-force" in out.stdout
    assert "pid_p_avic" in out.stdout

    res = _cli(["run", str(src / "integral-force.toml"), "--out", "run", "--no-plots"],
               env, tmp_path)  # fmt: skip
    assert res.returncode == 0, res.stderr
    rec = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert rec["controller"] == "integral_force"
    m = rec["metrics_true"]
    # closed form: from 1 cm above the surface at the speed cap v_max = 2 cm/s the tool
    # touches at 0.5 s; then an integral loop of time constant 1/(k_e k_f) = 50 ms takes
    # the force to f_d = 20 N without overshoot
    assert m["t_first_contact"] == pytest.approx(0.5, abs=2e-3)
    assert m["overshoot"] == pytest.approx(0.0, abs=1e-6)
    assert m["ss_error"] < 0.05

    suite = tmp_path / "suite.toml"
    suite.write_text(
        f'scenarios = ["{src / "integral-force.toml"}"]\n'
        'controllers = ["integral_force", "pid_p_avic"]\nlevels = ["1d"]\n'
    )
    cmp_ = _cli(["compare", "--suite", str(suite), "-j", "1", "--out", "cmp", "--no-plots",
                 "--quiet"], env, tmp_path)  # fmt: skip
    assert cmp_.returncode == 0, cmp_.stderr
    with open(tmp_path / "cmp" / "results.csv", newline="") as f:
        rows = {r["controller"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"integral_force", "pid_p_avic"}
    assert all(r["status"] == "ok" for r in rows.values())

    # without the package the kind is unknown, in one line
    bad = _cli(["run", str(src / "integral-force.toml"), "--out", "x"],
               {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}, tmp_path)  # fmt: skip
    assert bad.returncode == 2
    assert "controller.kind: must be one of" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_the_arm_rule_leaves_a_plugin_config_alone() -> None:
    from avic.envs.arm.defaults import arm_controller

    cfg = HoldConfig(speed=0.02)
    assert arm_controller(cfg, 1e4, 50.0) is cfg  # type: ignore[type-var]
    mapped = arm_controller(PIDPAVICConfig(), 1e4, 50.0)
    assert mapped.max_rate > 0.0  # the impedance family is mapped
