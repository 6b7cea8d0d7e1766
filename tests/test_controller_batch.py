"""A batch of controllers (avic.controllers.batch) against the same controllers stepped alone.

The batch runs the scalar law's own code on (N,) arrays; the expected values are the
scalar controllers' (the law's reference implementation, itself checked against the
paper's equations in test_controllers_unit.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from avic.controllers import CONFIG_KINDS, ImpedanceController, build
from avic.controllers.anfis_rate import AnfisRate, load_model
from avic.controllers.batch import PerRun, stack
from avic.controllers.impedance import ImpedanceBatch

# element-wise IEEE operations in the same order: equal to rounding; 1e-12 leaves room
# for numpy kernels that fuse or reorder (none do today: the check is bit-exact in practice)
RTOL = 1e-12


def _configs(T: float = 0.005) -> list:
    out = []
    for kind in ("impedance", "aic", "avic", "pid_p_avic", "pid_p_anfis_avic"):
        for vmax, cut, ntd in ((0.0, 0.0, None), (0.02, 30.0, True), (0.02, 30.0, False)):
            cfg = CONFIG_KINDS[kind](dt=0.001, T=T, max_rate=vmax, derivative_cutoff=cut)
            if ntd is not None:
                cfg = cfg.replace(ntd=cfg.ntd.replace(enabled=ntd))
            out.append(cfg)
        # the NTD's own r and h per row (not Table 1's), on and off
        slow = out[-3].ntd.replace(r=900.0, h=0.02)
        out.append(out[-3].replace(ntd=slow))
        out.append(out[-3].replace(ntd=slow.replace(enabled=False)))
    return out


def _closed_loop(
    single: list, groups: list, n: int = 1500, records: bool = True
) -> tuple[float, float, int]:
    """Step both on a spring contact (f_e = k_e max(0, ê − x_e) + a disturbance);
    return (max |Δê| / (1 + |ê|), max relative difference of the records, capped steps)."""
    N = len(single)
    e0 = np.linspace(-0.01, -0.005, N)
    for c, e in zip(single, e0, strict=True):
        c.reset(e0=float(e))
    for g in groups:
        g.reset(e0[g.rows])
    fe_s = np.zeros(N)
    fe_b = np.zeros(N)
    d_e = d_rec = 0.0
    capped = 0
    for i in range(n):
        fd = 20.0 + 5.0 * np.sin(i * 0.01) + 0.1 * np.arange(N)
        es = np.array(
            [c.step(float(a), float(b)) for c, a, b in zip(single, fd, fe_s, strict=True)]
        )
        eb = np.empty(N)
        for g in groups:
            eb[g.rows] = g.step(fd[g.rows], fe_b[g.rows])
        if records:
            rs = np.array([c.record() for c in single])
            rb = np.empty_like(rs)
            for g in groups:
                rb[g.rows] = g.record()
            capped += sum(bool(c._capped) for c in single)
            # a NaN where the scalar record has one (none today), nowhere else: a NaN
            # must not hide a difference (Python's max and np.nanmax both skip it)
            np.testing.assert_array_equal(np.isnan(rb), np.isnan(rs))
            d_rec = max(d_rec, float(np.nanmax(np.abs(rs - rb) / (1.0 + np.abs(rs)))))
        assert np.isfinite(es).all()
        assert np.isfinite(eb).all()
        d_e = max(d_e, float(np.max(np.abs(es - eb) / (1.0 + np.abs(es)))))
        dist = 0.1 * np.sin(i * 0.37 + np.arange(N))
        fe_s = np.maximum(0.0, 1e4 * (es + 0.002 * np.sin(i * 0.003))) + dist
        fe_b = np.maximum(0.0, 1e4 * (eb + 0.002 * np.sin(i * 0.003))) + dist
    return d_e, d_rec, capped


def test_batch_equals_the_scalar_controllers_for_every_kind(monkeypatch) -> None:
    # σ of the ANFIS rows one call per row here (the law's arithmetic is checked bit for
    # bit: this spring loop amplifies any rounding); AnfisRate.rows is checked on its own
    monkeypatch.setattr(AnfisRate, "rows", None)
    cfgs = _configs()
    groups = stack([build(c) for c in cfgs])
    # one batch: every built-in kind, NTD on and off, cap on and off, ANFIS σ per row
    assert [type(g) for g in groups] == [ImpedanceBatch]
    d_e, d_rec, capped = _closed_loop([build(c) for c in cfgs], groups)
    assert capped > 0  # the speed cap and its anti-windup were exercised
    assert d_e <= RTOL
    assert d_rec <= RTOL


def test_a_batch_refuses_rows_of_different_periods() -> None:
    a, b = (build(CONFIG_KINDS["avic"](dt=0.001, T=T)) for T in (0.005, 0.01))
    with pytest.raises(ValueError, match=r"^the rows of an ImpedanceBatch share T / dt$"):
        ImpedanceBatch([a, b], [0, 1])


def test_rows_with_another_adaptation_period_form_their_own_batch() -> None:
    cfgs = _configs(0.005)[:3] + _configs(0.01)[:3]
    groups = stack([build(c) for c in cfgs])
    assert sorted(g.rows.tolist() for g in groups) == [[0, 1, 2], [3, 4, 5]]
    d_e, d_rec, _ = _closed_loop([build(c) for c in cfgs], groups, n=400)
    assert d_e <= RTOL
    assert d_rec <= RTOL


class _Plugin:
    """A controller without batch support (a plug-in): ê = gain · (f_d − f_e)."""

    RECORD_FIELDS = ("gain",)
    dt = 0.001

    def __init__(self) -> None:
        self.gain = 1e-5

    def reset(self, e0: float = 0.0) -> None:
        self.e = e0

    def step(self, f_d: float, f_e: float) -> float:
        self.e = self.e + self.gain * (f_d - f_e)
        return self.e


class _Override(ImpedanceController):
    def step(self, f_d: float, f_e: float) -> float:  # type: ignore[override]
        return 2.0 * super().step(f_d, f_e)


def test_controllers_without_batch_support_are_stepped_one_by_one() -> None:
    cfg = _configs()[15]  # pid_p_avic (five configs per kind)
    ctls = [_Plugin(), build(cfg), _Override(cfg), build(cfg), _Plugin()]
    groups = stack(ctls)
    kinds = {tuple(g.rows.tolist()): type(g) for g in groups}
    assert kinds[(1, 3)] is ImpedanceBatch
    assert kinds[(2,)] is PerRun  # overrides step: the law is not its own
    assert kinds[(0, 4)] is PerRun
    ref = [_Plugin(), build(cfg), _Override(cfg), build(cfg), _Plugin()]
    d_e, _, _ = _closed_loop(ref, groups, n=200, records=False)
    assert d_e <= RTOL


def test_a_broken_batch_differs() -> None:
    """The comparison can fail: a batch whose integral gain is off by 1 % drifts away."""
    cfgs = _configs()
    groups = stack([build(c) for c in cfgs])
    groups[0]._ki = groups[0]._ki * 1.01  # type: ignore[attr-defined]
    d_e, _, _ = _closed_loop([build(c) for c in cfgs], groups, n=300)
    assert d_e > 1e-9


@pytest.mark.parametrize("kind", ["aic", "pid_p_avic"])
def test_the_scalar_step_is_the_shared_law(kind: str) -> None:
    """One implementation: the scalar controller's step is impedance_step itself."""
    from avic.controllers.impedance import impedance_step

    c = build(CONFIG_KINDS[kind](dt=0.001, T=0.005))
    assert type(c).step is impedance_step
    assert c.batch_key() == 5


def test_scalar_and_row_sign_agree_with_numpy_at_zero_and_both_sides():
    # fhan's sign must be 0 at 0 (a sign of 1 or -1 there moves a resting NTD state)
    from avic.controllers.arith import ROWS, SCALAR

    xs = [-2.5, -1e-300, -0.0, 0.0, 1e-300, 3.0]
    expected = np.sign(np.array(xs))  # numpy's sign: the independent reference
    assert [SCALAR.sign(x) for x in xs] == list(expected)
    np.testing.assert_array_equal(ROWS.sign(np.array(xs)), expected)


def test_per_run_fallback_steps_resets_and_records_each_row_by_hand() -> None:
    a, b = _Plugin(), _Plugin()
    b.gain = 3e-5
    (group,) = stack([a, b])
    assert isinstance(group, PerRun)
    assert group.rows.tolist() == [0, 1]
    assert group.RECORD_FIELDS == ("gain",)
    group.reset(np.array([0.5, -0.25]))
    assert (a.e, b.e) == (0.5, -0.25)  # each row's own start value
    out = group.step(np.array([20.0, 10.0]), np.array([18.0, 14.0]))
    # by hand: ê = e0 + gain · (f_d − f_e)
    np.testing.assert_allclose(out, [0.5 + 1e-5 * 2.0, -0.25 + 3e-5 * -4.0], rtol=0, atol=1e-15)
    assert out.shape == (2,)
    rec = group.record()
    assert rec.shape == (2, 1)
    np.testing.assert_array_equal(rec, [[1e-5], [3e-5]])


def test_per_run_rows_of_two_record_layouts_are_two_groups() -> None:
    class _Other(_Plugin):
        RECORD_FIELDS = ("gain", "e")

    ctls = [_Plugin(), _Other(), _Plugin()]
    groups = stack(ctls)
    by_rows = {tuple(g.rows.tolist()): g for g in groups}
    assert set(by_rows) == {(0, 2), (1,)}
    other = by_rows[(1,)]
    other.reset(np.array([2.0]))
    assert other.record().tolist() == [[1e-5, 2.0]]


def test_anfis_rows_equal_the_per_run_sources_to_rounding() -> None:
    # the rows evaluator sums the same terms as the compiled scalar one, in numpy's order:
    # equal to a few ulps of σ (~1e-2), over the training domain and past it (saturated)
    for name in ("builtin", "builtin-arm"):
        model = load_model(name)
        rates = [AnfisRate(model, lo, hi) for lo, hi in ((0.0, 0.5), (0.001, 0.02), (0.0, 0.004))]
        rows = AnfisRate.rows(rates * 4)
        assert rows is not None
        (f_lo, f_hi), (r_lo, r_hi) = model.input_ranges
        rng = np.random.default_rng(7)
        for _ in range(50):
            df = rng.uniform(1.3 * f_lo, 1.3 * f_hi, 12)
            dr = rng.uniform(1.3 * r_lo, 1.3 * r_hi, 12)
            want = np.array([r(a, b) for r, a, b in zip(rates * 4, df.tolist(), dr.tolist(),
                                                          strict=True)])  # fmt: skip
            np.testing.assert_allclose(rows(df, dr), want, rtol=1e-13, atol=1e-17)
        assert np.any(want == 0.004)  # the per-row clip is exercised
    # sources of two models: no rows evaluator (the batch calls them one by one)
    other = AnfisRate(load_model("builtin"), 0.0, 0.5)
    assert AnfisRate.rows([rates[0], other]) is None


def test_a_batch_evaluates_its_anfis_rows_at_once_from_three_on() -> None:
    cfg = _configs()[-1]  # PID-P-ANFIS-AVIC
    three = stack([build(cfg) for _ in range(3)])[0]
    two = stack([build(cfg) for _ in range(2)])[0]
    assert isinstance(three, ImpedanceBatch)
    assert isinstance(two, ImpedanceBatch)
    assert three._var_rows is not None  # one numpy evaluation of the ANFIS every T
    assert two._var_rows is None  # two scalar calls cost less


@pytest.mark.parametrize("ntd_off", [False, True])
def test_record_cols_and_derive_cols_give_the_record_of_every_step(ntd_off: bool) -> None:
    """The lockstep's record by one call a step (ê̇ and 0 in Δb's and Δk's places) and Δb,
    Δk per block give what ``record`` gives at each step, including the first steps (with
    every NTD off, ḟ_d is the float 0.0 at the first: it broadcasts); a block that skips
    derive_cols differs in Δb and Δk."""
    cfgs = _configs()
    if ntd_off:
        cfgs = [c.replace(ntd=c.ntd.replace(enabled=False)) for c in cfgs]
    (g,) = stack([build(c) for c in cfgs])
    n, nf = len(cfgs), len(g.RECORD_FIELDS)
    g.reset(np.linspace(-0.01, -0.005, n))
    m = 40
    block = np.empty((m, nf, n))
    e_hat = np.empty((m, n))
    want = np.empty((m, nf, n))
    fe = np.zeros(n)
    for i in range(m):
        e = g.step(20.0 + 0.1 * np.arange(n), fe)
        e_hat[i] = e
        g.record_cols(block[i].reshape(-1))
        want[i] = g.record().T
        fe = np.maximum(0.0, 1e4 * (e + 0.006)) + 0.1 * np.sin(i + np.arange(n))
    raw = block.copy()
    g.derive_cols(block, e_hat)
    # the same functions (delta_b_of, delta_k_of) on the same floats, element by element
    np.testing.assert_allclose(block, want, rtol=1e-15, atol=0.0)
    i_b, i_k = g.RECORD_FIELDS.index("delta_b"), g.RECORD_FIELDS.index("delta_k")
    assert np.any(raw[:, i_b] != want[:, i_b])
    assert np.any(raw[:, i_k] != want[:, i_k])
