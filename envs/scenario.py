"""The scenario schema: one frozen, validated record for both levels (docs/scenarios.md).

A :class:`Scenario` holds what a run needs: the surface (geometry; the 1-D level takes the
height change along the path as its x_e(t)), the wiping path, the desired-force profile,
the stiffness schedule, the controller and its parameters, the surface-estimate error,
seeds, the duration, and per-level settings (``[oned]``, ``[arm]``). Scenario files
(:mod:`avic.scenario`) only serialise it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, cast

from avic.controllers import ControllerConfig, PIDPAVICConfig, registry
from avic.controllers.registry import scenario_error
from avic.core import __version__
from avic.core.config import Config, deferring, did_you_mean, param, to_dict
from avic.core.errors import AvicError, ConfigError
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
MAX_RECORD_EVERY = 1_000_000
SEED_MAX = 2**63 - 1
MAX_STEPS = 50_000_000  # loop steps of one run (1-D: duration / oned.dt)
MEMORY_BUDGET_ENV = "AVIC_MEMORY_BUDGET"
DEFAULT_MEMORY_BUDGET = 4 << 30  # [bytes]


@dataclass(frozen=True, kw_only=True)
class OneDSettings(Config):
    """Settings of the 1-D level."""

    dt: float = param(
        5e-5, lo=1e-7, hi=0.01, unit="s", doc="loop period; controller.T a whole multiple of it"
    )
    gap: float = param(0.01, lo=0.0, hi=1.0, unit="m", doc="initial distance to the surface")
    servo: ServoConfig = param(default_factory=ServoConfig, doc="arm servo model")
    record_every: int = param(
        20, lo=1, hi=MAX_RECORD_EVERY, doc="keep every n-th loop sample in the trace (≥ 2 kept)"
    )


@dataclass(frozen=True, kw_only=True)
class Scenario(Config):
    """A run on either level (docs/scenarios.md)."""

    # controller.T is checked against the level's loop period (preflight), not against the
    # controller's placeholder dt, which the level overrides
    DEFERS: ClassVar[frozenset[str]] = frozenset({"loop_period"})

    name: str = param("custom", doc="name (used for output folders and tables)")
    description: str = param("", doc="one line for listings")
    level: Literal["1d", "arm"] = param("1d", choices=LEVELS, doc="default level")
    duration: float = param(2.0, lo=0.0, lo_open=True, hi=3600.0, unit="s", doc="simulated time")
    seed: int = param(
        0,
        lo=0,
        hi=SEED_MAX,
        doc="seed of every random draw of the run (sensor noise; on the arm seed + "
        "arm.sensor.seed must not exceed the maximum either)",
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
            from avic.geometry.surfaces.hfield import check_hfield_size

            radius = self.arm.robot.tool_radius
            try:
                check_hfield_size(self.surface, tool_radius=radius)
                _check_surface_cost(self.surface)
                plan = check_hfield_resolution(self.surface, tool_radius=radius)
                _check_surface_cost(self.surface, plan.nrow * plan.ncol)
            except ConfigError as e:
                raise e.within("surface") from None

    def with_level(self, level: str) -> Scenario:
        """This scenario on ``level``."""
        if level not in LEVELS:
            raise ConfigError(
                f"got {level!r}{did_you_mean(level, LEVELS)}; allowed {', '.join(LEVELS)}",
                field="level",
            )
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
        with deferring("loop_period"):
            ctl = new_cls(**{n: getattr(cur, n) for n in names})
        return self.replace(controller=ctl)

    def key(self) -> str:
        """Hash of the resolved scenario and the package version (for --resume)."""
        blob = json.dumps({"scenario": to_dict(self), "version": __version__}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


SURFACE_CHECK_UNITS = 1_500_000_000
"""Most work the geometry checks of one height-field surface may cost, in BLAS multiply-adds
(one BLAS thread does 3-25·10⁹ a second on the shared 2-core machine, so about 0.1-0.5 s):
a freeform surface costs 2 per mode and point of its scaling grid and of its height field,
6 per mode and point of its curvature grid, and every point :data:`SURFACE_POINT_UNITS` more.
More is refused, so that validating any surface takes well under a second."""
SURFACE_POINT_UNITS = 500
"""Work per grid point independent of the modes (elementwise passes, MuJoCo's height field:
100-175 ns a point measured, 0.3 ns a multiply-add)."""


def surface_check_units(surface: object, samples: int = 0) -> tuple[int, int]:
    """(work of the geometry checks of ``surface``, work per mode) in multiply-adds, with
    ``samples`` height-field samples (0: before the resolution is known)."""
    from avic.geometry.surfaces import FreeformSurface
    from avic.geometry.surfaces.freeform import NORM_GRID, curvature_grid

    if not isinstance(surface, FreeformSurface):
        return SURFACE_POINT_UNITS * samples, 0
    nu, nv = curvature_grid(surface)
    per_mode = 2 * NORM_GRID**2 + 6 * nu * nv + 2 * samples
    points = NORM_GRID**2 + nu * nv + samples
    return surface.n_modes * per_mode + SURFACE_POINT_UNITS * points, per_mode


def largest_freeform_patch(n_modes: int, correlation_length: float, tool_radius: float) -> float:
    """The side [m] (to 1 cm) of the largest square freeform patch of ``n_modes`` modes
    whose checks fit :data:`SURFACE_CHECK_UNITS`, with the height field at its coarsest
    (cells of half the tool radius; a sharper shape needs finer cells and a little more)."""
    from avic.geometry.surfaces import FreeformSurface

    def fits(side: float) -> bool:
        cfg = FreeformSurface(n_modes=n_modes, correlation_length=correlation_length,
                              size=(side, side))  # fmt: skip
        samples = (math.floor(side / (tool_radius / 2)) + 1) ** 2
        return surface_check_units(cfg, samples)[0] <= SURFACE_CHECK_UNITS

    lo, hi = 1, 2000  # [cm]
    if not fits(lo / 100):
        return 0.0
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if fits(mid / 100) else (lo, mid)
    return lo / 100


def _check_surface_cost(surface: object, samples: int = 0) -> None:
    """Refuse a freeform surface whose geometry checks (scaling, curvature bounds and, once
    ``samples`` is known, its height field) would take more than about a second."""
    from avic.geometry.surfaces import FreeformSurface

    if not isinstance(surface, FreeformSurface):
        return
    units, per_mode = surface_check_units(surface, samples)
    lu, lv = surface.size
    ell = surface.correlation_length
    if units > SURFACE_CHECK_UNITS:
        n_max = max(0, (SURFACE_CHECK_UNITS - (units - surface.n_modes * per_mode)) // per_mode)
        what = f", {samples} height-field samples" if samples else ""
        if n_max < 1:
            raise ConfigError(
                f"a {lu:g} × {lv:g} m patch is {max(lu, lv) / ell:.0f} correlation lengths "
                f"across (correlation_length {ell:g} m{what}): too large to check in about "
                "a second at any number of modes; use a smaller size or a longer "
                "correlation_length",
                field="size",
            )
        raise ConfigError(
            f"{surface.n_modes} modes over a {lu:g} × {lv:g} m patch with correlation_length "
            f"{ell:g} m{what} cost {units:.2g} multiply-adds to check, more than "
            f"{SURFACE_CHECK_UNITS:.2g} (about a second); allowed at most about {n_max} modes here "
            "(or a smaller size, a longer correlation_length"
            + (", a coarser resolution)" if samples else ")"),
            field="n_modes",
        )


# ----------------------------------------------------------------------------------------
# level views


def oned_config(scn: Scenario) -> tuple[OneDConfig, ControllerConfig]:
    """The 1-D model config and the controller config (dt = the 1-D loop period)."""
    return oned_view(scn)


# ----------------------------------------------------------------------------------------
# runnability: every check a run makes before its first step, made when the scenario is
# loaded (file, suite, --set), naming the user's fields (docs/robustness.md)


def memory_budget() -> int:
    """The most memory [bytes] one run may need: ``$AVIC_MEMORY_BUDGET`` (bytes, or with a
    K/M/G/T suffix: ``8G``) or :data:`DEFAULT_MEMORY_BUDGET`."""
    raw = os.environ.get(MEMORY_BUDGET_ENV, "").strip()
    if not raw:
        return DEFAULT_MEMORY_BUDGET
    m = re.fullmatch(r"(\d+(?:\.\d+)?)\s*([kKmMgGtT]?)i?[bB]?", raw)
    if not m:
        raise ConfigError(
            f"{raw!r} is not a size; use bytes or a K/M/G/T suffix, e.g. 8G",
            field=MEMORY_BUDGET_ENV,
        )
    scale = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}[m.group(2).lower()]
    return int(float(m.group(1)) * scale)


def _gib(n: float) -> str:
    return f"{n / (1 << 30):.2f} GiB" if n >= 1 << 28 else f"{n / (1 << 20):.0f} MiB"


# bytes per loop step and per recorded row, measured with /usr/bin/time on 2·10⁶-step runs
# (1-D: 191 B/step + 150 B/row; arm: the per-tick inputs and the 39 recorded columns), with
# margin for the copies made when the trace is cut, written and plotted
_MEM = {"1d": (220, 250, 300 << 20), "arm": (250, 900, 500 << 20)}  # (B/step, B/row, base)


def run_steps(scn: Scenario) -> tuple[int, int]:
    """(loop steps, recorded rows) of a run of ``scn`` on its level."""
    if scn.level == "1d":
        dt, every = scn.oned.dt, scn.oned.record_every
    else:
        dt, every = scn.arm.control_dt, scn.arm.record_every
    n = max(0, round(scn.duration / dt))
    return n, (n + every - 1) // every


def estimate_memory(scn: Scenario) -> int:
    """Memory [bytes] a run of ``scn`` will need at its peak (an upper estimate)."""
    n, m = run_steps(scn)
    per_step, per_row, base = _MEM[scn.level]
    return base + per_step * n + per_row * m


def preflight(scn: Scenario) -> None:
    """Refuse ``scn`` now if a run of it on its level would refuse it later.

    Checks every cross-field rule of its level (rates and periods, the run length, the
    stability bound of σ at the loop's own mass, the mount's stiffness limit, memory, the
    arm's reach and the room under it) and builds what the run builds before its first step
    (the controller, its σ model, on the arm the MuJoCo scene). Raises
    :class:`ConfigError` whose field is the user's (``oned.dt``, ``controller.T``,
    ``stiffness.values[0]``). Arm checks are cached per geometry (a suite's controllers
    share one scene).
    """
    if scn.level == "1d":
        _preflight_1d(scn)
    else:
        _preflight_arm(scn)
    need, budget = estimate_memory(scn), memory_budget()
    if need > budget:
        n, m = run_steps(scn)
        dt_name = "oned.dt" if scn.level == "1d" else "arm.control_dt"
        every = "oned.record_every" if scn.level == "1d" else "arm.record_every"
        raise ConfigError(
            f"{scn.duration:g} s needs about {_gib(need)} ({n} steps, {m} recorded rows), "
            f"above the memory budget of {_gib(budget)}; shorten it, raise {dt_name} or "
            f"{every}, or set {MEMORY_BUDGET_ENV} (e.g. {MEMORY_BUDGET_ENV}=16G)",
            field="duration",
        )


def _period_rule(T: float, dt: float, dt_name: str, *, dt_is_default: bool = False) -> None:
    """``T`` a whole multiple of the level's loop period; the message names the field the
    user changed (``controller.T`` when the loop period is the level's default)."""
    ratio = T / dt
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        k = max(1, round(ratio))
        raise ConfigError(
            f"{T:g} s must be a whole multiple of {dt_name} = {dt:g} s (T / dt = "
            f"{ratio:.6g}); use controller.T = {k * dt:.6g} or {dt_name} = {T / k:.6g}"
            if dt_is_default
            else f"controller.T = {T:g} s must be a whole multiple of {dt_name} = {dt:g} s "
            f"(T / dt = {ratio:.6g}); use {dt_name} = {T / k:.6g} or controller.T = "
            f"{k * dt:.6g}",
            field="controller.T" if dt_is_default else dt_name,
        )


def _controller_T(scn: Scenario, dt: float) -> float:
    """The controller's adaptation period T [s]; a plug-in kind without one runs every ``dt``."""
    T = getattr(scn.controller, "T", None)
    return float(T) if isinstance(T, (int, float)) else dt


def _length_rules(scn: Scenario, period: float, dt: float, dt_name: str, every: int,
                  every_name: str) -> None:  # fmt: skip
    T = _controller_T(scn, dt)
    if scn.duration < max(T, period) * (1.0 - 1e-9):
        raise ConfigError(
            f"{scn.duration:g} s is shorter than one control period (controller.T = {T:g} s"
            f"{f', {dt_name} = {period:g} s' if period > T else ''}); allowed >= "
            f"{max(T, period):g} s",
            field="duration",
        )
    n = round(scn.duration / dt)
    if n > MAX_STEPS:
        raise ConfigError(
            f"duration / {dt_name} = {scn.duration:g} / {dt:g} = {n:.3g} steps, more than "
            f"{MAX_STEPS:.0e}; shorten the run or raise {dt_name} (allowed duration <= "
            f"{MAX_STEPS * dt:g} s at this {dt_name})",
            field="duration",
        )
    if (n + every - 1) // every < 2:
        raise ConfigError(
            f"{every} keeps fewer than 2 of the run's {n} samples; allowed <= {max(1, n // 2)}",
            field=every_name,
        )


def _build_controller(cfg: ControllerConfig, dt_name: str) -> None:
    from avic.controllers import build

    try:
        build(cfg)
    except (AvicError, OSError, ValueError, ArithmeticError) as e:
        raise scenario_error(e, dt_name) from None


def _preflight_1d(scn: Scenario) -> None:

    o = scn.oned
    T = _controller_T(scn, o.dt)
    _period_rule(T, o.dt, "oned.dt", dt_is_default=o.dt == OneDSettings().dt)
    _length_rules(scn, T, o.dt, "oned.dt", o.record_every, "oned.record_every")
    try:
        cfg = scn.controller.replace(dt=o.dt)
    except AvicError as e:
        raise scenario_error(e, "oned.dt") from None
    names = {"dt": "oned.dt", "servo": "oned.servo", "record_every": "oned.record_every"}
    try:
        oned_config(scn)
    except ConfigError as e:
        f = (e.field or "").split(".")[0]
        if f in names:
            raise ConfigError(str(e)[len(f) + 2 :], field=names[f]) from None
        raise
    _build_controller(cfg, "oned.dt")


def _preflight_arm(scn: Scenario) -> None:
    arm = scn.arm
    dt = arm.control_dt
    _period_rule(_controller_T(scn, dt), dt, "arm.control_dt",
                 dt_is_default=dt == ArmSettings().control_dt)  # fmt: skip
    _length_rules(scn, dt, dt, "arm.control_dt", arm.record_every, "arm.record_every")
    if scn.seed + arm.sensor.seed > SEED_MAX:
        raise ConfigError(
            f"seed + arm.sensor.seed = {scn.seed + arm.sensor.seed} exceeds {SEED_MAX} (the "
            "sensor's noise is seeded by their sum)",
            field="seed",
        )
    from avic.envs.arm.mount import K_E_RANGE, check_spring_step

    mount = arm.mount
    for i, k_e in enumerate(scn.stiffness.values):
        name = f"stiffness.values[{i}]"
        if not K_E_RANGE[0] <= k_e <= K_E_RANGE[1]:
            raise ConfigError(
                f"{k_e:g} N/m is out of range on the arm; allowed [{K_E_RANGE[0]:g}, "
                f"{K_E_RANGE[1]:g}] N/m",
                field=name,
            )
        try:
            check_spring_step(k_e, mount.mass, arm.physics_dt, field=name)
        except ConfigError as e:
            raise ConfigError(
                str(e)[len(name) + 2 :].replace("timestep", "arm.physics_dt")
                .replace("mount.mass", "arm.mount.mass"), field=name,
            ) from None  # fmt: skip
    if mount.contact_timeconst < 2.0 * arm.physics_dt:
        raise ConfigError(
            f"{mount.contact_timeconst:g} s is below 2 × arm.physics_dt = "
            f"{2 * arm.physics_dt:g} s (MuJoCo would clamp it silently); allowed >= "
            f"{2 * arm.physics_dt:g} s",
            field="arm.mount.contact_timeconst",
        )
    from avic.envs.arm.run import arm_controller_config

    cfg = arm_controller_config(scn)  # the run's own derivation, refusals named for the user
    _build_controller(cfg, "arm.control_dt")
    key = _geometry_key(scn)
    if key not in _GEOMETRY_OK:  # lru_cache on (key, scn) would miss for every controller
        _arm_geometry(key, scn)
        if len(_GEOMETRY_OK) >= 64:
            _GEOMETRY_OK.clear()
        _GEOMETRY_OK.add(key)


def _geometry_key(scn: Scenario) -> str:
    """What the arm's scene and start posture depend on (a cache key)."""
    blob = json.dumps(
        {"surface": to_dict(scn.surface), "arm": to_dict(scn.arm), "k0": scn.stiffness.values[0],
         "path": to_dict(scn.path), "eta": scn.eta},
        sort_keys=True,
    )  # fmt: skip
    return hashlib.sha256(blob.encode()).hexdigest()


CLEARANCE = 0.005  # [m] nearest the surface may come to any robot body but the tool at the start
_GEOMETRY_OK: set[str] = set()  # geometry keys whose check passed (a suite's jobs share them)


@functools.lru_cache(maxsize=64)
def _arm_geometry(key: str, scn: Scenario) -> None:
    """Build the scene as the run does, put the arm at its start posture, and refuse a
    start out of reach or a surface that touches the robot (reaches under it)."""
    del key  # the cache key; ``scn`` is hashable too but its controller does not matter
    import mujoco
    import numpy as np
    from avic import robot_assets as ra
    from avic.envs.arm.ik import DiffIK
    from avic.envs.arm.kinematics import ArmKinematics
    from avic.envs.arm.run import (
        SurfaceEstimate,
        _checkin_scene,
        _start_posture,
        build_scene,
        scene_key,
    )

    arm = scn.arm
    try:
        scene = build_scene(scn)
    except ConfigError as e:
        f = e.field or ""
        msg = str(e)[len(f) + 2 :] if f else str(e)
        if f == "k_e":
            user = "stiffness.values[0]"
        elif f.startswith("mount."):
            user = f"arm.{f}"
        elif f.startswith(("surface", "arm", "stiffness", "path")):
            user = f
        else:
            user = f"surface.{f}" if f else "surface"
        raise ConfigError(msg, field=user) from None
    model, data = scene.model, scene.data
    ra.reset_home(model, data)
    kin = ArmKinematics(arm.robot)
    ik = DiffIK(kin)
    cx, cy = arm.surface_center
    x0, y0 = scn.path.xy(np.array([0.0]))[0] + np.array([cx, cy])
    truth = scene.surface
    z0 = float(truth.height(x0, y0))
    n0 = np.asarray(truth.normal(x0, y0), dtype=float).reshape(3)
    p_start = np.array([x0, y0, z0]) + arm.gap * n0
    est = SurfaceEstimate(
        truth, arm.estimate, scn.eta * arm.gap, arm.surface_height + scn.surface.z0
    )
    _, n_est0 = est.point_normal(x0, y0)
    q = _start_posture(kin, ik, np.asarray(arm.robot.home), p_start, -n_est0)
    data.qpos[:7] = q
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    surf = set(scene.surface_geoms)
    tool_body = int(model.geom_bodyid[scene.tool_geom])
    for geom in range(model.ngeom):
        body = int(model.geom_bodyid[geom])
        if geom in surf or body == 0 or body == tool_body:
            continue
        for sg in surf:
            collides = (model.geom_contype[geom] & model.geom_conaffinity[sg]) or (
                model.geom_contype[sg] & model.geom_conaffinity[geom]
            )
            if int(model.geom_bodyid[sg]) == body or not collides:
                continue
            dist = mujoco.mj_geomDistance(model, data, geom, sg, CLEARANCE, None)
            if dist < CLEARANCE:
                name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f"body {body}"
                raise ConfigError(
                    f"the surface ({scn.surface.size[0]:g} × {scn.surface.size[1]:g} m at "
                    f"{list(arm.surface_center)}, height {arm.surface_height:g} m) touches the "
                    f"robot's {name} at the start posture: it reaches under the robot; use a "
                    "smaller surface.size or move arm.surface_center away from the base",
                    field="surface.size",
                )
    # the scene checked is the one a run of this scenario compiles: the runs of this process
    # take it (ArmEnv.reset starts every run as on a new scene; a pool forked from here
    # inherits it) instead of compiling it again
    _checkin_scene(scene_key(scn), scene)
