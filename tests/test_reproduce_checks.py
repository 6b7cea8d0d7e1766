"""The verdicts and small texts of `avic reproduce` on hand-made rows (fast): the held-out
comparison of the σ ANFIS with fixed σ (its tolerance of 1 % or 5 mN, the pairing of the
cells, the count line), the Figure 12 trends, the joining of the per-cell "why" texts, and
the σ surface plot's data (recorded, not rendered). Every expected value is written out here.
"""

from __future__ import annotations

import math

import matplotlib as mpl
import matplotlib.colors as mcolors
import numpy as np
import pytest
from avic import reproduce as R
from avic.controllers import PIDPAVICConfig
from avic.reproduce import CellResult, Fig12Result, HeldOutRow


def _row(o_fixed: float, o_anfis: float, s_fixed: float, s_anfis: float) -> HeldOutRow:
    return HeldOutRow("Table 2", "plane", "constant", o_fixed, o_anfis, s_fixed, s_anfis, 1.0, 2.0)


@pytest.mark.parametrize(
    ("o_fixed", "o_anfis", "s_fixed", "s_anfis", "no_worse", "better"),
    [
        (1.0, 1.0, 0.2, 0.2, True, False),  # equal: no worse, not better
        (1.0, 1.009, 0.2, 0.2, True, False),  # +0.9 % of 1 N: inside the 1 % tolerance
        (1.0, 1.011, 0.2, 0.2, False, False),  # +1.1 %: worse
        (1.0, 0.991, 0.2, 0.2, True, False),  # -0.9 %: not better by more than 1 %
        (1.0, 0.989, 0.2, 0.2, True, True),  # -1.1 %: better
        (0.1, 0.1049, 0.2, 0.2, True, False),  # small: the 5 mN floor (1 % is 1 mN)
        (0.1, 0.1051, 0.2, 0.2, False, False),
        (0.1, 0.0949, 0.2, 0.2, True, True),
        (0.1, 0.0951, 0.2, 0.2, True, False),
        (1.0, 1.0, 0.2, 0.2049, True, False),  # ss error: the same rule, 5 mN floor
        (1.0, 1.0, 0.2, 0.2051, False, False),
        (1.0, 1.0, 0.2, 0.1949, True, True),
        (1.0, 1.0, 2.0, 2.019, True, False),  # ss error of 2 N: 1 % is 20 mN
        (1.0, 1.0, 2.0, 2.021, False, False),
        (1.0, 1.0, 2.0, 1.979, True, True),
        (1.0, 0.5, 0.2, 0.3, False, False),  # much better overshoot, worse ss: not better
        (1.0, 1.5, 0.2, 0.1, False, False),  # and the other way round
        (-1.0, -1.009, 0.2, 0.2, True, False),  # tolerance of |a|: 1 % of 1 N
        (-1.0, -0.989, 0.2, 0.2, False, False),
    ],
)
def test_held_out_no_worse_and_better(
    o_fixed: float, o_anfis: float, s_fixed: float, s_anfis: float, no_worse: bool, better: bool
) -> None:
    r = _row(o_fixed, o_anfis, s_fixed, s_anfis)
    assert r.no_worse() is no_worse
    assert r.better() is better


def _cell(ctl: str, ours: float, ss: float, *, case: str = "plane", row: str = "",
          kind: str = "constant", table: str = "Table 2", paper: float | None = 1.0) -> CellResult:  # fmt: skip
    return CellResult(table, case, case.title(), row, kind, ctl, ours, paper, 0.1, ss)


def test_held_out_rows_pair_the_same_cell_of_both_controllers() -> None:
    cells = [
        _cell("pid_p_avic", 1.0, 0.2),
        _cell("pid_p_anfis_avic", 0.9, 0.1, paper=0.8),
        _cell("pid_p_avic", 2.0, 0.3, kind="sinusoidal"),
        _cell("pid_p_anfis_avic", 2.5, 0.4, kind="sinusoidal", paper=None),
        _cell(
            "pid_p_avic", 3.0, 0.5, case="stiffness_change", row="k_e 1e4 -> 5e3", table="Table 7"
        ),
        _cell(
            "pid_p_anfis_avic",
            3.1,
            0.6,
            case="stiffness_change",
            row="k_e 1e4 -> 5e3",
            table="Table 7",
        ),
        _cell("pid_p_avic", 7.0, 0.7, case="sine_surface"),  # no ANFIS partner: left out
        _cell("pid_p_anfis_avic", 9.0, 0.9, case="plane", row="other"),  # no fixed partner
        _cell("aic", 5.0, 0.5),
    ]
    cells.insert(0, _cell("aic", 5.0, 0.5, case="sine_surface"))  # others come first too
    cells.insert(1, _cell("pid_p_avic", 7.5, 0.7, case="complex"))  # no partner, first
    rows = R.held_out_rows(cells)
    assert rows == [
        HeldOutRow("Table 2", "Plane", "constant", 1.0, 0.9, 0.2, 0.1, 1.0, 0.8),
        HeldOutRow("Table 2", "Plane", "sinusoidal", 2.0, 2.5, 0.3, 0.4, 1.0, None),
        HeldOutRow(
            "Table 7", "Stiffness_Change, k_e 1e4 -> 5e3", "constant", 3.0, 3.1, 0.5, 0.6, 1.0, 1.0
        ),
    ]


def test_held_out_tolerance_edges_are_inclusive_for_no_worse_strict_for_better() -> None:
    tol = lambda a: max(0.01 * abs(a), 0.005)  # noqa: E731 (the documented tolerance)
    for fixed in (2.0, 0.25):
        edge_up, edge_down = fixed + tol(fixed), fixed - tol(fixed)
        assert _row(fixed, edge_up, 0.2, 0.2).no_worse()  # at the tolerance: no worse
        assert _row(1.0, 1.0, fixed, edge_up).no_worse()
        assert not _row(fixed, edge_down, 0.2, 0.2).better()  # at the tolerance: not better
        assert not _row(1.0, 1.0, fixed, edge_down).better()


def test_held_out_markdown_counts_and_marks() -> None:
    rows = [
        _row(1.0, 0.9, 0.2, 0.1),  # better
        _row(1.0, 1.0, 0.2, 0.2),  # no worse
        _row(1.0, 1.2, 0.2, 0.2),  # worse
    ]
    md = R.held_out_markdown(rows, " (arm)")
    assert md[0] == (
        "## Held out: PID-P-ANFIS-AVIC against PID-P-AVIC with fixed σ = 0.01 (Tables 2–7) (arm)"
    )
    assert md[1] == ""
    assert md[2] == R.HELD_OUT_NOTE
    assert md[5] == "|---|---|---|---|---|---|---|---|---|---|"
    assert md[6] == (
        "| Table 2 | plane | constant | 1.000 | 0.900 | 1.00 / 2.00 | 0.200 | 0.100 | yes | yes |"
    )
    assert md[7].endswith("| 0.200 | 0.200 | yes | no |")
    assert md[8].endswith("| 1.200 | 1.00 / 2.00 | 0.200 | 0.200 | **no** | no |")
    # 2 of 3 no worse, 1 better; target: ceil(0.75 · 3) = 3 better
    assert md[10] == (
        "On 2 of 3 held-out cells the ANFIS is no worse than fixed σ on both overshoot and "
        "steady-state error (tolerance 1 % or 5 mN), better on 1 (target: all no worse, ≥ 3 "
        "better)."
    )
    # the worse cell's shortfall, by metric (the overshoot only: its ss error is equal)
    assert md[12].startswith("Short of the target by: Table 2 plane (constant): overshoot "
                             "1.000 → 1.200 N. The measured causes")  # fmt: skip
    assert "ss error" not in md[12].split(". ")[0]
    # on the arm the paper loop's measured cause is not claimed for the arm's cells
    arm = R.held_out_markdown(rows, " (arm)", level="arm")
    assert arm[:12] == md[:12]
    assert arm[12].startswith("Short of the target by: Table 2 plane (constant): overshoot "
                              "1.000 → 1.200 N. Their causes on the arm level are not "
                              "measured yet")  # fmt: skip
    assert "residual oscillation" not in arm[12]
    assert md[-1] == ""
    assert R.held_out_markdown(rows)[0] == (
        "## Held out: PID-P-ANFIS-AVIC against PID-P-AVIC with fixed σ = 0.01 (Tables 2–7)"
    )  # no suffix by default
    assert R.held_out_markdown([]) == []
    five = R.held_out_markdown([_row(1.0, 0.9, 0.2, 0.1)] * 5)
    assert "better on 5 (target: all no worse, ≥ 4 better)" in five[-2]  # ceil(3.75) = 4


def _fig12(kp_over: list[float], kp_settle: list[float], kd_over: list[float]) -> list[Fig12Result]:
    # given out of order: the trends sort by the gain's value
    rows = [Fig12Result("k_p", v, o, s, 0.0) for v, o, s in zip((4.5, 3.5, 4.0),
            (kp_over[2], kp_over[0], kp_over[1]), (kp_settle[2], kp_settle[0], kp_settle[1]),
            strict=True)]  # fmt: skip
    rows += [Fig12Result("k_d", v, o, 0.3, 0.0) for v, o in zip((0.6, 1.0, 0.8),
             (kd_over[0], kd_over[2], kd_over[1]), strict=True)]  # fmt: skip
    return rows


def test_fig12_trends_with_their_tolerances() -> None:
    t = R.fig12_trends(_fig12([0.3, 0.2, 0.1], [0.5, 0.4, 0.3], [0.1, 0.2, 0.3]))
    assert t == {
        "k_p overshoot falls": True,
        "k_p settling falls": True,
        "k_d overshoot rises": True,
    }
    # a rise of 4 mN in overshoot is within 5 mN; 6 mN is not
    assert R.fig12_trends(_fig12([0.3, 0.304, 0.1], [0.5, 0.4, 0.3], [0.1, 0.2, 0.3]))[
        "k_p overshoot falls"
    ]
    bad = R.fig12_trends(_fig12([0.3, 0.306, 0.1], [0.5, 0.4, 0.3], [0.1, 0.094, 0.3]))
    assert bad == {"k_p overshoot falls": False, "k_p settling falls": True,
                   "k_d overshoot rises": False}  # fmt: skip
    # settling: 10 ms of tolerance
    assert R.fig12_trends(_fig12([0.3, 0.2, 0.1], [0.5, 0.509, 0.3], [0.1, 0.2, 0.3]))[
        "k_p settling falls"
    ]
    assert not R.fig12_trends(_fig12([0.3, 0.2, 0.1], [0.5, 0.511, 0.3], [0.1, 0.2, 0.3]))[
        "k_p settling falls"
    ]
    # k_d: a fall of 4 mN is within tolerance, 6 mN is not
    assert R.fig12_trends(_fig12([0.3, 0.2, 0.1], [0.5, 0.4, 0.3], [0.1, 0.096, 0.3]))[
        "k_d overshoot rises"
    ]
    # at the tolerance exactly: still holds (the same sums as the code's a + tol)
    a = 0.3
    edge = R.fig12_trends(_fig12([a, a + 0.005, 0.1], [0.5, 0.5 + 0.01, 0.3],
                                 [0.2, 0.2 - 0.005, 0.3]))  # fmt: skip
    assert edge == {"k_p overshoot falls": True, "k_p settling falls": True,
                    "k_d overshoot rises": True}  # fmt: skip
    text = " ".join(R.fig12_trend_text(_fig12([0.3, 0.2, 0.1], [0.5, 0.4, 0.3], [0.1, 0.2, 0.3])))
    assert (
        "k_p → less overshoot holds, k_p → sooner settling holds, k_d → more overshoot holds."
        in text
    )
    text = " ".join(R.fig12_trend_text(_fig12([0.3, 0.2, 0.1], [0.5, 0.6, 0.3], [0.3, 0.2, 0.1])))
    assert "k_p → less overshoot holds, k_p → sooner settling does **not** hold" in text
    assert "k_d → more overshoot does **not** hold." in text


def test_why_texts_are_joined_once_when_the_cells_agree() -> None:
    assert R._join_whys({}) == ""
    assert R._join_whys({"constant": "", "sinusoidal": ""}) == ""
    a = "impact peak at 0.12 s of 3.4 N"
    b = "impact peak at 0.15 s of 2.9 N"  # the same shape, other numbers
    assert R._join_whys({"constant": a, "sinusoidal": a}) == a
    assert R._join_whys({"constant": a, "sinusoidal": b}) == a + " (the sinusoidal run alike)"
    assert R._join_whys({"constant": a}) == a
    other = "f_d steps up 10 N at 1.0 s"
    assert R._join_whys({"constant": a, "sinusoidal": other}) == (
        f"constant: {a}; sinusoidal: {other}"
    )
    c = "impact peak at 0.20 s of 1.0 N"
    assert R._join_whys({"constant": a, "sinusoidal": b, "ramp": c}) == (
        a + " (the sinusoidal, ramp run alike)"
    )
    # one cell without a text: each named
    assert R._join_whys({"constant": a, "sinusoidal": ""}) == f"constant: {a}"
    # the step sizes are part of the shape, the times are not
    assert R._shape("f_d steps up 10 N at 1.25 s") == "f_d steps up 10 N at # s"
    assert (
        R._shape("f_d steps down 5 N after 0.5 s, peak 3.2")
        == "f_d steps down 5 N after # s, peak #"
    )
    up10, up20 = "f_d steps up 10 N at 1.0 s", "f_d steps up 20 N at 1.0 s"
    assert R._join_whys({"constant": up10, "sinusoidal": up20}) == (
        f"constant: {up10}; sinusoidal: {up20}"
    )


def test_sigma_surface_plot_shows_the_model_and_both_bounds(monkeypatch, tmp_path) -> None:
    """The plotted data, recorded (no rendering): the unclipped model on an 81 × 81 grid
    over its input box, the Routh bound of Table 1's gains at k_e = 1e4 N/m and σ_max, in
    the colours the title names, translucent."""
    from avic import plots
    from avic.controllers import anfis_rate
    from avic.controllers.anfis_rate import load_model
    from mpl_toolkits.mplot3d import Axes3D

    shipped = load_model("builtin")
    # the shipped model stays inside its bounds on its box (bounded consequents): scaled up,
    # its unclipped surface rises above σ_max, so the plot must not clip
    model = shipped.with_consequents(shipped.consequents * 3.0)
    asked: list[str] = []
    monkeypatch.setattr(anfis_rate, "load_model", lambda name: asked.append(name) or model)
    calls: list[tuple[tuple, dict]] = []

    def record(self, *a, **kw):  # what matplotlib would check, without drawing
        if "cmap" in kw:
            mpl.colormaps[kw["cmap"]]
        calls.append((a, kw))

    monkeypatch.setattr(Axes3D, "plot_surface", record)
    saved = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: saved.append((fig, path)))
    out = R.plot_sigma_surface(tmp_path / "s.png")
    assert out == tmp_path / "s.png"
    assert [p for _, p in saved] == [out]
    assert asked == ["builtin"]  # the shipped model

    (f0, f1), (r0, r1) = (-2.0, 2.0), (-100.0, 100.0)  # the shipped model's box
    assert model.input_ranges == ((f0, f1), (r0, r1))
    F, Rr = np.meshgrid(np.linspace(f0, f1, 81), np.linspace(r0, r1, 81))
    S = model.predict(np.column_stack([F.ravel(), Rr.ravel()]), clip=False).reshape(81, 81)
    routh = PIDPAVICConfig().bounds(1e4).hi
    assert model.output_bounds is not None
    assert len(calls) == 3
    (F1, R1, S1), kw = calls[0]
    np.testing.assert_array_equal(F1, F)
    np.testing.assert_array_equal(R1, Rr)
    np.testing.assert_allclose(S1, S, rtol=1e-12)  # the same model on the same points
    assert S1.max() > model.output_bounds[1]  # unclipped: the box corners exceed σ_max
    assert kw.get("cmap") is not None  # coloured by σ
    for (args, kw), level, colour in ((calls[1], routh, "red"),
                                      (calls[2], model.output_bounds[1], "orange")):  # fmt: skip
        np.testing.assert_array_equal(args[0], F)
        np.testing.assert_array_equal(args[1], Rr)
        assert args[2].shape == (81, 81)
        np.testing.assert_array_equal(args[2], np.full((81, 81), level))
        assert mcolors.same_color(kw["color"], colour)
        assert 0.0 < kw["alpha"] < 0.5  # see-through: the σ surface stays visible
    fig = saved[0][0]
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == (
        "Δf [N]",
        "Δr [N/s]",
        "σ (unclipped)",
    )
    title = ax.get_title()
    assert f"max {S.max():.3f}" in title
    assert f"Routh bound {routh:.3f} (Table 1)" in title
    assert "orange: σ_max, red: Routh bound" in title
    assert math.isfinite(routh)


def test_fig12_gap0_text_says_whether_the_k_d_trend_holds_from_contact() -> None:
    def rows(over: list[float]) -> list[Fig12Result]:
        return [Fig12Result(R.FIG12_GAP0, v, o, 0.2, 0.0)
                for v, o in zip((1.0, 0.6, 0.8), (over[2], over[0], over[1]), strict=True)]  # fmt: skip

    text = " ".join(R._fig12_gap0_text(rows([0.05, 0.06, 0.07])))
    assert "k_d → more overshoot holds: 0.050 / 0.060 / 0.070 N for k_d = 0.6 / 0.8 / 1" in text
    assert "does **not** hold" in " ".join(R._fig12_gap0_text(rows([0.07, 0.06, 0.05])))
    assert R._fig12_gap0_text(_fig12([0.3, 0.2, 0.1], [0.5, 0.4, 0.3], [0.1, 0.2, 0.3])) == []


def test_compare_summary_passes_each_level_to_the_paper_tables(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the arm's held-out verdict must not claim the paper loop's measured causes: the
    # summary tells paper_tables_markdown which level its cells ran on
    from avic.batch import summary as S

    seen: list[tuple[str, str]] = []

    def tables(cells, controllers, *, heading_suffix="", notes=None, level="1d"):  # type: ignore[no-untyped-def]
        seen.append((heading_suffix, level))
        return []

    monkeypatch.setattr(S, "paper_cells", lambda rows, level: ([], {}))
    monkeypatch.setattr(R, "paper_tables_markdown", tables)
    rows = [{"scenario": "plane-constant", "level": lvl, "controller": "pid_p_avic",
             "status": "ok"} for lvl in ("1d", "arm")]  # fmt: skip
    S.summary_markdown(rows)
    assert seen == [(" (1d)", "1d"), (" (arm)", "arm")]
