"""`avic reproduce`'s report as a reader gets it, on hand-made cells (fast): well-formed
Markdown (blank lines around headings, tables and lists; every table row as wide as its
header; capitalised sentences, no garbled words), the table logic (row order, the health
mark, "n/a" settling and their definitions, sine-only rows, the held-out section), the
definitions under a table (the f_d steps and k_e switches its cells are taken after) and
the "why it differs" rule with the run's facts. Expected texts are written out here.
"""

from __future__ import annotations

import math
import re

from avic import reproduce as R
from avic.report import SUSPECT_MARK, RunFacts
from avic.reproduce import CellResult, Fig2Result, Fig12Result

NAN = math.nan


def _facts(*, segment: int = 0, t_start: float = 0.0, f_d_step: float = 0.0,
           k_e_step: float = NAN, k_e_kick: float = NAN, t_first_contact: float = 0.1,
           t_peak: float = NAN, level: str = "1d") -> RunFacts:  # fmt: skip
    return RunFacts(level=level, segment=segment, t_start=t_start,
                    t_first_contact=t_first_contact, t_peak=t_peak, f_d_step=f_d_step,
                    k_e_step=k_e_step, k_e_kick=k_e_kick, out_of_contact=0.0, noise_sigma=NAN,
                    meas_overshoot=NAN, settle_band=0.2)  # fmt: skip


def _cell(ctl: str, ours: float, paper: float | None, *, table: str = "Table 2",
          case: str = "plane", label: str = "plane", row: str = "", kind: str = "constant",
          settle: float = 0.25, ss: float = 0.0123, facts: RunFacts | None = None,
          suspect: str = "") -> CellResult:  # fmt: skip
    return CellResult(table, case, label, row, kind, ctl, ours, paper, settle, ss,
                      facts=facts, suspect=suspect)  # fmt: skip


def _cells() -> list[CellResult]:
    impact = _facts(t_first_contact=0.10, t_peak=0.12)
    step = _facts(segment=1, t_start=1.0, f_d_step=-10.0, t_peak=1.2)
    switch = _facts(segment=1, t_start=1.5, k_e_step=-5000.0, k_e_kick=-8.0, t_peak=1.51)
    return [
        # Table 2: the four paper controllers, one suspect run, one n/a settling time
        _cell("aic", 7.0, 7.65, facts=impact),
        _cell("aic", 7.1, 7.24, kind="sinusoidal", facts=impact),
        _cell("avic", 9.0, 11.24, facts=impact, settle=NAN),
        _cell("pid_p_avic", 0.5, 0.32, facts=impact, suspect="contact lost for 30 ms"),
        _cell("pid_p_avic", 0.25, 0.30, kind="sinusoidal", facts=impact),
        _cell("pid_p_anfis_avic", 0.03, 0.03, facts=impact),
        _cell("pid_p_anfis_avic", 0.02, 0.02, kind="sinusoidal", facts=impact),
        # Table 6: rows, one of them sine only, an f_d step down
        _cell(
            "aic",
            3.0,
            2.0,
            table="Table 6",
            case="force_change",
            label="Force change",
            row="step down",
            facts=step,
        ),
        _cell(
            "aic",
            1.0,
            1.1,
            table="Table 6",
            case="force_change",
            label="Force change",
            row="ramp",
            kind="sinusoidal",
        ),
        # Table 7: a k_e switch
        _cell(
            "pid_p_avic",
            6.0,
            1.0,
            table="Table 7",
            case="stiffness_change",
            label="Stiffness change",
            facts=switch,
        ),
    ]


def _blocks(lines: list[str]) -> list[tuple[str, list[str]]]:
    """Consecutive non-blank lines of one kind: heading, table, list, text."""

    def kind(line: str) -> str:
        if line.startswith("#"):
            return "heading"
        if line.startswith("|"):
            return "table"
        if line.startswith("- "):
            return "list"
        return "text"

    out: list[tuple[str, list[str]]] = []
    for i, line in enumerate(lines):
        if not line:
            continue
        k = kind(line)
        if out and lines[i - 1] and out[-1][0] == k and k != "heading":
            out[-1][1].append(line)
        else:
            # a new block starts after a blank line (or at the top)
            assert i == 0 or lines[i - 1] == "", f"no blank line before {line!r}"
            out.append((k, [line]))
    return out


UNITS = {"N", "s", "mm", "N/s", "N/m", "m", "-"}


def _check_markdown(md: str) -> None:
    lines = md.splitlines()
    blocks = _blocks(lines)
    for kind, block in blocks:
        for line in block:
            assert not re.search(r"[A-Z]{2,}[a-z]|[a-z][A-Z]{2,}\b", line), f"garbled: {line!r}"
            # the controllers' names are acronyms (PID-P-ANFIS-AVIC): the rest is prose
            prose = re.sub(r"\b(PID|P|ANFIS|AVIC|AIC|NTD|MINE)\b", "", line)
            letters = [c for c in prose if c.isalpha()]
            shouted = [w for w in re.findall(r"[^\W\d_]{3,}", prose) if w.isupper()]
            assert not shouted, f"shouting {shouted}: {line!r}"
            assert sum(c.isupper() for c in letters) <= 0.5 * len(letters), f"shouting: {line!r}"
            for unit in re.findall(r"\[([^\]0-9,]*)\]", line):
                assert unit in UNITS, f"unit [{unit}] in {line!r}"
        if kind == "table":
            assert re.fullmatch(r"(\|---)+\|", block[1]), block[1]
            width = block[1].count("|")
            for line in block:
                assert line.startswith("| ") or line.startswith("|-"), line
                assert line.endswith(" |") or line.endswith("-|"), line
                # cells: | separated, '|' inside a cell would widen the row
                assert line.count("|") == width, f"{line!r}: not {width - 1} columns"
        elif kind == "text":
            for line in block:
                assert line[0].isupper() or line[0] in "*`(", f"sentence start: {line!r}"
                assert line.endswith((".", ":", ")")), f"sentence end: {line!r}"
                assert not re.search(r"\. [a-z]", line), f"sentence start: {line!r}"
        elif kind == "list":
            for line in block:
                assert line[2].islower() or line[2] in SUSPECT_MARK, line


def test_the_whole_report_is_well_formed_markdown() -> None:
    fig2 = [Fig2Result("both", "impedance only", 2.01, 1.0, 2.01, 2.0, 1.996),
            Fig2Result("r", "r = 100", 1.5, 1.2, 1.5, None, None)]  # fmt: skip
    fig12 = [Fig12Result("k_p", 3.5, 0.123, 0.4, 0.0011), Fig12Result("k_d", 0.6, 0.2, 0.5, 0.0)]
    order = [(0.01, 7.9, 6.0), (0.0, 2.0, 3.0)]
    md = R.report_markdown(fig2, _cells(), 12.34, fig12, order)
    _check_markdown(md)
    lines = md.splitlines()
    assert lines[:2] == ["# Reproduction of the seed paper on the 1-D contact model", ""]
    i = lines.index("## Figure 2: NTD on a step (m = 1, b = 50, k = 0, k_e = 3000 N/m, T = 1 ms)")
    assert lines[i + 2] == (
        "| curve | overshoot, ours [N] | step 10 N | step 20 N | paper [N] | second-order "
        "closed form [N] |"
    )
    assert lines[i + 5] == "| r = 100 | **1.500** | 1.200 | 1.500 | — | — |"
    # the paper's column order, whatever the cells' order
    t2 = [ln for ln in lines if ln.startswith("| plane |")]
    assert [ln.split(" | ")[1] for ln in t2[:4]] == [
        "AIC",
        "AVIC",
        "PID-P-AVIC",
        "PID-P-ANFIS-AVIC",
    ]
    # the bare report (no Figure 12, no order study) is well formed too
    _check_markdown(R.report_markdown(fig2[:1], _cells()[:2], 1.0))


def test_table_logic_marks_suspects_na_and_sine_only_rows() -> None:
    md = R.paper_tables_markdown(_cells())
    _check_markdown("\n".join(md))
    assert md[0] == "## Table 2: plane — maximum overshoot [N]"  # no suffix by default
    assert md[1] == ""
    # the ANFIS column is there: its runs are held out from its training
    assert md[2] == (
        "Held out: every Table 2 run is held out from the σ ANFIS's training (no training "
        "run is a paper case); the 1-D model's options were chosen partly on the 1-D tables "
        "in an earlier session, the arm model's on arm validation runs only "
        "(docs/anfis-training.md)."
    )
    assert md[3] == ""
    rows = {ln.split(" | ")[1]: ln for ln in md if ln.startswith("| plane |")}
    assert rows["AVIC"].split(" | ")[6] == "n/a"  # settling NaN
    pid = rows["PID-P-AVIC"]
    assert f"**0.50** {SUSPECT_MARK} | 0.32 | **0.25** | 0.30 |" in pid
    assert (
        pid.endswith(
            f"| {SUSPECT_MARK} suspect — constant: contact lost for 30 ms; constant: impact: the "
            "peak comes 20 ms after first contact (t = 0.100 s); " + R.WHY["pid_p_avic"] + " |"
        )
        or f"{SUSPECT_MARK} suspect — constant: contact lost for 30 ms; " in pid
    )
    assert f"**7.00** {SUSPECT_MARK}" not in rows["AIC"]  # only the suspect run is marked
    t2_end = md.index("## Table 6: Force change — maximum overshoot [N]")
    t2_defs = md[:t2_end]
    assert any(ln.startswith("- n/a (settling):") for ln in t2_defs)
    assert (
        f"- {SUSPECT_MARK}: the run's health verdict is not ok (its reason is in the last column)"
        in t2_defs
    )
    # Table 6: no n/a, no suspect: neither definition; the rows in order, the unnamed first
    t6 = md[t2_end : md.index("## Table 7: Stiffness change — maximum overshoot [N]")]
    assert not any(ln.startswith("- n/a") or ln.startswith(f"- {SUSPECT_MARK}") for ln in t6)
    assert not any(ln.startswith("Held out: every") for ln in t6)  # no ANFIS column there
    body = [ln for ln in t6 if ln.startswith("| ") and not ln.startswith("| case")]
    assert [ln.split(" | ")[0] for ln in body] == ["| ramp", "| step down"]
    ramp = body[0].split(" | ")
    assert ramp[2:8] == ["—", "—", "**1.00**", "1.10", "—", "0.012"]  # sine only: no settling
    # the held-out comparison closes the tables (one pair per force kind)
    h = md.index(
        "## Held out: PID-P-ANFIS-AVIC against PID-P-AVIC with fixed σ = 0.01 (Tables 2–7)"
    )
    assert sum(1 for ln in md[h:] if ln.startswith("| Table 2 | plane |")) == 2
    suffixed = R.paper_tables_markdown(_cells(), heading_suffix=" (arm)")
    assert suffixed[0] == "## Table 2: plane — maximum overshoot [N] (arm)"
    assert (
        "## Held out: PID-P-ANFIS-AVIC against PID-P-AVIC with fixed σ = 0.01 (Tables 2–7) (arm)"
        in suffixed
    )


def test_both_suspect_cells_of_a_row_are_named() -> None:
    cells = [
        _cell("aic", 1.0, 1.0, suspect="contact lost for 30 ms"),
        _cell("aic", 1.0, 1.0, kind="sinusoidal", suspect="force spike"),
    ]
    row = R.paper_tables_markdown(cells)[4]
    assert row.endswith(
        f"| {SUSPECT_MARK} suspect — constant: contact lost for 30 ms; sinusoidal: force spike |"
    )


def test_a_table_of_one_cell_and_many_rows() -> None:
    one = R.paper_tables_markdown([_cell("aic", 1.0, 1.0, table="Table 3", label="slope")])
    assert one[4] == "| slope | AIC | **1.00** | 1.00 | — | — | 0.25 | — |  |"
    names = ["", "e", "d", "c", "b", "a"]
    md = R.paper_tables_markdown([_cell("aic", 1.0, 1.0, row=r) for r in names])
    body = [ln.split(" | ")[0][2:] for ln in md[4:10]]
    assert body == ["plane", "a", "b", "c", "d", "e"]  # the unnamed row first, then sorted


def test_definitions_name_the_steps_and_switches_the_cells_are_taken_after() -> None:
    up = _facts(segment=1, f_d_step=10.0)
    down = _facts(segment=2, f_d_step=-5.0)
    first = _facts(segment=0, f_d_step=0.0)
    cells = [
        _cell("aic", 1.0, 1.0, facts=first),  # the first segment: not named
        _cell("aic", 1.0, 1.0, row="up", facts=up),
        _cell("aic", 1.0, 1.0, kind="sinusoidal", label="Force change", facts=down),
        _cell("aic", 1.0, 1.0, facts=None),
    ]
    d = R.table_definitions(cells)
    assert d[0] == "Definitions (avic/metrics.py):"
    over = d[2]
    assert over.endswith(
        " — here up, constant f_d: f_d steps up 10.0 N, max(f − f_d); Force change, "
        "sinusoidal f_d: f_d steps down 5.0 N, max(f_d − f)"
    )
    assert "k_e switch" not in over
    assert not any(ln.startswith("- n/a") or ln.startswith(f"- {SUSPECT_MARK}") for ln in d)
    switch = _facts(segment=1, k_e_step=-5000.0)
    no_switch = _facts(segment=1, k_e_step=0.0)
    unknown = _facts(segment=1, k_e_step=NAN)
    for facts, named in ((switch, True), (no_switch, False), (unknown, False)):
        d = R.table_definitions([_cell("pid_p_avic", 1.0, 1.0, facts=facts)])
        assert (
            d[2].endswith("; taken on the segment after each k_e switch (f_d does not step)")
            is named
        ), facts
        assert " — here" not in d[2]
    flagged = R.table_definitions(cells, na_settling=True, suspect=True)
    assert any(ln.startswith("- n/a (settling):") for ln in flagged)
    assert flagged[-2] == (
        f"- {SUSPECT_MARK}: the run's health verdict is not ok (its reason is in the last column)"
    )
    assert flagged[-1] == ""


def test_why_it_differs_with_the_runs_facts() -> None:
    impact = _facts(t_first_contact=0.10, t_peak=0.12)
    said = "impact: the peak comes 20 ms after first contact (t = 0.100 s)"
    # the 20 % rule at its edges (exact binary values)
    assert R.why_differs(_cell("aic", 3.0, 2.5, facts=impact)) == ""  # 0.5 = 20 % of 2.5
    assert R.why_differs(_cell("aic", 0.02, 0.0, facts=impact)) == f"{said}; {R.WHY['aic']}"
    assert R.why_differs(_cell("aic", 0.015625, 0.0, facts=impact)) == ""  # below 0.02 N
    # an impact: on the 1-D model the controller's text, on the arm the servo's
    assert R.why_differs(_cell("avic", 5.0, 1.0, facts=impact)) == f"{said}; {R.WHY['avic']}"
    arm = _facts(t_first_contact=0.10, t_peak=0.12, level="arm")
    assert R.why_differs(_cell("avic", 5.0, 1.0, facts=arm)) == f"{said}; {R.WHY_ARM_IMPACT}"
    assert R.why_differs(_cell("mine", 5.0, 1.0, facts=impact)) == said
    # nothing happened that a sentence names: the controller's own text, or none
    quiet = _facts()
    assert R.why_differs(_cell("aic", 5.0, 1.0, facts=quiet)) == R.WHY["aic"]
    assert R.why_differs(_cell("mine", 5.0, 1.0, facts=quiet)) == ""
    # a step of f_d: raw for the baselines (no NTD), the NTD's ramp for the others
    step = _facts(segment=1, t_start=1.0, f_d_step=10.0, t_peak=1.2)
    st = "f_d steps up 10.0 N at 1.00 s (overshoot = max(f − f_d))"
    assert R.why_differs(_cell("aic", 5.0, 1.0, facts=step)) == f"{st}; {R.WHY_STEP_RAW}"
    assert R.why_differs(_cell("pid_p_avic", 5.0, 1.0, facts=step)) == f"{st}; {R.WHY_STEP_NTD}"
    assert R.why_differs(_cell("mine", 5.0, 1.0, facts=step)) == f"{st}; {R.WHY_STEP_NTD}"
    assert R.why_differs(_cell("pid_p_anfis_avic", 5.0, 1.0, facts=step)) == (
        f"{st}; {R.WHY_STEP_NTD}; {R.WHY_ANFIS}"
    )
    # a step in the first segment is not the cell's event
    first = _facts(segment=0, f_d_step=10.0, t_first_contact=0.1, t_peak=0.12)
    assert R.why_differs(_cell("aic", 5.0, 1.0, facts=first)) == f"{said}; {R.WHY['aic']}"
    # a k_e switch: the paper's smaller numbers only when ours is larger
    sw = _facts(segment=1, t_start=1.5, k_e_step=-5000.0, t_peak=2.5, t_first_contact=0.1)
    text = R.why_differs(_cell("pid_p_avic", 5.0, 1.0, facts=sw))
    assert text.startswith("k_e jumps by -5000 N/m at 1.50 s")
    assert text.endswith(f"; {R.WHY_STIFFNESS}")
    assert not R.why_differs(_cell("pid_p_avic", 0.5, 1.0, facts=sw)).endswith(R.WHY_STIFFNESS)
    # no switch in the segment (k_e unknown or unchanged): the peak's sentence only
    late = _facts(segment=1, t_start=1.5, k_e_step=NAN, t_peak=2.5, t_first_contact=0.1)
    assert R.why_differs(_cell("pid_p_avic", 5.0, 1.0, facts=late)) == (
        "the peak comes at t = 2.50 s, 1.00 s after the switch: not an impact but the slower "
        "response after it"
    )
    flat = _facts(segment=1, t_start=1.5, k_e_step=0.0, t_peak=2.5, t_first_contact=0.1)
    assert not R.why_differs(_cell("pid_p_avic", 5.0, 1.0, facts=flat)).endswith(R.WHY_STIFFNESS)
