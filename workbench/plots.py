"""PNG figures in the style of the paper's (matplotlib, Agg backend, atomic writes).

Every figure names the controllers by their paper names (PID-P-ANFIS-AVIC), gives units on
its axes, colours each controller the same in every figure (``avic.report.COLOURS``), adds a
zoomed inset where curves lie within 2 % of the axis range of each other, a panel with the
stiffness / desired-force schedule under the force where it changes, and on the arm the
tangential force and the tool path beside the normal force. The ``*_figure`` functions
return the matplotlib Figure (for tests and notebooks); the ``plot_*`` ones write PNGs.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from avic.core.io import write_bytes
from avic.core.trace import CORE_COLUMNS, Trace
from avic.report import DESIRED_COLOUR, colour_of, display_name
from matplotlib.axes import Axes
from matplotlib.figure import Figure

FIGURE_OF = {"plane": 6, "slope": 7, "sinusoid": 8, "complex": 9, "stiffness_change": 10,
             "force_change": 11}  # fmt: skip
OVERLAP_FRACTION = 0.02  # curves within 2 % of the axis range of each other get an inset
OVERLAP_QUANTILE = 90  # ... for 90 % of the samples after both touched the surface
DPI = 110

# labels of the axes, found by tests and by anyone editing a figure
FORCE, SCHEDULE, TANGENTIAL, PATH, INSET = "force", "schedule", "tangential", "path", "inset"


PNG_LEVEL = 3
"""zlib level of the PNGs (:func:`encode_png`): 3 instead of PIL's 6 (matplotlib's
``savefig``) took 10 % off a figure's cost when PIL still encoded them, for files 2.5 %
larger."""


def encode_png(rgba: np.ndarray, dpi: float, level: int = PNG_LEVEL) -> bytes:
    """A PNG file of an (h, w, 4) uint8 RGBA image (8 bits a channel, as Agg renders it):
    every row with filter type 0 ("None"), the pixels deflated by zlib at ``level``, the
    resolution ``dpi`` [dots per inch] in a pHYs chunk, matplotlib's Software text.

    Why not PIL, which matplotlib's ``savefig`` uses: PIL tries all five PNG row filters on
    every row and keeps the best (libpng's heuristic), which on a figure's large flat areas
    buys little (the 12 arm paper PNGs are 6 % larger without them) and cost two thirds of
    the encoding (an arm figure 19 ms -> 7 ms); PIL has no option to skip them. The format
    is the PNG specification's (ISO/IEC 15948: signature, IHDR, pHYs, tEXt, IDAT, IEND,
    each chunk with its length and CRC-32); tests decode the files with PIL."""
    import struct
    import zlib

    if rgba.ndim != 3 or rgba.shape[2] != 4 or rgba.dtype != np.uint8:
        raise ValueError(
            f"encode_png wants an (h, w, 4) uint8 image, got {rgba.shape} {rgba.dtype}"
        )
    h, w, _ = rgba.shape
    rows = np.zeros((h, 1 + 4 * w), dtype=np.uint8)  # each row: its filter type (0), its pixels
    rows[:, 1:] = rgba.reshape(h, 4 * w)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    per_metre = round(dpi / 0.0254)
    software = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/"
    return b"".join((
        b"\x89PNG\r\n\x1a\n",
        chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)),  # 8 bits, RGBA
        chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),  # 1: per metre
        chunk(b"tEXt", b"Software\0" + software.encode("latin-1")),
        chunk(b"IDAT", zlib.compress(rows.data, level)),
        chunk(b"IEND", b""),
    ))  # fmt: skip


def figure_png(fig: Figure) -> bytes:
    """``fig`` drawn by Agg at ``DPI`` as PNG bytes (:func:`encode_png`); what ``savefig``
    at that resolution draws, without PIL's encoding. Sets the figure's dpi to ``DPI``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if fig.dpi != DPI:
        fig.set_dpi(DPI)
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return encode_png(np.asarray(canvas.buffer_rgba()), DPI)


FIGURE_RC: dict[Any, Any] = {"axes.titley": 1.0, "text.hinting": "no_hinting"}
"""rcParams of the force figures, while they are built and saved. The titles sit at a fixed
height (``axes.titley`` = 1, their ``pad`` above the axes): no panel has anything above
it, which is where matplotlib's automatic placement would move a title, and that placement
measured every panel's decorations at each draw, 15 % of the figure's cost. The glyphs are
rendered without FreeType's hinting (``text.hinting``; matplotlib's default is its
auto-hinter, which fits each glyph's outline to the pixel grid): 6-9 % of a figure (the 12
arm figures 3.00 -> 2.74 s and 2.70 -> 2.54 s), for text that reads the same at this
resolution (docs/batch.md)."""


def save_figure(fig: Figure, path: Path) -> None:
    """Write ``fig`` as a PNG (:func:`figure_png`, ``FIGURE_RC``) atomically and close it."""
    with matplotlib.rc_context(FIGURE_RC):
        data = figure_png(fig)
    write_bytes(path, data)
    plt.close(fig)


def paper_figure_title(case: str, force_kind: str, level: str) -> str:
    """``Figure 6(a): plane, constant f_d (1-D model)``; on the arm "cf." the paper's."""
    n = FIGURE_OF.get(case)
    sub = "a" if force_kind == "constant" else "b"
    what = f"{case.replace('_', ' ')}, {'constant' if sub == 'a' else 'sinusoidal'} f_d"
    if n is None:
        return f"{what} ({level})"
    if level == "1d":
        return f"Figure {n}({sub}): {what} (1-D model)"
    return f"{what}, Franka arm in MuJoCo (cf. Figure {n}({sub}))"


def figure_columns(use: str = "f_true") -> tuple[str, ...]:
    """The trace columns a force figure (:func:`force_figure`, :func:`force_png`) of the
    force ``use`` reads: time, the raw desired force, that force, the stiffness (the
    schedule panel), contact, and on the arm the tool path, its target, the normal estimate
    and the contact force vector (the tangential panel). What :func:`avic.batch.summary.
    draw_overlay` reads of a trace file (17 of an arm trace's 47 columns)."""
    vectors = ("p_tool", "p_ref", "n_est", "f_contact")
    return ("t", "fd_raw", use, "k_e", "contact", *(f"{v}_{a}" for v in vectors for a in "xyz"))


def trace_from_columns(cols: Mapping[str, np.ndarray]) -> Trace:
    """A Trace (what the figures use) from a trace file's columns (``runner.read_trace_columns``):
    the core columns, and each vector field of the trace whose ``_x/_y/_z`` columns exist.
    A core column that was not read (``read_trace_columns(..., figure_columns())``) is NaN."""
    n = len(cols["t"])
    kw: dict[str, Any] = {k: cols[k] if k in cols else np.full(n, np.nan) for k in CORE_COLUMNS}
    names = {f.name for f in dataclasses.fields(Trace)}
    for name in names - set(CORE_COLUMNS):
        if f"{name}_x" in cols:
            kw[name] = np.column_stack([cols[f"{name}_{ax}"] for ax in "xyz"])
    kw["controller"] = {k[4:]: v for k, v in cols.items() if k.startswith("ctl_")}
    return Trace(**kw)


# ----------------------------------------------------------------------------------------
# pieces


def _switch_indices(tr: Trace) -> tuple[list[int], list[int]]:
    """Samples where k_e changes and where f_d steps (a change ten times the typical one
    between samples), found in the data: a trace read back from its file has no
    breakpoints."""
    k = np.asarray(tr.k_e, dtype=float)
    k_idx = [int(i) + 1 for i in np.flatnonzero(np.diff(k) != 0.0)] if k.size > 1 else []
    fd = np.asarray(tr.fd_raw, dtype=float)
    fd_idx: list[int] = []
    if fd.size > 2:
        d = np.abs(np.diff(fd))
        fd_idx = [int(i) + 1 for i in np.flatnonzero(d > 10.0 * float(np.median(d)) + 1e-9)]
        fd_idx = [i for i in fd_idx if i > 1]  # the step at t = 0 is the start, not a switch
    return k_idx, fd_idx


def _schedule_changes(tr: Trace) -> tuple[bool, bool, list[float]]:
    """(k_e changes, f_d steps, the switching times [s]) of this run."""
    k_idx, fd_idx = _switch_indices(tr)
    t = np.asarray(tr.t)
    times = sorted({*tr.breakpoints, *(float(t[i]) for i in k_idx + fd_idx)})
    return bool(k_idx), bool(fd_idx), times


def _first_contact_index(tr: Trace) -> int:
    c = np.asarray(tr.contact, dtype=bool)
    return int(np.argmax(c)) if c.any() else len(c)


def overlapping_groups(curves: Mapping[str, tuple[np.ndarray, np.ndarray, int]],
                       axis_range: float) -> list[list[str]]:  # fmt: skip
    """Groups of curves that lie on top of each other, tightest first: for every pair,
    |a − b| within ``OVERLAP_FRACTION`` of the axis range for ``OVERLAP_QUANTILE`` % of the
    samples after both touched the surface. ``curves``: name -> (t, y, first-contact index)."""
    names = list(curves)
    parent = {n: n for n in names}
    spread: dict[frozenset[str], float] = {}

    def root(n: str) -> str:
        while parent[n] != n:
            n = parent[n]
        return n

    for a, b in itertools.combinations(names, 2):
        ta, ya, ia = curves[a]
        tb, yb, ib = curves[b]
        n = min(len(ta), len(tb))
        i0 = max(ia, ib)
        if n - i0 < 10:
            continue
        if len(ta) != len(tb) or not np.allclose(ta[:n], tb[:n]):
            d = np.abs(ya[i0:n] - np.interp(ta[i0:n], tb, yb))
        else:
            d = np.abs(ya[i0:n] - yb[i0:n])
        q = float(np.percentile(d, OVERLAP_QUANTILE))
        if q <= OVERLAP_FRACTION * axis_range:
            parent[root(b)] = root(a)
            spread[frozenset((a, b))] = q
    groups: dict[str, list[str]] = {}
    for name in names:
        groups.setdefault(root(name), []).append(name)

    def tightness(g: list[str]) -> float:
        return min((v for k, v in spread.items() if k <= set(g)), default=math.inf)

    return sorted((g for g in groups.values() if len(g) > 1), key=tightness)


def _inset_window(t: np.ndarray, fd: np.ndarray, ys: Sequence[np.ndarray],
                  axis_range: float) -> tuple[float, float, float, float]:  # fmt: skip
    """(t0, t1, y0, y1) of the zoom: from when every curve of the group has come within 5 %
    of the axis range of f_d, over a quarter of the run; y from the curves and f_d there."""
    near = np.ones_like(t, dtype=bool)
    for y in ys:
        near &= np.abs(y - fd) <= 0.05 * axis_range
    idx = np.flatnonzero(near)
    i0 = int(idx[0]) if idx.size else 0
    span = 0.25 * float(t[-1] - t[0])
    t0 = float(t[i0])
    t1 = min(float(t[-1]), t0 + span)
    sel = (t >= t0) & (t <= t1)
    vals = np.concatenate([y[sel] for y in ys] + [fd[sel]])
    lo, hi = float(vals.min()), float(vals.max())
    pad = max(0.15 * (hi - lo), 0.002 * axis_range)
    return t0, t1, lo - pad, hi + pad


INSET_BOXES = (  # axes fractions (x, y, w, h), larger ones first
    (0.47, 0.07, 0.5, 0.42),
    (0.27, 0.07, 0.5, 0.42),
    (0.08, 0.07, 0.5, 0.42),
    (0.47, 0.30, 0.5, 0.42),
    (0.27, 0.30, 0.5, 0.42),
    (0.61, 0.07, 0.36, 0.36),
    (0.42, 0.07, 0.36, 0.36),
    (0.24, 0.07, 0.36, 0.36),
    (0.08, 0.07, 0.36, 0.36),
    (0.42, 0.30, 0.36, 0.36),
    (0.24, 0.30, 0.36, 0.36),
)


def _emptiest_box(
    ax: Axes, curves: Sequence[tuple[np.ndarray, np.ndarray]]
) -> tuple[float, float, float, float]:
    """The candidate inset box (axes fractions) that hides the fewest curve samples."""
    xmin, xmax = ax.get_xlim()
    ymin, ymax = ax.get_ylim()
    pts = [np.column_stack(((x - xmin) / (xmax - xmin), (y - ymin) / (ymax - ymin)))
           for x, y in curves]  # fmt: skip
    xy = np.concatenate(pts)

    def hidden(b: tuple[float, float, float, float]) -> int:
        x0, y0, w, h = b
        inside = (xy[:, 0] >= x0 - 0.02) & (xy[:, 0] <= x0 + w + 0.02)
        inside &= (xy[:, 1] >= y0 - 0.02) & (xy[:, 1] <= y0 + h + 0.08)  # and its title
        return int(np.count_nonzero(inside))

    return min(INSET_BOXES, key=hidden)


class _InsetBox:
    """An axes locator: ``bounds`` (x, y, w, h) in the axes fractions of ``parent``, what
    ``Axes.inset_axes`` places an inset with (a kept inset is moved by a new one)."""

    def __init__(self, bounds: tuple[float, float, float, float], parent: Axes) -> None:
        self.bounds, self.parent = bounds, parent

    def __call__(self, ax: Any, renderer: Any) -> Any:
        from matplotlib.transforms import Bbox, TransformedBbox

        fig = ax.get_figure(root=False)
        assert fig is not None  # an inset lives in its parent's figure
        return TransformedBbox(Bbox.from_bounds(*self.bounds),
                               self.parent.transAxes - fig.transSubfigure)  # fmt: skip


def _add_inset(ax: Axes, t: np.ndarray, fd: np.ndarray,
               lines: Mapping[str, tuple[np.ndarray, np.ndarray, str]],
               group: Sequence[str], axis_range: float,
               kept: Axes | None = None) -> Axes:  # fmt: skip
    """A zoomed inset (lower right, where the force plots are empty) of the ``group``;
    drawn into ``kept`` (an inset of ``ax`` that :meth:`_Panels.clear` emptied) if given."""
    t0, t1, y0, y1 = _inset_window(t, fd, [lines[g][1] for g in group], axis_range)
    box = _emptiest_box(ax, [(t, fd)] + [(tt, y) for tt, y, _ in lines.values()])
    if kept is None:
        axins = ax.inset_axes(box)
    else:
        axins = kept
        axins.set_axes_locator(_InsetBox(box, ax))
        axins.set_visible(True)
    axins.set_label(INSET)
    axins.plot(t, fd, "--", color=DESIRED_COLOUR, lw=0.9)
    for name, (tt, y, colour) in lines.items():
        axins.plot(tt, y, color=colour, lw=1.4 if name in group else 0.8)
    axins.set_xlim(t0, t1)
    axins.set_ylim(y0, y1)
    axins.tick_params(labelsize=7)
    axins.grid(alpha=0.3)
    axins.set_title("zoom", fontsize=7, pad=2)
    ax.indicate_inset_zoom(axins, edgecolor="0.4")
    return axins


def _mark_breakpoints(ax: Axes, panel: Axes, breakpoints: Sequence[float]) -> None:
    """The switches: dotted lines across the schedule panel, ticks on the force axes' top
    edge (a full-height line there would show through the inset)."""
    for b in breakpoints:
        panel.axvline(b, color="0.55", lw=0.7, ls=":", zorder=0)
        ax.plot([b], [1.0], marker="v", ms=5, color="0.45", clip_on=False,
                transform=ax.get_xaxis_transform())  # fmt: skip


def _schedule_panel(ax: Axes, twin: Axes | None, tr: Trace, k_changes: bool,
                    fd_steps: bool) -> None:  # fmt: skip
    """The k_e and/or f_d schedule on ``ax``; f_d on ``twin`` (its second y axis) when both."""
    ax.set_label(SCHEDULE)
    if k_changes:
        ax.step(tr.t, np.asarray(tr.k_e) / 1e3, where="post", color="0.2", lw=1.2)
        ax.set_ylabel("k_e [kN/m]")
        ax.set_title("environment stiffness schedule", fontsize=8, loc="left", pad=2)
    if fd_steps:
        target = twin if k_changes and twin is not None else ax
        target.plot(tr.t, tr.fd_raw, "--", color=DESIRED_COLOUR, lw=1.0)
        target.set_ylabel("f_d [N]")
        if not k_changes:
            ax.set_title("desired-force schedule", fontsize=8, loc="left", pad=2)
    ax.grid(alpha=0.3)


def _tangential(tr: Trace) -> np.ndarray | None:
    """|f_contact − (f_contact·n) n| [N] when the trace has the contact force vector."""
    fc = getattr(tr, "f_contact", None)
    if fc is None:
        return None
    fc = np.asarray(fc, dtype=float)
    n = tr.n_est if tr.n_est is not None else np.tile([0.0, 0.0, 1.0], (fc.shape[0], 1))
    n = np.asarray(n, dtype=float)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    ft = fc - np.sum(fc * n, axis=1, keepdims=True) * n
    return np.asarray(np.linalg.norm(ft, axis=1))


def _gap(gap: float, span: float, n: int) -> float:
    """A GridSpec ``wspace``/``hspace`` for a gap of ``gap`` [in] between ``n`` cells that
    share ``span`` [in] (the spacing is a fraction of the mean cell size)."""
    return gap / max(1e-6, (span - (n - 1) * gap) / n)


def _margins(w: float, h: float, *, left: float, right: float, top: float, bottom: float,
             gap_w: float = 0.0, n_w: int = 1, gap_h: float = 0.0,
             n_h: int = 1) -> dict[str, float]:  # fmt: skip
    """GridSpec keywords for a ``w`` × ``h`` [in] figure with margins and gaps in inches."""
    return {"left": left / w, "right": 1.0 - right / w, "bottom": bottom / h,
            "top": 1.0 - top / h, "wspace": _gap(gap_w, w - left - right, n_w),
            "hspace": _gap(gap_h, h - top - bottom, n_h)}  # fmt: skip


# ----------------------------------------------------------------------------------------
# figures


def force_figure(traces: Mapping[str, Trace], title: str, use: str = "f_true",
                 *, desired_label: str = "desired f_d") -> Figure:  # fmt: skip
    """Normal force against time, one curve per controller (``traces``: name -> trace;
    controller kinds get their paper names and colours), the raw desired force dashed; an
    inset where curves overlap; the k_e / f_d schedule below where it changes; on the arm
    the tangential force (when the trace has ``f_contact``) and the tool path beside it.

    A new figure (pyplot's); save it with :func:`save_figure` (``FIGURE_RC``)."""
    with matplotlib.rc_context(FIGURE_RC):
        layout = _layout_of(traces)
        panels = _new_panels(layout, plt.figure(figsize=_figure_size(layout), dpi=DPI))
        _draw_force(panels, layout, traces, title, use, desired_label)
        return panels.fig


def force_png(traces: Mapping[str, Trace], title: str, use: str = "f_true") -> bytes:
    """:func:`force_figure` as PNG bytes, drawn on a figure of the same layout that this
    process keeps from one call to the next (its panels, their ticks and the renderer;
    the curves, legends and limits are removed and drawn anew, the inset moved): a quarter
    cheaper than a new figure each time (the 12 arm figures 3.28 -> 2.70 s, the inset kept
    too 3.10 -> 2.88 s; docs/batch.md), and the same bytes as :func:`force_figure` saved
    with :func:`save_figure` (tested)."""
    with matplotlib.rc_context(FIGURE_RC):
        layout = _layout_of(traces)
        panels = _KEPT.get(layout)
        if panels is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            fig = Figure(figsize=_figure_size(layout), dpi=DPI)
            FigureCanvasAgg(fig)
            panels = _KEPT[layout] = _new_panels(layout, fig)
        else:
            panels.clear()
        try:
            _draw_force(panels, layout, traces, title, use, "desired f_d")
            return figure_png(panels.fig)
        except BaseException:
            del _KEPT[layout]  # half drawn: the next figure of this layout starts anew
            raise


@dataclasses.dataclass(frozen=True)
class _Layout:
    """What decides a force figure's panels (and so its size)."""

    arm: bool
    k_changes: bool  # the schedule panel shows k_e ...
    fd_steps: bool  # ... and/or f_d (both: f_d on a second y axis)
    tangential: bool  # the arm's tangential-force panel

    @property
    def schedule(self) -> bool:
        return self.k_changes or self.fd_steps

    @property
    def twin(self) -> bool:
        return self.k_changes and self.fd_steps


def _layout_of(traces: Mapping[str, Trace]) -> _Layout:
    first = next(iter(traces.values()))
    k_idx, fd_idx = _switch_indices(first)
    arm = any(tr.p_tool is not None for tr in traces.values())
    tang = arm and any(getattr(tr, "f_contact", None) is not None for tr in traces.values())
    return _Layout(arm, bool(k_idx), bool(fd_idx), tang)


def _figure_size(layout: _Layout) -> tuple[float, float]:
    if layout.arm:
        return 12.5, 5.4 if layout.schedule else 4.8
    return 7.5, 5.4 if layout.schedule else 4.3


@dataclasses.dataclass
class _Panels:
    """A force figure's axes: the force, the schedule (and its second y axis), the
    tangential force, the tool path."""

    fig: Figure
    ax: Axes
    ax_s: Axes | None
    ax_s2: Axes | None
    ax_t: Axes | None
    ax_p: Axes | None
    inset: Axes | None = None  # the force panel's zoom, kept hidden when a figure has none

    def clear(self) -> None:
        """Remove what :func:`_draw_force` drew: every curve, marker and legend, the inset's
        too (hidden until the next figure needs one); the limits back to autoscaling from
        the data, the aspect to free."""
        for a in (self.ax, self.ax_s, self.ax_s2, self.ax_t, self.ax_p, self.inset):
            if a is None:
                continue
            for child in list(a.child_axes):
                if child is not self.inset:
                    child.remove()
            for art in [*a.lines, *a.patches, *a.collections, *a.texts, *a.artists,
                        *a.images]:  # fmt: skip
                art.remove()
            if a.legend_ is not None:
                a.legend_.remove()
            a.relim()  # no data: the next curves set the limits
            a.set_autoscale_on(True)
            a.set_aspect("auto", adjustable="box")
        if self.inset is not None:
            self.inset.set_visible(False)


_KEPT: dict[_Layout, _Panels] = {}
"""The figures :func:`force_png` draws on, one per layout, kept for the process's life."""


def _new_panels(layout: _Layout, fig: Figure) -> _Panels:
    """The axes of a ``layout`` figure, with fixed margins [in] (no layout engine:
    constrained layout laid the figure out twice per savefig, half its cost;
    tests/test_report.py checks that nothing is clipped or overlaps)."""
    w, h = _figure_size(layout)
    sched, twin = layout.schedule, layout.twin
    if layout.arm:
        outer = fig.add_gridspec(1, 2, width_ratios=(1.7, 1.0),
                                 **_margins(w, h, left=0.75, right=0.2, top=0.4, bottom=0.55,
                                            gap_w=0.85 + 0.55 * twin, n_w=2))  # fmt: skip
        left = outer[0, 0].subgridspec(2 if sched else 1, 1,
                                       height_ratios=(3, 1.1) if sched else (1,),
                                       hspace=_gap(0.3, h - 0.95, 2))  # fmt: skip
        right = outer[0, 1].subgridspec(2 if layout.tangential else 1, 1,
                                        hspace=_gap(0.85, h - 0.95, 2))  # fmt: skip
        ax = fig.add_subplot(left[0, 0])
        ax_s = fig.add_subplot(left[1, 0], sharex=ax) if sched else None
        ax_t = fig.add_subplot(right[0, 0]) if layout.tangential else None
        ax_p = fig.add_subplot(right[1, 0] if layout.tangential else right[0, 0])
    else:
        gs = fig.add_gridspec(2 if sched else 1, 1, height_ratios=(3, 1.1) if sched else (1,),
                              **_margins(w, h, left=0.75, right=0.2 + 0.55 * twin, top=0.4,
                                         bottom=0.55, gap_h=0.3, n_h=2))  # fmt: skip
        ax = fig.add_subplot(gs[0, 0])
        ax_s = fig.add_subplot(gs[1, 0], sharex=ax) if sched else None
        ax_t = ax_p = None
    ax_s2 = ax_s.twinx() if ax_s is not None and twin else None  # f_d beside k_e
    return _Panels(fig, ax, ax_s, ax_s2, ax_t, ax_p)


def _draw_force(panels: _Panels, layout: _Layout, traces: Mapping[str, Trace], title: str,
                use: str, desired_label: str) -> None:  # fmt: skip
    first = next(iter(traces.values()))
    _, _, switches = _schedule_changes(first)
    arm = layout.arm
    tang = {n: _tangential(tr) for n, tr in traces.items()} if layout.tangential else {}
    ax, ax_s, ax_t, ax_p = panels.ax, panels.ax_s, panels.ax_t, panels.ax_p
    ax.set_label(FORCE)
    ax.plot(first.t, first.fd_raw, "--", color=DESIRED_COLOUR, lw=1.0, label=desired_label)
    lines: dict[str, tuple[np.ndarray, np.ndarray, str]] = {}
    for i, (name, tr) in enumerate(traces.items()):
        colour = colour_of(name, i)
        y = np.asarray(getattr(tr, use), dtype=float)
        ax.plot(tr.t, y, color=colour, lw=1.3, label=display_name(name))
        lines[name] = (np.asarray(tr.t), y, colour)
    what = "true contact force" if use == "f_true" else "measured force"
    ax.set(ylabel=f"normal force f_e [N] ({what})" if arm else "contact force f_e [N]",
           title=title)  # fmt: skip
    ax.grid(alpha=0.3)
    if ax_s is None:
        ax.set_xlabel("t [s]")
    else:
        ax.tick_params(labelbottom=False)
        _schedule_panel(ax_s, panels.ax_s2, first, layout.k_changes, layout.fd_steps)
        ax_s.set_xlabel("t [s]")
        _mark_breakpoints(ax, ax_s, switches)
    y0, y1 = ax.get_ylim()
    groups = overlapping_groups(
        {n: (tr.t, lines[n][1], _first_contact_index(tr)) for n, tr in traces.items()}, y1 - y0
    )
    if groups:
        panels.inset = _add_inset(ax, np.asarray(first.t), np.asarray(first.fd_raw), lines,
                                  groups[0], y1 - y0, panels.inset)  # fmt: skip
    # the insets sit low: the legend above them; without one where the curves leave room
    ax.legend(fontsize=8, loc="upper right" if groups else "best", framealpha=0.9)
    if ax_t is not None:
        ax_t.set_label(TANGENTIAL)
        for i, (name, tr) in enumerate(traces.items()):
            ft = tang.get(name)
            if ft is not None:
                ax_t.plot(tr.t, ft, color=colour_of(name, i), lw=1.0, label=display_name(name))
        ax_t.set(xlabel="t [s]", ylabel="tangential force |f_t| [N]",
                 title="tangential (friction) force")  # fmt: skip
        ax_t.grid(alpha=0.3)
    if ax_p is not None:
        ax_p.set_label(PATH)
        ref_drawn = False
        for i, (name, tr) in enumerate(traces.items()):
            if tr.p_ref is not None and not ref_drawn:
                ax_p.plot(1e3 * tr.p_ref[:, 0], 1e3 * tr.p_ref[:, 1], color="0.6", lw=2.5,
                          alpha=0.5, label="reference")  # fmt: skip
                ref_drawn = True
            if tr.p_tool is not None:
                pc = np.asarray(tr.contact, dtype=bool)
                xy = 1e3 * np.asarray(tr.p_tool)[:, :2]
                ax_p.plot(np.where(pc, xy[:, 0], np.nan), np.where(pc, xy[:, 1], np.nan),
                          color=colour_of(name, i), lw=1.0)  # fmt: skip
        ax_p.set(xlabel="x [mm]", ylabel="y [mm]", title="tool path in contact (world xy)")
        x0, x1 = ax_p.get_xlim()
        y0, y1 = ax_p.get_ylim()
        if min(x1 - x0, y1 - y0) > 0.1 * max(x1 - x0, y1 - y0):
            ax_p.set_aspect("equal", adjustable="datalim")  # a raster: true proportions
        else:  # a line: its sideways deviation, at least ±1 mm
            if y1 - y0 < 2.0:
                mid = 0.5 * (y0 + y1)
                ax_p.set_ylim(mid - 1.0, mid + 1.0)
            x_is_long = x1 - x0 >= y1 - y0
            ax_p.set_title("tool path in contact (world xy; "
                           f"{'y' if x_is_long else 'x'} axis magnified)")  # fmt: skip
        ax_p.grid(alpha=0.3)
        if ref_drawn:
            ax_p.legend(fontsize=7, loc="best")


def plot_force_overlay(traces: Mapping[str, Trace], title: str, path: Path,
                       use: str = "f_true") -> Path:  # fmt: skip
    """Write :func:`force_figure` as a PNG (drawn by :func:`force_png`); return its path."""
    write_bytes(path, force_png(traces, title, use))
    return path


def plot_fig2(traces: Mapping[str, Trace], out_dir: Path) -> list[Path]:
    """Figure 2 (a) r sweep and (b) h sweep: contact force against time."""
    paths = []
    for sweep, sub, title in (
        ("r", "a", "h = 0.002, varying r"),
        ("h", "b", "r = 3000, varying h"),
    ):
        group = {
            label: tr
            for label, tr in traces.items()
            if label == "impedance only"
            or (f"{sweep} = " in label
                and ((sweep == "r" and "h = 0.002" in label)
                     or (sweep == "h" and "r = 3000" in label)))
        }  # fmt: skip
        fig = force_figure(group, f"Figure 2({sub}): NTD on a force step, {title}")
        p = out_dir / f"fig2_{sweep}.png"
        save_figure(fig, p)
        paths.append(p)
    return paths


def plot_tables(traces: Mapping[tuple[str, str, str], Trace], out_dir: Path) -> list[Path]:
    """Figures 6-11: per case, (a) constant and (b) sinusoidal force, all controllers."""
    paths = []
    cases = dict.fromkeys((c, f) for c, f, _ in traces)
    for case, force_kind in cases:
        group = {ctl: tr for (c, f, ctl), tr in traces.items() if c == case and f == force_kind}
        n = FIGURE_OF.get(case, 0)
        sub = "a" if force_kind == "constant" else "b"
        title = paper_figure_title(case, force_kind, "1d")
        paths.append(plot_force_overlay(group, title, out_dir / f"fig{n}{sub}_{case}.png"))
    return paths


def plot_run(trace: Trace, title: str, out_dir: Path, controller: str = "") -> list[Path]:
    """``force.png`` (desired raw/smoothed, measured, true; schedule and arm panels) and
    ``controller.png`` (the controller's internals)."""
    curves = {"true contact force": trace}
    fig = force_figure(curves, title + (f" · {display_name(controller)}" if controller else ""),
                       desired_label="f_d (raw)")  # fmt: skip
    ax = next(a for a in fig.axes if a.get_label() == FORCE)
    ax.plot(trace.t, trace.fd_smooth, ":", color=DESIRED_COLOUR, lw=1.0, label="f_d (NTD)")
    if trace.q is not None:
        ax.plot(trace.t, trace.f_meas, lw=0.7, alpha=0.6, color="#56B4E9", zorder=1,
                label="measured (F/T)")  # fmt: skip
    ax.legend(fontsize=8, loc="upper right", framealpha=0.9)
    p_force = out_dir / "force.png"
    save_figure(fig, p_force)

    names = [n for n in ("sigma", "gamma_b", "integral") if n in trace.controller]
    units = {"sigma": "σ [–]", "gamma_b": "γ_b [–]", "integral": "∫e dt [N s]"}
    fig, axes_ = plt.subplots(len(names) + 1, 1, figsize=(8, 2 + 1.6 * len(names)), sharex=True)
    axes = list(np.atleast_1d(axes_))
    axes[0].plot(trace.t, 1e3 * trace.e_hat, color="#0072B2")
    axes[0].set_ylabel("ê [mm]")
    for a, name in zip(axes[1:], names, strict=True):
        a.plot(trace.t, trace.controller[name], color="#0072B2")
        a.set_ylabel(units.get(name, name))
    for a in axes:
        a.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"{title}: controller internals")
    fig.tight_layout()
    p_ctl = out_dir / "controller.png"
    save_figure(fig, p_ctl)
    return [p_force, p_ctl]


def figure_has_inset(fig: Figure) -> bool:
    """The figure's force axes carry a zoomed inset."""
    return any(a.get_label() == INSET for a in _all_axes(fig))


def _all_axes(fig: Figure) -> list[Any]:
    out: list[Any] = []
    for a in fig.axes:
        out.append(a)
        out += [c for c in a.child_axes]
    return out
