"""PNG plots in the style of the paper's figures (matplotlib, Agg backend, atomic writes)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from avic.core.io import write_with
from avic.envs.oned import Trace

FIGURE_OF = {"plane": 6, "slope": 7, "sinusoid": 8, "complex": 9, "stiffness_change": 10,
             "force_change": 11}  # fmt: skip


def save_figure(fig: plt.Figure, path: Path) -> None:
    """Write a PNG atomically and close the figure."""
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def plot_fig2(traces: Mapping[str, Trace], out_dir: Path) -> list[Path]:
    """Figure 2 (a) r sweep and (b) h sweep: contact force against time."""
    paths = []
    for sweep, title in (("r", "(a) h = 0.002, varying r"), ("h", "(b) r = 3000, varying h")):
        fig, ax = plt.subplots(figsize=(7, 4))
        first = next(iter(traces.values()))
        ax.plot(first.t, first.fd_raw, "k--", lw=1, label="desired f_d")
        for label, tr in traces.items():
            if label == "impedance only" or (
                f"{sweep} = " in label
                and (
                    (sweep == "r" and "h = 0.002" in label)
                    or (sweep == "h" and "r = 3000" in label)
                )
            ):
                ax.plot(tr.t, tr.f_true, lw=1.2, label=label)  # fmt: skip
        ax.set(xlabel="t [s]", ylabel="contact force [N]", title=f"Figure 2 {title}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        p = out_dir / f"fig2_{sweep}.png"
        save_figure(fig, p)
        paths.append(p)
    return paths


def plot_force_overlay(traces: Mapping[str, Trace], title: str, path: Path,
                       use: str = "f_true") -> Path:  # fmt: skip
    """Force against time for several controllers on one scenario."""
    fig, ax = plt.subplots(figsize=(7, 4))
    first = next(iter(traces.values()))
    ax.plot(first.t, first.fd_raw, "k--", lw=1, label="desired f_d")
    for name, tr in traces.items():
        ax.plot(tr.t, getattr(tr, use), lw=1.2, label=name)
    ax.set(xlabel="t [s]", ylabel="contact force [N]", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path)
    return path


def plot_tables(traces: Mapping[tuple[str, str, str], Trace], out_dir: Path) -> list[Path]:
    """Figures 6-11: per case, (a) constant and (b) sinusoidal force, all controllers."""
    paths = []
    cases = dict.fromkeys((c, f) for c, f, _ in traces)
    for case, force_kind in cases:
        group = {ctl: tr for (c, f, ctl), tr in traces.items() if c == case and f == force_kind}
        n = FIGURE_OF.get(case, 0)
        sub = "a" if force_kind == "constant" else "b"
        title = f"Figure {n}({sub}): {case.replace('_', ' ')}, {force_kind} force (1-D)"
        paths.append(plot_force_overlay(group, title, out_dir / f"fig{n}{sub}_{case}.png"))
    return paths


def plot_run(trace: Trace, title: str, out_dir: Path) -> list[Path]:
    """``force.png`` (desired raw/smoothed, measured, true) and ``controller.png``."""
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(trace.t, trace.fd_raw, "k--", lw=1, label="f_d (raw)")
    ax.plot(trace.t, trace.fd_smooth, "k:", lw=1, label="f_d (NTD)")
    if trace.q is not None:
        ax.plot(trace.t, trace.f_meas, lw=0.8, alpha=0.7, label="measured (F/T)")
    ax.plot(trace.t, trace.f_true, lw=1.2, label="true contact force")
    ax.set(xlabel="t [s]", ylabel="normal force [N]", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    p_force = out_dir / "force.png"
    save_figure(fig, p_force)

    names = [n for n in ("sigma", "gamma_b", "integral") if n in trace.controller]
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(8, 2 + 1.6 * len(names)), sharex=True)
    axes = list(axes) if len(names) else [axes]
    axes[0].plot(trace.t, 1e3 * trace.e_hat)
    axes[0].set_ylabel("ê [mm]")
    for ax, name in zip(axes[1:], names, strict=True):
        ax.plot(trace.t, trace.controller[name])
        ax.set_ylabel(name)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"{title}: controller internals")
    p_ctl = out_dir / "controller.png"
    save_figure(fig, p_ctl)
    return [p_force, p_ctl]
