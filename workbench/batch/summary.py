"""The Markdown summary of a compare (the layout of Tables 2-7, or a generic table) and
the overlay plots.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from avic import __version__
from avic.batch.jobs import STATUSES
from avic.batch.suite import _safe, paper_case_names

if TYPE_CHECKING:  # the heavy modules are imported where they are used: `avic --help` stays fast
    from avic.reproduce import CellResult


# ----------------------------------------------------------------------------------------
# summary


def _mean(rows: Sequence[Mapping[str, Any]], key: str) -> float:
    vals = [float(r[key]) for r in rows if isinstance(r.get(key), (int, float))]
    vals = [v for v in vals if not math.isnan(v)]
    return sum(vals) / len(vals) if vals else math.nan


def _groups(
    rows: Sequence[Mapping[str, Any]],
) -> dict[tuple[str, str, str], list[Mapping[str, Any]]]:
    g: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        g.setdefault((r["scenario"], r["level"], r["controller"]), []).append(r)
    return g


def _status_text(group: Sequence[Mapping[str, Any]]) -> str:
    """ "" when every run is ok; else "failed"/"stopped" (or counts)."""
    counts = {s: sum(r["status"] == s for r in group) for s in STATUSES}
    if counts["ok"] == len(group):
        return ""
    if counts["failed"] == len(group):
        return "failed"
    return ", ".join(f"{n} {s}" for s, n in counts.items() if n)


def _health_mark(group: Sequence[Mapping[str, Any]]) -> str:
    """ "" when every run of the group is healthy (or has no verdict); else the mark of a
    suspect cell, ``⚠ suspect: <checks>`` (avic.health; the reasons are in results.csv)."""
    checks = [c for r in group if r.get("health") == "suspect"
              for c in str(r.get("health_checks") or "").split(",") if c]  # fmt: skip
    if not any(r.get("health") == "suspect" for r in group):
        return ""
    return "⚠ suspect" + (f": {', '.join(dict.fromkeys(checks))}" if checks else "")


def _suspect_text(row: Mapping[str, Any]) -> str:
    from avic.report import health_of

    h = health_of(row)
    if h is None:
        return ""
    verdict, reason = h
    checks = str(row.get("health_checks") or "").replace(",", ", ")
    seed = f"seed {row.get('seed')}, " if row.get("seed") not in (None, "", 0, "0") else ""
    return f"{seed}{checks or verdict}" + (f" ({reason})" if reason else "")


def paper_cells(rows: Sequence[Mapping[str, Any]], level: str) -> tuple[list[CellResult], dict]:
    """Table cells (means over seeds) of the rows of paper scenarios on ``level``, and the
    status notes for :func:`paper_tables_markdown`."""
    from avic import paper
    from avic.report import facts_from_row, is_suspect
    from avic.reproduce import CellResult

    cases = paper_case_names()
    cells: list[CellResult] = []
    notes: dict[tuple[str, str, str], str] = {}
    for (scn, lvl, ctl), group in _groups(rows).items():
        if lvl != level or scn not in cases:
            continue
        case, force_kind = cases[scn]
        ok = [r for r in group if r["status"] != "failed"]
        st = _status_text(group)  # a suspect verdict: CellResult.suspect (its ⚠ and reasons)
        if len(ok) > 1:
            st = ", ".join(x for x in (st, f"mean of {len(ok)}") if x)
        if st:
            notes[(case.name, force_kind, ctl)] = st
        suspect = "; ".join(dict.fromkeys(_suspect_text(r) for r in ok if is_suspect(r)))
        for row, key in case.cells:
            facts = facts_from_row(ok[0], key, lvl) if ok else None
            cells.append(
                CellResult(case.table, case.name, case.label, row, force_kind, ctl,
                           _mean(ok, f"true_{key}"), paper.paper_value(case, row, ctl),
                           _mean(ok, "true_settling_time"), _mean(ok, "true_ss_error"),
                           facts=facts, suspect=suspect,
                           settle_band=_mean(ok, "true_settle_band"))
            )  # fmt: skip
    return cells, notes


GENERIC = (("true_overshoot", "overshoot [N]", 2), ("true_settling_time", "settling [s]", 2),
           ("true_ss_error", "ss error [N]", 3), ("true_rmse", "RMSE [N]", 3),
           ("true_peak_force", "peak force [N]", 2),
           ("meas_overshoot", "overshoot, measured [N]", 2))  # fmt: skip


def generic_table_markdown(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """One line per scenario × level × controller: the main metrics on the true force (means
    over seeds), the overshoot of the measured force, what happened; definitions below."""
    from avic.report import (
        SUSPECT_MARK,
        definitions_markdown,
        display_name,
        event_text,
        facts_from_row,
        is_suspect,
    )
    from avic.reproduce import fmt_number as _fmt

    head = (
        "| scenario | level | controller | runs | status | "
        + " | ".join(h for _, h, _ in GENERIC)
        + " | what happened |"
    )
    out = [head, "|" + "---|" * (6 + len(GENERIC))]
    any_na = any_suspect = False
    for (scn, lvl, ctl), group in _groups(rows).items():
        ok = [r for r in group if r["status"] != "failed"]
        vals = [_fmt(_mean(ok, k), nd) if ok else "—" for k, _, nd in GENERIC]
        any_na |= "n/a" in vals
        status = _status_text(group) or "ok"
        suspects = [_suspect_text(r) for r in ok if is_suspect(r)]
        if suspects:
            any_suspect = True
            status = " ".join(x for x in (status, _health_mark(group) or SUSPECT_MARK) if x)
        what = event_text(facts_from_row(ok[0], "overshoot", lvl)) if ok else ""
        if suspects:
            what = "; ".join(
                x for x in (f"suspect: {'; '.join(dict.fromkeys(suspects))}", what) if x
            )
        out.append(
            f"| {scn} | {lvl} | {display_name(ctl)} | {len(group)} | {status} | "
            f"{' | '.join(vals)} | {what} |"
        )
    extra = ["RMSE: sqrt(mean (f − f_d)²) from first contact to the end; peak force: max f; "
             "overshoot, measured: the same overshoot on the force the controller saw"]  # fmt: skip
    if any_suspect:
        extra.append(
            f"{SUSPECT_MARK}: the run's health verdict is not ok (its reason is in the last column)"
        )
    return [*out, "", *definitions_markdown(na_settling=any_na, extra=extra)]


def summary_markdown(
    rows: Sequence[Mapping[str, Any]],
    *,
    suite_name: str = "",
    plots: Sequence[Path] = (),
    out: Path | None = None,
    wall: float = math.nan,
) -> str:
    """``summary.md``: the paper's Tables 2-7 for paper scenarios (per level), a generic table
    for the others, failed runs, plots."""
    n = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    title = f"# Controller comparison{f': suite {suite_name}' if suite_name else ''}"
    lines = [
        title,
        "",
        f"Generated by `avic compare` ({__version__}): {len(rows)} runs, "
        + ", ".join(f"{v} {k}" for k, v in n.items())
        + (f", {wall:.1f} s" if not math.isnan(wall) else "")
        + ". Every number is on the true contact force; the full table is `results.csv`.",
        "",
    ]
    cases = paper_case_names()
    paper_rows = [r for r in rows if r["scenario"] in cases]
    other = [r for r in rows if r["scenario"] not in cases]
    levels = list(dict.fromkeys(r["level"] for r in paper_rows))
    if paper_rows:
        lines += [
            "Tables 2-7 of the paper: each cell shows **ours** beside the paper's number; the "
            "metrics are defined under each table (docs/metrics.md). Where ours differs from "
            "the paper's by more than 20 % the last column says why, from what happened in "
            "that run (as in `avic reproduce`'s report).",
            "",
        ]
        controllers = list(dict.fromkeys(r["controller"] for r in paper_rows))
        for level in levels:
            cells, notes = paper_cells(paper_rows, level)
            suffix = f" ({level})" if len(levels) > 1 or level != "1d" else ""
            from avic.reproduce import paper_tables_markdown

            lines += paper_tables_markdown(
                cells, controllers, heading_suffix=suffix, notes=notes, level=level
            )
    if other:
        lines += ["## Other scenarios", "", *generic_table_markdown(other)]
    failed = [r for r in rows if r["status"] == "failed"]
    if failed:
        lines += ["## Failed runs", ""]
        lines += [f"- {r['scenario']} · {r['controller']} · {r['level']} · seed {r['seed']}: "
                  f"{r['error']}" for r in failed]  # fmt: skip
        lines.append("")
    if plots:
        lines += ["## Plots", ""]
        for p in plots:
            rel = p.relative_to(out).as_posix() if out is not None else p.as_posix()
            lines.append(f"- [{p.stem}]({rel})")
        lines.append("")
    return "\n".join(lines)


REPORT_HTML = "report.html"


def write_html_report(
    path: Path, summary: str, plots: Sequence[Path], suite_name: str = ""
) -> Path:
    """``report.html`` beside ``summary.md``: the same tables and definitions with every plot
    inlined (one self-contained file that opens in a browser)."""
    from avic.core.io import write_text
    from avic.report import html_report, strip_links

    text = summary
    if plots:  # the figures are inlined at the end: the list of links to them goes
        text = text.split("\n## Plots\n", 1)[0]
    title = "Controller comparison" + (f": {suite_name}" if suite_name else "")
    write_text(path, html_report(strip_links(text), plots, title=title))
    return path


# ----------------------------------------------------------------------------------------
# plots


@dataclass(frozen=True)
class OverlayPlot:
    """One overlay plot of a compare: ``plots/<name>.png``, the true force of the first
    seed of every controller of a scenario on a level (``runs``: controller -> run folder
    relative to the compare's folder, in job order). Made in the driver without matplotlib;
    drawn where the executor puts it."""

    scenario: str
    level: str
    name: str  # the file's stem
    runs: tuple[tuple[str, str], ...]
    case: tuple[str, str] | None = None  # (paper case, "constant"/"sinusoidal")
    first_seed: bool = False  # several seeds ran: the plot shows the first

    def path(self, out: Path) -> Path:
        """Where the PNG goes in compare folder ``out``."""
        return out / "plots" / f"{self.name}.png"

    def title(self) -> str:
        """The figure's title (the paper's figure for a paper case)."""
        from avic.plots import paper_figure_title

        if self.case is not None:
            title = paper_figure_title(self.case[0], self.case[1], self.level)
        else:
            what = "1-D model" if self.level == "1d" else "Franka arm in MuJoCo"
            title = f"{self.scenario} ({what})"
        return title + (" (first seed)" if self.first_seed else "")


def overlay_plots(rows: Sequence[Mapping[str, Any]],
                  levels_of: Mapping[str, set[str]] | None = None) -> list[OverlayPlot]:  # fmt: skip
    """The overlay plots of ``rows`` (in job order), one per scenario × level with a
    finished run; ``levels_of`` (scenario -> its levels in the suite) names a plot
    ``<scenario>__<level>`` when its scenario runs on several levels (default: the levels
    of the finished rows)."""
    cases = paper_case_names()
    groups: dict[tuple[str, str], dict[str, Mapping[str, Any]]] = {}
    for r in rows:
        if r["status"] != "failed" and r.get("run_dir"):
            groups.setdefault((r["scenario"], r["level"]), {}).setdefault(r["controller"], r)
    if levels_of is None:
        found: dict[str, set[str]] = {}
        for scn, lvl in groups:
            found.setdefault(scn, set()).add(lvl)
        levels_of = found
    plots = []
    for (scn, lvl), by_ctl in groups.items():
        case = (cases[scn][0].name, cases[scn][1]) if scn in cases else None
        name = _safe(scn) + (f"__{lvl}" if len(levels_of.get(scn, ())) > 1 else "")
        runs = tuple((ctl, str(r["run_dir"])) for ctl, r in by_ctl.items())
        first_seed = len({r["seed"] for r in by_ctl.values()}) > 1
        plots.append(OverlayPlot(scn, lvl, name, runs, case, first_seed))
    return plots


def draw_overlay(plot: OverlayPlot, out: Path) -> Path:
    """Draw ``plot`` from the traces in compare folder ``out`` into ``plot.path(out)``."""
    from avic.core.trace import read_trace_columns
    from avic.plots import figure_columns, plot_force_overlay, trace_from_columns

    cols = figure_columns()  # only what the figure reads
    traces = {ctl: trace_from_columns(read_trace_columns(out / d / "trace.parquet", cols))
              for ctl, d in plot.runs}  # fmt: skip
    return plot_force_overlay(traces, plot.title(), plot.path(out))


def draw_overlay_png(plot: OverlayPlot, traces: Mapping[str, bytes]) -> bytes:
    """``plot`` as PNG bytes from the runs' ``trace.parquet`` bytes (controller -> bytes),
    for a worker that cannot see the compare folder: the bytes :func:`draw_overlay` writes."""
    import io

    from avic.core.trace import read_trace_columns
    from avic.plots import figure_columns, force_png, trace_from_columns

    cols = figure_columns()
    tr = {ctl: trace_from_columns(read_trace_columns(io.BytesIO(traces[ctl]), cols))
          for ctl, _ in plot.runs}  # fmt: skip
    return force_png(tr, plot.title())


def write_overlay_plots(rows: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    """``plots/<scenario>.png`` (``<scenario>__<level>.png`` when a scenario runs on several
    levels): true force against time, every controller, the first seed. Traces are read
    back from the runs' files one scenario at a time, in this process (the driver of a
    compare draws them on its workers: :mod:`avic.batch.driver`)."""
    return [draw_overlay(p, out) for p in overlay_plots(rows)]
