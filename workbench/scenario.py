"""Scenario files and the built-in scenarios (docs/scenarios.md).

The schema itself is :mod:`avic.envs.scenario` (re-exported here). TOML files only serialise
it: every key is a field of its frozen dataclasses, unknown keys, wrong types and
out-of-range values are errors that name the file and the field, and nothing runs until the
whole file is valid.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from avic.controllers import ImpedanceConfig, PIDPANFISAVICConfig, PIDPAVICConfig
from avic.core.config import did_you_mean, from_dict, to_dict
from avic.core.errors import ConfigError, ScenarioError
from avic.core.io import read_input_text
from avic.envs.arm.config import ArmSettings
from avic.envs.arm.sensor import FTSensorConfig
from avic.envs.scenario import (
    LEVELS,
    LOOP_FIELDS,
    ControllerKind,
    OneDSettings,
    Scenario,
    oned_config,
    preflight,
)
from avic.geometry.path import PathConfig
from avic.geometry.profiles import ForceProfile, StiffnessSchedule
from avic.geometry.surfaces import PlaneSurface

__all__ = [
    "LEVELS",
    "LOOP_FIELDS",
    "ArmSettings",
    "ControllerKind",
    "OneDSettings",
    "Scenario",
    "all_scenarios",
    "apply_sets",
    "arm_scenarios",
    "dumps",
    "from_mapping",
    "load",
    "oned_config",
    "paper_scenarios",
    "parse_toml",
    "preflight",
    "ready",
    "resolve",
]


# ----------------------------------------------------------------------------------------
# TOML


MAX_DEPTH = 12
"""Deepest nesting of tables and arrays a scenario or suite document may have (the schema
needs 4: ``arm.faults.surface_shift[0][2]``)."""


def from_mapping(data: Mapping[str, Any], *, source: str = "<scenario>",
                 check: bool = True) -> Scenario:  # fmt: skip
    """Validate a parsed TOML document into a scenario; errors name ``source`` and the field.

    ``check``: also refuse what a run on the scenario's level would refuse
    (:func:`avic.envs.scenario.preflight`); off only where more changes follow (``--set``,
    ``--level``) and the caller checks the final scenario.

    Level-aware defaults: a document with ``level = "arm"`` and no ``[controller]`` table
    gets the arm's default controller (:data:`ARM_PID_P_AVIC`), not the 1-D paper gains
    (docs/arm.md, "Defaults per level").
    """
    if data.get("level") == "arm" and "controller" not in data:
        data = {**data, "controller": to_dict(ARM_PID_P_AVIC)}
    try:
        scn = from_dict(Scenario, data)
    except ConfigError as e:
        raise ScenarioError(f"{source}: {e}") from None
    if check:
        ready(scn, source)
    return scn


def ready(scn: Scenario, source: str) -> Scenario:
    """``scn`` if a run of it can start, else a :class:`ScenarioError` naming ``source``."""
    try:
        preflight(scn)
    except ConfigError as e:
        raise ScenarioError(f"{source}: {e}") from None
    return scn


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse a TOML document of bounded nesting (:data:`MAX_DEPTH`); one-line errors."""
    depth = _bracket_depth(text)
    if depth > MAX_DEPTH:
        raise ScenarioError(
            f"{source}: nested {depth} levels deep; allowed at most {MAX_DEPTH} levels"
        )
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{source}: not valid TOML ({' '.join(str(e).split())})") from None
    except RecursionError:
        raise ScenarioError(f"{source}: nested too deeply") from None


def _bracket_depth(text: str) -> int:
    """Upper bound of the nesting of ``[``/``{`` in a TOML text (strings not skipped: a
    bracket inside a string only makes the bound larger, never smaller)."""
    depth = best = 0
    for ch in text:
        if ch in "[{":
            depth += 1
            best = max(best, depth)
        elif ch in "]}":
            depth = max(0, depth - 1)
    return best


def load(path: str | Path, *, check: bool = True) -> Scenario:
    """Read a scenario TOML file (a regular file of at most 1 MiB) and validate it;
    ``check`` as in :func:`from_mapping`."""
    p = Path(path)
    text = read_input_text(p, what="scenario file")
    data = parse_toml(text, str(p))
    return from_mapping(data, source=str(p), check=check)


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


MAX_SET_CHARS = 10_000


def apply_sets(scn: Scenario, sets: Sequence[str], *, check: bool = True) -> Scenario:
    """Apply ``--set key=value`` overrides (dotted keys, TOML values, one line each) and
    revalidate; ``check`` as in :func:`from_mapping`."""
    data = to_dict(scn)
    for item in sets:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected key=value")
        if "\n" in item or "\r" in item:
            raise ScenarioError(f"--set {item.splitlines()[0]!r}...: a value must be one line")
        if len(item) > MAX_SET_CHARS:
            raise ScenarioError(f"--set {item[:40]!r}...: longer than {MAX_SET_CHARS} characters")
        key, raw = (s.strip() for s in item.split("=", 1))
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*", key):
            raise ScenarioError(f"--set {key!r}: expected a dotted key such as controller.sigma")
        try:
            value = parse_toml(f"v = {raw}", f"--set {key}")["v"]
        except ScenarioError as e:
            if "nested" in str(e):
                raise
            value = raw  # a bare word is a string
        node = data
        parts = key.split(".")
        for depth, part in enumerate(parts[:-1]):
            if not isinstance(node.get(part), dict):
                where = ".".join(parts[: depth + 1])
                tables = sorted(k for k, v in node.items() if isinstance(v, dict))
                raise ScenarioError(
                    f"--set {key}: {where!r} is not a table of the scenario"
                    f"{did_you_mean(part, tables)}; tables here: {', '.join(tables) or '(none)'}"
                )
            node = node[part]
        if parts[-1] == "kind" and isinstance(value, str):
            node.clear()  # a new kind starts from its defaults
        node[parts[-1]] = value
    try:
        scn = from_dict(Scenario, data)
    except ConfigError as e:
        raise ScenarioError(f"{_set_source(e.field, sets, str(e))}: {e}") from None
    if check:
        try:
            preflight(scn)
        except ConfigError as e:
            raise ScenarioError(f"{_set_source(e.field, sets, str(e))}: {e}") from None
    return scn


def _set_source(field: str, sets: Sequence[str], message: str = "") -> str:
    """The ``--set`` item that set ``field`` (or a table above or below it, or a sibling
    the message names)."""
    for item in reversed(sets):
        key = item.split("=", 1)[0].strip()
        if field == key or field.startswith((key + ".", key + "[")) or key.startswith(field + "."):
            return f"--set {item.strip()}"
    for item in reversed(sets):
        key = item.split("=", 1)[0].strip()
        parent, _, last = key.rpartition(".")
        if (
            last
            and re.search(rf"\b{re.escape(last)}\b", message)
            and (field.rpartition(".")[0] == parent or key in message)
        ):
            return f"--set {item.strip()}"
    return "--set"


# ----------------------------------------------------------------------------------------
# the paper's experiments as built-in scenarios


PAPER_SPEED = 0.15  # [m/s] wiping speed of the paper scenarios: maps the 1-D profiles to shapes
# (at 15 cm/s the complex profile's 3 Hz ripple is 5 cm long, which the 2 cm tool can follow)
PAPER_START = -0.15  # [m] start of the line along +x from the surface centre


def _paper_surface(name: str) -> Any:
    from avic.geometry.surfaces import ComplexSurface, SinusoidSurface, SlopeSurface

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
        description=f"{table}: {surface} surface, {force_kind} force",
        duration=2.0,
        controller=PIDPAVICConfig(),
        force=force,
        stiffness=stiffness or StiffnessSchedule(),
        surface=_paper_surface(surface),
        # the paper's profiles are functions of time from t = 0 at a constant rate: the
        # constant time law keeps them (and Tables 2-7) unchanged by construction
        path=PathConfig(kind="line", speed=PAPER_SPEED, length=2.0 * PAPER_SPEED, start=(PAPER_START, 0.0), wipe_start=0.0, time_law="constant"),
        oned=OneDSettings(dt=dt, record_every=round(1e-3 / dt)),
    )  # fmt: skip


def paper_scenarios() -> dict[str, Scenario]:
    """The paper's experiments as scenarios (1-D by default): every case of Tables 2-7,
    Figure 2 (the NTD sweep) and Figure 12 (the k_p and k_d sensitivity); the arm
    demonstrations are :func:`arm_scenarios`, both together :func:`all_scenarios`."""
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
    from avic.geometry.surfaces import (
        ComplexSurface,
        FreeformSurface,
        SinusoidSurface,
        SlopeSurface,
    )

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
    """Built-in scenarios: the paper's (1-D by default) and the arm demonstrations (built
    once per process: scenarios are frozen; a new dict each call)."""
    return dict(_all_scenarios())


@functools.lru_cache(maxsize=1)
def _all_scenarios() -> dict[str, Scenario]:
    return {**paper_scenarios(), **arm_scenarios()}


def resolve(source: str, *, check: bool = True) -> Scenario:
    """A built-in scenario by name, or a TOML file by path; ``check`` as in
    :func:`from_mapping`."""
    builtins = all_scenarios()
    if source in builtins:
        return ready(builtins[source], source) if check else builtins[source]
    p = Path(source)
    if p.suffix == ".toml" or p.exists():
        return load(p, check=check)
    hint = did_you_mean(source, builtins)
    raise ScenarioError(
        f"{source!r} is neither a built-in scenario nor a file{hint}"
        + ("" if hint else "; `avic list scenarios` names the built-in ones")
    )
