"""The arm level's own settings (the ``[arm]`` table of a scenario): MuJoCo and control
periods, the start gap, the surface estimate, the mass rule, placement, safety limits, the
F/T sensor, the spring mount, faults and the robot."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from avic.core.config import Config, param
from avic.core.errors import ConfigError
from avic.envs.arm.faults import FaultConfig
from avic.envs.arm.mount import MountConfig
from avic.envs.arm.sensor import FTSensorConfig
from avic.robot_assets import ArmConfig


@dataclass(frozen=True, kw_only=True)
class ArmSettings(Config):
    """Settings of the MuJoCo arm level."""

    physics_dt: float = param(0.001, lo=1e-5, hi=0.01, unit="s", doc="MuJoCo time step")
    control_dt: float = param(
        0.001,
        lo=1e-4,
        hi=0.1,
        unit="s",
        doc="control period (a whole multiple of physics_dt; T a whole multiple of it)",
    )
    gap: float = param(
        0.01, lo=0.0, hi=0.2, unit="m", doc="start height of the tool above the surface"
    )
    estimate: Literal["offset", "plane"] = param(
        "offset",
        choices=("offset", "plane"),
        doc="surface estimate: the true surface shifted along its normal by η·gap, or the plane z = z0 shifted the same",
    )
    mass_rule: Literal["auto", "keep"] = param(
        "auto",
        choices=("auto", "keep"),
        doc="auto: raise the impedance mass m to what the control period needs (docs/arm.md); keep: refuse an unstable m",
    )
    servo_bandwidth: float = param(
        100.0,
        lo=1.0,
        hi=1e4,
        unit="rad/s",
        doc="fastest contact pole the arm's position servo follows (mass rule, docs/arm.md)",
    )
    tilt_rate: float = param(
        1.0,
        lo=0.01,
        hi=50.0,
        unit="rad/s",
        doc="largest tilt rate of the planned tool axis: the surface normal along the path, "
        "smoothed in time just enough (docs/arm.md, Tool axis); inf-like 50 = follow exactly",
    )
    surface_center: tuple[float, float] = param(
        (0.5, 0.0), lo=-2.0, hi=2.0, unit="m", doc="world xy of the surface centre"
    )
    surface_height: float = param(
        0.1, lo=-1.0, hi=1.5, unit="m", doc="world z of the surface centre (z0 adds to it)"
    )
    record_every: int = param(
        1, lo=1, hi=1_000_000, doc="keep every n-th control tick in the trace (≥ 2 kept)"
    )
    force_limit: float = param(
        150.0,
        lo=0.0,
        lo_open=True,
        hi=5000.0,
        unit="N",
        doc="safety limit on the true contact force: the run retracts and stops above it",
    )
    sensor_timeout: float = param(
        0.02,
        lo=0.0,
        lo_open=True,
        hi=3600.0,
        unit="s",
        doc="a sensor blind for longer (NaN, dropout, no new sample) retracts and stops the run",
    )
    sensor: FTSensorConfig = param(default_factory=FTSensorConfig, doc="F/T sensor model")
    mount: MountConfig = param(
        default_factory=MountConfig, doc="spring mount and contact of the surface"
    )
    fd_limit: float = param(
        100.0,
        lo=0.0,
        lo_open=True,
        hi=5000.0,
        unit="N",
        doc="desired forces above this are capped to it",
    )
    faults: FaultConfig = param(
        default_factory=FaultConfig, doc="injected faults (docs/robustness.md)"
    )
    robot: ArmConfig = param(default_factory=ArmConfig, doc="the arm: servo gains, tool, home pose")  # fmt: skip

    def check(self) -> None:
        period = 1.0 / self.sensor.rate_hz
        if self.sensor_timeout <= period + self.control_dt:
            raise ConfigError(
                f"{self.sensor_timeout:g} s is not longer than the sensor period {period:g} s "
                f"plus the control period {self.control_dt:g} s: every run would stop blind",
                field="sensor_timeout",
            )
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 * ratio:
            k = max(1, round(ratio))
            raise ConfigError(
                f"control_dt = {self.control_dt:g} s is not a whole multiple of physics_dt = "
                f"{self.physics_dt:g} s; use control_dt = {k * self.physics_dt:.6g} or "
                f"physics_dt = {self.control_dt / k:.6g}",
                field="control_dt",
            )
