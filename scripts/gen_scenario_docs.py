"""Write docs/scenarios.md: every scenario field, from the config dataclasses themselves.

python scripts/gen_scenario_docs.py          # rewrite the page
python scripts/gen_scenario_docs.py --check  # exit 1 if the page is out of date
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from avic.core.config import describe  # noqa: E402
from avic.core.io import write_text  # noqa: E402

INTRO = """# Scenario files

A scenario is one run on either level, written in TOML. Every key below is a field of a
frozen dataclass; loading a file builds and validates them all before anything runs. An
unknown key, a wrong type or an out-of-range value is an error that names the file, the
field (dotted, e.g. `controller.sigma`) and what is allowed. Tables chosen by `kind`
(`[controller]`, `[surface]`) take the fields of that kind only.

The ranges below are the enforced ones: this page is generated from the same declarations
the loader checks (`python scripts/gen_scenario_docs.py`; a test keeps it current). A few
rules join several fields; they are checked when the scenario is loaded too (file, suite,
`--set`), so `avic validate` accepts exactly what `avic run` accepts (docs/robustness.md):

{rules}
Start from a built-in: `avic list` names them, `examples/*.toml` are some of them written
out, and `avic run NAME --out DIR` writes the resolved `scenario.toml` of any run.

```toml
name = "my-run"
level = "arm"            # or "1d"
duration = 3.0

[controller]
kind = "pid_p_avic"      # impedance | aic | avic | pid_p_avic | pid_p_anfis_avic
sigma = 0.01

[surface]
kind = "sinusoid"        # plane | slope | sinusoid | complex | freeform
amplitude = 0.005

[force]
offset = [20.0]

[path]
kind = "line"
speed = 0.05
```
"""


def sections() -> list[tuple[str, type]]:
    from avic.controllers import CONFIG_KINDS, NTDConfig
    from avic.envs.arm.faults import FaultConfig
    from avic.envs.arm.mount import MountConfig
    from avic.envs.arm.sensor import FTSensorConfig
    from avic.envs.oned import ServoConfig
    from avic.geometry.path import PathConfig
    from avic.geometry.profiles import ForceProfile, StiffnessSchedule
    from avic.geometry.surfaces import SURFACE_KINDS
    from avic.robot_assets import ArmConfig
    from avic.scenario import ArmSettings, OneDSettings, Scenario

    out: list[tuple[str, type]] = [("top level", Scenario)]
    out += [(f'[controller] kind = "{k}"', c) for k, c in CONFIG_KINDS.items()]
    out += [("[controller.ntd]", NTDConfig), ("[force]", ForceProfile),
            ("[stiffness]", StiffnessSchedule)]  # fmt: skip
    out += [(f'[surface] kind = "{k}"', c) for k, c in SURFACE_KINDS.items()]
    out += [("[path]", PathConfig), ("[oned]", OneDSettings), ("[oned.servo]", ServoConfig),
            ("[arm]", ArmSettings), ("[arm.sensor]", FTSensorConfig), ("[arm.mount]", MountConfig),
            ("[arm.faults]", FaultConfig), ("[arm.robot]", ArmConfig)]  # fmt: skip
    return out


def _sup(n: int) -> str:
    return str(n).translate(str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻"))


def _sci(x: float) -> str:
    """5e7 -> 5·10⁷."""
    m, e = f"{x:.1e}".split("e")
    return f"{m.removesuffix('.0')}·10{_sup(int(e))}"


def rules() -> str:
    """The cross-field rules, with the limits the checks use (avic.envs.scenario)."""
    from avic.envs import scenario as S
    from avic.envs.arm.config import ArmSettings
    from avic.geometry.surfaces import FreeformSurface
    from avic.geometry.surfaces.freeform import NORM_GRID

    radius = ArmSettings().robot.tool_radius
    ell = FreeformSurface().correlation_length
    modes = (64, 256, 1024, 4096)
    table = [
        "  | `n_modes` | " + " | ".join(str(n) for n in modes) + " |",
        "  |---|" + "---|" * len(modes),
    ]
    for length in (ell / 4, ell, 4 * ell):
        sides = [f"{S.largest_freeform_patch(n, length, radius):.2f} m" for n in modes]
        table.append(f"  | ℓ = {length:g} m | " + " | ".join(sides) + " |")
    seed_max = "2⁶³ − 1" if S.SEED_MAX == 2**63 - 1 else str(S.SEED_MAX)
    return "\n".join(
        [
            "* `controller.T` a whole multiple of the level's loop period (`oned.dt`, or",
            "  `arm.control_dt`, itself a whole multiple of `arm.physics_dt`); `duration` at least one",
            "  control period; at least 2 samples kept (`record_every`);",
            f"* at most {_sci(S.MAX_STEPS)} loop steps, and the run's estimated memory within the budget "
            f"({S.DEFAULT_MEMORY_BUDGET >> 30} GiB, or",
            f"  `{S.MEMORY_BUDGET_ENV}`);",
            "* σ inside the Routh–Hurwitz bounds at the gains the loop uses (on the arm after the mass",
            "  rule); on the arm each `stiffness.values[i]` below the mount's spring-step limit for",
            "  `arm.physics_dt`, `arm.mount.contact_timeconst` ≥ 2 × `arm.physics_dt`,",
            f"  `seed + arm.sensor.seed` ≤ {seed_max}, the start point within the arm's reach and the",
            "  surface clear of the robot;",
            "* on the arm, a height-field surface's automatic resolution within the sample limit",
            "  (`surface.size`), and a freeform surface's checks within a work budget so that",
            "  validating it takes well under a second: `n_modes` × (2 × "
            f"{NORM_GRID}² + 6 × the curvature grid",
            "  (spacing ℓ/12) + 2 × the height-field samples) + "
            f"{S.SURFACE_POINT_UNITS} × the points ≤ {_sci(S.SURFACE_CHECK_UNITS)}",
            "  multiply-adds (refused naming `surface.n_modes`, or `surface.size` when no number of",
            "  modes fits). The largest square patch this admits (height field of the default tool's",
            "  coarsest cells; on the 1-D level there is no such limit):",
            "",
            *table,
            "",
        ]
    )


def render() -> str:
    lines = [INTRO.replace("{rules}", rules())]
    for title, cls in sections():
        doc = " ".join((cls.__doc__ or "").strip().split("\n\n")[0].split())
        lines += [f"## {title}", "", doc, "", "| field | type | default | allowed, meaning |",
                  "|---|---|---|---|"]  # fmt: skip
        for name, typ, default, allowed in describe(cls):
            if name in ("controller", "force", "stiffness", "surface", "path", "oned", "arm",
                        "ntd", "servo", "sensor", "mount", "faults", "robot"):  # fmt: skip
                allowed = f"{allowed} (table below)"
            cell = allowed.replace("|", "\\|")
            lines.append(f"| `{name}` | {typ} | `{default}` | {cell} |")
        lines.append("")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    path = ROOT / "docs" / "scenarios.md"
    text = render()
    if args.check:
        current = path.read_text(encoding="utf-8") if path.exists() else ""
        if current != text:
            print(f"{path} is out of date: run python scripts/gen_scenario_docs.py")
            return 1
        return 0
    write_text(path, text)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
