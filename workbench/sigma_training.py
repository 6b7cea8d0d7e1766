"""Training data for the update rate σ(Δf, Δr), generated from the 1-D model, and the
training of the shipped ANFIS (docs/anfis-training.md).

The paper replaces expert rules by an ANFIS but gives no data. We make them from the
project's own 1-D model, with no rule written by hand:

1. **A σ table searched on whole runs.** The (Δf, Δr) plane is split into the cells of a
   7 × 7 grid (the ANFIS MF centres); a table gives one σ per cell (a rate source that looks
   up the nearest centre). Starting from the fixed rate σ = 0.01 everywhere, coordinate
   descent tries every σ of ``sigma_grid`` in every cell the runs visit, keeping the best,
   for ``sweeps`` sweeps. The cost of a table is summed over a set of 1-D runs (surfaces ×
   force profiles × stiffness, 2 s each, PID-P-AVIC gains of Table 1):

       J = Σ_runs [ IAE / duration + w_o · overshoot + w_ss · ss_error ]        [N]

   (metrics of docs/metrics.md on the raw f_d). Cells no run visits keep σ = 0.01.
2. **Samples.** With the best table, the runs are repeated and every adaptation instant
   gives a sample (Δf, Δr, σ_table). Δr is the backward difference of Δf over T,
   Δr(t) = (Δf(t) − Δf(t − T)) / T [N/s], as the controller computes it.
   Cells no run visits get ``fill_samples`` samples of ``sigma_start`` at their centres, so
   the ANFIS keeps the conservative fixed rate where it has no evidence.
3. **Noise and bounds.** Gaussian noise of ``noise_share`` of each input's range is added to
   the inputs (the paper adds noise "of the input range"; its share is lost), inputs are
   saturated to their ranges, and targets lie in [0, max(sigma_grid)] by construction.

The same config gives the same data, bit for bit (no randomness but the seeded noise;
the worker count does not change the result).
"""

from __future__ import annotations

import bisect
import concurrent.futures
import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from avic import metrics as M
from avic.anfis import Anfis, TrainConfig, TrainHistory, train
from avic.controllers import PIDPAVICConfig
from avic.controllers.impedance import ImpedanceController
from avic.core.config import Config, param
from avic.core.io import write_text
from avic.envs.oned import OneDConfig, ServoConfig, simulate
from avic.geometry.profiles import (
    ComplexProfile,
    ForceProfile,
    PlaneProfile,
    SinusoidProfile,
    SlopeProfile,
    StiffnessSchedule,
    SurfaceProfile,
)

SURFACES: dict[str, SurfaceProfile] = {
    "plane": PlaneProfile(),
    "slope": SlopeProfile(),
    "sinusoid": SinusoidProfile(),
    "complex": ComplexProfile(),
}
FORCES = {
    "constant": ForceProfile(offset=(20.0,)),
    "sine": ForceProfile(offset=(20.0,), amplitude=(5.0,), omega=(2.0,)),
    "steps": ForceProfile(offset=(20.0, 35.0, 45.0), times=(0.8, 1.6)),
}


@dataclass(frozen=True, kw_only=True)
class SigmaDataConfig(Config):
    """How the σ training data are generated (defaults: the shipped model)."""

    surfaces: tuple[str, ...] = param(
        ("plane", "complex"), choices=tuple(SURFACES), doc="1-D surfaces of the runs"
    )
    forces: tuple[str, ...] = param(
        ("constant", "sine", "steps"), choices=tuple(FORCES), doc="force profiles of the runs"
    )
    k_e_values: tuple[float, ...] = param(
        (10000.0,), lo=100.0, hi=1e6, unit="N/m", doc="environment stiffness of the runs"
    )
    duration: float = param(2.0, lo=0.1, hi=60.0, unit="s", doc="length of each run")
    dt: float = param(1e-4, lo=1e-6, hi=1e-3, unit="s", doc="1-D loop period")
    n_cells: tuple[int, int] = param((7, 7), lo=2, hi=25, doc="table cells along Δf and Δr")
    sigma_grid: tuple[float, ...] = param(
        (0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2), lo=0.0, hi=1.0, doc="σ tried in each cell"
    )
    sigma_start: float = param(0.01, lo=0.0, hi=1.0, doc="σ of every cell before the search")
    sweeps: int = param(2, lo=1, hi=20, doc="coordinate-descent sweeps over the cells")
    overshoot_weight: float = param(2.0, lo=0.0, doc="w_o")
    ss_weight: float = param(4.0, lo=0.0, doc="w_ss")
    df_range: tuple[float, float] = param((-2.0, 2.0), unit="N", doc="Δf input range")
    dr_range: tuple[float, float] = param((-100.0, 100.0), unit="N/s", doc="Δr input range")
    fill_samples: int = param(
        5, lo=0, hi=1000, doc="samples of σ_start at each unvisited cell centre"
    )
    spacing: float = param(3.0, lo=1.0, hi=5.0, doc="p of the cell spacing (1: even)")
    noise_share: float = param(0.01, lo=0.0, hi=0.5, doc="input noise std as a share of the range")
    seed: int = param(0, lo=0, doc="seed of the input noise")
    workers: int = param(2, lo=1, hi=64, doc="processes (the result does not depend on it)")
    controller: PIDPAVICConfig = param(
        default_factory=PIDPAVICConfig, doc="gains of the runs (σ is what the search sets)"
    )
    servo: ServoConfig = param(default_factory=ServoConfig, doc="servo model of the runs")  # fmt: skip

    def check(self) -> None:
        for name in ("df_range", "dr_range"):
            lo, hi = getattr(self, name)
            if not hi > lo:
                from avic.core.errors import ConfigError

                raise ConfigError(f"needs lo < hi, got {(lo, hi)}", field=name)

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell centres along Δf and Δr: c = mid + half · sign(u) |u|^p, u evenly spaced in
        [−1, 1] (p = ``spacing``; p > 1 packs the cells near zero error, where the runs
        spend most of their time)."""

        def one(rng: tuple[float, float], n: int) -> np.ndarray:
            u = np.linspace(-1.0, 1.0, n)
            mid, half = (rng[0] + rng[1]) / 2.0, (rng[1] - rng[0]) / 2.0
            return mid + half * np.sign(u) * np.abs(u) ** self.spacing

        return one(self.df_range, self.n_cells[0]), one(self.dr_range, self.n_cells[1])


class TableRate:
    """σ(Δf, Δr) = table[nearest Δf centre, nearest Δr centre]; records visits."""

    def __init__(self, table: np.ndarray, df_c: np.ndarray, dr_c: np.ndarray, record: bool = False):
        self.table = table  # (n_df, n_dr)
        self._df_mid = ((df_c[1:] + df_c[:-1]) / 2.0).tolist()  # cell edges
        self._dr_mid = ((dr_c[1:] + dr_c[:-1]) / 2.0).tolist()
        self.record = record
        self.samples: list[tuple[float, float, int, int]] = []

    def reset(self) -> None:
        self.samples = []

    def cell(self, delta_f: float, delta_r: float) -> tuple[int, int]:
        """Indices of the nearest centre (inputs saturated to the ranges)."""
        return bisect.bisect(self._df_mid, delta_f), bisect.bisect(self._dr_mid, delta_r)

    def __call__(self, delta_f: float, delta_r: float) -> float:
        i, j = self.cell(delta_f, delta_r)
        if self.record:
            self.samples.append((delta_f, delta_r, i, j))
        return float(self.table[i, j])


def _runs(cfg: SigmaDataConfig) -> list[OneDConfig]:
    return [
        OneDConfig(
            surface=SURFACES[s],
            force=FORCES[f],
            stiffness=StiffnessSchedule(values=(k,)),
            duration=cfg.duration,
            dt=cfg.dt,
            record_every=max(1, round(1e-3 / cfg.dt)),
            servo=cfg.servo,
        )
        for s in cfg.surfaces
        for f in cfg.forces
        for k in cfg.k_e_values
    ]


def _cost_one(args: tuple[SigmaDataConfig, OneDConfig, np.ndarray, bool]) -> tuple[float, list]:
    cfg, one, table, record = args
    df_c, dr_c = cfg.centres()
    rate = TableRate(table, df_c, dr_c, record=record)
    ctl_cfg = cfg.controller.replace(dt=cfg.dt, k_e_design=max(one.stiffness.values))
    tr = simulate(one, ImpedanceController(ctl_cfg, rate))
    if tr.stop_reason:
        return float("inf"), rate.samples
    m = M.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints)
    j = m.iae / one.duration + cfg.overshoot_weight * m.overshoot + cfg.ss_weight * m.ss_error
    return j, rate.samples


class _Evaluator:
    """Total cost of a σ table over every run, optionally in a process pool."""

    def __init__(self, cfg: SigmaDataConfig) -> None:
        self.cfg = cfg
        self.runs = _runs(cfg)
        self.pool = concurrent.futures.ProcessPoolExecutor(cfg.workers) if cfg.workers > 1 else None
        self.evaluations = 0

    def __call__(self, table: np.ndarray, record: bool = False) -> tuple[float, list]:
        jobs = [(self.cfg, one, table, record) for one in self.runs]
        results = (
            list(self.pool.map(_cost_one, jobs)) if self.pool else [_cost_one(j) for j in jobs]
        )
        self.evaluations += 1
        return sum(r[0] for r in results), [s for r in results for s in r[1]]

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()


@dataclass(frozen=True)
class SigmaData:
    """Training set and its provenance."""

    X: np.ndarray  # (n, 2): (Δf [N], Δr [N/s]) with noise, saturated
    y: np.ndarray  # (n,): σ of the table cell
    X_clean: np.ndarray  # (n, 2) before noise
    table: np.ndarray  # (n_df, n_dr) the searched σ table
    visits: np.ndarray  # (n_df, n_dr) samples per cell
    cost_start: float  # J of the constant table (σ = sigma_start) [N]
    cost_best: float  # J of the searched table [N]
    evaluations: int
    wall: float  # [s]


def generate(cfg: SigmaDataConfig) -> SigmaData:
    """Search the σ table on whole runs and sample it (module docstring)."""
    t0 = time.perf_counter()
    ev = _Evaluator(cfg)
    try:
        table = np.full(cfg.n_cells, cfg.sigma_start)
        cost0, samples = ev(table, record=True)
        best = cost0
        for _ in range(cfg.sweeps):
            visits = _visits(samples, cfg.n_cells)
            for i, j in zip(*np.nonzero(visits), strict=True):  # every visited cell, in order
                for s in cfg.sigma_grid:
                    if s == table[i, j]:
                        continue
                    trial = table.copy()
                    trial[i, j] = s
                    c, _ = ev(trial)
                    if c < best - 1e-12:
                        best, table = c, trial
            best, samples = ev(table, record=True)
        visits = _visits(samples, cfg.n_cells)
    finally:
        ev.close()
    # cells no run visited keep the fixed rate: a few samples at their centres, so the ANFIS
    # does not extrapolate freely where the runs never went
    df_c, dr_c = cfg.centres()
    fill = [(df_c[i], dr_c[j], i, j) for i, j in zip(*np.nonzero(visits == 0), strict=True)]
    samples = samples + fill * cfg.fill_samples
    X_clean = np.array([(s[0], s[1]) for s in samples])  # (n, 2)
    y = np.array([table[s[2], s[3]] for s in samples])  # (n,)
    rng = np.random.default_rng(cfg.seed)
    spans = np.array([cfg.df_range[1] - cfg.df_range[0], cfg.dr_range[1] - cfg.dr_range[0]])
    lo = np.array([cfg.df_range[0], cfg.dr_range[0]])
    hi = np.array([cfg.df_range[1], cfg.dr_range[1]])
    X = np.clip(X_clean + rng.normal(0.0, 1.0, X_clean.shape) * cfg.noise_share * spans, lo, hi)
    return SigmaData(X, y, X_clean, table, visits, cost0, best, ev.evaluations,
                     time.perf_counter() - t0)  # fmt: skip


def _visits(samples: list, shape: tuple[int, int]) -> np.ndarray:
    v = np.zeros(shape, dtype=int)
    for _, _, i, j in samples:
        v[i, j] += 1
    return v


def arm_sigma_data(cfg: SigmaDataConfig) -> SigmaDataConfig:
    """The data config for the arm's loop: the arm scenarios' gains (docs/arm.md), a 5 ms
    first-order servo lag standing in for the position servo, a 1 kHz loop."""
    from avic.scenario import ARM_PID_P_AVIC

    return cfg.replace(
        controller=ARM_PID_P_AVIC,
        servo=ServoConfig(kind="lag", tau=0.005),
        dt=1e-3,
        sigma_grid=(0.0, 0.005, 0.01, 0.02, 0.05, 0.1),
    )


# ----------------------------------------------------------------------------------------
# training the ANFIS on the data


@dataclass(frozen=True, kw_only=True)
class SigmaModelConfig(Config):
    """The σ ANFIS and its training (defaults: the shipped 7 × 7 Gaussian model)."""

    n_mfs: int = param(7, lo=2, hi=15, doc="MFs per input (7: 49 rules)")
    mf: str = param("gaussian", choices=("gaussian", "bell", "triangular"), doc="MF type")
    epochs: int = param(100, lo=1, hi=10000, doc="hybrid-learning epochs")
    ridge: float = param(1e-6, lo=0.0, doc="ridge term of the consequent least squares")
    validation_share: float = param(0.2, lo=0.0, hi=0.9, doc="share of samples held out")
    sigma_max: float = param(0.5, lo=0.0, lo_open=True, hi=1.0, doc="output bound (paper: 0.5)")
    seed: int = param(0, lo=0, doc="seed of the train/validation split")


@dataclass(frozen=True)
class SigmaModel:
    """A trained σ model with its history and errors."""

    model: Anfis
    history: TrainHistory
    mae_train: float
    mae_val: float


def fit_sigma_model(
    data: SigmaData, data_cfg: SigmaDataConfig, cfg: SigmaModelConfig
) -> SigmaModel:
    """Jang's hybrid learning of σ(Δf, Δr) on the generated data."""
    rng = np.random.default_rng(cfg.seed)
    n = data.y.size
    perm = rng.permutation(n)
    n_val = round(cfg.validation_share * n)
    iv, it = perm[:n_val], perm[n_val:]
    init = Anfis.grid(
        [data_cfg.df_range, data_cfg.dr_range],
        (cfg.n_mfs, cfg.n_mfs),
        cfg.mf,
        input_names=("delta_f", "delta_r"),
        output_name="sigma",
        output_bounds=(0.0, cfg.sigma_max),
    )
    # step in units of each input's span: Δf [N] and Δr [N/s] differ by two orders
    tc = TrainConfig(epochs=cfg.epochs, ridge=cfg.ridge, seed=cfg.seed, step_units="span",
                     select="validation" if n_val else "train")  # fmt: skip
    if n_val:
        model, hist = train(init, data.X[it], data.y[it], tc, X_val=data.X[iv], y_val=data.y[iv])
    else:
        model, hist = train(init, data.X, data.y, tc)
    mae_t = float(np.mean(np.abs(model.predict(data.X[it]) - data.y[it])))
    mae_v = (
        float(np.mean(np.abs(model.predict(data.X[iv]) - data.y[iv]))) if n_val else float("nan")
    )
    return SigmaModel(model, hist, mae_t, mae_v)


# ----------------------------------------------------------------------------------------
# the whole pipeline: data, the MF-count study (paper Figure 5), the shipped model

PAPER_MAE = {3: 0.0198, 5: 0.0177, 7: 0.0156, 9: 0.0150}  # Section 3.3


@dataclass(frozen=True)
class TrainingReport:
    """What ``avic train-anfis`` measured."""

    data: SigmaData
    models: dict[int, SigmaModel]  # MFs per input -> trained model
    principle: list[tuple[str, int, float]]  # (|Δf| bin, samples, mean σ target)
    wall: float  # [s]


def principle_check(data: SigmaData) -> list[tuple[str, int, float]]:
    """Mean σ target by |Δf| bin: the paper wants small σ at large errors."""
    edges = (0.0, 0.05, 0.2, 0.5, 1.0, np.inf)
    af = np.abs(data.X_clean[:, 0])
    rows = []
    for a, b in itertools.pairwise(edges):
        sel = (af >= a) & (af < b)
        label = f"[{a:g}, {b:g}) N" if np.isfinite(b) else f">= {a:g} N"
        rows.append(
            (label, int(sel.sum()), float(data.y[sel].mean()) if sel.any() else float("nan"))
        )
    return rows


def run_training(data_cfg: SigmaDataConfig, model_cfg: SigmaModelConfig,
                 mf_counts: tuple[int, ...] = (3, 5, 7, 9)) -> TrainingReport:  # fmt: skip
    """Generate the data once, train one model per MF count."""
    t0 = time.perf_counter()
    data = generate(data_cfg)
    counts = tuple(dict.fromkeys((*mf_counts, model_cfg.n_mfs)))
    models = {n: fit_sigma_model(data, data_cfg, model_cfg.replace(n_mfs=n)) for n in counts}
    return TrainingReport(data, models, principle_check(data), time.perf_counter() - t0)


def report_markdown(rep: TrainingReport, data_cfg: SigmaDataConfig, n_default: int) -> str:
    """The training report: data, principle check, MF-count study."""
    d = rep.data
    df_c, dr_c = data_cfg.centres()
    lines = [
        "# ANFIS for the update rate σ: training report",
        "",
        f"Generated by `avic train-anfis` in {rep.wall:.1f} s ({d.evaluations} table evaluations "
        f"of {len(_runs(data_cfg))} runs each). Method: docs/anfis-training.md.",
        "",
        f"Cost of the runs with σ = {data_cfg.sigma_start:g} everywhere: {d.cost_start:.3f} N; "
        f"with the searched table: {d.cost_best:.3f} N. Samples: {d.y.size}.",
        "",
        "## The searched σ table (rows: Δf centre [N], columns: Δr centre [N/s]; visits in brackets)",
        "",
        "| Δf \\ Δr | " + " | ".join(f"{c:.3g}" for c in dr_c) + " |",
        "|---" * (len(dr_c) + 1) + "|",
    ]
    for i, c in enumerate(df_c):
        cells = [f"{d.table[i, j]:.3g} ({d.visits[i, j]})" for j in range(len(dr_c))]
        lines.append(f"| {c:.3g} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## The paper's design principle against the data",
        "",
        "| \\|Δf\\| | samples | mean σ target |",
        "|---|---|---|",
        *[f"| {label} | {n} | {s:.4f} |" for label, n, s in rep.principle],
        "",
        "## MF-count study (paper Figure 5): mean absolute error of σ",
        "",
        "| MFs per input | rules | MAE train | MAE validation | paper |",
        "|---|---|---|---|---|",
    ]
    for n, sm in sorted(rep.models.items()):
        paper = PAPER_MAE.get(n)
        lines.append(
            f"| {n}{' (shipped)' if n == n_default else ''} | {n * n} | {sm.mae_train:.4f} | "
            f"{sm.mae_val:.4f} | {paper if paper is not None else '—'} |"
        )
    lines += [
        "",
        "Our targets come from a searched table, not the paper's (unpublished) data, so the "
        "absolute MAE is not comparable; the trend with the MF count is. Rule surfaces: "
        "`rule_surface_<n>mf.png`.",
        "",
    ]
    return "\n".join(lines)


def plot_rule_surfaces(rep: TrainingReport, data_cfg: SigmaDataConfig, out_dir: Path) -> list[Path]:
    """σ(Δf, Δr) surfaces in the style of the paper's Figure 5."""
    from avic.plots import plt, save_figure

    paths = []
    f = np.linspace(*data_cfg.df_range, 61)
    r = np.linspace(*data_cfg.dr_range, 61)
    F, R = np.meshgrid(f, r)
    for n, sm in sorted(rep.models.items()):
        S = sm.model.predict(np.column_stack([F.ravel(), R.ravel()])).reshape(F.shape)
        fig = plt.figure(figsize=(6, 4.5))
        ax = fig.add_subplot(projection="3d")
        ax.plot_surface(F, R, S, cmap="viridis", linewidth=0)
        ax.set(xlabel="Δf [N]", ylabel="Δr [N/s]", zlabel="σ", title=f"{n} MFs per input")
        p = out_dir / f"rule_surface_{n}mf.png"
        save_figure(fig, p)
        paths.append(p)
    return paths


def write_training(out_dir: Path, data_cfg: SigmaDataConfig, model_cfg: SigmaModelConfig,
                   mf_counts: tuple[int, ...] = (3, 5, 7, 9), plots: bool = True,
                   install: bool = False, builtin: str = "builtin") -> TrainingReport:  # fmt: skip
    """Run the pipeline; write the model, the report and the rule surfaces into out_dir.

    With ``install`` the model also replaces the shipped one named ``builtin``.
    """
    rep = run_training(data_cfg, model_cfg, mf_counts)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = rep.models[model_cfg.n_mfs].model
    model.save(out_dir / "sigma_anfis.json")
    write_text(out_dir / "report.md", report_markdown(rep, data_cfg, model_cfg.n_mfs))
    if plots:
        plot_rule_surfaces(rep, data_cfg, out_dir)
    if install:
        from avic.controllers.anfis_rate import builtin_model_path

        model.save(builtin_model_path(builtin))
    return rep
