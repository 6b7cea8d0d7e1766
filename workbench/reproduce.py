"""Reproduce the paper's Figure 2 and Tables 2-7 on the 1-D model; write a Markdown report.

``avic reproduce --out DIR`` writes ``DIR/report.md``, ``DIR/report.html`` (the same text,
figures inlined) and PNG plots in the style of Figures 2 and 6-11. It runs in seconds.
"""

from __future__ import annotations

import itertools
import math
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from avic import metrics as M
from avic import paper
from avic.controllers import CONFIG_KINDS, ImpedanceConfig, NTDConfig, build
from avic.core.io import write_text
from avic.envs.oned import Trace, simulate
from avic.report import (
    SUSPECT_MARK,
    RunFacts,
    definitions_markdown,
    display_name,
    event_text,
    facts_from_row,
)


@dataclass(frozen=True)
class CellResult:
    """One cell of a reproduced table."""

    table: str
    case: str
    label: str
    row: str
    force_kind: str
    controller: str
    ours: float  # [N]
    paper: float | None  # [N]
    settling_time: float  # [s]
    ss_error: float  # [N]
    facts: RunFacts | None = None  # what happened in the run (for "why it differs")
    suspect: str = ""  # the health verdict's reason when the run is suspect, else ""
    settle_band: float = math.nan  # the band of settling_time [N]


@dataclass(frozen=True)
class Fig2Result:
    """One curve of Figure 2."""

    sweep: str
    label: str
    overshoot: float  # [N], max over both steps
    overshoot_step1: float
    overshoot_step2: float
    paper: float | None
    closed_form: float | None


def available_controllers() -> list[str]:
    """Table controllers that exist in this build, in the paper's column order."""
    return [c for c in paper.TABLE_CONTROLLERS if c in CONFIG_KINDS]


def controller_config(name: str, dt: float, **overrides: object) -> ImpedanceConfig:
    """The paper's config of a controller kind with the loop period ``dt`` [s]."""
    if name in paper.TABLE_NTD and "ntd" not in overrides:
        overrides["ntd"] = NTDConfig(enabled=paper.TABLE_NTD[name])
    return CONFIG_KINDS[name](dt=dt, **overrides)


def second_order_overshoot(m: float, b: float, k_e: float, step: float) -> float:
    """Peak overshoot [N] of m ë + b ė + k_e e = step (k = 0 impedance on a spring)."""
    zeta = b / (2.0 * math.sqrt(m * k_e))
    return step * math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def run_fig2() -> tuple[list[Fig2Result], dict[str, Trace]]:
    """Every curve of Figure 2 (impedance m = 1, b = 50, k = 0; k_e = 3000 N/m)."""
    cfg = paper.fig2_config()
    results, traces = [], {}
    for sweep, label, ntd in paper.fig2_settings():
        ctl = ImpedanceConfig(m=1.0, b=50.0, k=0.0, T=paper.FIG2_T, dt=cfg.dt, ntd=ntd)
        tr = simulate(cfg, build(ctl))
        met = M.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact | (tr.t >= 0), tr.breakpoints)
        closed = second_order_overshoot(1.0, 50.0, 3000.0, 10.0) if not ntd.enabled else None
        results.append(
            Fig2Result(sweep, label, met.overshoot, met.segments[0].overshoot,
                       met.segments[1].overshoot, paper.FIG2_PAPER.get(label), closed)
        )  # fmt: skip
        traces[label] = tr
    return results, traces


def run_tables(controllers: list[str] | None = None) -> tuple[list[CellResult], dict]:
    """Every cell of Tables 2-7 for the given controllers (default: all available)."""
    names = controllers or available_controllers()
    cells: list[CellResult] = []
    traces: dict[tuple[str, str, str], Trace] = {}
    for case in paper.table_cases():
        for name in names:
            tr = simulate(case.config, build(controller_config(name, case.config.dt)))
            met = M.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints, k_e=tr.k_e)
            flat = met.as_dict()
            traces[(case.name, case.force_kind, name)] = tr
            for row, key in case.cells:
                cells.append(
                    CellResult(case.table, case.name, case.label, row, case.force_kind, name,
                               flat[key], paper.paper_value(case, row, name),
                               met.settling_time, met.ss_error,
                               facts=facts_from_row(flat, key, "1d", prefix="", meas_prefix=None),
                               settle_band=met.settle_band)
                )  # fmt: skip
    return cells, traces


# ----------------------------------------------------------------------------------------
# report


def paper_tables_markdown(
    cells: Sequence[CellResult],
    controllers: Sequence[str] | None = None,
    *,
    heading_suffix: str = "",
    notes: Mapping[tuple[str, str, str], str] | None = None,
    level: str = "1d",
) -> list[str]:
    """Markdown of Tables 2-7 in the paper's layout: ours beside the paper's overshoot for
    constant and sinusoidal force (the layout of ``avic reproduce``'s report), a "why it
    differs" text per cell from what happened in its run, and the metric definitions once
    under each table.

    Args:
        cells: table cells (either force kind may be missing: shown as —).
        controllers: column order (default: the paper's, then others as they come).
        heading_suffix: appended to each table heading (e.g. the level).
        notes: (case, force_kind, controller) -> text that replaces ours (``failed``) or is
            appended to it.
        level: the level the cells ran on ("1d", "arm"): the held-out verdict names the
            measured causes of its shortfall only where they were measured (the 1-D level).
    """
    notes = notes or {}
    if controllers is None:
        seen = list(dict.fromkeys(c.controller for c in cells))
        order = [c for c in paper.TABLE_CONTROLLERS if c in seen]
        controllers = order + [c for c in seen if c not in order]
    out: list[str] = []
    tables = sorted({c.table for c in cells}, key=lambda s: int(s.split()[1]))
    for table in tables:
        tc = [c for c in cells if c.table == table]
        out += [f"## {table}: {tc[0].label} — maximum overshoot [N]{heading_suffix}", ""]
        if any(c.controller == "pid_p_anfis_avic" for c in tc):
            out += [f"Held out: every {table} run is held out from the σ ANFIS's training "
                    "(no training run is a paper case); the 1-D model's options were chosen "
                    "partly on the 1-D tables in an earlier session, the arm model's on arm "
                    "validation runs only (docs/anfis-training.md).", ""]  # fmt: skip
        head = "| case | controller | constant f_d: ours | paper | sinusoidal f_d: ours | paper | settling (const) [s] | ss error (sine) [N] | why it differs |"
        out += [head, "|---|---|---|---|---|---|---|---|---|"]
        rows = sorted({c.row for c in tc}, key=lambda r: (r != "", r))
        any_na = any_suspect = False
        for row in rows:
            for ctl in controllers:
                const = next((c for c in tc if c.row == row and c.controller == ctl
                              and c.force_kind == "constant"), None)  # fmt: skip
                sine = next((c for c in tc if c.row == row and c.controller == ctl
                             and c.force_kind == "sinusoidal"), None)  # fmt: skip
                if const is None and sine is None:
                    continue

                def ours(c: CellResult | None) -> str:
                    if c is None:
                        return "—"
                    note = notes.get((c.case, c.force_kind, c.controller), "")
                    if note == "failed":
                        return "failed"
                    mark = f" {SUSPECT_MARK}" if c.suspect else ""
                    return f"**{fmt_number(c.ours)}**{mark}" + (f" ({note})" if note else "")

                def ppr(c: CellResult | None) -> str:
                    return fmt_number(c.paper if c is not None else None)

                whys = {
                    c.force_kind: why_differs(c)
                    for c in (const, sine)
                    if c is not None and not math.isnan(c.ours)
                }
                why = _join_whys(whys)
                suspects = [f"{c.force_kind}: {c.suspect}" for c in (const, sine)
                            if c is not None and c.suspect]  # fmt: skip
                if suspects:
                    any_suspect = True
                    why = "; ".join(
                        x for x in (f"{SUSPECT_MARK} suspect — " + "; ".join(suspects), why) if x
                    )
                settle = fmt_number(const.settling_time) if const is not None else "—"
                any_na |= settle == "n/a"
                sserr = fmt_number(sine.ss_error, 3) if sine is not None else "—"
                out.append(
                    f"| {row or tc[0].label} | {display_name(ctl)} | {ours(const)} | {ppr(const)} | "
                    f"{ours(sine)} | {ppr(sine)} | {settle} | {sserr} | {why} |"
                )
        out.append("")
        out += table_definitions(tc, na_settling=any_na, suspect=any_suspect)
    out += held_out_markdown(held_out_rows(cells), heading_suffix, level=level)
    return out


def _shape(text: str) -> str:
    """A why-text with its times and peak sizes masked (the step sizes kept): two cells of a
    row with the same shape say the same thing."""
    return re.sub(r"(?<!steps up )(?<!steps down )\b[0-9][0-9.]*", "#", text)


def _join_whys(whys: Mapping[str, str]) -> str:
    """One text per cell; the force kind named when the two cells of a row differ."""
    texts = {k: w for k, w in whys.items() if w}
    if not texts:
        return ""
    if len(texts) == len(whys) and len({_shape(w) for w in texts.values()}) == 1:
        first, *others = texts
        alike = (
            f" (the {', '.join(others)} run alike)"
            if others and len(set(texts.values())) > 1
            else ""
        )
        return texts[first] + alike
    return "; ".join(f"{k}: {w}" for k, w in texts.items())


def table_definitions(cells: Sequence[CellResult], *, na_settling: bool = False,
                      suspect: bool = False) -> list[str]:  # fmt: skip
    """The definitions block under one table, from its cells: the overshoot's sign convention
    with the direction of each step the cells are taken after."""
    steps: dict[str, float] = {}
    switch_note = ""
    for c in cells:
        f = c.facts
        if f is None or f.segment == 0:
            continue
        if f.f_d_step != 0:
            steps[f"{c.row or c.label}, {c.force_kind} f_d"] = f.f_d_step
        elif not math.isnan(f.k_e_step) and f.k_e_step != 0:
            switch_note = "taken on the segment after each k_e switch (f_d does not step)"
    extra = []
    if suspect:
        extra.append(
            f"{SUSPECT_MARK}: the run's health verdict is not ok (its reason is in the last column)"
        )
    return definitions_markdown(steps=steps, segment_note=switch_note, na_settling=na_settling,
                                extra=extra)  # fmt: skip


def fmt_number(v: float | None, nd: int = 2) -> str:
    """A table cell: — for None, n/a for NaN, else fixed-point."""
    if v is None:
        return "—"
    if isinstance(v, float) and math.isnan(v):
        return "n/a"
    return f"{v:.{nd}f}"


WHY = {
    "aic": "the paper gives AIC only in words (ref. 25); our law (docs/paper-choices.md) and the "
    "approach (gap, speed set by the free-space impedance) set the impact peak",
    "avic": "the paper gives AVIC only in words (ref. 22, Duan: k = 0); the impact peak "
    "follows from the approach speed f_d / b, which the paper does not state",
    "pid_p_avic": "the surface profiles, x_e magnitude and gap are not given in the paper; the "
    "impact peak is set by the penetration at impact and by η x_e",
    "pid_p_anfis_avic": "the surface profiles, x_e magnitude and gap are not given in the "
    "paper; the impact peak is set by the penetration at impact and by η x_e",
}
"""Why the impact peak of a controller on the 1-D model differs from the paper's."""
WHY_ARM_IMPACT = (
    "on the arm the impact is set by the servo's lag and the tool's speed at contact "
    "(docs/arm.md), which the paper's 1-D simulation does not have"
)
WHY_STEP_RAW = (
    "it sees the raw step (no NTD, as the paper's baselines): its own step response, with a "
    "law the paper gives only in words"
)
WHY_STEP_NTD = "its NTD (Table 1's r, h) turns the step into a ramp that it follows"
WHY_STIFFNESS = (
    "the paper's smaller numbers suggest its change is not instantaneous or its force "
    "passes a sensor filter"
)
WHY_ANFIS = "the ANFIS training data are not given; ours is generated from this model (docs/anfis-training.md)"


def why_differs(cell: CellResult) -> str:
    """Why ours differs from the paper's by more than 20 %, or "": what happened in this
    cell's run (impact, a force step and its direction, a stiffness jump, contact loss,
    sensor noise: :func:`avic.report.event_text`), then what the paper leaves open about it."""
    if cell.paper is None:
        return ""
    diff = abs(cell.ours - cell.paper)
    if diff <= 0.2 * abs(cell.paper) or diff < 0.02:
        return ""
    f = cell.facts
    if f is None:
        return WHY.get(cell.controller, "")
    parts = [event_text(f)]
    if not parts[0]:
        return WHY.get(cell.controller, "")
    if f.segment > 0 and f.f_d_step != 0:
        ntd = cell.controller not in paper.TABLE_NTD or paper.TABLE_NTD[cell.controller]
        parts.append(WHY_STEP_NTD if ntd else WHY_STEP_RAW)
    elif f.segment > 0 and not math.isnan(f.k_e_step) and f.k_e_step != 0:
        if cell.ours > cell.paper:
            parts.append(WHY_STIFFNESS)
    elif f.impact:
        parts.append(WHY_ARM_IMPACT if f.level == "arm" else WHY.get(cell.controller, ""))
    if cell.controller == "pid_p_anfis_avic":
        parts.append(WHY_ANFIS)
    return "; ".join(p for p in parts if p)


@dataclass(frozen=True)
class Fig12Result:
    """One curve of Figure 12: PID-P-ANFIS-AVIC on the plane with one gain changed."""

    gain: str  # "k_p" or "k_d"
    value: float
    overshoot: float  # [N]
    settling_time: float  # [s]
    ss_error: float  # [N]


FIG12 = (("k_p", (3.5, 4.0, 4.5)), ("k_d", (0.6, 0.8, 1.0)))


def run_fig12() -> tuple[list[Fig12Result], dict[str, Trace]]:
    """Figure 12: sensitivity of PID-P-ANFIS-AVIC to k_p and k_d (plane, 20 N)."""
    case = next(c for c in paper.table_cases() if c.name == "plane" and c.force_kind == "constant")
    out, traces = [], {}
    for gain, values in FIG12:
        for v in values:
            cfg = controller_config("pid_p_anfis_avic", case.config.dt, **{gain: v})
            tr = simulate(case.config, build(cfg))
            m = M.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints)
            out.append(Fig12Result(gain, v, m.overshoot, m.settling_time, m.ss_error))
            traces[f"{gain} = {v:g}"] = tr
    # the cause of the k_d trend: the same sweep starting in contact (no free approach)
    at_surface = case.config.replace(surface=case.config.surface.replace(gap=0.0))
    for v in dict(FIG12)["k_d"]:
        cfg = controller_config("pid_p_anfis_avic", case.config.dt, k_d=v)
        tr = simulate(at_surface, build(cfg))
        m = M.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints)
        out.append(Fig12Result(FIG12_GAP0, v, m.overshoot, m.settling_time, m.ss_error))
    return out, traces


FIG12_GAP0 = "k_d, gap 0"  # the k_d sweep started at the surface (no 10 mm approach)


def _fig12_markdown(rows: list[Fig12Result]) -> list[str]:
    out = [
        "## Figure 12: sensitivity of PID-P-ANFIS-AVIC (plane, constant 20 N)",
        "",
        "| gain | value | overshoot [N] | settling [s] | ss error [N] |",
        "|---|---|---|---|---|",
    ]
    out += [f"| {r.gain} | {r.value:g} | {fmt_number(r.overshoot, 3)} | {fmt_number(r.settling_time)} | "
            f"{fmt_number(r.ss_error, 3)} |" for r in rows]  # fmt: skip
    out += ["", *fig12_trend_text(rows), ""]
    return out


def fig12_trends(rows: Sequence[Fig12Result]) -> dict[str, bool]:
    """Whether each of the paper's Figure 12 trends holds in ``rows``: a larger k_p
    overshoots less (or equal) and settles sooner; a larger k_d overshoots more."""

    def series(gain: str, attr: str) -> list[float]:
        return [getattr(r, attr) for r in sorted((r for r in rows if r.gain == gain),
                                                   key=lambda r: r.value)]  # fmt: skip

    def falls(v: list[float], tol: float = 0.005) -> bool:
        return all(b <= a + tol for a, b in itertools.pairwise(v))

    def rises(v: list[float], tol: float = 0.005) -> bool:
        return all(b >= a - tol for a, b in itertools.pairwise(v))

    return {
        "k_p overshoot falls": falls(series("k_p", "overshoot")),
        "k_p settling falls": falls(series("k_p", "settling_time"), 0.01),
        "k_d overshoot rises": rises(series("k_d", "overshoot")),
    }


def fig12_trend_text(rows: Sequence[Fig12Result]) -> list[str]:
    """The paper's Figure 12 trends against ours, measured."""
    t = fig12_trends(rows)
    yes = lambda b: "holds" if b else "does **not** hold"  # noqa: E731
    return [
        "The paper (no numbers): a larger k_p responds faster, settles sooner and overshoots "
        "less; a larger k_d responds slower and overshoots more. Ours, measured: "
        f"k_p → less overshoot {yes(t['k_p overshoot falls'])}, k_p → sooner settling "
        f"{yes(t['k_p settling falls'])}, k_d → more overshoot {yes(t['k_d overshoot rises'])}. "
        "The σ ANFIS was trained on gains drawn around Table 1 (k_p ∈ [3.2, 4.8], "
        "k_d ∈ [0.5, 2.2]), so these sweeps are inside its training distribution but none "
        "of them is a training run.",
        *_fig12_gap0_text(rows),
    ]


def _fig12_gap0_text(rows: Sequence[Fig12Result]) -> list[str]:
    """The k_d sweep started in contact against the one with the 10 mm approach."""
    gap0 = sorted((r for r in rows if r.gain == FIG12_GAP0), key=lambda r: r.value)
    if not gap0:
        return []
    over = [r.overshoot for r in gap0]
    rises = all(b >= a - 0.005 for a, b in itertools.pairwise(over))
    return [
        "",
        "Why the k_d trend depends on the start: with the 10 mm free approach (our choice; the "
        "paper gives none) the overshoot is the adaptive law's Γ wound up while the force "
        "rises, and a larger k_d shortens that rise (its k_d ḟ_d feed-forward drives the "
        "approach); fixed σ shows the same falling trend at every σ. Started in contact "
        f'(gap 0, rows "{FIG12_GAP0}"), k_d → more overshoot '
        f"{'holds' if rises else 'does **not** hold'}: "
        + " / ".join(f"{o:.3f}" for o in over)
        + " N for k_d = "
        + " / ".join(f"{r.value:g}" for r in gap0)
        + ".",
    ]


HELD_OUT_NOTE = (
    "**Held out.** Every cell of Tables 2–7 is held out from the σ ANFIS's training: its "
    "data come from random scenario families (surfaces, force profiles, stiffnesses and "
    "jumps, gains around Table 1, sensor noise; `avic train-anfis`, "
    "docs/anfis-training.md), none of which is a paper case. But the 1-D (paper-loop) "
    "model's options were chosen in an earlier session among six variants partly by the "
    "1-D table, so its 1-D verdict is partly in-sample; every later 1-D variant, and the "
    "arm model, was judged on validation families only (docs/anfis-training.md, section 4)."
)


@dataclass(frozen=True)
class HeldOutRow:
    """PID-P-ANFIS-AVIC against PID-P-AVIC (fixed σ) on one held-out cell."""

    table: str
    label: str  # case (and row)
    force_kind: str
    overshoot_fixed: float  # [N]
    overshoot_anfis: float  # [N]
    ss_fixed: float  # [N]
    ss_anfis: float  # [N]
    paper_fixed: float | None  # paper's overshoot [N]
    paper_anfis: float | None

    # tolerances of "no worse": 1 % or 0.005 N (M.no_worse: a difference below is none)
    def no_worse(self) -> bool:
        """ANFIS's overshoot and ss error both no worse than fixed σ's (within tolerance)."""
        return (M.no_worse(self.overshoot_anfis, self.overshoot_fixed)
                and M.no_worse(self.ss_anfis, self.ss_fixed))  # fmt: skip

    def better(self) -> bool:
        """No worse, and strictly better on at least one of the two by more than tolerance."""
        return self.no_worse() and (M.clearly_better(self.overshoot_anfis, self.overshoot_fixed)
                                    or M.clearly_better(self.ss_anfis, self.ss_fixed))  # fmt: skip


def held_out_rows(cells: Sequence[CellResult]) -> list[HeldOutRow]:
    """Pair the PID-P-AVIC and PID-P-ANFIS-AVIC cells of the tables."""
    out = []
    for c in cells:
        if c.controller != "pid_p_avic":
            continue
        a = next((x for x in cells if x.controller == "pid_p_anfis_avic" and x.table == c.table
                  and x.case == c.case and x.row == c.row and x.force_kind == c.force_kind), None)  # fmt: skip
        if a is None:
            continue
        label = c.label + (f", {c.row}" if c.row else "")
        out.append(HeldOutRow(c.table, label, c.force_kind, c.ours, a.ours, c.ss_error,
                              a.ss_error, c.paper, a.paper))  # fmt: skip
    return out


def held_out_markdown(rows: Sequence[HeldOutRow], heading_suffix: str = "", *,
                      level: str = "1d") -> list[str]:  # fmt: skip
    """The held-out comparison table and its verdict; ``level`` ("1d", "arm") says which
    causes of a shortfall the verdict may name (those measured on that level)."""
    if not rows:
        return []
    n_ok = sum(r.no_worse() for r in rows)
    n_better = sum(r.better() for r in rows)
    out = [
        "## Held out: PID-P-ANFIS-AVIC against PID-P-AVIC with fixed σ = 0.01 (Tables 2–7)"
        + heading_suffix,
        "",
        HELD_OUT_NOTE,
        "",
        "| table | case | f_d | overshoot fixed σ [N] | overshoot ANFIS [N] | paper fixed / ANFIS [N] "
        "| ss error fixed σ [N] | ss error ANFIS [N] | ANFIS no worse | better |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r.table} | {r.label} | {r.force_kind} | {fmt_number(r.overshoot_fixed, 3)} | "
            f"{fmt_number(r.overshoot_anfis, 3)} | {fmt_number(r.paper_fixed)} / "
            f"{fmt_number(r.paper_anfis)} | {fmt_number(r.ss_fixed, 3)} | "
            f"{fmt_number(r.ss_anfis, 3)} | {'yes' if r.no_worse() else '**no**'} | "
            f"{'yes' if r.better() else 'no'} |"
        )
    out += [
        "",
        f"On {n_ok} of {len(rows)} held-out cells the ANFIS is no worse than fixed σ on both "
        f"overshoot and steady-state error (tolerance 1 % or 5 mN), better on {n_better} "
        f"(target: all no worse, ≥ {math.ceil(0.75 * len(rows))} better).",
        "",
    ]
    worse = [_shortfall(r) for r in rows if not r.no_worse()]
    if worse and level == "1d":
        out += [
            "Short of the target by: " + "; ".join(worse) + ". The measured causes are in "
            "docs/anfis-training.md, section 4 (the shipped model's σ in the steady state is "
            "0.05–0.10, about six times fixed σ's: its training targets near zero error are "
            "that large; the ss error of the last 0.2 s then samples a residual oscillation; "
            "the RMS error over the last second falls).",
            "",
        ]
    elif worse:  # measured on the paper loop only: not claimed for another level's cells
        out += [
            "Short of the target by: " + "; ".join(worse) + f". Their causes on the {level} "
            "level are not measured yet (docs/anfis-training.md, section 4, has the paper "
            "loop's).",
            "",
        ]
    return out


def _shortfall(r: HeldOutRow) -> str:
    """How much worse than fixed σ a held-out cell is, metric by metric."""
    parts = []
    if not M.no_worse(r.overshoot_anfis, r.overshoot_fixed):
        parts.append(f"overshoot {r.overshoot_fixed:.3f} → {r.overshoot_anfis:.3f} N")
    if not M.no_worse(r.ss_anfis, r.ss_fixed):
        parts.append(f"ss error {r.ss_fixed:.3f} → {r.ss_anfis:.3f} N")
    return f"{r.table} {r.label} ({r.force_kind}): " + ", ".join(parts)


ORDER_GAPS = (0.01, 0.005, 0.002, 0.0)  # [m] initial gap to the surface


def run_order_study() -> list[tuple[float, float, float]]:
    """AIC and AVIC overshoot on the plane (20 N) against the initial gap: (gap [m], AIC [N],
    AVIC [N]). Our default gap is 10 mm; 0 starts at the surface, as Section 2 does."""
    case = next(c for c in paper.table_cases() if c.name == "plane" and c.force_kind == "constant")
    out = []
    for gap in ORDER_GAPS:
        one = case.config.replace(surface=case.config.surface.replace(gap=gap))
        row = [gap]
        for name in ("aic", "avic"):
            tr = simulate(one, build(controller_config(name, one.dt)))
            row.append(M.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints).overshoot)
        out.append((row[0], row[1], row[2]))
    return out


def _order_markdown(rows: list[tuple[float, float, float]]) -> list[str]:
    p = paper.PAPER_OVERSHOOT[("plane", "")]
    out = [
        "## Why our AIC and AVIC come out in the other order (plane, constant 20 N)",
        "",
        f"The paper: AIC {p['aic'][0]:.2f} N < AVIC {p['avic'][0]:.2f} N (ratio "
        f"{p['avic'][0] / p['aic'][0]:.2f}). The impact overshoot of both is set by the speed "
        "at first contact, and that depends on the approach, which the paper does not give:",
        "",
        "| initial gap [mm] | AIC [N] | AVIC [N] | AVIC / AIC |",
        "|---|---|---|---|",
    ]
    out += [f"| {g * 1e3:g} | {a:.2f} | {v:.2f} | {v / a:.2f} |" for g, a, v in rows]
    _, a0, v0 = min(rows, key=lambda r: r[0])
    out += [
        "",
        "In free space AIC (k = 800 N/m) is driven by f_d − k ê with ê < 0 above the "
        "surface: at 10 mm (ê₀ = −11 mm) that is 20 + 8.8 N, so AIC arrives faster than "
        "AVIC, whose k = 0 (Duan) caps its approach at f_d / b = 0.17 m/s. Starting at the "
        "surface (gap 0, as the paper's Section 2 does), AIC's spring resists the "
        f"penetration and AVIC's does not: the paper's order comes back (ratio {v0 / a0:.2f}), "
        f"but the overshoots stay {p['aic'][0] / a0:.1f}× (AIC) and {p['avic'][0] / v0:.1f}× "
        "(AVIC) smaller than the paper's. Our "
        "tables keep the 10 mm approach (docs/paper-choices.md); a reading with contact at "
        "t = 0 reproduces the order, not the magnitudes.",
        "",
    ]
    return out


def report_markdown(fig2: list[Fig2Result], cells: list[CellResult], wall: float,
                    fig12: list[Fig12Result] | None = None,
                    order: list[tuple[float, float, float]] | None = None) -> str:  # fmt: skip
    """The reproduction report as Markdown."""
    out = ["# Reproduction of the seed paper on the 1-D contact model", ""]
    out += [
        "Generated by `avic reproduce`. Each cell shows **ours** beside the paper's number; "
        "the metrics are defined under each table (docs/metrics.md). Where ours differs from "
        "the paper's by more than 20 % the last column says why, from what happened in that "
        "run. "
        f"Wall time of the whole run: {wall:.1f} s.",
        "",
        "## Figure 2: NTD on a step (m = 1, b = 50, k = 0, k_e = 3000 N/m, T = 1 ms)",
        "",
        "| curve | overshoot, ours [N] | step 10 N | step 20 N | paper [N] | second-order closed form [N] |",
        "|---|---|---|---|---|---|",
    ]
    for r in fig2:
        out.append(
            f"| {r.label} | **{fmt_number(r.overshoot, 3)}** | {fmt_number(r.overshoot_step1, 3)} | "
            f"{fmt_number(r.overshoot_step2, 3)} | {fmt_number(r.paper)} | {fmt_number(r.closed_form, 3)} |"
        )
    out += [
        "",
        "The paper reports the trends (smaller r, larger h: less overshoot) and three numbers; "
        "the other curves are shown as plots only (`fig2_r.png`, `fig2_h.png`).",
        "",
    ]
    controllers = sorted({c.controller for c in cells}, key=paper.TABLE_CONTROLLERS.index)
    out += paper_tables_markdown(cells, controllers)
    if fig12:
        out += _fig12_markdown(fig12)
    if order:
        out += _order_markdown(order)
    missing = [c for c in paper.TABLE_CONTROLLERS if c not in controllers]
    if missing:
        out += [f"Not yet available (no column): {', '.join(missing)}.", ""]
    return "\n".join(out) + "\n"


def plot_sigma_surface(path: Path) -> Path:
    """The shipped σ ANFIS over its whole input box (unclipped) with σ_max and the Routh
    bound of Table 1's gains."""
    import numpy as np
    from avic.controllers.anfis_rate import load_model
    from avic.plots import plt, save_figure

    model = load_model("builtin")
    (f0, f1), (r0, r1) = model.input_ranges
    F, R = np.meshgrid(np.linspace(f0, f1, 81), np.linspace(r0, r1, 81))
    S = model.predict(np.column_stack([F.ravel(), R.ravel()]), clip=False).reshape(F.shape)
    routh = CONFIG_KINDS["pid_p_avic"]().bounds(1e4).hi
    fig = plt.figure(figsize=(6.5, 4.8))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(F, R, S, cmap="viridis", linewidth=0)
    ax.plot_surface(F, R, np.full_like(S, routh), color="red", alpha=0.15, linewidth=0)
    if model.output_bounds is not None:
        ax.plot_surface(F, R, np.full_like(S, model.output_bounds[1]), color="orange",
                        alpha=0.15, linewidth=0)  # fmt: skip
    ax.set(xlabel="Δf [N]", ylabel="Δr [N/s]", zlabel="σ (unclipped)",
           title=f"shipped σ ANFIS over its input box: max {S.max():.3f}\n"
                 f"orange: σ_max, red: Routh bound {routh:.3f} (Table 1)")  # fmt: skip
    save_figure(fig, path)
    return path


def write_report(out_dir: Path, controllers: list[str] | None = None, plots: bool = True) -> Path:
    """Run everything and write ``report.md``, PNGs and ``report.html`` (the same text with
    the figures inlined) into ``out_dir``; return the Markdown file's path."""
    t0 = time.perf_counter()
    fig2, fig2_traces = run_fig2()
    cells, traces = run_tables(controllers)
    with_anfis = controllers is None or "pid_p_anfis_avic" in controllers
    fig12, fig12_traces = run_fig12() if with_anfis else ([], {})
    baselines = controllers is None or {"aic", "avic"} <= set(controllers)
    order = run_order_study() if baselines else []
    wall = time.perf_counter() - t0
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "report.md"
    write_text(path, report_markdown(fig2, cells, wall, fig12, order))
    if plots:
        from avic import plots as P

        if with_anfis:
            plot_sigma_surface(out_dir / "sigma_surface.png")
        P.plot_fig2(fig2_traces, out_dir)
        P.plot_tables(traces, out_dir)
        for gain, _ in FIG12:
            group = {k: v for k, v in fig12_traces.items() if k.startswith(gain)}
            if group:
                P.plot_force_overlay(group, f"Figure 12({'a' if gain == 'k_p' else 'b'}): "
                                     f"PID-P-ANFIS-AVIC, varying {gain}",
                                     out_dir / f"fig12_{gain}.png")  # fmt: skip
    # the same report as one self-contained page, every figure inlined (as ``avic compare``)
    from avic.report import html_report, strip_links

    text = path.read_text(encoding="utf-8")
    figures = sorted(out_dir.glob("*.png")) if plots else []
    write_text(out_dir / "report.html",
               html_report(strip_links(text), figures, title="Reproduction of the paper"))  # fmt: skip
    return path
