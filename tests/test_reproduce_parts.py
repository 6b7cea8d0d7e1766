"""The parts of `avic reproduce` on short runs and hand-made cells (fast).

tests/test_reproduce.py checks the whole report; here each piece is checked on its own:
the closed form, the table layout, the "why it differs" rule, and the runners on short
copies of the paper's cases whose overshoot is computed here from the trace.
"""

from __future__ import annotations

import math
import re
import time

import numpy as np
import pytest
from avic import paper
from avic import reproduce as R
from avic.controllers import AICConfig, NTDConfig, PIDPANFISAVICConfig, PIDPAVICConfig
from avic.reproduce import CellResult, Fig2Result, Fig12Result

PAPER_CONTROLLERS = ("aic", "avic", "pid_p_avic", "pid_p_anfis_avic")  # written here


def _cell(ctl: str, ours: float, paper_v: float | None, *, table="Table 2", case="plane",
          row="", kind="constant", label="plane") -> CellResult:  # fmt: skip
    return CellResult(table, case, label, row, kind, ctl, ours, paper_v, 0.25, 0.0123)


def test_second_order_overshoot_closed_form() -> None:
    # ζ = b / (2 √(m k_e)); overshoot = step · exp(−π ζ / √(1 − ζ²))
    z = 50.0 / (2.0 * math.sqrt(3000.0))
    assert R.second_order_overshoot(1.0, 50.0, 3000.0, 10.0) == pytest.approx(
        10.0 * math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-14
    )
    assert R.second_order_overshoot(2.0, 0.0, 100.0, 4.0) == pytest.approx(4.0)  # undamped
    z = 10.0 / (2.0 * math.sqrt(2.0 * 800.0))
    assert R.second_order_overshoot(2.0, 10.0, 800.0, 1.0) == pytest.approx(
        math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-14
    )


def test_controller_config_follows_the_paper_ntd_rule() -> None:
    assert R.available_controllers() == list(PAPER_CONTROLLERS)
    aic = R.controller_config("aic", 1e-4)
    assert isinstance(aic, AICConfig)
    assert aic.dt == 1e-4
    assert not aic.ntd.enabled  # the baselines run without the NTD
    assert not R.controller_config("avic", 5e-5).ntd.enabled
    pid = R.controller_config("pid_p_avic", 5e-5)
    assert isinstance(pid, PIDPAVICConfig)
    assert pid.ntd.enabled
    assert isinstance(R.controller_config("pid_p_anfis_avic", 5e-5), PIDPANFISAVICConfig)
    forced = R.controller_config("aic", 5e-5, ntd=NTDConfig(enabled=True), sigma=0.02)
    assert forced.ntd.enabled  # an explicit NTD wins
    assert forced.sigma == 0.02


def test_fmt_number() -> None:
    assert R.fmt_number(None) == "—"
    assert R.fmt_number(math.nan) == "n/a"
    assert R.fmt_number(1.23456) == "1.23"
    assert R.fmt_number(1.23456, 3) == "1.235"
    assert R.fmt_number(2) == "2.00"


def test_why_it_differs_only_beyond_20_percent() -> None:
    assert R.why_differs(_cell("aic", 1.0, None)) == ""  # no paper number
    assert R.why_differs(_cell("aic", 1.19, 1.0)) == ""  # within 20 %
    assert R.why_differs(_cell("aic", 0.81, 1.0)) == ""
    assert R.why_differs(_cell("aic", 1.21, 1.0)) == R.WHY["aic"]
    assert R.why_differs(_cell("avic", 0.5, 1.0)) == R.WHY["avic"]
    assert R.why_differs(_cell("pid_p_avic", 0.035, 0.02)) == ""  # below 0.02 N apart
    assert R.why_differs(_cell("pid_p_avic", 0.045, 0.02)) == R.WHY["pid_p_avic"]
    assert R.why_differs(_cell("other", 5.0, 1.0)) == ""
    # without the run's facts the controller's own text; per-cell texts: tests/test_report.py
    assert R.why_differs(_cell("aic", 5.0, 1.0, case="stiffness_change")) == R.WHY["aic"]


def test_tables_markdown_layout() -> None:
    cells = [
        _cell("pid_p_avic", 0.5, 0.32),
        _cell("pid_p_avic", 0.25, 0.30, kind="sinusoidal"),
        _cell("aic", 7.0, 7.65),
        _cell("aic", math.nan, 7.24, kind="sinusoidal"),
        _cell("mine", 1.0, None, table="Table 10", case="x", label="X", row="first"),
    ]
    md = R.paper_tables_markdown(cells, heading_suffix=" (arm)")
    assert md[0] == "## Table 2: plane — maximum overshoot [N] (arm)"
    assert md[1] == ""
    assert md[2].startswith("| case | controller | constant f_d: ours | paper |")
    assert md[3] == "|---|---|---|---|---|---|---|---|---|"
    # the paper's column order (aic before pid_p_avic), whatever the cells' order
    assert md[4] == "| plane | AIC | **7.00** | 7.65 | **n/a** | 7.24 | 0.25 | 0.012 |  |"
    why = R.WHY["pid_p_avic"]
    assert (
        md[5]
        == f"| plane | PID-P-AVIC | **0.50** | 0.32 | **0.25** | 0.30 | 0.25 | 0.012 | constant: {why} |"
    )
    assert md[6] == ""
    # tables by number (2 < 10), each followed by its definitions block
    t10 = md.index("## Table 10: X — maximum overshoot [N] (arm)")
    assert t10 > md.index("Definitions (avic/metrics.py):") > 6
    assert md[t10 + 4] == "| first | MINE | **1.00** | — | — | — | 0.25 | — |  |"
    notes = {
        ("plane", "constant", "aic"): "failed",
        ("plane", "sinusoidal", "pid_p_avic"): "3 runs",
    }
    md = R.paper_tables_markdown(cells[:4], ["pid_p_avic", "aic"], notes=notes)
    assert md[4].startswith("| plane | PID-P-AVIC | **0.50** | 0.32 | **0.25** (3 runs) | 0.30 |")
    assert md[5].startswith("| plane | AIC | failed | 7.65 |")


def test_report_markdown_has_every_part() -> None:
    fig2 = [Fig2Result("both", "impedance only", 2.01, 1.0, 2.01, 2.0, 1.996)]
    cells = [_cell("pid_p_avic", 0.5, 0.32), _cell("aic", 7.0, 7.65)]
    fig12 = [Fig12Result("k_p", 3.5, 0.123, 0.4, 0.0011)]
    order = [(0.01, 7.9, 6.0), (0.0, 2.0, 3.0)]
    md = R.report_markdown(fig2, cells, 12.34, fig12, order)
    lines = md.splitlines()
    assert lines[0] == "# Reproduction of the seed paper on the 1-D contact model"
    assert "Wall time of the whole run: 12.3 s." in md
    assert "| impedance only | **2.010** | 1.000 | 2.010 | 2.00 | 1.996 |" in lines
    assert "| k_p | 3.5 | 0.123 | 0.40 | 0.001 |" in lines
    assert "| 10 | 7.90 | 6.00 | 0.76 |" in lines
    assert "| 0 | 2.00 | 3.00 | 1.50 |" in lines
    # the sections' layout (the report is the product): heading, blank, header, rule
    i = lines.index("## Figure 12: sensitivity of PID-P-ANFIS-AVIC (plane, constant 20 N)")
    assert lines[i + 1 : i + 6] == [
        "",
        "| gain | value | overshoot [N] | settling [s] | ss error [N] |",
        "|---|---|---|---|---|",
        "| k_p | 3.5 | 0.123 | 0.40 | 0.001 |",
        "",
    ]
    assert lines[i + 6].startswith("The paper (no numbers): a larger k_p")
    assert lines[i + 7] == ""
    j = lines.index("## Why our AIC and AVIC come out in the other order (plane, constant 20 N)")
    assert lines[j + 1] == ""
    # Table 2 of the paper: AIC 7.65 N, AVIC 11.24 N (constant f_d)
    assert lines[j + 2] == (
        "The paper: AIC 7.65 N < AVIC 11.24 N (ratio 1.47). The impact overshoot of both is "
        "set by the speed at first contact, and that depends on the approach, which the paper "
        "does not give:"
    )
    assert lines[j + 3 : j + 6] == [
        "",
        "| initial gap [mm] | AIC [N] | AVIC [N] | AVIC / AIC |",
        "|---|---|---|---|",
    ]
    p = paper.PAPER_OVERSHOOT[("plane", "")]
    assert f"AIC {p['aic'][0]:.2f} N < AVIC {p['avic'][0]:.2f} N" in md
    assert "the paper's order comes back (ratio 1.50)" in md  # from the gap-0 row
    assert f"stay {p['aic'][0] / 2.0:.1f}× (AIC) and {p['avic'][0] / 3.0:.1f}× (AVIC)" in md
    assert md.index("| plane | AIC |") < md.index("| plane | PID-P-AVIC |")
    assert "Not yet available (no column): avic, pid_p_anfis_avic." in md
    assert md.endswith("\n")
    # the paper's order at the smallest gap, whichever row has the smallest AIC overshoot
    md = R.report_markdown(fig2, cells, 1.0, None, [(0.01, 1.0, 6.0), (0.0, 2.0, 3.0)])
    assert "the paper's order comes back (ratio 1.50)" in md
    bare = R.report_markdown(fig2, cells, 1.0)
    assert "## Figure 12" not in bare
    assert "other order" not in bare


def _overshoot(tr) -> float:
    """max(f − f_d) after first contact, from the trace (one segment)."""
    e = (tr.f_true - tr.fd_raw)[np.argmax(tr.contact) :]
    return max(0.0, float(e.max()))


@pytest.fixture
def short_cases(monkeypatch: pytest.MonkeyPatch):
    """Tables 2 and 7 cut to 0.3 s (one constant, one sinusoidal, one with a switch)."""
    full = paper.table_cases()
    keep = [c for c in full if c.name == "plane"]
    short = [
        dataclasses_replace(c, config=c.config.replace(duration=0.3))
        for c in keep
    ]  # fmt: skip
    monkeypatch.setattr(paper, "table_cases", lambda: short)
    return short


def dataclasses_replace(obj, **kw):
    import dataclasses

    return dataclasses.replace(obj, **kw)


def test_run_tables_reports_our_overshoot_beside_the_papers(short_cases) -> None:
    cells, traces = R.run_tables(["aic", "pid_p_avic"])
    assert len(cells) == sum(len(c.cells) for c in short_cases) * 2
    for c in cells:
        tr = traces[(c.case, c.force_kind, c.controller)]
        assert c.ours == pytest.approx(_overshoot(tr), abs=1e-9)  # ours is the run's
        assert c.paper == paper.PAPER_OVERSHOOT[("plane", "")][c.controller][
            0 if c.force_kind == "constant" else 1]  # fmt: skip
        assert c.ours != c.paper
        assert c.table == "Table 2"
        assert c.ss_error >= 0.0
    aic = next(c for c in cells if c.controller == "aic" and c.force_kind == "constant")
    pid = next(c for c in cells if c.controller == "pid_p_avic" and c.force_kind == "constant")
    assert aic.ours > pid.ours  # the paper's ordering holds from the first impact on


def test_run_fig2_matches_the_closed_form(monkeypatch: pytest.MonkeyPatch) -> None:
    settings = paper.fig2_settings()
    monkeypatch.setattr(paper, "fig2_settings", lambda: [settings[0], settings[1]])
    res, traces = R.run_fig2()
    assert [r.label for r in res] == [settings[0][1], settings[1][1]]
    imp = res[0]
    assert imp.closed_form == pytest.approx(R.second_order_overshoot(1, 50, 3000, 10), rel=1e-12)
    assert imp.overshoot_step1 == pytest.approx(imp.closed_form, abs=0.05)
    assert imp.overshoot == max(imp.overshoot_step1, imp.overshoot_step2)
    assert imp.paper == 2.0
    assert res[1].closed_form is None  # with the NTD there is no closed form
    assert res[1].overshoot < imp.overshoot
    tr = traces[imp.label]
    half = tr.t < 0.5
    assert imp.overshoot_step1 == pytest.approx(
        float((tr.f_true - tr.fd_raw)[half].max()), abs=1e-9
    )


def test_run_fig12_and_order_study_on_short_runs(short_cases) -> None:
    rows, traces = R.run_fig12()
    assert [(r.gain, r.value) for r in rows] == [
        ("k_p", 3.5), ("k_p", 4.0), ("k_p", 4.5), ("k_d", 0.6), ("k_d", 0.8), ("k_d", 1.0),
        (R.FIG12_GAP0, 0.6), (R.FIG12_GAP0, 0.8), (R.FIG12_GAP0, 1.0)]  # fmt: skip
    swept = rows[:6]  # the gap-0 rows are the cause check, not curves of the figure
    assert sorted(traces) == sorted(f"{g} = {v:g}" for g, v in ((r.gain, r.value) for r in swept))
    for r in swept:
        assert r.overshoot == pytest.approx(_overshoot(traces[f"{r.gain} = {r.value:g}"]), abs=1e-9)
    order = R.run_order_study()
    assert [g for g, _, _ in order] == [0.01, 0.005, 0.002, 0.0]
    for _, aic, avic in order:
        assert aic > 0.0
        assert avic > 0.0
    # starting at the surface the paper's order (AIC < AVIC) comes back (reproduce report)
    assert order[-1][1] < order[-1][2]


def test_write_report_runs_what_the_controllers_need(short_cases, tmp_path, monkeypatch) -> None:
    settings = paper.fig2_settings()
    monkeypatch.setattr(paper, "fig2_settings", lambda: [settings[0]])
    path = R.write_report(tmp_path / "a", ["pid_p_avic"], plots=False)
    assert path == tmp_path / "a" / "report.md"
    md = path.read_text()
    assert "| plane | PID-P-AVIC | **" in md
    assert "## Figure 12" not in md  # no ANFIS column: no sensitivity study
    assert "other order" not in md  # no baselines: no order study
    assert "Not yet available (no column): aic, avic, pid_p_anfis_avic." in md
    # no plots asked for: the report and its HTML page only, with no figure inlined
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["report.html", "report.md"]
    assert "data:image/png" not in (tmp_path / "a" / "report.html").read_text(encoding="utf-8")
    from avic import plots

    calls: list[tuple[str, object]] = []
    # the σ surface's data: tests/test_reproduce_checks.py (rendering it takes seconds)
    monkeypatch.setattr(R, "plot_sigma_surface", lambda path: calls.append(("sigma", path.name)))
    out_b = tmp_path / "b" / "nested"  # folders made as needed
    monkeypatch.setattr(plots, "plot_fig2",
                        lambda tr, out: calls.append(("fig2", sorted(tr), out)))  # fmt: skip
    monkeypatch.setattr(plots, "plot_tables",
                        lambda tr, out: calls.append(("tables", len(tr), out)))  # fmt: skip
    monkeypatch.setattr(plots, "plot_force_overlay",
                        lambda group, title, path: calls.append((path, sorted(group), title)))  # fmt: skip
    t0 = time.perf_counter()
    md = R.write_report(out_b, ["aic", "avic", "pid_p_anfis_avic"]).read_text()
    took = time.perf_counter() - t0
    assert "## Figure 12" in md
    assert "## Why our AIC and AVIC come out in the other order" in md
    assert calls == [
        ("sigma", "sigma_surface.png"),  # the ANFIS column is there
        ("fig2", [settings[0][1]], out_b),
        ("tables", 2 * 3, out_b),  # two plane cases × three controllers
        (out_b / "fig12_k_p.png", ["k_p = 3.5", "k_p = 4", "k_p = 4.5"],
         "Figure 12(a): PID-P-ANFIS-AVIC, varying k_p"),
        (out_b / "fig12_k_d.png", ["k_d = 0.6", "k_d = 0.8", "k_d = 1"],
         "Figure 12(b): PID-P-ANFIS-AVIC, varying k_d"),
    ]  # fmt: skip
    wall = float(re.search(r"Wall time of the whole run: ([0-9.]+) s\.", md).group(1))
    assert 0.0 < wall <= took + 0.05  # the report's own run time, not a clock reading
    # again into the same folder (it exists now), exactly the two baselines: the order study
    calls.clear()
    md = R.write_report(out_b, ["aic", "avic"], plots=False).read_text()
    assert "## Why our AIC and AVIC come out in the other order" in md
    assert "## Figure 12" not in md
    assert calls == []
