"""Scenarios: one schema for both levels, serialised as TOML (docs/scenarios.md).

A :class:`Scenario` holds what a run needs: the surface (geometry; the 1-D level takes the
height change along the path as its x_e(t)), the wiping path, the desired-force profile,
the stiffness schedule, the controller and its parameters, the surface-estimate error,
seeds, the duration, and per-level settings (``[oned]``, ``[arm]``). TOML files only
serialise it: every key is a field of these frozen dataclasses, unknown keys, wrong types and
out-of-range values are errors that name the file and the field, and nothing runs until the
whole file is valid.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from avic import __version__
from avic.config import Config, from_dict, param, to_dict
from avic.errors import ConfigError, ScenarioError
from controllers import (
    CONFIG_KINDS,
    AICConfig,
    AVICConfig,
    ImpedanceConfig,
    PIDPANFISAVICConfig,
    PIDPAVICConfig,
)
from envs.arm.contact import MountConfig
from envs.arm.faults import FaultConfig
from envs.arm.sensor import FTSensorConfig
from envs.arm.surfaces import PlaneSurface, SurfaceKind
from envs.oned import OneDConfig, ServoConfig
from envs.path import PathConfig, PathProfile
from envs.profiles import ForceProfile, StiffnessSchedule
from robot_assets import ArmConfig

ControllerKind = ImpedanceConfig | AICConfig | AVICConfig | PIDPAVICConfig | PIDPANFISAVICConfig
LEVELS = ("1d", "arm")
# controller settings that belong to the loop, not to a controller's law
LOOP_FIELDS = frozenset({"T", "dt", "ntd", "max_rate", "derivative_cutoff", "k_e_design"})


@dataclass(frozen=True, kw_only=True)
class OneDSettings(Config):
    """Settings of the 1-D level."""

    dt: float = param(5e-5, lo=1e-7, hi=0.01, unit="s", doc="loop period (controller dt)")
    gap: float = param(0.01, lo=0.0, hi=1.0, unit="m", doc="initial distance to the surface")
    servo: ServoConfig = param(default_factory=ServoConfig, doc="arm servo model")
    record_every: int = param(20, lo=1, doc="keep every n-th loop sample in the trace")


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
    surface_center: tuple[float, float] = param(
        (0.5, 0.0), lo=-2.0, hi=2.0, unit="m", doc="world xy of the surface centre"
    )
    surface_height: float = param(
        0.1, lo=-1.0, hi=1.5, unit="m", doc="world z of the surface centre (z0 adds to it)"
    )
    record_every: int = param(1, lo=1, doc="keep every n-th control tick in the trace")
    force_limit: float = param(
        150.0,
        lo=0.0,
        lo_open=True,
        hi=5000.0,
        unit="N",
        doc="safety limit on the true contact force: the run retracts and stops above it",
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
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ConfigError(
                f"control_dt = {self.control_dt:g} s is not a whole multiple of physics_dt = "
                f"{self.physics_dt:g} s",
                field="control_dt",
            )


@dataclass(frozen=True, kw_only=True)
class Scenario(Config):
    """A run on either level (docs/scenarios.md)."""

    name: str = param("custom", doc="name (used for output folders and tables)")
    description: str = param("", doc="one line for listings")
    level: Literal["1d", "arm"] = param("1d", choices=LEVELS, doc="default level")
    duration: float = param(2.0, lo=0.0, lo_open=True, hi=3600.0, unit="s", doc="simulated time")
    seed: int = param(
        0, lo=0, hi=2**63 - 1, doc="seed of every random draw of the run (sensor noise)"
    )
    eta: float = param(
        0.1,
        lo=-0.9,
        hi=10.0,
        doc="η of the surface estimate x̂_e = x_e + η x_e (arm: an offset of η·gap along the normal)",
    )
    controller: ControllerKind = param(
        default_factory=PIDPAVICConfig, doc="controller, chosen by kind"
    )
    force: ForceProfile = param(default_factory=ForceProfile, doc="desired normal force f_d(t)")
    stiffness: StiffnessSchedule = param(
        default_factory=StiffnessSchedule, doc="environment stiffness k_e(t)"
    )
    surface: SurfaceKind = param(default_factory=PlaneSurface, doc="surface, chosen by kind")
    path: PathConfig = param(default_factory=PathConfig, doc="wiping path")
    oned: OneDSettings = param(default_factory=OneDSettings, doc="1-D level settings")
    arm: ArmSettings = param(default_factory=ArmSettings, doc="arm level settings")  # fmt: skip

    def check(self) -> None:
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}", self.name):
            raise ConfigError(
                f"{self.name!r}: use letters, digits, '.', '_' and '-' (it names output folders)",
                field="name",
            )
        if self.level == "arm" and self.surface.HFIELD:
            # the height field is checked against the tool before anything runs
            from envs.arm.surfaces import check_hfield_resolution

            try:
                check_hfield_resolution(self.surface, tool_radius=self.arm.robot.tool_radius)
            except ConfigError as e:
                raise e.within("surface") from None

    def with_level(self, level: str) -> Scenario:
        """This scenario on ``level``."""
        if level not in LEVELS:
            raise ConfigError(f"got {level!r}; allowed {', '.join(LEVELS)}", field="level")
        return self.replace(level=level)

    def with_controller(self, kind: str) -> Scenario:
        """This scenario with controller ``kind``.

        Within one family (PID-P-AVIC and PID-P-ANFIS-AVIC) every shared setting carries
        over: the same gains, σ from another source. Across families only the loop and
        safety settings carry over (T, dt, the NTD, the speed cap, the derivative filter,
        k_e_design); the gains take the new kind's defaults, as its reference defines them.
        """
        if kind not in CONFIG_KINDS:
            raise ConfigError(
                f"unknown controller {kind!r}; allowed {', '.join(CONFIG_KINDS)}",
                field="controller",
            )
        cur = self.controller
        new_cls = CONFIG_KINDS[kind]
        family = isinstance(cur, PIDPAVICConfig) and issubclass(new_cls, PIDPAVICConfig)
        shared = {f.name for f in dataclasses.fields(cur)} & {
            f.name for f in dataclasses.fields(new_cls)
        }
        names = shared if family else shared & LOOP_FIELDS
        return self.replace(controller=new_cls(**{n: getattr(cur, n) for n in names}))

    def key(self) -> str:
        """Hash of the resolved scenario and the package version (for --resume)."""
        blob = json.dumps({"scenario": to_dict(self), "version": __version__}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------------------
# level views


def oned_config(scn: Scenario) -> tuple[OneDConfig, ImpedanceConfig]:
    """The 1-D model config and the controller config (dt = the 1-D loop period)."""
    one = OneDConfig(
        surface=PathProfile(gap=scn.oned.gap, surface=scn.surface, path=scn.path),
        force=scn.force,
        stiffness=scn.stiffness,
        servo=scn.oned.servo,
        eta=scn.eta,
        duration=scn.duration,
        dt=scn.oned.dt,
        record_every=scn.oned.record_every,
    )
    return one, scn.controller.replace(dt=scn.oned.dt)


# ----------------------------------------------------------------------------------------
# TOML


def from_mapping(data: Mapping[str, Any], *, source: str = "<scenario>") -> Scenario:
    """Validate a parsed TOML document into a scenario; errors name ``source`` and the field."""
    try:
        return from_dict(Scenario, data)
    except ConfigError as e:
        raise ScenarioError(f"{source}: {e}") from None


def load(path: str | Path) -> Scenario:
    """Read a scenario TOML file."""
    p = Path(path)
    if not p.exists():
        raise ScenarioError(f"{p}: no such file")
    if p.is_dir():
        raise ScenarioError(f"{p}: is a folder, not a scenario file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{p}: cannot read it ({e})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{p}: not valid TOML ({e})") from None
    return from_mapping(data, source=str(p))


def dumps(scn: Scenario) -> str:
    """The scenario as TOML (every field, resolved)."""
    import tomli_w

    return tomli_w.dumps(_tomlable(to_dict(scn)))


def _tomlable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _tomlable(v) for k, v in x.items() if v is not None}
    if isinstance(x, list):
        return [_tomlable(v) for v in x]
    return x


def apply_sets(scn: Scenario, sets: Sequence[str]) -> Scenario:
    """Apply ``--set key=value`` overrides (dotted keys, TOML values) and revalidate."""
    data = to_dict(scn)
    for item in sets:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected key=value")
        key, raw = (s.strip() for s in item.split("=", 1))
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw  # a bare word is a string
        node = data
        parts = key.split(".")
        for depth, part in enumerate(parts[:-1]):
            if not isinstance(node.get(part), dict):
                where = ".".join(parts[: depth + 1])
                tables = sorted(k for k, v in node.items() if isinstance(v, dict))
                raise ScenarioError(
                    f"--set {key}: {where!r} is not a table of the scenario; tables here: "
                    f"{', '.join(tables) or '(none)'}"
                )
            node = node[part]
        if parts[-1] == "kind" and isinstance(value, str):
            node.clear()  # a new kind starts from its defaults
        node[parts[-1]] = value
    return from_mapping(data, source="--set")


# ----------------------------------------------------------------------------------------
# the paper's experiments as built-in scenarios


PAPER_SPEED = 0.15  # [m/s] wiping speed of the paper scenarios: maps the 1-D profiles to shapes
# (at 15 cm/s the complex profile's 3 Hz ripple is 5 cm long, which the 2 cm tool can follow)
PAPER_START = -0.15  # [m] start of the line along +x from the surface centre


def _paper_surface(name: str) -> Any:
    from envs.arm.surfaces import ComplexSurface, SinusoidSurface, SlopeSurface

    v, u0 = PAPER_SPEED, PAPER_START
    if name == "plane":
        return PlaneSurface()
    if name == "slope":  # x_e rate 5 mm/s: downhill at atan(0.005 / 0.05)
        return SlopeSurface(angle=-math.degrees(math.atan(0.005 / v)), z0=0.005 * u0 / v)
    if name == "sinusoid":  # 2 mm at 1 Hz: λ = v / f, phase so that x_e = gap + A sin(2π f t)
        lam = v / 1.0
        return SinusoidSurface(
            amplitude=0.002, wavelength=lam, phase=(360.0 - 360.0 * u0 / lam) % 360.0 - 180.0
        )
    if name == "complex":
        return ComplexSurface.from_time_profile(rate=0.003, a1=0.002, f1=0.5, a2=0.0005, f2=3.0,
                                                speed=v, u_start=u0)  # fmt: skip
    raise KeyError(name)


def _paper(name: str, table: str, surface: str, force: ForceProfile, force_kind: str,
           stiffness: StiffnessSchedule | None = None, dt: float = 5e-5) -> Scenario:  # fmt: skip
    return Scenario(
        name=name,
        description=f"{table}: {surface} surface, {force_kind} force (paper section 4)",
        duration=2.0,
        controller=PIDPAVICConfig(),
        force=force,
        stiffness=stiffness or StiffnessSchedule(),
        surface=_paper_surface(surface),
        path=PathConfig(kind="line", speed=PAPER_SPEED, length=2.0 * PAPER_SPEED, start=(PAPER_START, 0.0), wipe_start=0.0),
        oned=OneDSettings(dt=dt, record_every=round(1e-3 / dt)),
    )  # fmt: skip


def builtin_scenarios() -> dict[str, Scenario]:
    """Every case of the paper (Figure 2, Tables 2-7) plus arm demonstrations."""
    from avic import paper

    out: dict[str, Scenario] = {}
    for force_kind, force in (("constant", paper.FORCE_CONSTANT), ("sine", paper.FORCE_SINE)):
        for surf, table in (("plane", "Table 2"), ("slope", "Table 3"), ("sinusoid", "Table 4"),
                            ("complex", "Table 5")):  # fmt: skip
            out[f"{surf}-{force_kind}"] = _paper(
                f"{surf}-{force_kind}", table, surf, force, force_kind
            )
        out[f"stiffness-change-{force_kind}"] = _paper(
            f"stiffness-change-{force_kind}", "Table 6", "complex", force, force_kind,
            paper.STIFFNESS_STEPS, dt=paper.DT_1D_STIFF,
        )  # fmt: skip
        fc = paper.FORCE_STEPS if force_kind == "constant" else paper.FORCE_SINE_STEPS
        out[f"force-change-{force_kind}"] = _paper(
            f"force-change-{force_kind}", "Table 7", "complex", fc, force_kind
        )
    out["fig2-impedance"] = Scenario(
        name="fig2-impedance",
        description="Figure 2: impedance m = 1, b = 50, k = 0 on k_e = 3000 N/m, 10 N then 20 N",
        duration=1.0,
        eta=0.0,
        controller=ImpedanceConfig(m=1.0, b=50.0, k=0.0, T=0.001, ntd=dataclasses.replace(
            PIDPAVICConfig().ntd, enabled=False)),
        force=ForceProfile(offset=(10.0, 20.0), times=(0.5,)),
        stiffness=StiffnessSchedule(values=(3000.0,)),
        path=PathConfig(kind="hold", start=(0.0, 0.0)),
        oned=OneDSettings(dt=1e-4, gap=0.0, record_every=1),
    )  # fmt: skip
    fig2 = out["fig2-impedance"]
    imp = fig2.controller
    for _sweep, label, ntd in paper.fig2_settings():
        if not ntd.enabled:
            continue
        name = f"fig2-r{ntd.r:g}-h{ntd.h:g}"
        out[name] = fig2.replace(
            name=name,
            description=f"Figure 2: the same with the NTD, {label}",
            controller=imp.replace(ntd=ntd),
        )
    for k_p in (3.5, 4.0, 4.5):
        out[f"fig12-kp{k_p:g}"] = out["plane-constant"].replace(
            name=f"fig12-kp{k_p:g}",
            description=f"Figure 12(a): plane, constant force, PID-P-ANFIS-AVIC with k_p = {k_p:g}",
            controller=PIDPANFISAVICConfig(k_p=k_p),
        )
    for k_d in (0.6, 0.8, 1.0):
        out[f"fig12-kd{k_d:g}"] = out["plane-constant"].replace(
            name=f"fig12-kd{k_d:g}",
            description=f"Figure 12(b): plane, constant force, PID-P-ANFIS-AVIC with k_d = {k_d:g}",
            controller=PIDPANFISAVICConfig(k_d=k_d),
        )
    return out


# The arm's default controller. Table 1's gains need the loop closed far faster than a real
# arm's servo can follow (docs/arm.md): k_d = 2 with k_e = 10 000 N/m puts a pole near
# −(b + k_e k_d)/m. On the arm we keep Table 1's m, b, k, k_p, k_i, σ and NTD, lower k_d to
# 0.2, raise m to 20 kg (fastest contact pole 100 rad/s, below the servo's bandwidth), cap
# the approach at 20 mm/s with anti-windup, and low-pass the measured-force derivative.
ARM_PID_P_AVIC = PIDPAVICConfig(m=20.0, k_d=0.2, max_rate=0.02, derivative_cutoff=30.0)
ARM_SENSOR = FTSensorConfig(noise_force_std=0.2, noise_torque_std=0.004)


def arm_scenarios() -> dict[str, Scenario]:
    """Demonstrations on the arm: every surface kind, line and raster paths."""
    from envs.arm.surfaces import ComplexSurface, FreeformSurface, SinusoidSurface, SlopeSurface

    base = Scenario(
        level="arm",
        duration=3.0,
        controller=ARM_PID_P_AVIC,
        path=PathConfig(kind="line", speed=0.05, length=0.2, start=(-0.1, 0.0), wipe_start=0.5),
        arm=ArmSettings(sensor=ARM_SENSOR),
    )
    surfaces = {
        "plane": PlaneSurface(),
        "slope": SlopeSurface(angle=10.0),
        "sinusoid": SinusoidSurface(amplitude=0.005, wavelength=0.15),
        "complex": ComplexSurface(),
        "freeform": FreeformSurface(),
    }
    out = {
        f"arm-{k}": base.replace(name=f"arm-{k}", surface=v,
                                 description=f"arm: {k} surface, 20 N, line at 5 cm/s")
        for k, v in surfaces.items()
    }  # fmt: skip
    out["arm-raster"] = base.replace(
        name="arm-raster",
        description="arm: freeform surface, 20 N, zigzag raster 10 cm × 4 cm at 5 cm/s",
        surface=surfaces["freeform"],
        duration=7.5,
        path=PathConfig(kind="raster", speed=0.05, length=0.1, width=0.04, pitch=0.02,
                        start=(-0.05, -0.02), wipe_start=0.5),
    )  # fmt: skip
    out["arm-sine-force"] = base.replace(
        name="arm-sine-force",
        description="arm: plane, f_d = 20 + 5 sin 2t N (Table 1)",
        force=ForceProfile(offset=(20.0,), amplitude=(5.0,), omega=(2.0,)),
    )
    out["arm-stiffness-change"] = base.replace(
        name="arm-stiffness-change",
        description="arm: plane, k_e 10 000 / 14 000 / 18 000 N/m (Eq. 34, shifted by the approach)",
        stiffness=StiffnessSchedule(values=(10000.0, 14000.0, 18000.0), times=(1.5, 2.2)),
    )
    return out


def all_scenarios() -> dict[str, Scenario]:
    """Built-in scenarios: the paper's (1-D by default) and the arm demonstrations."""
    return {**builtin_scenarios(), **arm_scenarios()}


def resolve(source: str) -> Scenario:
    """A built-in scenario by name, or a TOML file by path."""
    builtins = all_scenarios()
    if source in builtins:
        return builtins[source]
    p = Path(source)
    if p.suffix == ".toml" or p.exists():
        return load(p)
    raise ScenarioError(
        f"{source!r} is neither a built-in scenario nor a file; built-in: {', '.join(builtins)}"
    )
