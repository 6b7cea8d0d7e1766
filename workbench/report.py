"""What the reports share: controller display names and colours, the facts of a run that
explain its numbers ("why it differs"), the metric definitions printed under each table, and
the self-contained HTML report of a compare.

No matplotlib here (the plots import this module, not the other way round).
"""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from avic import metrics as M

# ----------------------------------------------------------------------------------------
# names and colours

DISPLAY_NAMES = {
    "impedance": "Impedance",
    "aic": "AIC",
    "avic": "AVIC",
    "pid_p_avic": "PID-P-AVIC",
    "pid_p_anfis_avic": "PID-P-ANFIS-AVIC",
}

# Okabe-Ito: distinguishable with the common colour-vision deficiencies and in greyscale
# print; one colour per controller in every figure of every report.
COLOURS = {
    "aic": "#0072B2",  # blue
    "avic": "#E69F00",  # orange
    "pid_p_avic": "#009E73",  # bluish green
    "pid_p_anfis_avic": "#CC79A7",  # reddish purple
    "impedance": "#56B4E9",  # sky blue
}
OTHER_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#D55E00", "#56B4E9", "#999999",
                 "#882255")  # fmt: skip
DESIRED_COLOUR = "#000000"

_KIND = re.compile(r"[a-z][a-z0-9_]*")


def display_name(name: str) -> str:
    """``pid_p_anfis_avic`` -> ``PID-P-ANFIS-AVIC``; a known kind by its paper name, another
    code name in upper case with dashes, free text (a curve label) unchanged."""
    if name in DISPLAY_NAMES:
        return DISPLAY_NAMES[name]
    if _KIND.fullmatch(name):
        return name.upper().replace("_", "-")
    return name


def colour_of(name: str, index: int = 0) -> str:
    """The colour of a controller (the same in every figure); other curves by ``index``."""
    return COLOURS.get(name, OTHER_COLOURS[index % len(OTHER_COLOURS)])


# ----------------------------------------------------------------------------------------
# what happened in a run


@dataclass(frozen=True)
class RunFacts:
    """What happened in the segment of a run that a table cell is taken on.

    Built from a run's flat metrics (``Metrics.as_dict``, or a results.csv row with the
    ``true_``/``meas_`` prefixes), so the reproduction report and a compare say the same.
    """

    level: str  # "1d" or "arm"
    segment: int  # index of the segment the cell's number comes from
    t_start: float  # its start [s]
    t_first_contact: float  # [s], NaN: never touched
    t_peak: float  # time of the overshoot's peak [s], NaN: no overshoot
    f_d_step: float  # step of f_d at t_start (new − old) [N], 0: no step
    k_e_step: float  # change of k_e at t_start [N/m], NaN: unknown
    k_e_kick: float  # the force that k_e change adds at once (f⁻ Δk_e / k_e⁻) [N]
    out_of_contact: float  # time out of contact in the segment after first contact [s]
    noise_sigma: float  # σ of the measured force's noise [N], NaN: unknown
    meas_overshoot: float  # the same cell on the measured force [N], NaN: unknown
    settle_band: float  # the band of the run's settling time [N]

    @property
    def impact(self) -> bool:
        """The peak comes within IMPACT_WINDOW of first contact."""
        return (
            not math.isnan(self.t_peak)
            and not math.isnan(self.t_first_contact)
            and self.t_peak - self.t_first_contact <= IMPACT_WINDOW
        )


IMPACT_WINDOW = 0.15  # a peak this soon after first contact is the impact's [s]
NOISE_WORTH_NAMING = 0.02  # σ_noise [N] below which the sensor is called clean


def _num(row: Mapping[str, Any], key: str) -> float:
    v = row.get(key)
    if v is None or v == "":
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def cell_segment(row: Mapping[str, Any], key: str, prefix: str = "") -> int:
    """The segment a cell's metric ``key`` (``overshoot`` or ``seg{i}_overshoot``) is on: the
    named one, or for the run's overshoot the segment with the largest one."""
    m = re.fullmatch(r"seg(\d+)_.+", key)
    if m:
        return int(m.group(1))
    best, i = -math.inf, 0
    while f"{prefix}seg{i}_overshoot" in row:
        v = _num(row, f"{prefix}seg{i}_overshoot")
        if not math.isnan(v) and v > best:
            best, best_i = v, i
        i += 1
    return best_i if best > -math.inf else 0


def facts_from_row(row: Mapping[str, Any], key: str, level: str, prefix: str = "true_",
                   meas_prefix: str | None = "meas_") -> RunFacts:  # fmt: skip
    """The facts of the cell ``key`` from a flat metrics row (see :class:`RunFacts`)."""
    seg = cell_segment(row, key, prefix)

    def s(name: str) -> float:
        return _num(row, f"{prefix}seg{seg}_{name}")

    meas = math.nan
    sigma = math.nan
    if meas_prefix is not None:
        meas = _num(row, f"{meas_prefix}{key}")
        sigma = _num(row, f"{meas_prefix}noise_sigma")
    return RunFacts(
        level=level,
        segment=seg,
        t_start=s("t_start"),
        t_first_contact=_num(row, f"{prefix}t_first_contact"),
        t_peak=s("t_peak"),
        f_d_step=0.0 if math.isnan(s("f_d_step")) else s("f_d_step"),
        k_e_step=s("k_e_step"),
        k_e_kick=s("k_e_kick"),
        out_of_contact=s("t_out_of_contact"),
        noise_sigma=sigma,
        meas_overshoot=meas,
        settle_band=_num(row, f"{prefix}settle_band"),
    )


def _n(v: float, nd: int = 2) -> str:
    return f"{v:.{nd}f}"


def _step_words(step: float) -> tuple[str, str]:
    """("up", "max(f − f_d)") or ("down", "max(f_d − f)") for a step of f_d."""
    return ("up", "max(f − f_d)") if step >= 0 else ("down", "max(f_d − f)")


def event_text(f: RunFacts) -> str:
    """One sentence on what set this cell's number in this run (the event of its segment)."""
    parts: list[str] = []
    if f.segment > 0 and abs(f.f_d_step) > 0:
        d, formula = _step_words(f.f_d_step)
        parts.append(f"f_d steps {d} {_n(abs(f.f_d_step), 1)} N at {_n(f.t_start)} s "
                     f"(overshoot = {formula})")  # fmt: skip
    elif f.segment > 0 and not math.isnan(f.k_e_step) and abs(f.k_e_step) > 0:
        kick = "" if math.isnan(f.k_e_kick) else (
            f", which at unchanged penetration adds f·Δk_e/k_e ≈ {_n(f.k_e_kick, 1)} N at once, "
            "before any controller can act"
        )  # fmt: skip
        parts.append(f"k_e jumps by {f.k_e_step:+.0f} N/m at {_n(f.t_start)} s{kick}")
    elif f.impact:
        ms = 1e3 * (f.t_peak - f.t_first_contact)
        when = f"{ms:.0f} ms after first contact" if ms >= 1.0 else "at first contact"
        parts.append(f"impact: the peak comes {when} (t = {_n(f.t_first_contact, 3)} s)")
    elif not math.isnan(f.t_peak):
        after = f.t_peak - (f.t_start if f.segment > 0 else f.t_first_contact)
        since = "the switch" if f.segment > 0 else "first contact"
        parts.append(
            f"the peak comes at t = {_n(f.t_peak)} s, {_n(after)} s after {since}: not an "
            "impact but the slower response after it"
        )
    if not math.isnan(f.out_of_contact) and f.out_of_contact > 0:
        ms = 1e3 * f.out_of_contact
        if f.segment > 0 and f.f_d_step < 0:
            parts.append(
                f"the tool left the surface for {ms:.0f} ms: with f = 0 the undershoot "
                "max(f_d − f) is as large as f_d itself"
            )
        else:
            again = " and hit the surface again" if f.out_of_contact >= 0.005 else ""
            parts.append(f"the tool lost contact for {ms:.0f} ms{again}")
    if not math.isnan(f.noise_sigma) and f.noise_sigma > NOISE_WORTH_NAMING:
        meas = (f", measured-force overshoot {_n(f.meas_overshoot)} N"
                if not math.isnan(f.meas_overshoot) else "")  # fmt: skip
        parts.append(f"the controller saw sensor noise σ = {_n(f.noise_sigma)} N{meas}")
    return "; ".join(parts)


# ----------------------------------------------------------------------------------------
# definitions under a table


def settle_band_text() -> str:
    """The settling band as the code computes it."""
    return (
        f"max({M.SETTLE_BAND_REL:.0%} of the segment's mean |f_d|, {M.SETTLE_BAND_MIN:g} N, "
        f"{M.SETTLE_NOISE_K:g} σ_noise)"
    ).replace("%", " %")


def overshoot_definition(steps: Mapping[str, float]) -> str:
    """The overshoot definition in the code's sign convention, with the direction of each
    step the table's cells are taken after (``steps``: cell label -> f_d step [N]; empty:
    no step)."""
    base = (
        "overshoot: the largest d·(f − f_d) from first contact on, at least 0, against the raw "
        "desired force, with d = +1 when f_d stepped up into the segment or did not step "
        "(so max(f − f_d)) and d = −1 when it stepped down (so max(f_d − f), the undershoot "
        "below the new value)"
    )
    if not steps:
        return base
    said = []
    for label, step in steps.items():
        if step == 0:
            said.append(f"{label}: no f_d step, max(f − f_d)")
        else:
            d, formula = _step_words(step)
            said.append(f"{label}: f_d steps {d} {_n(abs(step), 1)} N, {formula}")
    return base + " — here " + "; ".join(said)


def definitions_markdown(
    *,
    steps: Mapping[str, float] | None = None,
    segment_note: str = "",
    na_settling: bool = False,
    extra: Sequence[str] = (),
) -> list[str]:
    """The metric definitions printed once under a table (Markdown lines), matching
    avic/metrics.py. ``steps``: cell label -> f_d step of that cell's segment [N];
    ``segment_note``: where the table's cells are taken; ``na_settling``: the table shows
    "n/a" settling times; ``extra``: more definitions (e.g. the health mark)."""
    items = [overshoot_definition(steps or {}) + (f"; {segment_note}" if segment_note else "")]
    items.append(
        "settling: of the first segment, from t = 0 (so it includes the approach), until "
        f"|f − f_d| stays within the band {settle_band_text()}; σ_noise from the force's "
        f"second differences in the last {M.SS_WINDOW:g} s (docs/metrics.md)"
    )
    if na_settling:
        items.append(
            "n/a (settling): |f − f_d| was still outside the band at the end of the first "
            "segment (the end of the run, or the first switch of a change scenario): it did not "
            "settle in that time"
        )
    items.append(f"ss error: mean |f − f_d| over the last {M.SS_WINDOW:g} s of the run")
    items += list(extra)
    return ["Definitions (avic/metrics.py):", "", *[f"- {i}" for i in items], ""]


# ----------------------------------------------------------------------------------------
# suspect runs


HEALTH_COLUMNS = ("health", "health_verdict")  # the verdict column, when the table has one
HEALTH_REASON_COLUMNS = ("health_reason", "health_reasons", "health_detail")
SUSPECT_MARK = "⚠"


def health_of(row: Mapping[str, Any]) -> tuple[str, str] | None:
    """(verdict, reason) of a run when its row has a health verdict; None without one."""
    for col in HEALTH_COLUMNS:
        v = row.get(col)
        if v not in (None, ""):
            reason = next((str(row[c]) for c in HEALTH_REASON_COLUMNS if row.get(c)), "")
            return str(v), reason
    return None


def is_suspect(row: Mapping[str, Any]) -> bool:
    """The run's health verdict is anything but ok/healthy."""
    h = health_of(row)
    return h is not None and h[0].strip().lower() not in ("ok", "healthy", "good", "pass")


# ----------------------------------------------------------------------------------------
# HTML


CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1b1b1b;
       max-width: 1320px; margin: 2em auto; padding: 0 1.5em; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 2em;
     border-bottom: 1px solid #ddd; padding-bottom: .2em; }
table { border-collapse: collapse; margin: .6em 0 1em; font-size: 13px; }
th, td { border: 1px solid #d0d0d0; padding: 3px 7px; vertical-align: top; }
th { background: #f3f3f3; text-align: left; }
tr:nth-child(even) td { background: #fafafa; }
td:nth-child(n+3) { font-variant-numeric: tabular-nums; }
code { background: #f2f2f2; padding: 0 3px; border-radius: 3px; }
ul { padding-left: 1.4em; } li { margin: .15em 0; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; height: auto;
         border: 1px solid #eee; }
figcaption { color: #555; font-size: 13px; }
.figs { display: grid; grid-template-columns: repeat(auto-fill, minmax(600px, 1fr)); gap: 1em; }
"""


def _markdown_to_html(text: str) -> str:
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    return md.render(text)


def png_data_uri(path: Path) -> str:
    """A PNG file as a ``data:`` URI (the report needs no other file)."""
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def html_report(markdown: str, figures: Sequence[Path] = (), *, title: str = "avic report") -> str:
    """One self-contained HTML page: the Markdown (tables, definitions, notes) and every
    figure inlined as a base64 PNG; no script, no external asset.

    Args:
        markdown: the report text (``summary.md``); links to the figures are kept as text.
        figures: PNG files shown at the end, each with its file name as caption.
    """
    body = _markdown_to_html(markdown)
    figs = "".join(
        f'<figure><img alt="{html.escape(p.stem)}" src="{png_data_uri(p)}">'
        f"<figcaption>{html.escape(p.name)}</figcaption></figure>"
        for p in figures
        if p.is_file()
    )
    fig_block = f'<h2 id="figures">Figures</h2><div class="figs">{figs}</div>' if figs else ""
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title><style>{CSS}</style></head>"
        f"<body>{body}{fig_block}</body></html>\n"
    )


def strip_links(markdown: str) -> str:
    """Markdown links ``[text](target)`` as plain text (the HTML report inlines the figures
    it links to and must not point at other files)."""
    return re.sub(r"\[([^\]]*)\]\(([^)]*)\)", r"\1", markdown)
