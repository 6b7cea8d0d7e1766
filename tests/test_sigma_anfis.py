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
    SigmaDataConfig,
    SigmaModelConfig,
    TableRate,
    fit_sigma_model,
    generate,
    principle_check,
)

QUICK = SigmaDataConfig(
    surfaces=("plane",), forces=("constant",), sweeps=1, duration=0.6,
    sigma_grid=(0.0, 0.01, 0.05), workers=1, dt=1e-4,
)  # fmt: skip


def _plane_metrics(cfg, force=None):
    one = OneDConfig(dt=5e-5, duration=2.0, force=force or ForceProfile(offset=(20.0,)))
    tr = simulate(one, build(cfg))
    return metrics.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact), tr


def test_shipped_anfis_beats_fixed_rate_on_plane():
    # issue check: lower overshoot than PID-P-AVIC (σ = 0.01), no worse steady-state error
    fixed, _ = _plane_metrics(PIDPAVICConfig(dt=5e-5))
    anfis, tr = _plane_metrics(PIDPANFISAVICConfig(dt=5e-5))
    assert anfis.overshoot < fixed.overshoot
    assert anfis.ss_error <= fixed.ss_error
    sigma = tr.controller["sigma"]
    assert sigma.min() >= 0.0
    assert sigma.max() <= PIDPANFISAVICConfig().bounds(1e4).hi
    assert np.ptp(sigma[tr.contact]) > 0.0  # σ really varies with the state


def test_shipped_model_is_7x7_and_bounded():
    model = load_model("builtin")
    assert model.n_mfs == (7, 7)
    assert model.n_rules == 49
    assert model.output_bounds == (0.0, 0.5)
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
    sm = fit_sigma_model(data, QUICK, SigmaModelConfig(n_mfs=3, epochs=5))
    path = tmp_path / "m.json"
    sm.model.save(path)
    cfg = PIDPANFISAVICConfig(model=str(path), dt=1e-4)
    assert load_model(str(path)) == sm.model
    assert sm.mae_train < 0.05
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
