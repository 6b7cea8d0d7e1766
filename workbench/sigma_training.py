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
   Options: closing-error blocks before the cells (``block_moves``, ``block_sides``),
   no single cells (``cell_moves``), and the ``objective``: the summed J under the guard
   (shipped) or the count of runs no worse / better than fixed σ first (:func:`search_key`).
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
import dataclasses
import itertools
import math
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
)


@dataclass(frozen=True, kw_only=True)
class SigmaDataConfig(Config):
    """How the σ training data are generated (defaults: the shipped model).

    The runs are drawn at random from scenario families that contain none of the paper's
    evaluation cases (:func:`training_runs`; docs/anfis-training.md): random surfaces,
    force profiles (steps, ramps, sinusoids), stiffnesses and stiffness jumps, gains around
    Table 1, and the sensor noise model on the measured force.
    """

    n_runs: int = param(12, lo=1, hi=1000, doc="random training runs")
    family_seed: int = param(1, lo=0, doc="seed of the random scenario families")
    duration: float = param(1.2, lo=0.1, hi=60.0, unit="s", doc="length of each run")
    dt: float = param(
        1e-4, lo=1e-6, hi=1e-3, unit="s",
        doc="1-D loop period (halved per run until dt (b + k_e k_d) / m <= 1.2)",
    )  # fmt: skip
    k_e_range: tuple[float, float] = param(
        (6000.0, 14000.0), lo=100.0, hi=1e6, unit="N/m", doc="environment stiffness k_e"
    )
    jump_share: float = param(0.3, lo=0.0, hi=1.0, doc="share of runs with a stiffness jump")
    jump_factor: tuple[float, float] = param(
        (0.6, 1.5), lo=0.1, hi=10.0, doc="k_e after a jump / before"
    )
    k_p_range: tuple[float, float] = param((3.2, 4.8), lo=0.0, doc="k_p of the runs")
    k_d_range: tuple[float, float] = param((0.5, 2.2), lo=0.0, unit="s", doc="k_d of the runs")
    force_range: tuple[float, float] = param(
        (10.0, 40.0), lo=0.0, hi=500.0, unit="N", doc="force levels of the runs"
    )
    gap_range: tuple[float, float] = param(
        (0.004, 0.016), lo=0.0, hi=1.0, unit="m", doc="initial gap to the surface"
    )
    sensor_noise: float = param(
        0.02, lo=0.0, unit="N", doc="std of the measured-force noise (sensor model)"
    )
    sensor_tau: float = param(
        0.002, lo=0.0, lo_open=True, unit="s", doc="correlation time of the sensor noise"
    )
    n_cells: tuple[int, int] = param((7, 7), lo=2, hi=25, doc="table cells along Δf and Δr")
    sigma_grid: tuple[float, ...] = param(
        (0.0, 0.005, 0.01, 0.03, 0.1, 0.2), lo=0.0, hi=1.0, doc="σ tried in each cell"
    )
    sigma_start: float = param(0.01, lo=0.0, hi=1.0, doc="σ of every cell before the search")
    sweeps: int = param(1, lo=1, hi=20, doc="coordinate-descent sweeps over the cells")
    guard: bool = param(
        True,
        doc="accept a cell change only if no run's overshoot or ss error gets worse than "
        "with the fixed rate σ_start (by more than guard_tol)",
    )
    guard_tol: float = param(
        0.005, lo=0.0, hi=1.0, unit="N", doc="slack of the guard on overshoot and ss error"
    )
    ss_window: float = param(
        0.6, lo=0.05, hi=60.0, unit="s",
        doc="window at the end of each run over which the search scores the steady-state "
        "error (longer than the metrics' 0.2 s, so a sinusoidal force is scored over about "
        "a period, not at one phase)",
    )  # fmt: skip
    max_jumps: int = param(
        2, lo=1, hi=3, doc="stiffness jumps in a run that has jumps (1 to max_jumps)"
    )
    block_moves: bool = param(
        False, doc="try the closing-error blocks (closing_blocks) before the single cells"
    )
    block_sides: str = param(
        "both",
        choices=("both", "approach"),
        doc='closing-error blocks of both signs, or only "approach" ones (Δf > 0 closing: '
        "the measured force rising towards f_d, the paper's initial control phase)",
    )
    cell_moves: bool = param(
        True, doc="try every visited cell alone (after the blocks, if block_moves)"
    )
    objective: str = param(
        "cost",
        choices=("cost", "count"),
        doc='what the search minimises: "cost" the summed J (under the guard); "count" '
        "lexicographically: most runs no worse than fixed σ, then most runs better (the "
        "validation verdict's rule, avic.metrics.no_worse), then the summed J",
    )
    steady_box: tuple[float, float] = param(
        (0.0, 0.0),
        lo=0.0,
        unit="N, N/s",
        doc="(a_f, a_r): the steady-state region |Δf| <= a_f and |Δr| <= a_r, where σ is "
        "σ_start by construction: the search's table rate returns it there, the samples "
        "there get it as target and the ANFIS is pinned to it (SigmaModelConfig.pin_grid); "
        "(0, 0): no such region (the shipped paper-loop model)",
    )
    overshoot_weight: float = param(2.0, lo=0.0, doc="w_o")
    ss_weight: float = param(10.0, lo=0.0, doc="w_ss")
    df_range: tuple[float, float] = param((-2.0, 2.0), unit="N", doc="Δf input range")
    dr_range: tuple[float, float] = param((-100.0, 100.0), unit="N/s", doc="Δr input range")
    fill_samples: int = param(
        5, lo=0, hi=1000, doc="samples of σ_start at each unvisited cell centre"
    )
    spacing: float = param(3.0, lo=1.0, hi=5.0, doc="p of the cell spacing (1: even)")
    noise_share: float = param(
        0.01, lo=0.0, hi=0.5, doc="Gaussian input noise std as a share of each input's range"
    )
    seed: int = param(0, lo=0, doc="seed of the input noise")
    workers: int = param(2, lo=1, hi=64, doc="processes (the result does not depend on it)")
    controller: PIDPAVICConfig = param(
        default_factory=PIDPAVICConfig,
        doc="base gains of the runs (k_p, k_d drawn per run; σ is what the search sets)",
    )
    servo: ServoConfig = param(default_factory=ServoConfig, doc="servo model of the runs")  # fmt: skip

    def check(self) -> None:
        for name in ("df_range", "dr_range", "k_e_range", "k_p_range", "k_d_range",
                     "force_range", "gap_range", "jump_factor"):  # fmt: skip
            lo, hi = getattr(self, name)
            if not hi >= lo:
                from avic.core.errors import ConfigError

                raise ConfigError(f"needs lo <= hi, got {(lo, hi)}", field=name)
        if not self.df_range[1] > self.df_range[0] or not self.dr_range[1] > self.dr_range[0]:
            from avic.core.errors import ConfigError

            raise ConfigError("needs lo < hi", field="df_range")

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell centres along Δf and Δr: c = mid + half · sign(u) |u|^p, u evenly spaced in
        [−1, 1] (p = ``spacing``; p > 1 packs the cells near zero error, where the runs
        spend most of their time)."""

        return (packed(self.df_range, self.n_cells[0], self.spacing),
                packed(self.dr_range, self.n_cells[1], self.spacing))  # fmt: skip


def packed(rng: tuple[float, float], n: int, p: float) -> np.ndarray:
    """n points over ``rng``: mid + half · sign(u)|u|^p, u evenly spaced in [−1, 1]."""
    u = np.linspace(-1.0, 1.0, n)
    mid, half = (rng[0] + rng[1]) / 2.0, (rng[1] - rng[0]) / 2.0
    out = mid + half * np.sign(u) * np.abs(u) ** p
    out[0], out[-1] = rng  # exactly the range ends
    return out


def initial_model(data_cfg: SigmaDataConfig, n_mfs: int, kinds: tuple[str, str],
                  sigma_max: float) -> Anfis:  # fmt: skip
    """The initial σ ANFIS: MFs at the packed centres of the data's cells (where the runs
    spend their time: most MFs near zero error), neighbours crossing at μ = ½."""
    from avic.anfis import GaussianMFs, InputMFs, TriangularPartition
    from avic.anfis.mf import MF_CLASSES, mf_kind

    inputs: list[InputMFs] = []
    for rng, kind in zip((data_cfg.df_range, data_cfg.dr_range), kinds, strict=True):
        c = packed(rng, n_mfs, data_cfg.spacing)
        k = mf_kind(kind)
        if k == "triangular":
            inputs.append(TriangularPartition(c))
        elif k == "gaussian":
            gaps = np.diff(c)
            half = 0.5 * np.minimum(np.r_[gaps[0], gaps], np.r_[gaps, gaps[-1]])
            inputs.append(GaussianMFs(c, half / math.sqrt(2.0 * math.log(2.0))))
        else:
            inputs.append(MF_CLASSES[str(k)].evenly(rng[0], rng[1], n_mfs))
    return Anfis(inputs, input_ranges=[data_cfg.df_range, data_cfg.dr_range],
                 input_names=("delta_f", "delta_r"), output_name="sigma",
                 output_bounds=(0.0, sigma_max))  # fmt: skip


class TableRate:
    """σ(Δf, Δr) = table[nearest Δf centre, nearest Δr centre]; records visits. With
    ``steady`` = (a_f, a_r, σ_0): σ_0 wherever |Δf| <= a_f and |Δr| <= a_r."""

    def __init__(self, table: np.ndarray, df_c: np.ndarray, dr_c: np.ndarray, record: bool = False,
                 steady: tuple[float, float, float] | None = None):  # fmt: skip
        self.table = table  # (n_df, n_dr)
        self.steady = steady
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
        st = self.steady
        if st is not None and abs(delta_f) <= st[0] and abs(delta_r) <= st[1]:
            return st[2]
        return float(self.table[i, j])


@dataclass(frozen=True)
class TrainingRun:
    """One random training scenario: the 1-D run, its gains and its sensor-noise seed."""

    label: str
    one: OneDConfig
    k_p: float
    k_d: float
    noise_seed: int


def _surface(
    rng: np.random.Generator, gap: float
) -> tuple[str, PlaneProfile | SlopeProfile | SinusoidProfile | ComplexProfile]:
    kind = str(rng.choice(["plane", "slope", "sinusoid", "complex"]))
    if kind == "plane":
        return kind, PlaneProfile(gap=gap)
    if kind == "slope":
        return kind, SlopeProfile(gap=gap, rate=float(rng.uniform(-0.008, 0.008)))
    if kind == "sinusoid":
        return kind, SinusoidProfile(gap=gap, amplitude=float(rng.uniform(0.0005, 0.003)),
                                     frequency=float(rng.uniform(0.3, 2.0)))  # fmt: skip
    return kind, ComplexProfile(
        gap=gap, rate=float(rng.uniform(-0.005, 0.005)), a1=float(rng.uniform(0.0005, 0.003)),
        f1=float(rng.uniform(0.2, 1.0)), a2=float(rng.uniform(0.0, 0.001)),
        f2=float(rng.uniform(1.5, 4.0)),
    )  # fmt: skip


def _force(rng: np.random.Generator, cfg: SigmaDataConfig) -> tuple[str, ForceProfile]:
    lo, hi = cfg.force_range
    kind = str(rng.choice(["constant", "steps", "ramp", "sine"]))
    level = float(rng.uniform(lo, hi))
    if kind == "constant":
        return kind, ForceProfile(offset=(level,))
    if kind == "steps":
        n = int(rng.integers(2, 4))
        times = tuple(sorted(float(t) for t in rng.uniform(0.3, cfg.duration - 0.2, n - 1)))
        return kind, ForceProfile(offset=tuple(float(v) for v in rng.uniform(lo, hi, n)),
                                  times=times)  # fmt: skip
    if kind == "ramp":  # a quarter sine over the run: from start up to level, smooth ends
        start = float(rng.uniform(0.5, 0.8)) * level  # offset >= amplitude (never pulling)
        return kind, ForceProfile(offset=(start,), amplitude=(level - start,),
                                  omega=(math.pi / (2.0 * cfg.duration),))  # fmt: skip
    amp = float(rng.uniform(0.1, 0.4)) * level
    return kind, ForceProfile(offset=(level,), amplitude=(amp,),
                              omega=(float(rng.uniform(1.0, 6.0)),))  # fmt: skip


def training_runs(cfg: SigmaDataConfig) -> list[TrainingRun]:
    """The random training scenarios (seeded by ``family_seed``).

    Surface: plane, slope, sinusoid or complex with random parameters; force: constant,
    2–3 steps, ramp or sinusoid at random levels in ``force_range``; k_e uniform in
    ``k_e_range``, with a jump by ``jump_factor`` at a random time in a share of the runs;
    k_p, k_d uniform in their ranges (Table 1's 4 and 2 and Figure 12's values are inside,
    never drawn exactly); the initial gap uniform in ``gap_range``. The paper's evaluation
    cases are not among them (tested: :func:`paper_case_distance`).
    """
    rng = np.random.default_rng(cfg.family_seed)
    runs = []
    for i in range(cfg.n_runs):
        gap = float(rng.uniform(*cfg.gap_range))
        s_kind, surface = _surface(rng, gap)
        f_kind, force = _force(rng, cfg)
        k_e = float(rng.uniform(*cfg.k_e_range))
        if rng.uniform() < cfg.jump_share:
            n_j = int(rng.integers(1, cfg.max_jumps + 1))
            values = [k_e]
            for _ in range(n_j):
                values.append(values[-1] * float(rng.uniform(*cfg.jump_factor)))
            times = sorted(float(t) for t in rng.uniform(0.4, cfg.duration - 0.3, n_j))
            stiff = StiffnessSchedule(values=tuple(values), times=tuple(times))
        else:
            stiff = StiffnessSchedule(values=(k_e,))
        k_p = float(rng.uniform(*cfg.k_p_range))
        k_d = float(rng.uniform(*cfg.k_d_range))
        # the loop period: dt (b + k_e k_d) / m <= 1.2 (docs/paper-choices.md: coarser loops
        # of Table 1's gains are inaccurate, and unstable from about 2), halving cfg.dt
        c = cfg.controller
        dt = cfg.dt
        while dt * (c.b + max(stiff.values) * k_d) / c.m > 1.2 and dt > cfg.dt / 16:
            dt /= 2.0
        one = OneDConfig(surface=surface, force=force, stiffness=stiff, duration=cfg.duration,
                         dt=dt, record_every=max(1, round(1e-3 / dt)), servo=cfg.servo)  # fmt: skip
        label = (f"{s_kind}/{f_kind}/k_e {k_e:.0f}{'+jump' if len(stiff.values) > 1 else ''}"
                 f"/k_p {k_p:.2f}/k_d {k_d:.2f}")  # fmt: skip
        runs.append(TrainingRun(label, one, k_p, k_d, cfg.seed * 100003 + i))
    return runs


def _runs(cfg: SigmaDataConfig) -> list[TrainingRun]:
    return training_runs(cfg)


class NoisySensorController(ImpedanceController):
    """The controller fed the measured force f_e + n: n Gaussian, first-order correlated
    with time constant τ (AR(1): n_k = a n_{k−1} + √(1 − a²) s ξ_k, a = exp(−dt/τ)), std s."""

    def __init__(self, config: PIDPAVICConfig, rate: object, std: float, tau: float,
                 seed: int) -> None:  # fmt: skip
        self._noise_a = math.exp(-config.dt / tau)
        self._noise_s = std * math.sqrt(1.0 - self._noise_a * self._noise_a)
        self._noise_std = std
        self._noise_seed = seed
        self._noise = 0.0
        super().__init__(config, rate)  # type: ignore[arg-type]  # (calls reset)

    def reset(self, e0: float = 0.0) -> None:
        super().reset(e0)
        self._noise_rng = np.random.default_rng(self._noise_seed)
        self._noise_buf = self._noise_rng.standard_normal(4096)
        self._noise_i = 0
        self._noise = (
            self._noise_std * float(self._noise_rng.standard_normal()) if self._noise_std else 0.0
        )

    def step(self, f_d: float, f_e: float) -> float:
        if self._noise_std:
            if self._noise_i == 4096:
                self._noise_buf = self._noise_rng.standard_normal(4096)
                self._noise_i = 0
            self._noise = self._noise_a * self._noise + self._noise_s * float(
                self._noise_buf[self._noise_i]
            )
            self._noise_i += 1
            f_e = f_e + self._noise
        return super().step(f_d, f_e)


def run_controller_config(cfg: SigmaDataConfig, run: TrainingRun) -> PIDPAVICConfig:
    """The PID-P-AVIC config of a training run (σ is what the rate source sets)."""
    return cfg.controller.replace(dt=run.one.dt, k_p=run.k_p, k_d=run.k_d,
                                  k_e_design=max(run.one.stiffness.values))  # fmt: skip


@dataclass(frozen=True)
class RunCost:
    """One training run's score under a σ table (true force)."""

    j: float  # IAE / duration + w_o overshoot + w_ss ss_error [N]
    overshoot: float  # [N]
    ss_error: float  # mean |f − f_d| over the last ``ss_window`` [N]
    samples: list  # (Δf, Δr, i, j) at every adaptation instant when recording


def _cost_one(args: tuple[SigmaDataConfig, TrainingRun, np.ndarray, bool]) -> RunCost:
    cfg, run, table, record = args
    one = run.one
    df_c, dr_c = cfg.centres()
    rate = TableRate(table, df_c, dr_c, record=record, steady=steady_region(cfg))
    ctl = NoisySensorController(run_controller_config(cfg, run), rate, cfg.sensor_noise,
                                cfg.sensor_tau, run.noise_seed)  # fmt: skip
    tr = simulate(one, ctl)
    if tr.stop_reason:
        return RunCost(math.inf, math.inf, math.inf, rate.samples)
    m = M.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints)
    tail = tr.t >= tr.t[-1] - cfg.ss_window
    ss = float(np.mean(np.abs(tr.f_true[tail] - tr.fd_raw[tail])))
    j = m.iae / one.duration + cfg.overshoot_weight * m.overshoot + cfg.ss_weight * ss
    return RunCost(j, m.overshoot, ss, rate.samples)


class _Evaluator:
    """Total cost of a σ table over every run, optionally in a process pool."""

    def __init__(self, cfg: SigmaDataConfig) -> None:
        self.cfg = cfg
        self.runs = _runs(cfg)
        self.pool = concurrent.futures.ProcessPoolExecutor(cfg.workers) if cfg.workers > 1 else None
        self.evaluations = 0

    def per_run(self, table: np.ndarray, record: bool = False) -> list[RunCost]:
        jobs = [(self.cfg, one, table, record) for one in self.runs]
        self.evaluations += 1
        return list(self.pool.map(_cost_one, jobs)) if self.pool else [_cost_one(j) for j in jobs]

    def __call__(self, table: np.ndarray, record: bool = False) -> tuple[float, list]:
        results = self.per_run(table, record)
        return sum(r.j for r in results), [s for r in results for s in r.samples]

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
        base = ev.per_run(table, record=True)  # the fixed rate σ_start: the guard's reference
        cost0 = sum(r.j for r in base)
        samples = [s for r in base for s in r.samples]
        for _ in range(cfg.sweeps):
            visits = _visits(samples, cfg.n_cells)
            # block moves first (a whole region at once), then every visited cell, in order
            moves: list[np.ndarray | tuple[int, int]] = []
            moves += closing_blocks(cfg) if cfg.block_moves else []
            if cfg.cell_moves:
                moves += [(int(i), int(j)) for i, j in zip(*np.nonzero(visits), strict=True)]
            best_key = search_key(base, base, cfg)
            for where in moves:
                for s in cfg.sigma_grid:
                    if np.all(table[where] == s):
                        continue
                    trial = table.copy()
                    trial[where] = s
                    res = ev.per_run(trial)
                    key = search_key(res, base, cfg)
                    if _improves(key, best_key) and (
                        not cfg.guard or _guarded(res, base, cfg.guard_tol)
                    ):
                        best_key, table = key, trial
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
    st = steady_region(cfg)
    if st is not None:  # the steady-state region's target is σ_start, as the search ran it
        y[(np.abs(X_clean[:, 0]) <= st[0]) & (np.abs(X_clean[:, 1]) <= st[1])] = st[2]
    rng = np.random.default_rng(cfg.seed)
    spans = np.array([cfg.df_range[1] - cfg.df_range[0], cfg.dr_range[1] - cfg.dr_range[0]])
    lo = np.array([cfg.df_range[0], cfg.dr_range[0]])
    hi = np.array([cfg.df_range[1], cfg.dr_range[1]])
    X = np.clip(X_clean + rng.normal(0.0, 1.0, X_clean.shape) * cfg.noise_share * spans, lo, hi)
    return SigmaData(X, y, X_clean, table, visits, cost0, best, ev.evaluations,
                     time.perf_counter() - t0)  # fmt: skip


def steady_region(cfg: SigmaDataConfig) -> tuple[float, float, float] | None:
    """(a_f [N], a_r [N/s], σ_start) of the steady-state region, or None if it is off."""
    a_f, a_r = cfg.steady_box
    return (a_f, a_r, cfg.sigma_start) if a_f > 0.0 and a_r > 0.0 else None


def steady_pins(cfg: SigmaDataConfig, n: int) -> tuple[tuple[float, float, float], ...]:
    """n × n points over the steady-state region, each with the value σ_start: the ANFIS's
    equality constraints (``TrainConfig.consequent_pins``); () if the region is off."""
    st = steady_region(cfg)
    if st is None:
        return ()
    f, r = np.linspace(-st[0], st[0], n), np.linspace(-st[1], st[1], n)
    return tuple((float(a), float(b), st[2]) for a in f for b in r)


def closing_blocks(cfg: SigmaDataConfig) -> list[np.ndarray]:
    """The block moves of the search: regions where the error is large **and closing**
    (Δf and Δr of opposite signs, |Δf| ≥ a row centre, |Δr| ≥ a column centre), largest
    first, each as a boolean mask of the table. One cell at a time the search cannot find
    "no adaptation while the proportional path is closing a large error" (the paper's
    initial-phase principle): a single cell changes only a sliver of a transient, so its
    gain is small against the noise of the runs; a block changes the whole phase."""
    df_c, dr_c = cfg.centres()
    rows = [i for i in range(df_c.size) if df_c[i] > 0.0]  # Δf ≥ df_c[i]
    cols = [j for j in reversed(range(dr_c.size)) if dr_c[j] < 0.0]  # Δr ≤ dr_c[j]
    row, col = np.indices((df_c.size, dr_c.size))  # (n_df, n_dr) each
    out = []
    for i in rows:
        for j in cols:
            pos = (row >= i) & (col <= j)  # Δf > 0 and falling: f_e rising towards f_d
            neg = (row <= df_c.size - 1 - i) & (col >= dr_c.size - 1 - j)  # the mirror image
            out += [pos] if cfg.block_sides == "approach" else [pos, neg]
    return out


def search_key(res: list[RunCost], base: list[RunCost], cfg: SigmaDataConfig) -> tuple[float, ...]:
    """What the search maximises for a table whose runs scored ``res`` (``base``: the fixed
    rate σ_start). ``objective`` "cost": (−J,). "count": (runs no worse than fixed σ, runs
    better, −J), compared lexicographically: the validation verdict's rule applied to the
    training runs (overshoot and the ss error over ``ss_window``, tolerance of
    :func:`avic.metrics.no_worse`), so a table that trades one run's steady state for a
    lower total is refused, and among tables that keep every run no worse the one that
    improves the most runs wins before the one with the lowest summed cost."""
    j = -sum(r.j for r in res)
    if cfg.objective == "cost":
        return (j,)
    runs = [Comparison("", b.overshoot, r.overshoot, b.ss_error, r.ss_error)
            for r, b in zip(res, base, strict=True)]  # fmt: skip
    return (float(sum(c.no_worse() for c in runs)), float(sum(c.better() for c in runs)), j)


def _improves(key: tuple[float, ...], best: tuple[float, ...]) -> bool:
    """Lexicographically larger, the last entry (−J) by more than 1e-12 N."""
    head, best_head = key[:-1], best[:-1]
    if head != best_head:
        return head > best_head
    return key[-1] > best[-1] + 1e-12


def _guarded(res: list[RunCost], base: list[RunCost], tol: float) -> bool:
    """True when no run's overshoot or ss error is worse than the fixed rate's by more
    than ``tol`` [N]: the search may only trade within what fixed σ already achieves, so
    the learned rate is no worse than fixed σ on any training run (the held-out target of
    docs/anfis-training.md, imposed on the training runs)."""
    return all(r.overshoot <= b.overshoot + tol and r.ss_error <= b.ss_error + tol
               for r, b in zip(res, base, strict=True))  # fmt: skip


def _visits(samples: list, shape: tuple[int, int]) -> np.ndarray:
    v = np.zeros(shape, dtype=int)
    for _, _, i, j in samples:
        v[i, j] += 1
    return v


# ----------------------------------------------------------------------------------------
# the validation family: where the configuration of the pipeline is chosen

VALIDATION_SEED = 2
"""``family_seed`` of the validation family. The pipeline's options (grid, windows,
weights, ...) are chosen on it, never on the paper's tables (the held-out test) and never on
the seeds the tests judge the shipped model on (12345, 777)."""

VALIDATION_SIZE = (48, 6, 4)
"""(runs, trend runs, noise realisations) of the validation verdict: 48 runs × 4 sensor-noise
realisations = 192 comparisons, the trends on 6 × 4 sweeps (docs/anfis-training.md: with 24
runs × 1 the count moved by about ±2 between models that differ by less)."""

FIG12_GAINS = (("k_p", (3.5, 4.0, 4.5)), ("k_d", (0.6, 0.8, 1.0)))
"""The gain sweeps of the paper's Figure 12, repeated on validation runs."""


@dataclass(frozen=True)
class Comparison:
    """One validation run: the σ ANFIS against the fixed rate (true force, metrics of
    docs/metrics.md, the held-out table's rule of "no worse": :func:`avic.metrics.no_worse`)."""

    label: str
    overshoot_fixed: float  # [N]
    overshoot_anfis: float  # [N]
    ss_fixed: float  # [N]
    ss_anfis: float  # [N]

    def no_worse(self) -> bool:
        return M.no_worse(self.overshoot_anfis, self.overshoot_fixed) and M.no_worse(
            self.ss_anfis, self.ss_fixed
        )

    def better(self) -> bool:
        return self.no_worse() and (
            M.clearly_better(self.overshoot_anfis, self.overshoot_fixed)
            or M.clearly_better(self.ss_anfis, self.ss_fixed)
        )


@dataclass(frozen=True)
class Validation:
    """The validation family's verdict on one model."""

    rows: list[Comparison]
    trends: dict[str, tuple[int, int]]  # Figure 12 trend -> (runs where it holds, runs)

    @property
    def n_no_worse(self) -> int:
        return sum(r.no_worse() for r in self.rows)

    @property
    def n_better(self) -> int:
        return sum(r.better() for r in self.rows)

    def score(self, better_share: float = 0.75) -> tuple[bool, int, int, int]:
        """What selection maximises, in order: whether the model is better than fixed σ on
        at least ``better_share`` of the runs (the held-out target's "better on at least
        three quarters"), runs no worse, runs better, trends held. Without the first entry
        a model that is nearly fixed σ would win (it is no worse everywhere and better
        nowhere: measured, 24 of 24 no worse and 2 better, docs/anfis-training.md)."""
        return (self.n_better >= better_share * len(self.rows), self.n_no_worse,
                self.n_better, sum(h for h, _ in self.trends.values()))  # fmt: skip


def validation_runs(cfg: SigmaDataConfig, n_runs: int = 24) -> list[TrainingRun]:
    """The validation family: the training family's generator with :data:`VALIDATION_SEED`,
    2 s runs (the tables' length, so the metrics' windows are the tables')."""
    return training_runs(cfg.replace(family_seed=VALIDATION_SEED, n_runs=n_runs, duration=2.0))


def _run_metrics(cfg: SigmaDataConfig, run: TrainingRun, ctl_cfg: PIDPAVICConfig) -> M.Metrics:
    rate = ctl_cfg.rate_source()  # fixed σ or the ANFIS
    ctl = NoisySensorController(ctl_cfg, rate, cfg.sensor_noise, cfg.sensor_tau, run.noise_seed)
    tr = simulate(run.one, ctl)
    return M.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints)


def validate(model_path: str, cfg: SigmaDataConfig, n_runs: int = 24,
             trend_runs: int = 6, noise_seeds: int = 1) -> Validation:  # fmt: skip
    """Judge a σ model file on the validation family, with the family's sensor noise:
    per run, PID-P-ANFIS-AVIC against PID-P-AVIC with σ = ``sigma_start`` (same gains), and
    the Figure 12 trends (a larger k_p overshoots less and settles sooner, a larger k_d
    overshoots more) with the Figure 12 gain values on the first ``trend_runs`` runs.

    ``noise_seeds``: each run (and each trend sweep) is repeated with that many sensor-noise
    realisations (:func:`noise_variant`; the first is the run's own), each one a row of the
    verdict: one realisation per run moves the count by about ±2 of 24 between models that
    differ by less, so a variant could not be told from noise. The runs go to
    ``cfg.workers`` processes (the result does not depend on it)."""
    runs = validation_runs(cfg, n_runs)
    pairs = [noise_variant(run, s) for run in runs for s in range(noise_seeds)]
    jobs: list[_Job] = [(model_path, cfg, run, None, None) for run in pairs]
    sweeps = [noise_variant(run, s) for run in runs[:trend_runs] for s in range(noise_seeds)]
    jobs += [(model_path, cfg, run, g, v) for run in sweeps for g, vals in FIG12_GAINS
             for v in vals]  # fmt: skip
    if cfg.workers > 1:
        with concurrent.futures.ProcessPoolExecutor(cfg.workers) as pool:
            out = list(pool.map(_validation_job, jobs, chunksize=4))
    else:
        out = [_validation_job(j) for j in jobs]
    rows = []
    for run, (f, a) in zip(pairs, out[: len(pairs)], strict=True):
        assert f is not None  # a pair's job runs both controllers (_validation_job)
        rows.append(Comparison(run.label, f.overshoot, a.overshoot, f.ss_error, a.ss_error))
    held = {"k_p overshoot falls": 0, "k_p settling falls": 0, "k_d overshoot rises": 0}
    it = iter(out[len(pairs) :])
    for _ in sweeps:
        series = {g: [next(it)[1] for _ in vals] for g, vals in FIG12_GAINS}
        held["k_p overshoot falls"] += _monotone([m.overshoot for m in series["k_p"]], -1, 0.005)
        held["k_p settling falls"] += _monotone([m.settling_time for m in series["k_p"]], -1, 0.01)
        held["k_d overshoot rises"] += _monotone([m.overshoot for m in series["k_d"]], 1, 0.005)
    return Validation(rows, {k: (v, len(sweeps)) for k, v in held.items()})


def noise_variant(run: TrainingRun, k: int) -> TrainingRun:
    """The run with its k-th sensor-noise realisation (k = 0: the run itself)."""
    if k == 0:
        return run
    return dataclasses.replace(run, label=f"{run.label} [noise {k}]",
                               noise_seed=run.noise_seed + 1_000_003 * k)  # fmt: skip


_Job = tuple[str, "SigmaDataConfig", TrainingRun, str | None, float | None]


def _validation_job(args: _Job) -> tuple[M.Metrics | None, M.Metrics]:
    """One validation run: (fixed σ, ANFIS) metrics, or (None, ANFIS) for a gain sweep's
    point (``gain`` set to ``value``)."""
    from avic.controllers.anfis_rate import PIDPANFISAVICConfig

    model_path, cfg, run, gain, value = args
    base = run_controller_config(cfg, run)
    if gain is not None:
        base = base.replace(**{gain: value})
    fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(PIDPAVICConfig)}
    anfis = _run_metrics(cfg, run, PIDPANFISAVICConfig(**fields, model=model_path))
    if gain is not None:
        return None, anfis
    return _run_metrics(cfg, run, base.replace(sigma=cfg.sigma_start)), anfis


def _monotone(v: list[float], direction: int, tol: float) -> bool:
    """Whether v falls (direction −1) or rises (+1) step by step, within ``tol``."""
    return all(direction * (b - a) >= -tol for a, b in itertools.pairwise(v))


def validation_markdown(val: Validation) -> list[str]:
    """The validation family's table for the training report."""
    out = [
        f"## Validation family (family_seed {VALIDATION_SEED}; the pipeline's options are "
        "chosen here, not on the paper's tables)",
        "",
        f"PID-P-ANFIS-AVIC against fixed σ on {len(val.rows)} random 2 s runs (runs × "
        "sensor-noise realisations) with the family's sensor noise: **{val.n_no_worse} no worse, {val.n_better} better** "
        "(overshoot and ss error, tolerance 1 % or 5 mN; better on at least three quarters, "
        f"the selection rule's first test: {'met' if val.score()[0] else '**not met**'}). "
        "Figure 12 trends with the paper's "
        "gain values on validation runs: "
        + ", ".join(f"{k} on {h} of {n}" for k, (h, n) in val.trends.items())
        + ".",
        "",
        "| run | overshoot fixed σ [N] | overshoot ANFIS [N] | ss fixed σ [N] | ss ANFIS [N] "
        "| no worse | better |",
        "|---|---|---|---|---|---|---|",
    ]
    out += [f"| {r.label} | {r.overshoot_fixed:.3f} | {r.overshoot_anfis:.3f} | "
            f"{r.ss_fixed:.3f} | {r.ss_anfis:.3f} | {'yes' if r.no_worse() else '**no**'} | "
            f"{'yes' if r.better() else 'no'} |" for r in val.rows]  # fmt: skip
    return [*out, ""]


ARM_SIGMA_MAX = 0.05
"""σ_max of the arm's model: the arm loop's gains (m = 20 kg, k_d ≈ 0.2) have a much lower
Routh bound than Table 1's (0.114 at k_e = 5000 N/m with the nominal gains, 0.069 at the
worst corner of the training gains), so the paper loop's 0.25 would not be inside it."""


def arm_sigma_model(cfg: SigmaModelConfig) -> SigmaModelConfig:
    """The model config for the arm's loop: σ_max = :data:`ARM_SIGMA_MAX`."""
    return cfg.replace(sigma_max=ARM_SIGMA_MAX)


def arm_sigma_data(cfg: SigmaDataConfig) -> SigmaDataConfig:
    """The data config for the arm's loop: the arm scenarios' gains (docs/arm.md), a 5 ms
    first-order servo lag standing in for the position servo, a 1 kHz loop, the arm's
    sensor noise, and runs long enough to score the steady state under that noise."""
    from avic.scenario import ARM_PID_P_AVIC

    return cfg.replace(
        controller=ARM_PID_P_AVIC,
        servo=ServoConfig(kind="lag", tau=0.005),
        dt=1e-3,
        sigma_grid=(0.0, 0.005, 0.01, 0.02, 0.03, ARM_SIGMA_MAX),  # none above σ_max
        k_d_range=(0.1, 0.3),  # around the arm's k_d = 0.2
        k_e_range=(5000.0, 20000.0),  # the arm suites' surfaces (up to Table 6's 18 000 N/m)
        sensor_noise=0.2,  # the arm scenarios' F/T noise (ARM_SENSOR: 0.2 N) ...
        sensor_tau=1e-4,  # ... white at the 1 kHz loop (ARM_SENSOR has no low-pass)
        duration=2.5,  # the arm loop settles in about 0.7 s: 1.2 s runs end in transients
        ss_window=1.0,  # so the ss error under noise is scored over the last second
        block_moves=True,  # chosen on the arm's validation runs (docs/anfis-training.md)
    )


# ----------------------------------------------------------------------------------------
# training the ANFIS on the data


@dataclass(frozen=True, kw_only=True)
class SigmaModelConfig(Config):
    """The σ ANFIS and its training (defaults: the shipped 7 × 7 model).

    Membership functions: Gaussian on Δf, triangular on Δr (the paper combines the two;
    docs/anfis-training.md says why each input gets its kind).
    """

    n_mfs: int = param(7, lo=2, hi=15, doc="MFs per input (7: 49 rules)")
    mf: tuple[str, str] = param(
        ("gaussian", "triangular"),
        choices=("gaussian", "gbell", "bell", "triangular"),
        doc="MF kind of Δf and of Δr",
    )
    epochs: int = param(100, lo=1, hi=10000, doc="hybrid-learning epochs")
    ridge: float = param(1e-6, lo=0.0, doc="ridge term of the consequent least squares")
    validation_share: float = param(0.2, lo=0.0, hi=0.9, doc="share of samples held out")
    sigma_max: float = param(
        0.25, lo=0.0, lo_open=True, hi=1.0,
        doc="σ bound: every rule's consequent stays in [0, σ_max] on its support (a training "
        "constraint), so σ does on the whole input box; about half the Routh bound",
    )  # fmt: skip
    bounded: bool = param(True, doc="fit the consequents under the bound (else: only a clip)")
    pin_grid: int = param(
        9, lo=2, hi=51,
        doc="points per input of the grid over the data's steady-state region "
        "(SigmaDataConfig.steady_box) where the output is pinned to σ_start",
    )  # fmt: skip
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
    init = initial_model(data_cfg, cfg.n_mfs, cfg.mf, cfg.sigma_max)
    # step in units of each input's span: Δf [N] and Δr [N/s] differ by two orders
    tc = TrainConfig(epochs=cfg.epochs, ridge=cfg.ridge, seed=cfg.seed, step_units="span",
                     select="validation" if n_val else "train",
                     consequent_bounds=(0.0, cfg.sigma_max) if cfg.bounded else None,
                     consequent_pins=steady_pins(data_cfg, cfg.pin_grid) if cfg.bounded else ())  # fmt: skip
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
    routh_min: float = 0.5  # smallest Routh upper bound of σ over the training gains
    validation: Validation | None = None  # the validation family's verdict, if judged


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
    return TrainingReport(data, models, principle_check(data), time.perf_counter() - t0,
                          routh_min(data_cfg))  # fmt: skip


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
        "## Training runs (random families; none is a paper case)",
        "",
        f"Sensor noise on the measured force: Gaussian, std {data_cfg.sensor_noise:g} N, "
        f"correlation time {data_cfg.sensor_tau * 1e3:g} ms. Input noise on the ANFIS data: "
        f"Gaussian, {data_cfg.noise_share:.0%} of each input's range.",
        "",
        *[f"- {r.label} (dt {r.one.dt * 1e6:g} µs)" for r in _runs(data_cfg)],
        "",
        *safety_markdown(rep),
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
    if rep.validation is not None:
        lines += validation_markdown(rep.validation)
    return "\n".join(lines)


def sigma_box_extremes(model: Anfis, n: int = 201) -> tuple[float, float]:
    """Min and max of the unclipped σ on an n × n grid of the whole input box plus its
    edges and 2 000 random points (what the model can output: inputs are saturated)."""
    (f0, f1), (r0, r1) = model.input_ranges
    F, R = np.meshgrid(np.linspace(f0, f1, n), np.linspace(r0, r1, n))
    rng = np.random.default_rng(0)
    X = np.vstack([np.column_stack([F.ravel(), R.ravel()]),
                   np.column_stack([rng.uniform(f0, f1, 2000), rng.uniform(r0, r1, 2000)])])  # fmt: skip
    y = model.predict(X, clip=False)
    return float(y.min()), float(y.max())


def routh_min(data_cfg: SigmaDataConfig) -> float:
    """The smallest Routh upper bound of σ over the training gains and stiffnesses (corners
    of the k_p, k_d, k_e ranges, k_e up to the largest jumps)."""
    c = data_cfg.controller
    k_e_hi = data_cfg.k_e_range[1] * max(1.0, data_cfg.jump_factor[1]) ** data_cfg.max_jumps
    his = [
        c.replace(k_p=kp, k_d=kd).bounds(ke).hi
        for kp in data_cfg.k_p_range for kd in data_cfg.k_d_range
        for ke in (data_cfg.k_e_range[0], k_e_hi)
    ]  # fmt: skip
    return min(his)


def safety_markdown(rep: TrainingReport) -> list[str]:
    """σ over the whole input box against the bound and the Routh bound."""
    out = ["## σ over the whole input box (safety)", ""]
    bound = rep.routh_min
    for n, sm in sorted(rep.models.items()):
        lo, hi = sigma_box_extremes(sm.model)
        out.append(f"- {n} MFs: unclipped σ ∈ [{lo:.4f}, {hi:.4f}] over the box "
                   f"(bound {sm.model.output_bounds}; smallest Routh bound of the training "
                   f"gains {bound:.3f}: margin {1 - hi / bound:.0%})")  # fmt: skip
    out += [
        "",
        "Every rule's linear consequent is fitted under 0 ≤ f_j ≤ σ_max at the corners of the "
        "rule's support box (the whole Δf range × the rule's triangle on Δr), so σ, a convex "
        "combination of the f_j, stays in [0, σ_max] everywhere the saturated inputs can go; "
        "the clip at the output and the controller's Routh clip are a second guard. "
        "Surfaces: `rule_surface_<n>mf.png` (the Routh bound and σ_max drawn as planes).",
        "",
    ]
    return out


def plot_rule_surfaces(rep: TrainingReport, data_cfg: SigmaDataConfig, out_dir: Path) -> list[Path]:
    """σ(Δf, Δr) surfaces in the style of the paper's Figure 5."""
    from avic.plots import plt, save_figure

    paths = []
    f = np.linspace(*data_cfg.df_range, 61)
    r = np.linspace(*data_cfg.dr_range, 61)
    F, R = np.meshgrid(f, r)
    for n, sm in sorted(rep.models.items()):
        S = sm.model.predict(np.column_stack([F.ravel(), R.ravel()]), clip=False).reshape(F.shape)
        fig = plt.figure(figsize=(6, 4.5))
        ax = fig.add_subplot(projection="3d")
        ax.plot_surface(F, R, S, cmap="viridis", linewidth=0)
        top = sm.model.output_bounds[1] if sm.model.output_bounds else rep.routh_min
        for level, colour in ((rep.routh_min, "red"), (top, "orange")):
            ax.plot_surface(F, R, np.full_like(S, level), color=colour, alpha=0.15, linewidth=0)
        ax.set(xlabel="Δf [N]", ylabel="Δr [N/s]", zlabel="σ (unclipped)",
               title=f"{n} MFs per input: σ over the whole input box\n"
                     f"red: smallest Routh bound {rep.routh_min:.2f}, orange: σ_max")  # fmt: skip
        p = out_dir / f"rule_surface_{n}mf.png"
        save_figure(fig, p)
        paths.append(p)
    return paths


def write_training(out_dir: Path, data_cfg: SigmaDataConfig, model_cfg: SigmaModelConfig,
                   mf_counts: tuple[int, ...] = (3, 5, 7, 9), plots: bool = True,
                   install: bool = False, builtin: str = "builtin",
                   validation: tuple[int, ...] | None = VALIDATION_SIZE) -> TrainingReport:  # fmt: skip
    """Run the pipeline; write the model, the report and the rule surfaces into out_dir.

    ``validation``: (runs, trend runs[, noise realisations]) of the validation family the
    model is judged on (:func:`validate`; the report's last section), or None. With ``install`` the model also
    replaces the shipped one named ``builtin``.
    """
    rep = run_training(data_cfg, model_cfg, mf_counts)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = rep.models[model_cfg.n_mfs].model
    model.save(out_dir / "sigma_anfis.json")
    if validation is not None:
        val = validate(str(out_dir / "sigma_anfis.json"), data_cfg, *validation)
        rep = dataclasses.replace(rep, validation=val)
    write_text(out_dir / "report.md", report_markdown(rep, data_cfg, model_cfg.n_mfs))
    if plots:
        plot_rule_surfaces(rep, data_cfg, out_dir)
    if install:
        from avic.controllers.anfis_rate import builtin_model_path

        model.save(builtin_model_path(builtin))
    return rep
