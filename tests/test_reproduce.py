"""`avic reproduce`: the report exists and fills every cell it can."""

import math
import re
import subprocess
import sys

import pytest
from avic import metrics, paper
from avic.cli import main
from avic.controllers import ImpedanceConfig, build
from avic.envs.oned import simulate
from avic.reproduce import available_controllers, run_fig2, run_order_study

# the paper's table columns, written here (not read from the code under test)
PAPER_CONTROLLERS = ("aic", "avic", "pid_p_avic", "pid_p_anfis_avic")
# ... as the tables name them (the paper's names) -> the code's kinds
PAPER_NAMES = {"AIC": "aic", "AVIC": "avic", "PID-P-AVIC": "pid_p_avic",
               "PID-P-ANFIS-AVIC": "pid_p_anfis_avic"}  # fmt: skip


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--out", str(out)]) == 0
    return out


def _table_cells(report: str) -> dict[tuple[str, str, str], tuple[str, str]]:
    """(table, row, controller) -> (ours const, paper const) and (…, "sine") from report.md."""
    cells, table = {}, ""
    for line in report.splitlines():
        if line.startswith("## Table"):
            table = line.split(":")[0][3:]
        m = re.match(r"\| ([^|]+) \| ([\w-]+) \| ([^|]+) \| ([^|]+) \| ([^|]+) \| ([^|]+) \|", line)
        if table and m and m.group(2) in PAPER_NAMES:
            row, ctl = m.group(1).strip(), PAPER_NAMES[m.group(2)]
            cells[(table, row, ctl, "constant")] = (m.group(3).strip(), m.group(4).strip())
            cells[(table, row, ctl, "sinusoidal")] = (m.group(5).strip(), m.group(6).strip())
    return cells


def _num(text: str) -> float:
    return float(re.search(r"-?\d+\.\d+", text).group(0))


# Cells where our 1-D model is known to differ from the paper by far more than rounding
# (docs/paper-choices.md): the baselines' impact overshoot depends on the unpublished
# approach (AVIC: ~6 N against 11.24 N), the stiffness jump is instantaneous here (Δk_e × p
# at once). A copy that writes the paper's number into "ours" must fail here.
KNOWN_DIFFERENT = [
    ("Table 2", "plane", "avic", "constant"),
    ("Table 2", "plane", "avic", "sinusoidal"),
    ("Table 3", "slope", "avic", "constant"),
    ("Table 6", "first mutation", "pid_p_avic", "constant"),
    ("Table 6", "first mutation", "pid_p_avic", "sinusoidal"),
]


def test_ours_is_not_the_papers_where_they_are_known_to_differ(report_dir):
    cells = _table_cells((report_dir / "report.md").read_text())
    assert len(cells) == 2 * 8 * 4  # 8 rows of Tables 2-7 x 4 controllers x 2 forces
    for key in KNOWN_DIFFERENT:
        ours, ppr = cells[key]
        assert ours.strip("*") != ppr, key
        assert abs(_num(ours) - float(ppr)) > 0.2 * float(ppr), key


def test_reproduced_orderings_match_the_papers(report_dir):
    # the paper's orderings that our model reproduces: PID-P-AVIC far below both baselines
    # on every surface table, constant and sinusoidal force
    cells = _table_cells((report_dir / "report.md").read_text())
    for table, row in (("Table 2", "plane"), ("Table 3", "slope"),
                       ("Table 4", "sinusoidal surface"), ("Table 5", "complex surface")):  # fmt: skip
        for force in ("constant", "sinusoidal"):
            pid = _num(cells[(table, row, "pid_p_avic", force)][0])
            for base in ("aic", "avic"):
                assert pid < 0.2 * _num(cells[(table, row, base, force)][0]), (table, force, base)


def test_fig2_impedance_only_is_the_closed_form_second_order_overshoot():
    # m ẍ + b ẋ + k_e x = f_d k_e/k_e with m = 1, b = 50, k_e = 3000: a damped oscillator
    # driven by a 10 N step (twice); overshoot = step · exp(-π ζ / √(1 - ζ²))
    zeta = 50.0 / (2.0 * math.sqrt(1.0 * 3000.0))
    expected = 10.0 * math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
    assert expected == pytest.approx(2.0, abs=0.01)  # "about 2 N" (paper, Section 2)
    imp = next(r for r in run_fig2()[0] if r.label == "impedance only")
    # the loop is sampled at T/10 with a held command: within 1 % of the continuous peak
    assert imp.overshoot_step1 == pytest.approx(expected, rel=0.01)
    assert imp.overshoot_step2 == pytest.approx(expected, rel=0.01)


def test_fixed_impedance_steady_state_is_the_closed_form():
    # fixed impedance (k_p = 1, k = 800) on the plane: at rest k ê = f_d − f_e and
    # f_e = k_e (ê + η x_e), so f_e = (k_e f_d + k k_e η x_e) / (k + k_e)
    case = next(c for c in paper.table_cases() if c.name == "plane" and c.force_kind == "constant")
    one = case.config
    k, k_e, f_d = 800.0, 1e4, 20.0
    eta_xe = one.eta * one.surface.gap
    f_ss = (k_e * f_d + k * k_e * eta_xe) / (k + k_e)
    tr = simulate(one, build(ImpedanceConfig(m=1.0, b=120.0, k=k, dt=one.dt)))
    m = metrics.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints)
    assert tr.f_true[-1] == pytest.approx(f_ss, abs=1e-3)
    assert m.ss_error == pytest.approx(f_d - f_ss, abs=2e-3)


def test_aic_avic_order_follows_the_approach():
    # from the surface (gap 0) AVIC (k = 0) overshoots more than AIC, the paper's order;
    # with our 10 mm approach AIC's spring drives it in faster (docs/paper-choices.md)
    rows = {g: (a, v) for g, a, v in run_order_study()}
    assert rows[0.0][1] > 1.3 * rows[0.0][0]
    assert rows[0.01][0] > rows[0.01][1]


def test_reproduce_writes_report_with_every_cell(report_dir):
    tmp_path = report_dir
    report = (tmp_path / "report.md").read_text()
    for label, _sweep, _ntd in ((s[1], s[0], s[2]) for s in paper.fig2_settings()):
        assert f"| {label} |" in report
    for table in ("Table 2", "Table 3", "Table 4", "Table 5", "Table 6", "Table 7"):
        assert f"## {table}" in report
    n_rows = sum(len(c.cells) for c in paper.table_cases()) // 2  # constant + sine share a row
    assert report.count("| **") >= len(paper.fig2_settings())
    assert "## Why our AIC and AVIC come out in the other order" in report
    # held out, stated per table, and the comparison against fixed σ
    for table in ("Table 2", "Table 3", "Table 4", "Table 5", "Table 6", "Table 7"):
        assert f"Held out: every {table} run is held out" in report
    assert "## Held out: PID-P-ANFIS-AVIC against PID-P-AVIC with fixed σ = 0.01" in report
    assert (tmp_path / "sigma_surface.png").stat().st_size > 1000
    table_rows = [line for line in report.splitlines() if line.count("**") == 4]
    assert len(table_rows) == n_rows * len(PAPER_CONTROLLERS)
    assert available_controllers() == list(PAPER_CONTROLLERS)  # every column, in order
    for name in ("fig2_r.png", "fig2_h.png", "fig6a_plane.png", "fig11b_force_change.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_reproduce_html_is_the_report_with_its_figures_inlined(report_dir):
    html = (report_dir / "report.html").read_text(encoding="utf-8")
    for table in ("Table 2", "Table 3", "Table 4", "Table 5", "Table 6", "Table 7"):
        assert f"{table}:" in html
    assert "Held out: PID-P-ANFIS-AVIC against PID-P-AVIC" in html
    n_png = len(list(report_dir.glob("*.png")))
    assert n_png >= 10
    assert html.count("data:image/png;base64,") == n_png  # self-contained: each figure inlined
    assert 'src="http' not in html
    assert "src='http" not in html


def test_cli_error_is_one_line_and_exit_2(tmp_path):
    target = tmp_path / "a_file"
    target.write_text("x")
    proc = subprocess.run(
        [sys.executable, "-m", "avic.cli", "reproduce", "--out", str(target)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "not a folder" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_scenario_docs_are_current():
    proc = subprocess.run([sys.executable, "scripts/gen_scenario_docs.py", "--check"],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stdout


def test_example_files_are_the_builtins():
    proc = subprocess.run([sys.executable, "scripts/write_examples.py", "--check"],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stdout
