"""The CLI driven as a user would: list, run (built-in and file), validate, Rerun recording."""

import json
import subprocess
import sys

import numpy as np
import pytest
from avic.cli import main
from avic.runner import read_trace_columns
from rrd import read_rows


def test_list_names_scenarios_controllers_surfaces(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for word in ("plane-constant", "arm-raster", "fig12-kd1", "pid_p_anfis_avic", "freeform"):
        assert word in out


def test_help_has_examples_under_each_command():
    for cmd in ("run", "compare", "list", "validate", "reproduce", "train-anfis"):
        proc = subprocess.run([sys.executable, "-m", "avic.cli", cmd, "--help"],
                              capture_output=True, text=True, check=True)  # fmt: skip
        assert "examples:" in proc.stdout, cmd
        assert "avic " + cmd in proc.stdout, cmd


def test_run_builtin_writes_trace_metrics_scenario_plots(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "plane-constant", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "overshoot [N]" in text
    for name in ("trace.parquet", "metrics.json", "scenario.toml", "force.png", "controller.png"):
        assert (out / name).is_file(), name
    rec = json.loads((out / "metrics.json").read_text())
    cols = read_trace_columns(out / "trace.parquet")
    assert rec["samples"] == len(cols["t"]) == 2000
    # the reported overshoot is the trace's: max(f − f_d) over the run (one segment, the
    # force is 0 before contact); abs 1e-4: the trace file holds float32 forces
    f, fd = np.asarray(cols["f_true"], float), np.asarray(cols["fd_raw"], float)
    expected = max(0.0, float(np.max(f - fd)))
    assert expected > 0.05  # the check is not trivial
    assert rec["metrics_true"]["overshoot"] == pytest.approx(expected, abs=1e-4)
    assert not list(out.glob(".*tmp*"))


def test_run_file_and_its_resolved_scenario_reproduce_the_run(tmp_path):
    first = tmp_path / "a"
    assert main(["run", "fig2-impedance", "--out", str(first), "--no-plots"]) == 0
    second = tmp_path / "b"  # the written scenario.toml is a scenario file
    assert main(["run", str(first / "scenario.toml"), "--out", str(second), "--no-plots"]) == 0
    a = json.loads((first / "metrics.json").read_text())["metrics_true"]
    b = json.loads((second / "metrics.json").read_text())["metrics_true"]
    assert a == b
    assert a["overshoot"] == pytest.approx(2.0, abs=0.1)


def test_run_with_set_and_controller_and_level(tmp_path):
    out = tmp_path / "r"
    argv = ["run", "plane-constant", "--controller", "aic", "--set", "duration=0.5",
            "--set", "controller.sigma=0.02", "--out", str(out), "--no-plots"]  # fmt: skip
    assert main(argv) == 0
    rec = json.loads((out / "metrics.json").read_text())
    assert rec["controller"] == "aic"
    assert rec["samples"] == 500
    assert "sigma = 0.02" in (out / "scenario.toml").read_text()


def test_validate_good_and_bad(tmp_path, capsys):
    assert (
        main(["validate", "examples/arm/arm-plane.toml", "examples/paper/plane-constant.toml"]) == 0
    )
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\nkind = 'aic'\nsigmaa = 1\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "controller.sigmaa: unknown key" in err


def test_rerun_recording_is_read_back(tmp_path):
    rrd = tmp_path / "run.rrd"
    out = tmp_path / "out"
    assert main(["run", "arm-plane", "--set", "duration=0.4", "--rerun", f"save={rrd}",
                 "--out", str(out), "--no-plots"]) == 0  # fmt: skip
    rows, _static = read_rows(rrd)
    n = json.loads((out / "metrics.json").read_text())["samples"]
    assert rows["/force/measured"] == n
    assert rows["/force/true"] == n
    assert any(p.startswith("/world/panda_link") for p in rows)  # the arm's links, posed
    assert "/world/contact_force" in rows
