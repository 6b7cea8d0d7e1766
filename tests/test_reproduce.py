"""`avic reproduce`: the report exists and fills every cell it can."""

import subprocess
import sys

from avic import paper
from avic.cli import main
from avic.reproduce import available_controllers


def test_reproduce_writes_report_with_every_cell(tmp_path):
    assert main(["reproduce", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    for label, _sweep, _ntd in ((s[1], s[0], s[2]) for s in paper.fig2_settings()):
        assert f"| {label} |" in report
    for table in ("Table 2", "Table 3", "Table 4", "Table 5", "Table 6", "Table 7"):
        assert f"## {table}" in report
    n_rows = sum(len(c.cells) for c in paper.table_cases()) // 2  # constant + sine share a row
    assert report.count("| **") >= len(paper.fig2_settings())
    table_rows = [line for line in report.splitlines() if line.count("**") == 4]
    assert len(table_rows) == n_rows * len(available_controllers())
    for name in ("fig2_r.png", "fig2_h.png", "fig6a_plane.png", "fig11b_force_change.png"):
        assert (tmp_path / name).stat().st_size > 1000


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
