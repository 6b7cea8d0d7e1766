"""The scenario schema: one frozen, validated record for both levels (docs/scenarios.md).

A :class:`Scenario` holds what a run needs: the surface (geometry; the 1-D level takes the
height change along the path as its x_e(t)), the wiping path, the desired-force profile,
the stiffness schedule, the controller and its parameters, the surface-estimate error,
seeds, the duration, and per-level settings (``[oned]``, ``[arm]``). Scenario files
(:mod:`avic.scenario`) only serialise it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass
from typing import Any, Literal, cast

from avic.controllers import ControllerConfig, PIDPAVICConfig, registry
from avic.core import __version__
from avic.core.config import Config, param, to_dict
from avic.core.errors import ConfigError
from avic.envs.arm.config import ArmSettings
from avic.envs.oned import OneDConfig, ServoConfig, oned_view
from avic.geometry.path import PathConfig
from avic.geometry.profiles import ForceProfile, StiffnessSchedule
from avic.geometry.surfaces import PlaneSurface, SurfaceKind

ControllerKind = ControllerConfig
"""A scenario's controller: the config of any registered kind (ours or a plug-in's)."""
LEVELS = ("1d", "arm")
# controller settings that belong to the loop, not to a controller's law
# Carried over to another controller family by ``with_controller``. Not the NTD: whether a
# kind tracks f_d through the NTD is part of what the kind means (AIC and AVIC: off, as
# their references; the PID-P family: on), the same in ``avic run`` and ``avic compare``.
LOOP_FIELDS = frozenset({"T", "dt", "max_rate", "derivative_cutoff", "k_e_design"})


@dataclass(frozen=True, kw_only=True)
class OneDSettings(Config):
    """Settings of the 1-D level."""

    dt: float = param(5e-5, lo=1e-7, hi=0.01, unit="s", doc="loop period (controller dt)")
    gap: float = param(0.01, lo=0.0, hi=1.0, unit="m", doc="initial distance to the surface")
    servo: ServoConfig = param(default_factory=ServoConfig, doc="arm servo model")
    record_every: int = param(20, lo=1, doc="keep every n-th loop sample in the trace")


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
        dt_default = next(
            f.default for f in dataclasses.fields(cast(Any, self.controller)) if f.name == "dt"
        )
        if self.controller.dt != dt_default:
            # the loop period belongs to the level; a controller.dt would be overridden
            raise ConfigError(
                f"{self.controller.dt:g} s: a scenario's loop period is set by its level, "
                f"oned.dt (now {self.oned.dt:g} s) on the 1-D model and arm.control_dt (now "
                f"{self.arm.control_dt:g} s) on the arm; set those instead of controller.dt",
                field="controller.dt",
            )
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}", self.name):
            raise ConfigError(
                f"{self.name!r}: use letters, digits, '.', '_' and '-' (it names output folders)",
                field="name",
            )
        if self.level == "arm" and self.surface.HFIELD:
            # the height field is checked against the tool before anything runs
            from avic.geometry.surfaces import check_hfield_resolution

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
        over: the same gains and NTD, σ from another source. Across families only the loop
        and safety settings carry over (T, dt, the speed cap, the derivative filter,
        k_e_design); the gains and the NTD take the new kind's defaults, as its reference
        defines them (AIC and AVIC without the NTD).
        """
        new_cls = registry.get(kind).config
        cur = self.controller
        family = isinstance(cur, PIDPAVICConfig) and issubclass(new_cls, PIDPAVICConfig)
        shared = {f.name for f in dataclasses.fields(cast(Any, cur))} & {
            f.name for f in dataclasses.fields(cast(Any, new_cls))
        }
        names = shared if family else shared & LOOP_FIELDS
        return self.replace(controller=new_cls(**{n: getattr(cur, n) for n in names}))

    def key(self) -> str:
        """Hash of the resolved scenario and the package version (for --resume)."""
        blob = json.dumps({"scenario": to_dict(self), "version": __version__}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------------------
# level views


def oned_config(scn: Scenario) -> tuple[OneDConfig, ControllerConfig]:
    """The 1-D model config and the controller config (dt = the 1-D loop period)."""
    return oned_view(scn)
