"""What a viewer shows about a run besides its signals: the recording's name (so that runs of
several controllers and seeds are told apart side by side), the scenario in a few lines, and
at the end the metrics and the health verdict.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from typing import Any

from avic.core.trace import Trace

#: Key parameters of the controller shown in the text view, in this order.
CONTROLLER_KEYS = ("m", "b", "k", "k_p", "k_i", "k_d", "T", "sigma", "model", "k_e_design")


def scenario_digest(scenario: Mapping[str, Any]) -> str:
    """6 hex digits of the resolved scenario (two runs differing in any field differ)."""
    text = json.dumps(scenario, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:6]


def recording_name(name: str, scenario: Mapping[str, Any], level: str) -> str:
    """``scenario · controller · level · seed N · #digest``."""
    parts = [str(scenario.get("name") or name)]
    ctl = scenario.get("controller")
    if isinstance(ctl, Mapping) and ctl.get("kind"):
        parts.append(str(ctl["kind"]))
    parts.append(level)
    if "seed" in scenario:
        parts.append(f"seed {scenario['seed']}")
    if scenario:
        parts.append(f"#{scenario_digest(scenario)}")
    return " · ".join(parts)


def recording_id(name: str, scenario: Mapping[str, Any], level: str, unique: str) -> str:
    """A recording id: the name's parts joined by ``-`` and a unique suffix."""
    ctl = scenario.get("controller")
    kind = str(ctl.get("kind")) if isinstance(ctl, Mapping) and ctl.get("kind") else "run"
    seed = scenario.get("seed", "")
    return f"{scenario.get('name') or name}-{kind}-{level}-s{seed}-{unique}"


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def scenario_text(name: str, scenario: Mapping[str, Any], level: str) -> str:
    """The scenario in a few Markdown lines: name, description, controller and its key
    parameters, force and stiffness schedule, surface, path, duration."""
    s = scenario
    lines = [f"## {s.get('name') or name}"]
    if s.get("description"):
        lines.append(str(s["description"]))
    lines.append("")
    ctl = s.get("controller")
    if isinstance(ctl, Mapping):
        keys = [f"{k} = {_fmt(ctl[k])}" for k in CONTROLLER_KEYS if k in ctl]
        lines.append(f"* **controller** `{ctl.get('kind', '?')}`: " + ", ".join(keys))
    lines.append(f"* **level** {level}, duration {_fmt(s.get('duration', '?'))} s, "
                 f"seed {s.get('seed', '?')}")  # fmt: skip
    force = s.get("force")
    if isinstance(force, Mapping):
        txt = f"f_d = {_fmt(force.get('offset'))} N"
        if any(float(a) for a in force.get("amplitude") or []):
            txt += f" + {_fmt(force.get('amplitude'))} sin({_fmt(force.get('omega'))} t)"
        if force.get("times"):
            txt += f", switching at {_fmt(force.get('times'))} s"
        lines.append(f"* **force** {txt}")
    stiff = s.get("stiffness")
    if isinstance(stiff, Mapping):
        txt = f"k_e = {_fmt(stiff.get('values'))} N/m"
        if stiff.get("times"):
            txt += f", switching at {_fmt(stiff.get('times'))} s"
        lines.append(f"* **stiffness** {txt}")
    surf = s.get("surface")
    if isinstance(surf, Mapping):
        lines.append(f"* **surface** {surf.get('kind', '?')}")
    path = s.get("path")
    if isinstance(path, Mapping) and level == "arm":
        lines.append(f"* **path** {path.get('kind', '?')} at {_fmt(path.get('speed'))} m/s, "
                     f"length {_fmt(path.get('length'))} m")  # fmt: skip
    return "\n".join(lines)


def metrics_lines(trace: Trace, health: str | None = None) -> list[str]:
    """The metrics of the run (on the true and the measured force, as ``avic run`` prints
    them) and the health verdict, as Markdown lines."""
    from avic import metrics as M

    n = len(trace)
    lines = ["", "### Result"]
    t_end = float(trace.t[-1]) if n else 0.0
    lines.append(f"* {n} rows, {t_end:.4g} s simulated; "
                 f"{'stopped: ' + trace.stop_reason if trace.stop_reason else 'completed'}")  # fmt: skip
    if n >= 2:
        mt = M.compute(trace.t, trace.fd_raw, trace.f_true, trace.contact, trace.breakpoints)
        mm = M.compute(trace.t, trace.fd_raw, trace.f_meas, trace.contact, trace.breakpoints)
        rows = M.metric_rows(mt, mm)
        lines.insert(2, f"**true force: RMSE {_num(mt.rmse)} N, overshoot {_num(mt.overshoot)} N, "
                        f"settling {_num(mt.settling_time)} s, steady-state error "
                        f"{_num(mt.ss_error)} N**")  # fmt: skip
        lines += ["", "| metric | true force | measured |", "|---|---|---|"]
        for label, a, b in rows:
            lines.append(f"| {label} | {_num(a)} | {_num(b)} |")
    if trace.breakpoints:
        lines.append(f"\nbreakpoints: {', '.join(f'{b:g}' for b in trace.breakpoints)} s")
    if health:
        lines += ["", f"**health:** {health}"]
    return lines


def _num(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.4g}"
