"""PID-P-ANFIS-AVIC: the σ training pipeline and the shipped model."""

import numpy as np
import pytest
from avic import metrics
from avic.controllers import PIDPANFISAVICConfig, PIDPAVICConfig, build
from avic.controllers.anfis_rate import AnfisRate, builtin_model_path, load_model
from avic.core.errors import ConfigError, ModelFileError
from avic.envs.oned import OneDConfig, simulate
from avic.geometry.profiles import ForceProfile
from avic.sigma_training import (
    NoisySensorController,
    SigmaDataConfig,
    SigmaModelConfig,
    TableRate,
    fit_sigma_model,
    generate,
    principle_check,
    run_controller_config,
    sigma_box_extremes,
    training_runs,
)

QUICK = SigmaDataConfig(n_runs=2, sweeps=1, duration=0.6, sigma_grid=(0.0, 0.01, 0.05), workers=1)


def _plane_metrics(cfg, force=None):
    one = OneDConfig(dt=5e-5, duration=2.0, force=force or ForceProfile(offset=(20.0,)))
    tr = simulate(one, build(cfg))
    return metrics.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact), tr


def test_shipped_anfis_varies_sigma_within_bounds_on_a_held_out_case():
    _, tr = _plane_metrics(
        PIDPANFISAVICConfig(dt=5e-5), ForceProfile(offset=(20.0,), amplitude=(5.0,), omega=(2.0,))
    )
    sigma = tr.controller["sigma"]
    assert sigma.min() >= 0.0
    assert sigma.max() <= 0.25 + 1e-12
    assert np.ptp(sigma[tr.contact]) > 0.01  # σ really varies with the state


def test_held_out_sine_cells_beat_fixed_sigma():
    # Tables 2 and 5 with sinusoidal force (held out: no training run is a paper case): the
    # ANFIS lowers the overshoot of fixed σ = 0.01 by > 25 % and its steady-state error by
    # > 5 % (shipped model: 36 % / 22 % on the plane, 38 % / 9 % on the complex surface)
    from avic import paper
    from avic.reproduce import controller_config

    for name in ("plane", "complex"):
        case = next(
            c for c in paper.table_cases() if c.name == name and c.force_kind == "sinusoidal"
        )
        res = {}
        for kind in ("pid_p_avic", "pid_p_anfis_avic"):
            tr = simulate(case.config, build(controller_config(kind, case.config.dt)))
            res[kind] = metrics.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints)
        assert res["pid_p_anfis_avic"].overshoot < 0.75 * res["pid_p_avic"].overshoot, name
        assert res["pid_p_anfis_avic"].ss_error < 0.95 * res["pid_p_avic"].ss_error, name


def test_shipped_model_is_7x7_mixed_and_bounded_by_construction():
    from avic.scenario import ARM_PID_P_AVIC

    # (model, σ_max, the Routh upper bound of the loop it serves at its softest surface):
    # Table 1's gains at 10 000 N/m; the arm's gains (m = 20 kg) at 5 000 N/m, the softest
    # surface of its training families
    loops = (("builtin", 0.25, PIDPANFISAVICConfig().bounds(1e4).hi),
             ("builtin-arm", 0.05, ARM_PID_P_AVIC.bounds(5e3).hi))  # fmt: skip
    for name, sigma_max, routh in loops:
        model = load_model(name)
        assert model.n_mfs == (7, 7)
        assert model.n_rules == 49
        assert [i.kind for i in model.inputs] == ["gaussian", "triangular"]
        assert model.output_bounds == (0.0, sigma_max)
        lo, hi = sigma_box_extremes(model)  # unclipped, over the whole input box
        assert lo >= -1e-12
        assert hi <= sigma_max + 1e-12
        assert hi < 0.5 * routh + 1e-9, name  # a margin of at least half to the Routh bound
    assert builtin_model_path().is_file()


def test_anfis_rate_clips_to_stability_bounds():
    cfg = PIDPANFISAVICConfig(sigma_max=0.5)
    rate = cfg.rate_source()
    assert isinstance(rate, AnfisRate)
    assert rate.hi < cfg.bounds(cfg.k_e_design).hi
    for df, dr in [(-1e6, 1e6), (1e6, -1e6), (0.0, 0.0), (1e-3, -5.0)]:
        assert rate.lo <= rate(df, dr) <= rate.hi


def test_generation_is_deterministic_and_worker_independent():
    a = generate(QUICK)
    b = generate(QUICK.replace(workers=2))
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.table, b.table)
    assert a.cost_best <= a.cost_start
    assert a.y.size == a.visits.sum() + QUICK.fill_samples * int((a.visits == 0).sum())
    assert set(np.unique(a.y)) <= set(QUICK.sigma_grid)


def test_fitted_model_roundtrips_and_matches_table_rate(tmp_path):
    data = generate(QUICK)
    sm = fit_sigma_model(data, QUICK, SigmaModelConfig(n_mfs=3, epochs=5, bounded=False))
    path = tmp_path / "m.json"
    sm.model.save(path)
    cfg = PIDPANFISAVICConfig(model=str(path), dt=1e-4)
    assert load_model(str(path)) == sm.model
    # a σ table rate source and the principle check are usable on their own
    rate = TableRate(data.table, *QUICK.centres())
    assert rate(0.0, 0.0) == data.table[QUICK.n_cells[0] // 2, QUICK.n_cells[1] // 2]
    assert sum(n for _, n, _ in principle_check(data)) == data.y.size
    assert build(cfg).rate is not None


def test_missing_model_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="model"):
        PIDPANFISAVICConfig(model=str(tmp_path / "nope.json"))


def test_corrupt_model_file_is_refused(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "anfis", "version": 1')
    cfg = PIDPANFISAVICConfig(model=str(bad))
    with pytest.raises(ModelFileError):
        cfg.rate_source()


def test_training_runs_are_random_families_disjoint_from_the_paper_cases():
    from avic import paper

    cases = paper.table_cases()
    runs = training_runs(SigmaDataConfig(n_runs=40))
    kinds = {r.label.split("/")[0] for r in runs}
    assert kinds == {"plane", "slope", "sinusoid", "complex"}
    assert {r.label.split("/")[1] for r in runs} == {"constant", "steps", "ramp", "sine"}
    assert any(len(r.one.stiffness.values) > 1 for r in runs)  # stiffness jumps
    for r in runs:
        # Table 1's gains are k_p = 4, k_d = 2; Figure 12's k_p 3.5/4.5 and k_d 0.6/0.8/1
        assert min(abs(r.k_p - v) for v in (3.5, 4.0, 4.5)) > 1e-6
        assert min(abs(r.k_d - v) for v in (0.6, 0.8, 1.0, 2.0)) > 1e-6
        for c in cases:
            assert r.one.force != c.config.force
            assert r.one.surface != c.config.surface
    # the gain ranges cover Figure 12's sweeps (inside the distribution, never drawn)
    cfg = SigmaDataConfig()
    assert cfg.k_p_range[0] < 3.5
    assert cfg.k_p_range[1] > 4.5
    assert cfg.k_d_range[0] < 0.6
    assert cfg.k_d_range[1] > 2.0


def test_sensor_noise_reaches_the_controller_with_its_std():
    import math

    from avic.controllers.rate import ConstantRate

    seen = []
    ctl = NoisySensorController(
        PIDPAVICConfig(dt=1e-4), ConstantRate(0.01), std=0.05, tau=0.002, seed=3
    )
    ctl.reset()
    # the noise process alone: n_k = a n_{k-1} + sqrt(1 - a^2) s xi; std s, lag-1 corr a
    for _ in range(60000):
        ctl.step(20.0, 20.0)
        seen.append(ctl._noise)
    x = np.array(seen)
    assert np.std(x) == pytest.approx(0.05, rel=0.1)  # 60 000 samples, tau/dt = 20: ~3 % noise
    a = math.exp(-1e-4 / 0.002)
    assert np.corrcoef(x[:-1], x[1:])[0, 1] == pytest.approx(a, abs=0.01)


def test_shipped_anfis_beats_constant_predictors_and_fixed_sigma_on_unseen_runs():
    """Issue 10: the ANFIS against constant predictors and fixed σ on whole runs.

    On 16 scenarios that are neither paper cases nor training runs (two other family seeds,
    8 runs each), the shipped model's summed run cost J = IAE/T + 2·overshoot + 10·ss error
    must be at least 1.5 % below that of every constant σ in {0.002, 0.003, 0.005, 0.007,
    0.01 (the paper's fixed rate), 0.03, 0.1} (measured: 3.0 % below the best constant,
    0.003, and 14.9 % below σ = 0.01; on 4 runs of one seed alone the best constant came
    within 0.2 %, which is why the set is 16 runs). A copy whose ANFIS returns a constant is
    one of those (or near one) and fails.
    """
    from avic.controllers import PIDPAVICConfig

    shared = ("m", "b", "k", "k_p", "k_i", "k_d", "T", "dt", "ntd", "k_e_design")
    totals: dict[str, float] = {}
    for family_seed in (12345, 777):
        cfg = SigmaDataConfig(family_seed=family_seed, n_runs=8, duration=1.2)
        for run in training_runs(cfg):
            base = run_controller_config(cfg, run)
            kw = {f: getattr(base, f) for f in shared}
            configs = {"anfis": PIDPANFISAVICConfig(**kw)}
            configs |= {f"{s:g}": PIDPAVICConfig(**kw, sigma=s)
                        for s in (0.002, 0.003, 0.005, 0.007, 0.01, 0.03, 0.1)}  # fmt: skip
            for name, ctl_cfg in configs.items():
                tr = simulate(run.one, build(ctl_cfg))
                m = metrics.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints)
                j = m.iae / run.one.duration + 2.0 * m.overshoot + 10.0 * m.ss_error
                totals[name] = totals.get(name, 0.0) + j
    for name, j in totals.items():
        if name != "anfis":
            assert totals["anfis"] < 0.985 * j, (name, totals)


def test_train_anfis_runs_end_to_end_at_reduced_size(tmp_path, capsys):
    from avic.cli import main

    out = tmp_path / "anfis"
    argv = ["train-anfis", "--quick", "--no-study", "--mfs", "3", "--epochs", "5", "-j", "1",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    model = load_model(str(out / "sigma_anfis.json"))
    assert model.n_mfs == (3, 3)
    assert [i.kind for i in model.inputs] == ["gaussian", "triangular"]
    lo, hi = sigma_box_extremes(model)
    assert lo >= -1e-12
    assert hi <= 0.25 + 1e-12
    report = (out / "report.md").read_text()
    assert "## Training runs" in report
    assert "## σ over the whole input box" in report
    assert (out / "rule_surface_3mf.png").stat().st_size > 1000
    # reproducible: the same options give the same model file
    out2 = tmp_path / "again"
    assert main([*argv[:-1], str(out2)]) == 0
    assert (out2 / "sigma_anfis.json").read_text() == (out / "sigma_anfis.json").read_text()


def test_guard_refuses_a_table_that_worsens_any_run_beyond_the_slack():
    from avic.sigma_training import RunCost, _guarded

    base = [RunCost(1.0, 0.20, 0.05, []), RunCost(2.0, 0.10, 0.02, [])]
    tol = 0.005
    # a lower cost that keeps every run within the slack passes
    assert _guarded([RunCost(0.5, 0.204, 0.054, []), RunCost(1.0, 0.05, 0.01, [])], base, tol)
    # one run's overshoot 6 mN worse: refused, however much the total improves
    assert not _guarded([RunCost(0.1, 0.206, 0.05, []), RunCost(0.1, 0.0, 0.0, [])], base, tol)
    # one run's steady-state error 6 mN worse: refused
    assert not _guarded([RunCost(0.1, 0.1, 0.01, []), RunCost(0.1, 0.05, 0.026, [])], base, tol)
    # a diverged run (inf) is refused
    inf = float("inf")
    assert not _guarded([RunCost(0.1, 0.1, 0.01, []), RunCost(inf, inf, inf, [])], base, tol)


def test_search_scores_the_steady_state_over_its_window():
    # the search's ss error is the mean |f − f_d| over the last ss_window of the run, by hand
    from avic.sigma_training import _cost_one

    cfg = QUICK.replace(ss_window=0.3)
    run = training_runs(cfg)[0]
    table = np.full(cfg.n_cells, cfg.sigma_start)
    rc = _cost_one((cfg, run, table, False))
    rate = TableRate(table, *cfg.centres())
    ctl = NoisySensorController(run_controller_config(cfg, run), rate, cfg.sensor_noise,
                                cfg.sensor_tau, run.noise_seed)  # fmt: skip
    tr = simulate(run.one, ctl)
    tail = tr.t >= tr.t[-1] - 0.3
    assert rc.ss_error == pytest.approx(np.abs(tr.f_true - tr.fd_raw)[tail].mean(), rel=1e-12)
    assert tail.sum() > 0.4 * len(tr.t)  # 0.3 s of a 0.6 s run, not the metrics' 0.2 s


def test_noise_free_sensor_controller_is_the_plain_controller():
    # NoisySensorController with std 0 must be the controller it extends, step for step (the
    # same operations in the same order: exact). Caught a name clash: its noise-buffer index
    # once shared the name of the impedance law's stiffness state (``_k``) and overwrote it.
    cfg = QUICK
    run = training_runs(cfg)[0]
    table = np.full(cfg.n_cells, 0.03)
    noisy = NoisySensorController(run_controller_config(cfg, run),
                                  TableRate(table, *cfg.centres()), 0.0, 0.002, 0)  # fmt: skip
    from avic.controllers.impedance import ImpedanceController

    plain = ImpedanceController(run_controller_config(cfg, run), TableRate(table, *cfg.centres()))
    a, b = simulate(run.one, noisy), simulate(run.one, plain)
    np.testing.assert_array_equal(a.f_true, b.f_true)
    # and with noise, the impedance law's own state is untouched by the noise bookkeeping
    noisy = NoisySensorController(run_controller_config(cfg, run),
                                  TableRate(table, *cfg.centres()), 0.02, 0.002, 0)  # fmt: skip
    for _ in range(50):
        noisy.step(20.0, 19.0)
    assert noisy._k == run_controller_config(cfg, run).k


def test_closing_blocks_cover_only_large_closing_errors():
    # by hand for the 7 × 7 packed cells: Δf centres 0, ±0.074, ±0.593, ±2; Δr 0, ±3.7, ...
    from avic.sigma_training import closing_blocks

    cfg = SigmaDataConfig()
    df_c, dr_c = cfg.centres()
    blocks = closing_blocks(cfg)
    assert len(blocks) == 18  # 3 Δf thresholds × 3 Δr thresholds × 2 signs
    for b in blocks:
        i, j = np.nonzero(b)
        assert np.all(df_c[i] * dr_c[j] < 0.0)  # error and its rate of opposite signs
    assert blocks[0].sum() == 9  # the largest first: Δf ≥ 0.074, Δr ≤ −3.7
    assert blocks[0][4:, :3].all()
    assert blocks[1][:3, 4:].all()  # its mirror image
    assert blocks[-1].sum() == 1  # the smallest: Δf = −2, Δr = +100
    assert blocks[-1][0, 6]
    # approach side only: the 9 blocks with Δf > 0 and Δr < 0, the same ones in order
    approach = closing_blocks(cfg.replace(block_sides="approach"))
    assert len(approach) == 9
    for a, b in zip(approach, blocks[::2], strict=True):
        np.testing.assert_array_equal(a, b)
        i, j = np.nonzero(a)
        assert np.all(df_c[i] > 0.0)
        assert np.all(dr_c[j] < 0.0)
    assert approach[-1].sum() == 1
    assert approach[-1][6, 0]  # Δf = 2, Δr = −100


def test_validation_of_the_fixed_rate_is_no_worse_and_never_better(tmp_path):
    # an ANFIS that returns σ_start everywhere is the fixed-rate controller: every validation
    # run must come out equal (no worse, not better); the trends are counted per run
    from avic.anfis import Anfis
    from avic.sigma_training import VALIDATION_SEED, validate, validation_runs

    cfg = SigmaDataConfig()
    model = Anfis.grid(ranges=[cfg.df_range, cfg.dr_range], n_mfs=2, mf="gaussian",
                       output_bounds=(0.0, 0.25))  # fmt: skip
    model = model.with_consequents(np.tile([0.0, 0.0, cfg.sigma_start], (4, 1)))
    path = tmp_path / "const.json"
    model.save(path)
    val = validate(str(path), cfg, n_runs=3, trend_runs=1)
    assert len(val.rows) == 3
    assert val.n_no_worse == 3
    assert val.n_better == 0
    for r in val.rows:
        assert r.overshoot_anfis == pytest.approx(r.overshoot_fixed, abs=1e-9)
        assert r.ss_anfis == pytest.approx(r.ss_fixed, abs=1e-9)
    assert all(n == 1 for _, n in val.trends.values())
    # the validation family is neither the training family nor the tests' unseen seeds
    assert VALIDATION_SEED not in (cfg.family_seed, 12345, 777)
    train = {r.label for r in training_runs(cfg.replace(n_runs=24))}
    assert not train & {r.label for r in validation_runs(cfg)}


def test_count_objective_ranks_runs_no_worse_then_better_then_cost():
    # keys worked out by hand from the no-worse rule (1 % or 5 mN) on two runs
    from avic.sigma_training import RunCost, _improves, search_key

    cfg = SigmaDataConfig(objective="count")
    base = [RunCost(1.0, 0.200, 0.050, []), RunCost(2.0, 0.100, 0.020, [])]
    assert search_key(base, base, cfg) == (2.0, 0.0, -3.0)
    # run 0's overshoot 10 mN lower (better), run 1's ss 6 mN higher (worse): 1 no worse
    trade = [RunCost(0.2, 0.190, 0.050, []), RunCost(0.3, 0.100, 0.026, [])]
    assert search_key(trade, base, cfg) == (1.0, 1.0, pytest.approx(-0.5))
    # both within 4 mN (no worse), run 1's ss 6 mN lower (better): 2 no worse, 1 better
    safe = [RunCost(1.5, 0.204, 0.054, []), RunCost(2.5, 0.100, 0.014, [])]
    assert search_key(safe, base, cfg) == (2.0, 1.0, -4.0)
    # the summed cost decides only between equal counts: safe beats trade (lower J) and base
    assert _improves(search_key(safe, base, cfg), search_key(base, base, cfg))
    assert not _improves(search_key(trade, base, cfg), search_key(base, base, cfg))
    assert _improves((2.0, 1.0, -2.9), (2.0, 1.0, -3.0))
    assert not _improves((2.0, 1.0, -3.0), (2.0, 1.0, -3.0))  # equal: kept, not replaced
    # the cost objective: J alone, so the trade wins there
    cost = cfg.replace(objective="cost")
    assert _improves(search_key(trade, base, cost), search_key(base, base, cost))
    # a diverged run is never no worse
    inf = float("inf")
    assert search_key([RunCost(inf, inf, inf, []), base[1]], base, cfg)[0] == 1.0


def test_search_without_moves_keeps_the_fixed_rate_and_blocks_alone_set_only_blocks():
    # no blocks and no single cells: nothing to try, the table stays σ_start everywhere
    still = generate(QUICK.replace(cell_moves=False))
    assert np.all(still.table == QUICK.sigma_start)
    assert still.cost_best == pytest.approx(still.cost_start, rel=1e-12)
    assert still.evaluations == 2  # the reference runs and the recording
    # blocks alone: every accepted move is a whole closing block, so the approach-side
    # quadrant (Δf > 0, Δr < 0) is the only place the table may differ from σ_start
    from avic.sigma_training import closing_blocks

    cfg = QUICK.replace(cell_moves=False, block_moves=True, block_sides="approach")
    blocks = generate(cfg)
    assert 2 + len(closing_blocks(cfg)) <= blocks.evaluations  # every block tried
    assert blocks.evaluations <= 2 + len(closing_blocks(cfg)) * len(cfg.sigma_grid)
    outside = ~np.logical_or.reduce(closing_blocks(cfg))
    assert np.all(blocks.table[outside] == cfg.sigma_start)


def test_validation_score_ranks_a_do_nothing_model_below_one_that_improves():
    # 24 runs: a model equal to fixed σ on every run (24 no worse, 0 better) against one
    # worse on 6 runs and better on the other 18 (3/4: the held-out target's share)
    from avic.sigma_training import Comparison, Validation

    same = Comparison("same", 0.2, 0.2, 0.05, 0.05)
    worse = Comparison("worse", 0.2, 0.1, 0.05, 0.08)  # ss 30 mN worse
    better = Comparison("better", 0.2, 0.1, 0.05, 0.05)  # overshoot halved
    trends = {"k_d overshoot rises": (0, 6)}
    idle = Validation([same] * 22 + [better] * 2, trends)
    useful = Validation([worse] * 6 + [better] * 18, trends)
    assert (idle.n_no_worse, idle.n_better) == (24, 2)
    assert (useful.n_no_worse, useful.n_better) == (18, 18)
    assert useful.score() > idle.score()
    assert useful.score()[0]
    assert not Validation([worse] * 7 + [better] * 17, trends).score()[0]  # 17 < 18
    # among models that both improve enough, more runs no worse wins
    assert Validation([worse] * 5 + [better] * 19, trends).score() > useful.score()
    from avic.sigma_training import validation_markdown

    assert "first test: **not met**" in validation_markdown(idle)[2]
    assert "first test: met" in validation_markdown(useful)[2]


def test_steady_region_is_sigma_start_in_the_search_the_targets_and_the_model():
    # the steady-state region |Δf| <= 0.05 N, |Δr| <= 5 N/s: a table of 0.2 everywhere
    # gives σ_start inside it and 0.2 just outside (on either input)
    cfg = SigmaDataConfig(steady_box=(0.05, 5.0))
    from avic.sigma_training import steady_pins, steady_region

    table = np.full(cfg.n_cells, 0.2)
    rate = TableRate(table, *cfg.centres(), steady=steady_region(cfg))
    assert rate(0.0, 0.0) == cfg.sigma_start
    assert rate(-0.05, 5.0) == cfg.sigma_start
    assert rate(0.051, 0.0) == 0.2
    assert rate(0.0, -5.1) == 0.2
    assert steady_region(SigmaDataConfig()) is None  # off by default (the shipped model)
    assert steady_pins(SigmaDataConfig(), 9) == ()
    pins = steady_pins(cfg, 3)
    assert len(pins) == 9
    assert {p[2] for p in pins} == {cfg.sigma_start}
    assert max(abs(p[0]) for p in pins) == 0.05
    assert max(abs(p[1]) for p in pins) == 5.0
    # the pipeline: every sample inside the region has the target σ_start, and the fitted
    # model is σ_start on the whole region (pinned on a 9 × 9 grid; checked on a finer one)
    quick = QUICK.replace(steady_box=(0.05, 5.0), sigma_grid=(0.0, 0.01, 0.2))
    data = generate(quick)
    inside = (np.abs(data.X_clean[:, 0]) <= 0.05) & (np.abs(data.X_clean[:, 1]) <= 5.0)
    assert inside.any()
    assert np.all(data.y[inside] == quick.sigma_start)
    sm = fit_sigma_model(data, quick, SigmaModelConfig(epochs=3, n_mfs=5))
    f, r = np.meshgrid(np.linspace(-0.05, 0.05, 21), np.linspace(-5.0, 5.0, 21))
    out = sm.model.predict(np.column_stack([f.ravel(), r.ravel()]), clip=False)
    np.testing.assert_allclose(out, quick.sigma_start, atol=2e-4)  # between the pins: smooth
    lo, hi = sigma_box_extremes(sm.model)
    assert lo >= -1e-12
    assert hi <= SigmaModelConfig().sigma_max + 1e-12


def test_validation_with_several_noise_realisations_judges_each_one(tmp_path):
    from avic.anfis import Anfis
    from avic.sigma_training import noise_variant, validate, validation_runs

    cfg = SigmaDataConfig()
    run = validation_runs(cfg, 1)[0]
    assert noise_variant(run, 0) is run
    other = noise_variant(run, 1)
    assert other.noise_seed != run.noise_seed
    assert other.one == run.one  # the same scenario, another noise realisation
    model = Anfis.grid(ranges=[cfg.df_range, cfg.dr_range], n_mfs=2, mf="gaussian",
                       output_bounds=(0.0, 0.25))  # fmt: skip
    model = model.with_consequents(np.tile([0.0, 0.0, 0.03], (4, 1)))  # σ = 0.03 everywhere
    model.save(tmp_path / "m.json")
    val = validate(str(tmp_path / "m.json"), cfg.replace(workers=1), n_runs=2, trend_runs=1,
                   noise_seeds=2)  # fmt: skip
    assert len(val.rows) == 4  # 2 runs × 2 realisations, each a row
    assert all(n == 2 for _, n in val.trends.values())
    # the two realisations of one run are different runs (the fixed-σ ss error differs)
    assert val.rows[0].label != val.rows[1].label
    assert val.rows[0].ss_fixed != val.rows[1].ss_fixed
    assert val.rows[0].overshoot_fixed == pytest.approx(val.rows[1].overshoot_fixed, abs=0.05)
