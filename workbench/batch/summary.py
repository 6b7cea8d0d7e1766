"""The Markdown summary of a compare (the layout of Tables 2-7, or a generic table) and
the overlay plots.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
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


def paper_cells(rows: Sequence[Mapping[str, Any]], level: str) -> tuple[list[CellResult], dict]:
    """Table cells (means over seeds) of the rows of paper scenarios on ``level``, and the
    status notes for :func:`paper_tables_markdown`."""
    from avic import paper
    from avic.reproduce import CellResult

    cases = paper_case_names()
    cells: list[CellResult] = []
    notes: dict[tuple[str, str, str], str] = {}
    for (scn, lvl, ctl), group in _groups(rows).items():
        if lvl != level or scn not in cases:
            continue
        case, force_kind = cases[scn]
        ok = [r for r in group if r["status"] != "failed"]
        st = ", ".join(x for x in (_status_text(group), _health_mark(group)) if x)
        if len(ok) > 1:
            st = ", ".join(x for x in (st, f"mean of {len(ok)}") if x)
        if st:
            notes[(case.name, force_kind, ctl)] = st
        for row, key in case.cells:
            cells.append(
                CellResult(case.table, case.name, case.label, row, force_kind, ctl,
                           _mean(ok, f"true_{key}"), paper.paper_value(case, row, ctl),
                           _mean(ok, "true_settling_time"), _mean(ok, "true_ss_error"))
            )  # fmt: skip
    return cells, notes


GENERIC = (("true_overshoot", "overshoot [N]", 2), ("true_settling_time", "settling [s]", 2),
           ("true_ss_error", "ss error [N]", 3), ("true_rmse", "RMSE [N]", 3),
           ("true_peak_force", "peak force [N]", 2),
           ("meas_overshoot", "overshoot, measured [N]", 2))  # fmt: skip


def generic_table_markdown(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """One line per scenario × level × controller: the main metrics on the true force (means
    over seeds), and the overshoot of the measured force."""
    from avic.reproduce import fmt_number as _fmt

    head = (
        "| scenario | level | controller | runs | status | "
        + " | ".join(h for _, h, _ in GENERIC)
        + " |"
    )
    out = [head, "|" + "---|" * (5 + len(GENERIC))]
    for (scn, lvl, ctl), group in _groups(rows).items():
        ok = [r for r in group if r["status"] != "failed"]
        vals = " | ".join(_fmt(_mean(ok, k), nd) if ok else "—" for k, _, nd in GENERIC)
        out.append(
            f"| {scn} | {lvl} | {ctl} | {len(group)} | "
            f"{' '.join(x for x in (_status_text(group) or 'ok', _health_mark(group)) if x)} | "
            f"{vals} |"
        )
    return [*out, ""]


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
            "Tables 2-7 of the paper: each cell shows **ours** beside the paper's number. "
            "Overshoot is max(f_e − f_d) against the raw desired force after first contact; for "
            "the change scenarios it is taken on the segment after each switch "
            "(docs/metrics.md). Where ours differs from the paper's by more than 20 % the last "
            "column says why we think so (as in `avic reproduce`'s report).",
            "",
        ]
        controllers = list(dict.fromkeys(r["controller"] for r in paper_rows))
        for level in levels:
            cells, notes = paper_cells(paper_rows, level)
            suffix = f" ({level})" if len(levels) > 1 or level != "1d" else ""
            from avic.reproduce import paper_tables_markdown

            lines += paper_tables_markdown(cells, controllers, heading_suffix=suffix, notes=notes)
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


# ----------------------------------------------------------------------------------------
# plots


def _trace_from_file(path: Path) -> Any:
    from avic import runner
    from avic.core.trace import CORE_COLUMNS, Trace

    cols = runner.read_trace_columns(path)
    core: dict[str, Any] = {k: cols[k] for k in CORE_COLUMNS}
    return Trace(**core)


def write_overlay_plots(rows: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    """``plots/<scenario>.png`` (``<scenario>__<level>.png`` when a scenario runs on several
    levels): true force against time, every controller, the first seed. Traces are read
    back from the runs' files one scenario at a time."""
    from avic.plots import FIGURE_OF, plot_force_overlay

    cases = paper_case_names()
    groups: dict[tuple[str, str], dict[str, Mapping[str, Any]]] = {}
    for r in rows:
        if r["status"] != "failed" and r.get("run_dir"):
            groups.setdefault((r["scenario"], r["level"]), {}).setdefault(r["controller"], r)
    levels_of: dict[str, set[str]] = {}
    for scn, lvl in groups:
        levels_of.setdefault(scn, set()).add(lvl)
    paths = []
    for (scn, lvl), by_ctl in groups.items():
        traces = {
            ctl: _trace_from_file(out / r["run_dir"] / "trace.parquet") for ctl, r in by_ctl.items()
        }
        if scn in cases and lvl == "1d":
            case, force_kind = cases[scn]
            sub = "a" if force_kind == "constant" else "b"
            title = (f"Figure {FIGURE_OF.get(case.name, 0)}({sub}): {case.name.replace('_', ' ')}, "
                     f"{force_kind} force (1-D)")  # fmt: skip
        else:
            title = f"{scn} ({lvl}): true contact force"
        seeds = {r["seed"] for r in by_ctl.values()}
        if len(seeds) > 1:
            title += " (first seed)"
        name = _safe(scn) + (f"__{lvl}" if len(levels_of[scn]) > 1 else "")
        paths.append(plot_force_overlay(traces, title, out / "plots" / f"{name}.png"))
        del traces
    return paths
