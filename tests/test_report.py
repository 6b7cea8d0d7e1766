"""Figures and tables that explain themselves: display names, the zoomed inset, the schedule
panel, the per-cell "why it differs", the definitions' sign convention, the HTML report."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from avic import metrics as M
from avic import plots as P
from avic import report as R
from avic.core.trace import Trace
from avic.reproduce import CellResult, paper_tables_markdown, why_differs


def _trace(f: np.ndarray, fd: np.ndarray | float = 20.0, k_e: np.ndarray | float = 1e4,
           t: np.ndarray | None = None, **arm: np.ndarray) -> Trace:  # fmt: skip
    t = np.arange(f.size) * 1e-3 if t is None else t
    fd_arr = np.broadcast_to(np.asarray(fd, dtype=float), f.shape).copy()
    z = np.zeros_like(f)
    return Trace(t=t, fd_raw=fd_arr, fd_smooth=fd_arr, f_meas=f, f_true=f, x=z, x_e=z, x_ref=z,
                 e_hat=z, k_e=np.broadcast_to(np.asarray(k_e, dtype=float), f.shape).copy(),
                 contact=f > 0.0, **arm)  # fmt: skip


def _step_response(t: np.ndarray, tau: float, level: float = 20.0) -> np.ndarray:
    return level * (1.0 - np.exp(-t / tau))


T = np.arange(2000) * 1e-3


def test_legends_use_the_paper_names() -> None:
    traces = {"pid_p_anfis_avic": _trace(_step_response(T, 0.05)),
              "aic": _trace(_step_response(T, 0.2))}  # fmt: skip
    fig = P.force_figure(traces, "t")
    ax = next(a for a in fig.axes if a.get_label() == P.FORCE)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "PID-P-ANFIS-AVIC" in labels
    assert "AIC" in labels
    assert not any("_" in lab for lab in labels if lab != "desired f_d")
    # one colour per controller, the same in another figure with other company
    colours = {ln.get_label(): ln.get_color() for ln in ax.get_lines()}
    fig2 = P.force_figure({"pid_p_anfis_avic": traces["pid_p_anfis_avic"]}, "u")
    ax2 = next(a for a in fig2.axes if a.get_label() == P.FORCE)
    colours2 = {ln.get_label(): ln.get_color() for ln in ax2.get_lines()}
    assert colours["PID-P-ANFIS-AVIC"] == colours2["PID-P-ANFIS-AVIC"] != colours["AIC"]
    assert ax.get_xlabel() == "t [s]"
    assert "[N]" in ax.get_ylabel()


def test_inset_when_curves_overlap_within_two_percent_and_not_otherwise() -> None:
    a = _step_response(T, 0.05)
    # 0.2 N apart on an axis of ~21 N: 1 % of the range -> on top of each other
    close = {"pid_p_avic": _trace(a), "pid_p_anfis_avic": _trace(a + 0.2)}
    assert P.figure_has_inset(P.force_figure(close, "close"))
    # 2 N apart: ~10 % of the range, told apart without help
    apart = {"pid_p_avic": _trace(a), "pid_p_anfis_avic": _trace(a + 2.0)}
    assert not P.figure_has_inset(P.force_figure(apart, "apart"))


def test_inset_zooms_on_the_overlapping_pair() -> None:
    a = _step_response(T, 0.05)
    traces = {"aic": _trace(_step_response(T, 0.3) * 1.3), "pid_p_avic": _trace(a),
              "pid_p_anfis_avic": _trace(a + 0.1)}  # fmt: skip
    fig = P.force_figure(traces, "x")
    inset = next(c for a in fig.axes for c in a.child_axes if c.get_label() == P.INSET)
    y0, y1 = inset.get_ylim()
    main = next(a for a in fig.axes if a.get_label() == P.FORCE)
    m0, m1 = main.get_ylim()
    assert (y1 - y0) < 0.25 * (m1 - m0)  # a real zoom
    assert y0 < 20.0 < y1  # around the target the pair approaches


def test_schedule_panel_where_the_stiffness_changes_only() -> None:
    f = _step_response(T, 0.05)
    k = np.where(T < 0.7, 1e4, 1.4e4)
    fig = P.force_figure({"aic": _trace(f, k_e=k)}, "k")
    panel = next(a for a in fig.axes if a.get_label() == P.SCHEDULE)
    assert "k_e" in panel.get_ylabel()
    assert "kN/m" in panel.get_ylabel()
    assert not any(
        a.get_label() == P.SCHEDULE for a in P.force_figure({"aic": _trace(f)}, "c").axes
    )
    fd = np.where(T < 0.8, 20.0, 35.0)
    fig = P.force_figure({"aic": _trace(f, fd=fd)}, "f")
    panel = next(a for a in fig.axes if a.get_label() == P.SCHEDULE)
    assert "f_d [N]" in panel.get_ylabel()


def test_arm_figure_has_tangential_force_when_traced_and_the_tool_path() -> None:
    f = _step_response(T, 0.05)
    n = T.size
    p_tool = np.column_stack([0.4 + 0.05 * T, np.zeros(n), np.zeros(n)])
    normal = np.tile([0.0, 0.0, 1.0], (n, 1))
    tr = _trace(f, p_tool=p_tool, p_ref=p_tool, n_est=normal, q=np.zeros((n, 7)))
    fig = P.force_figure({"aic": tr}, "arm")
    labels = {a.get_label() for a in fig.axes}
    assert P.PATH in labels
    assert P.TANGENTIAL not in labels
    fc = np.column_stack([3.0 * np.ones(n), 4.0 * np.ones(n), f])  # |f_t| = 5 N
    with_fc = _trace(f, p_tool=p_tool, n_est=normal, f_contact=fc)
    fig = P.force_figure({"aic": with_fc}, "arm")
    ax_t = next(a for a in fig.axes if a.get_label() == P.TANGENTIAL)
    assert ax_t.get_lines()[0].get_ydata() == pytest.approx(np.full(n, 5.0))


@pytest.mark.parametrize("arm", [False, True])
def test_kept_figure_draws_the_same_png_as_a_new_one(tmp_path: Path, arm: bool) -> None:
    """``force_png`` draws on a figure it keeps per layout, cleared between calls: after
    figures with an inset, a stiffness schedule, a tool raster and wider forces, each PNG is
    byte for byte what a new figure gives (a clear() that left a curve, a legend, an inset,
    the old limits or the raster's aspect behind would change the pixels)."""
    n = T.size
    kw: dict[str, np.ndarray] = {}
    raster: dict[str, np.ndarray] = {}
    if arm:
        line = np.column_stack([0.35 + 0.2 * T, 0.001 * np.sin(T), np.zeros(n)])
        kw = {"p_tool": line, "p_ref": line, "n_est": np.tile([0.0, 0.0, 1.0], (n, 1)),
              "f_contact": np.column_stack([3.0 * np.ones(n), np.zeros(n), np.ones(n)])}  # fmt: skip
        square = np.column_stack([0.4 + 0.05 * np.sin(9 * T), 0.05 * np.cos(7 * T), np.zeros(n)])
        raster = {**kw, "p_tool": square, "p_ref": square}
    k = np.where(T < 0.7, 1e4, 2e4)
    f = _step_response(T, 0.05)
    figures = [
        ({"aic": _trace(f, **kw), "avic": _trace(1.001 * f, **kw)}, "overlap: an inset"),
        ({"aic": _trace(50.0 * f, k_e=k, **raster)}, "wide forces, k_e steps, a raster"),
        ({"aic": _trace(f, **kw), "pid_p_avic": _trace(0.5 * f, **kw)}, "apart"),
        ({"aic": _trace(f, k_e=k, **kw)}, "k_e steps"),
    ]
    for traces, title in figures + figures[::-1]:
        png = tmp_path / "new.png"
        P.save_figure(P.force_figure(traces, title), png)
        assert P.force_png(traces, title) == png.read_bytes(), title


def _decoded(png: bytes) -> tuple[np.ndarray, object]:
    """(h, w, 4) RGBA pixels of PNG bytes, decoded by PIL (another PNG implementation than
    ``encode_png``; it checks every chunk's CRC), and the resolution PIL reads."""
    import io

    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        im.load()
        return np.asarray(im.convert("RGBA")), im.info.get("dpi")


@pytest.mark.parametrize("shape", [(1, 1), (3, 7), (64, 257)])
def test_encode_png_decodes_to_its_pixels(shape: tuple[int, int]) -> None:
    """Any RGBA image, translucent pixels and odd widths included, decodes to itself at its
    resolution (a wrong row filter byte, colour type, chunk length or CRC fails it)."""
    rgba = np.random.default_rng(7).integers(0, 256, size=(*shape, 4), dtype=np.uint8)
    rgba[0, 0, 3] = 0
    px, dpi = _decoded(P.encode_png(rgba, P.DPI))
    assert np.array_equal(px, rgba)
    assert dpi == pytest.approx((P.DPI, P.DPI), abs=0.01)  # pHYs: 4331 dots per metre
    with pytest.raises(ValueError, match="uint8"):
        P.encode_png(rgba[..., :3], P.DPI)


def test_figure_png_has_the_pixels_of_savefig() -> None:
    """``figure_png`` (Agg at ``DPI``, our encoder) draws exactly what matplotlib's own
    ``savefig`` at ``DPI`` writes through PIL, pixel for pixel: the arm figure with an
    inset and a stiffness schedule, and a pyplot figure made at matplotlib's default dpi."""
    import io

    import matplotlib

    n = T.size
    line = np.column_stack([0.35 + 0.2 * T, 0.001 * np.sin(T), np.zeros(n)])
    kw = {"p_tool": line, "p_ref": line, "n_est": np.tile([0.0, 0.0, 1.0], (n, 1)),
          "f_contact": np.column_stack([3.0 * np.ones(n), np.zeros(n), np.ones(n)])}  # fmt: skip
    f = _step_response(T, 0.05)
    k = np.where(T < 0.7, 1e4, 2e4)
    traces = {"aic": _trace(f, k_e=k, **kw), "avic": _trace(1.001 * f, k_e=k, **kw)}
    plain = P.plt.figure(figsize=(3, 2))  # dpi 100: figure_png draws it at DPI
    plain.add_subplot().plot([0, 1], [1, 0])
    for fig in (P.force_figure(traces, "arm, inset, k_e steps"), plain):
        with matplotlib.rc_context(P.FIGURE_RC):
            buf = io.BytesIO()
            fig.savefig(buf, dpi=P.DPI, format="png")
            ours = P.figure_png(fig)
        ref, _ = _decoded(buf.getvalue())
        px, _ = _decoded(ours)
        assert px.shape == ref.shape
        assert np.array_equal(px, ref)
        P.plt.close(fig)


def _arm_trace(f: np.ndarray, seed: int, k_e: np.ndarray | float = 1e4) -> Trace:
    """An arm trace with every field a run writes (joints, sensor, controller fields too)."""
    n = f.size
    rng = np.random.default_rng(seed)
    path = np.column_stack([0.35 + 0.2 * T, 1e-4 * rng.standard_normal(n), np.zeros(n)])
    tr = _trace(f, k_e=k_e, p_tool=path, p_ref=path, n_est=np.tile([0.0, 0.0, 1.0], (n, 1)),
                f_contact=np.column_stack([0.3 * f, 0.1 * f, f]), q=rng.standard_normal((n, 7)),
                f_sensor=rng.standard_normal((n, 3)), tau_sensor=rng.standard_normal((n, 3)),
                sensor_age=np.zeros(n))  # fmt: skip
    return Trace(**{**{fl: getattr(tr, fl) for fl in tr.__dataclass_fields__},
                    "controller": {"sigma": rng.random(n)}})  # fmt: skip


def test_overlay_reads_only_the_figures_columns_and_draws_the_same_png(tmp_path: Path) -> None:
    """``draw_overlay`` reads only :func:`figure_columns` of each trace file (17 of the arm's
    47): its PNG is byte for byte the figure of the traces read whole (a figure that used a
    column not read, NaN then, would differ), and the reader returns exactly the asked
    columns the file has, with the whole file's values."""
    from avic.batch.summary import OverlayPlot, draw_overlay, draw_overlay_png
    from avic.core.trace import read_trace_columns
    from avic.runner import write_trace

    f = _step_response(T, 0.05)
    k = np.where(T < 0.7, 1e4, 2e4)
    traces = {"aic": _arm_trace(f, 1, k), "avic": _arm_trace(1.001 * f, 2, k)}
    for ctl, tr in traces.items():
        (tmp_path / ctl).mkdir()
        write_trace(tmp_path / ctl / "trace.parquet", tr)
    plot = OverlayPlot("s", "arm", "s", (("aic", "aic"), ("avic", "avic")))
    png = draw_overlay(plot, tmp_path).read_bytes()
    whole = {c: P.trace_from_columns(read_trace_columns(tmp_path / c / "trace.parquet"))
             for c in traces}  # fmt: skip
    assert png == P.force_png(whole, plot.title())
    data = {c: (tmp_path / c / "trace.parquet").read_bytes() for c in traces}
    assert draw_overlay_png(plot, data) == png  # the Ray path: from the files' bytes
    full = read_trace_columns(tmp_path / "aic" / "trace.parquet")
    assert {"q0", "f_sensor_x", "tau_sensor_z", "sensor_age", "ctl_sigma", "e_hat"} <= set(full)
    part = read_trace_columns(tmp_path / "aic" / "trace.parquet", [*P.figure_columns(), "nope"])
    assert list(part) == list(P.figure_columns())  # in the asked order, "nope" skipped
    assert all(np.array_equal(part[c], full[c]) for c in part)
    assert np.isnan(P.trace_from_columns(part).f_meas).all()  # not read: NaN, not zeros


def _text_boxes(fig) -> list[tuple[object, object]]:  # (axes, bbox in display units)
    """Every visible, non-empty text of every top-level axes (title, labels, tick labels)."""
    renderer = fig.canvas.get_renderer()
    out = []
    for ax in fig.axes:
        texts = [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label]
        for axis in (ax.xaxis, ax.yaxis):  # the tick labels drawn: ticks inside the view
            lo, hi = sorted(axis.get_view_interval())
            eps = 1e-9 * max(1.0, abs(hi - lo))
            texts += [t.label1 for t in axis.get_major_ticks()
                      if lo - eps <= t.get_loc() <= hi + eps]  # fmt: skip
            texts += [t.label2 for t in axis.get_major_ticks()
                      if lo - eps <= t.get_loc() <= hi + eps]  # fmt: skip
        for t in texts:
            if t.get_visible() and t.get_text().strip():
                out.append((ax, t.get_window_extent(renderer)))
    return out


@pytest.mark.parametrize("arm", [False, True])
@pytest.mark.parametrize("schedule", ["none", "fd", "k+fd"])
def test_fixed_layout_clips_nothing_and_panels_do_not_overlap(arm: bool, schedule: str) -> None:
    """The figures have fixed margins (no layout engine): every label, title and tick label
    lies inside the figure and outside every other panel, for wide tick labels (forces up
    to 1000 N, stiffness 20 kN/m with f_d steps on a second axis)."""
    f = 1000.0 * _step_response(T, 0.05) / 20.0
    fd = np.where(T < 0.8, 200.0, 950.0) if schedule != "none" else 500.0
    k = np.where(T < 0.7, 1e4, 2e4) if schedule == "k+fd" else 1e4
    kw: dict[str, np.ndarray] = {}
    if arm:
        n = T.size
        kw = {"p_tool": np.column_stack([0.35 + 0.2 * T, 0.001 * np.sin(T), np.zeros(n)]),
              "n_est": np.tile([0.0, 0.0, 1.0], (n, 1)),
              "f_contact": np.column_stack([300.0 * np.ones(n), np.zeros(n), f])}  # fmt: skip
        kw["p_ref"] = kw["p_tool"]
    traces = {"aic": _trace(f, fd=fd, k_e=k, **kw),
              "pid_p_anfis_avic": _trace(0.98 * f, fd=fd, k_e=k, **kw)}  # fmt: skip
    fig = P.force_figure(traces, "stiffness change, sinusoidal f_d, Franka arm in MuJoCo "
                                 "(cf. Figure 10(b))")  # fmt: skip
    fig.canvas.draw()
    assert fig.get_layout_engine() is None  # the margins are fixed (a layout engine would
    # lay the figure out twice per savefig)
    page = fig.bbox
    boxes = _text_boxes(fig)
    assert len(boxes) > 10
    for ax, b in boxes:
        assert page.x0 - 0.5 <= b.x0, (ax.get_label(), b)  # half a pixel: rounding
        assert b.x1 <= page.x1 + 0.5, (ax.get_label(), b)
        assert page.y0 - 0.5 <= b.y0, (ax.get_label(), b)
        assert b.y1 <= page.y1 + 0.5, (ax.get_label(), b)
        for other in fig.axes:
            if other is ax or other.bbox.bounds == ax.bbox.bounds:  # itself or its twin
                continue
            assert not b.overlaps(other.bbox), (ax.get_label(), other.get_label(), b)
    for i, (ax, b) in enumerate(boxes):  # nor a text of another panel (its twin included)
        for other, c in boxes[i + 1 :]:
            assert other is ax or not b.overlaps(c), (ax.get_label(), other.get_label(), b, c)
    fig.clf()


def test_display_names() -> None:
    assert R.display_name("pid_p_anfis_avic") == "PID-P-ANFIS-AVIC"
    assert R.display_name("pid_p_avic") == "PID-P-AVIC"
    assert R.display_name("my_new_ctl") == "MY-NEW-CTL"
    assert R.display_name("r = 3000, h = 0.002") == "r = 3000, h = 0.002"


# ----------------------------------------------------------------------------------------
# tables


def _run_facts(fd: np.ndarray, f: np.ndarray, key: str, k_e: np.ndarray | None = None,
               breakpoints: tuple[float, ...] = (0.8, 1.6)) -> tuple[M.Metrics, R.RunFacts]:  # fmt: skip
    m = M.compute(T, fd, f, f > 0, breakpoints, k_e=k_e)
    return m, R.facts_from_row(m.as_dict(), key, "1d", prefix="", meas_prefix=None)


def test_why_for_a_force_step_cell_names_the_step_and_its_direction() -> None:
    # Eq. 36's second mutation steps f_d down 5 N; the force lags and dips 0.3 N below
    fd = np.where(T < 0.8, 20.0, np.where(T < 1.6, 25.0, 20.0))
    f = fd.copy()
    f[(T >= 0.8) & (T < 0.85)] = 26.0  # overshoot 1 N above after the step up
    f[(T >= 1.65) & (T < 1.7)] = 19.7  # 0.3 N below after the step down
    f[:20] = 0.0
    m, facts = _run_facts(fd, f, "seg2_overshoot")
    assert m.segments[2].overshoot == pytest.approx(0.3)
    cell = CellResult("Table 7", "force_change", "force change", "second mutation",
                      "sinusoidal", "pid_p_avic", 0.3, 0.02, 0.2, 0.1, facts=facts)  # fmt: skip
    why = why_differs(cell)
    assert "steps down 5.0 N at 1.60 s" in why
    assert "max(f_d − f)" in why
    assert "impact" not in why  # the complaint: a force step blamed on the impact
    up = why_differs(CellResult("Table 7", "force_change", "force change", "first mutation",
                                "constant", "aic", 1.0, 0.1, 0.2, 0.1,
                                facts=_run_facts(fd, f, "seg1_overshoot")[1]))  # fmt: skip
    assert "steps up 5.0 N at 0.80 s" in up
    assert "max(f − f_d)" in up


def test_why_is_per_cell_not_per_controller() -> None:
    # the same controller: an impact in one run, a stiffness jump in the other
    f = _step_response(T, 0.05)
    f[:30] = 0.0
    f[40:60] = 25.0  # an impact peak 10-30 ms after first contact
    _, impact = _run_facts(np.full_like(T, 20.0), f, "overshoot", breakpoints=())
    k = np.where(T < 0.7, 1e4, 1.4e4)
    g = _step_response(T, 0.05)
    g[(T >= 0.7) & (T < 0.72)] += 8.0
    _, jump = _run_facts(np.full_like(T, 20.0), g, "seg1_overshoot", k_e=k, breakpoints=(0.7,))
    a = why_differs(CellResult("Table 2", "plane", "plane", "", "constant", "pid_p_avic", 5.0, 0.3,
                               0.2, 0.1, facts=impact))  # fmt: skip
    b = why_differs(CellResult("Table 6", "stiffness_change", "stiffness change", "first mutation",
                               "constant", "pid_p_avic", 8.0, 4.0, 0.2, 0.1, facts=jump))  # fmt: skip
    assert "impact" in a
    assert "k_e" not in a
    assert "k_e jumps by +4000 N/m at 0.70 s" in b
    assert "impact" not in b
    # Δk_e p with p = 20 N / 10 kN/m = 2 mm: 8 N (the force just before the switch ~ 20 N)
    assert re.search(r"≈ 8\.0 N", b)


def test_definitions_match_the_codes_sign_convention() -> None:
    # a downward step: the code measures max(f_d − f) (an undershoot counts, a lag does not)
    fd = np.where(T < 1.0, 20.0, 15.0)
    f = fd.copy()
    f[(T > 1.05) & (T < 1.1)] = 14.0  # 1 N below the new value
    f[(T >= 1.0) & (T < 1.03)] = 16.0  # still above it, on the way down: not an overshoot
    m = M.compute(T, fd, f, np.ones_like(T, dtype=bool), (1.0,))
    assert m.segments[1].overshoot == pytest.approx(1.0)
    facts = R.facts_from_row(m.as_dict(), "seg1_overshoot", "1d", prefix="", meas_prefix=None)
    cell = CellResult("Table 7", "force_change", "force change", "second mutation", "sinusoidal",
                      "aic", 1.0, 0.2, 0.3, 0.1, facts=facts)  # fmt: skip
    text = "\n".join(paper_tables_markdown([cell]))
    defs = text[text.index("Definitions") :]
    assert "second mutation, sinusoidal f_d: f_d steps down 5.0 N, max(f_d − f)" in defs
    assert "max(f_e − f_d)" not in text  # the old, wrong wording for a downward step
    # and the band as the code has it
    assert f"{M.SETTLE_NOISE_K:g} σ_noise" in defs
    assert f"{M.SETTLE_BAND_MIN:g} N" in defs


def test_na_is_explained_and_suspect_runs_are_marked() -> None:
    cell = CellResult("Table 2", "plane", "plane", "", "constant", "aic", 7.9, 7.65, math.nan,
                      0.1, suspect="suspect (sensor saturated)")  # fmt: skip
    text = "\n".join(paper_tables_markdown([cell]))
    row = next(line for line in text.splitlines() if line.startswith("| plane | AIC"))
    assert "| n/a |" in row
    assert R.SUSPECT_MARK in row
    assert "sensor saturated" in row
    assert "n/a (settling):" in text
    assert "did not settle" in text
    assert row.count("**") == 2


def test_health_verdict_from_a_row() -> None:
    assert not R.is_suspect({"scenario": "x"})  # no verdict column: nothing to mark
    assert not R.is_suspect({"health": "ok"})
    assert R.is_suspect({"health": "suspect", "health_reason": "sensor saturated"})
    assert R.health_of({"health": "suspect", "health_reason": "r"}) == ("suspect", "r")


# ----------------------------------------------------------------------------------------
# HTML


def test_html_report_is_self_contained_and_has_every_table(tmp_path: Path) -> None:
    fig = P.force_figure({"aic": _trace(_step_response(T, 0.05))}, "Figure 6(a)")
    png = tmp_path / "plane.png"
    P.save_figure(fig, png)
    md = ("# Controller comparison\n\n## Table 2: plane\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n"
          "## Table 7: force change\n\n| c | d |\n|---|---|\n| 3 | 4 |\n\n"
          "see [plane](plots/plane.png) and <script>alert(1)</script>\n")  # fmt: skip
    page = R.html_report(R.strip_links(md), [png], title="t")
    assert page.count("<table>") == 2
    assert "Table 7: force change" in page
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:)""", page)  # no file either
    assert "data:image/png;base64," in page
    assert "<script>" not in page  # raw HTML in the Markdown is escaped
