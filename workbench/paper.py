"""The seed paper's experiments as data: Figure 2's sweeps, Tables 2-7, reported numbers.

Every case is a 1-D model config plus the names of the table cells it fills. The arm level
reuses the same force and stiffness profiles (see envs.arm).
"""

from __future__ import annotations

from dataclasses import dataclass

from avic.controllers import NTDConfig
from avic.envs.oned import OneDConfig
from avic.geometry.profiles import (
    ComplexProfile,
    ForceProfile,
    PlaneProfile,
    SinusoidProfile,
    SlopeProfile,
    StiffnessSchedule,
    SurfaceProfile,
)

TABLE_CONTROLLERS = ("aic", "avic", "pid_p_avic", "pid_p_anfis_avic")

# The NTD is the paper's own contribution (Section 2); the baselines run as their references
# define them, without it (with it, AIC's plane overshoot drops from 7.9 N to 3.8 N, against
# the paper's 7.65 N). docs/paper-choices.md.
TABLE_NTD = {"aic": False, "avic": False}

# Section 4 loop period in the 1-D model. With Table 1's gains the closed loop has a pole
# near -(b + k_e k_d)/m (controllers.impedance), so the loop is closed at dt with
# dt (b + k_e k_d)/m <= 1: T/100 up to k_e = 10 000 N/m, T/200 for the 18 000 N/m of Eq. 34.
DT_1D = 5e-5
DT_1D_STIFF = 2.5e-5

FORCE_CONSTANT = ForceProfile(offset=(20.0,))
FORCE_SINE = ForceProfile(offset=(20.0,), amplitude=(5.0,), omega=(2.0,))
FORCE_STEPS = ForceProfile(offset=(20.0, 35.0, 45.0), times=(0.8, 1.6))  # Eq. 35
FORCE_SINE_STEPS = ForceProfile(  # Eq. 36
    offset=(20.0, 20.0, 15.0), amplitude=(5.0, 10.0, 10.0), omega=(2.0, 2.0, 2.0), times=(0.8, 1.6)
)
STIFFNESS_STEPS = StiffnessSchedule(values=(10000.0, 14000.0, 18000.0), times=(0.7, 1.2))  # Eq 34

SURFACES: dict[str, SurfaceProfile] = {
    "plane": PlaneProfile(),
    "slope": SlopeProfile(),
    "sinusoid": SinusoidProfile(),
    "complex": ComplexProfile(),
}


@dataclass(frozen=True)
class TableCase:
    """One row group of Tables 2-7: a scenario and the table cells it fills."""

    table: str  # "Table 2" ...
    name: str  # "plane", "stiffness_change", ...
    label: str  # text in the report
    force_kind: str  # "constant" or "sinusoidal"
    config: OneDConfig
    # which metric fills each reported cell: "overshoot" (whole run) or "seg{i}_overshoot"
    cells: tuple[tuple[str, str], ...]  # ((row label, metric key), ...)


def _case(table: str, name: str, label: str, surface: str, force_kind: str, force: ForceProfile,
          stiffness: StiffnessSchedule | None = None,
          cells: tuple[tuple[str, str], ...] = (("", "overshoot"),)) -> TableCase:  # fmt: skip
    cfg = OneDConfig(
        surface=SURFACES[surface],
        force=force,
        stiffness=stiffness or StiffnessSchedule(),
        dt=DT_1D if stiffness is None else DT_1D_STIFF,
        duration=2.0,
        record_every=20 if stiffness is None else 40,  # a sample per ms in the trace
    )
    return TableCase(table, name, label, force_kind, cfg, cells)


def table_cases() -> list[TableCase]:
    """Every case of Tables 2-7, constant and sinusoidal force."""
    cases = []
    for force_kind, force in (("constant", FORCE_CONSTANT), ("sinusoidal", FORCE_SINE)):
        for table, surf, label in (
            ("Table 2", "plane", "plane"),
            ("Table 3", "slope", "slope"),
            ("Table 4", "sinusoid", "sinusoidal surface"),
            ("Table 5", "complex", "complex surface"),
        ):
            cases.append(_case(table, surf, label, surf, force_kind, force))
        cases.append(
            _case(
                "Table 6",
                "stiffness_change",
                "stiffness change",
                "complex",
                force_kind,
                force,
                STIFFNESS_STEPS,
                (("first mutation", "seg1_overshoot"), ("second mutation", "seg2_overshoot")),
            )
        )
        fc = FORCE_STEPS if force_kind == "constant" else FORCE_SINE_STEPS
        cases.append(
            _case("Table 7", "force_change", "force change", "complex", force_kind, fc, None,
                  (("first mutation", "seg1_overshoot"), ("second mutation", "seg2_overshoot")))
        )  # fmt: skip
    return cases


# Reported maximum overshoot [N], docs/equations.md section 7: (case, row) -> controller -> (const, sine)
PAPER_OVERSHOOT: dict[tuple[str, str], dict[str, tuple[float, float]]] = {
    ("plane", ""): {"aic": (7.65, 7.24), "avic": (11.24, 10.40), "pid_p_avic": (0.32, 0.30),
                    "pid_p_anfis_avic": (0.03, 0.02)},
    ("slope", ""): {"aic": (10.05, 9.64), "avic": (13.15, 12.90), "pid_p_avic": (0.41, 0.38),
                    "pid_p_anfis_avic": (0.03, 0.02)},
    ("sinusoid", ""): {"aic": (10.25, 9.64), "avic": (13.20, 12.90), "pid_p_avic": (0.35, 0.31),
                       "pid_p_anfis_avic": (0.04, 0.02)},
    ("complex", ""): {"aic": (11.20, 10.51), "avic": (13.81, 13.70), "pid_p_avic": (1.30, 1.27),
                      "pid_p_anfis_avic": (0.05, 0.02)},
    ("stiffness_change", "first mutation"): {"aic": (7.89, 9.84), "avic": (8.07, 10.04),
                                             "pid_p_avic": (4.16, 5.02),
                                             "pid_p_anfis_avic": (3.72, 4.89)},
    ("stiffness_change", "second mutation"): {"aic": (5.66, 6.70), "avic": (5.71, 6.63),
                                              "pid_p_avic": (2.62, 3.07),
                                              "pid_p_anfis_avic": (2.29, 2.63)},
    ("force_change", "first mutation"): {"aic": (0.93, 0.74), "avic": (1.25, 0.79),
                                         "pid_p_avic": (0.34, 0.30),
                                         "pid_p_anfis_avic": (0.03, 0.02)},
    ("force_change", "second mutation"): {"aic": (0.85, 0.20), "avic": (0.92, 0.41),
                                          "pid_p_avic": (0.05, 0.02),
                                          "pid_p_anfis_avic": (0.03, 0.01)},
}  # fmt: skip


def paper_value(case: TableCase, row: str, controller: str) -> float | None:
    """The paper's number for a cell, or None."""
    entry = PAPER_OVERSHOOT.get((case.name, row), {}).get(controller)
    if entry is None:
        return None
    return entry[0] if case.force_kind == "constant" else entry[1]


# ----------------------------------------------------------------------------------------
# Figure 2 (Section 2): impedance m = 1, b = 50, k = 0; k_e = 3000 N/m; T = 1 ms;
# f_d = 10 N then 20 N at 0.5 s; start at the surface with zero force; 1 s.

FIG2_T = 0.001
FIG2_DT = 1e-4  # the loop is closed at T/10 (Simulink's loop is continuous)
FIG2_R_SWEEP = (500.0, 1000.0, 2000.0, 3000.0)  # at h = 0.002
FIG2_H_SWEEP = (0.005, 0.01, 0.05)  # at r = 3000 (h = 0.002 is in the r sweep)


def fig2_config() -> OneDConfig:
    """The Section 2 environment and force."""
    return OneDConfig(
        surface=PlaneProfile(gap=0.0),
        force=ForceProfile(offset=(10.0, 20.0), times=(0.5,)),
        stiffness=StiffnessSchedule(values=(3000.0,)),
        eta=0.0,
        duration=1.0,
        dt=FIG2_DT,
        record_every=1,
    )


def fig2_settings() -> list[tuple[str, str, NTDConfig]]:
    """(sweep, label, NTD config) for every curve of Figure 2."""
    out = [("both", "impedance only", NTDConfig(enabled=False))]
    out += [("r", f"r = {r:g}, h = 0.002", NTDConfig(r=r, h=0.002)) for r in FIG2_R_SWEEP]
    out += [("h", f"r = 3000, h = {h:g}", NTDConfig(r=3000.0, h=h)) for h in FIG2_H_SWEEP]
    return out


# What the paper reports for Figure 2 (overshoot [N]); None: shown only as a curve.
FIG2_PAPER = {"impedance only": 2.0, "r = 500, h = 0.002": 0.1, "r = 3000, h = 0.05": 0.0}
