"""The adversarial suite (docs/robustness.md): bad inputs and bad situations, each one line on
stderr, the right exit status (2: the user's mistake, 1: the environment's), no traceback,
and nothing half-written. Grouped by class; docs/robustness.md gives the count per class
(``test_docs_count_matches``)."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest
from avic.cli import main
from avic.core.errors import ConfigError, EnvironmentFault, ModelFileError
from avic.core.io import (
    MANIFEST,
    fs_error,
    read_input_text,
    staged_dir,
    sweep_stale,
    verify_manifest,
)
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``avic ARGV`` in this process."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str, code: int, want: int = 2) -> str:
    """The single stderr line of a refused command (and its exit status checked)."""
    assert code == want, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


def refused(capsys: pytest.CaptureFixture[str], *argv: str, want: int = 2) -> str:
    """The one stderr line of ``avic ARGV`` refused with exit status ``want``."""
    code, _, err = cli(capsys, *argv)
    return one_line(err, code, want)


def proc(*argv: str, cwd: Path | None = None, env: dict[str, str] | None = None,
         timeout: float = 120) -> subprocess.CompletedProcess[str]:  # fmt: skip
    """``avic ARGV`` in a real process."""
    e = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "avic.cli", *argv], cwd=cwd, env=e,
                          capture_output=True, text=True, timeout=timeout)  # fmt: skip


# ========================================================================================
# class 1: validate accepts exactly what run accepts (cross-field rules, 1-D), 47 cases

PARITY_1D = [
    # (--set items, the user's field the message must name)
    (["oned.dt=0.003"], "oned.dt: controller.T = 0.005 s must be a whole multiple of oned.dt"),
    (["oned.dt=0.0003"], "oned.dt: controller.T"),
    (["controller.T=0.00507"], "controller.T: 0.00507 s must be a whole multiple of oned.dt = 5e-05 s"),
    (["controller.T=0.02", "oned.dt=0.0003"], "must be a whole multiple"),
    (["oned.dt=0.01"], "oned.dt"),  # T = 5 ms < dt: no whole multiple
    (["duration=1000"], "duration: 1000 s needs about"),
    (["oned.dt=1e-7"], "memory budget"),
    (["duration=3600", "oned.record_every=1000000"], "steps, more than 5e+07"),
    (["duration=0.001"], "shorter than one control period"),
    (["duration=0.0049"], "shorter than one control period"),
    (["oned.record_every=1000000"], "oned.record_every: 1000000 keeps fewer than 2"),
    (["oned.record_every=1000001"], "oned.record_every: 1000001 is out of range"),
    (["oned.record_every=0"], "oned.record_every"),
    (["oned.record_every=99999999999999999999"], "oned.record_every"),
    (["controller.m=1e308"], "controller.m: 1e+308 is out of range; allowed (0, 1e+06] kg"),
    (["controller.b=1e10"], "controller.b"),
    (["controller.k=1e10"], "controller.k"),
    (["controller.k_p=1e5"], "controller.k_p"),
    (["controller.k_i=1e7"], "controller.k_i"),
    (["controller.k_d=1e4"], "controller.k_d"),
    (["controller.derivative_cutoff=1e7"], "controller.derivative_cutoff"),
    (["controller.k_e_design=1e10"], "controller.k_e_design"),
    (["controller.ntd.r=1e10"], "controller.ntd.r"),
    (["controller.ntd.h=11.0"], "controller.ntd.h"),
    (["controller.sigma=0.7"], "controller.sigma: 0.7 is outside the Routh-Hurwitz bounds"),
    (["controller.sigma=-0.5"], "controller.sigma"),
    (["controller.max_rate=11.0"], "controller.max_rate"),
    (["seed=-1"], "seed"),
    (["seed=9223372036854775808"], "seed: 9223372036854775808 is out of range; allowed [0, 9223372036854775807]"),
    (["oned.gap=2.0"], "oned.gap"),
    (["oned.servo.tau=0.0"], "oned.servo.tau"),
    (["oned.servo.kind='laggy'"], "oned.servo.kind"),
    (["eta=11.0"], "eta"),
    (["force.offset=[600.0]"], "force.offset[0]"),
    (["stiffness.values=[0.5]"], "stiffness.values[0]"),
    (["stiffness.values=[1e4, 2e4]"], "stiffness"),  # two values need one switching time
    (["duration=3601"], "duration"),
    (["oned.dt=0.02"], "oned.dt"),
    (["path.speed=2.0"], "path.speed"),
    (["controller.T=0.0"], "controller.T"),
]  # fmt: skip


@pytest.mark.parametrize(("sets", "needle"), PARITY_1D, ids=[" ".join(s) for s, _ in PARITY_1D])
def test_parity_1d(capsys, tmp_path, sets, needle):
    out = tmp_path / "out"
    args = [a for s in sets for a in ("--set", s)]
    lines = []
    for argv in (["validate", "plane-constant", *args],
                 ["run", "plane-constant", *args, "--out", str(out), "--no-plots"]):  # fmt: skip
        line = refused(capsys, *argv)
        assert needle in line, line
        assert "--set " in line  # the source: the --set that set it
        lines.append(line.split("error: ", 1)[1])
    assert lines[0] == lines[1]  # the same refusal, word for word
    assert not out.exists()  # refused before anything was created


ACCEPTED_1D = [
    ["seed=9223372036854775807"],  # the documented maximum
    ["duration=0.005"],  # exactly one control period
    ["controller.max_rate=10.0"],
    ["oned.dt=1e-4"],
    ["oned.dt=0.0025", "oned.record_every=1"],
    # T a whole multiple of the loop period, not of the controller's placeholder dt (5e-5)
    ["oned.dt=3e-5", "controller.T=9e-5"],
    ["oned.dt=1e-5", "controller.T=1e-5"],
]


@pytest.mark.parametrize("sets", ACCEPTED_1D, ids=[" ".join(s) for s in ACCEPTED_1D])
def test_parity_1d_accepted_edges(capsys, tmp_path, sets):
    args = [a for s in sets for a in ("--set", s)]
    assert cli(capsys, "validate", "plane-constant", *args)[0] == 0
    code, _, err = cli(capsys, "run", "plane-constant", *args, "--out", str(tmp_path / "o"),
                       "--no-plots", "--set", "duration=0.02")  # fmt: skip
    assert code == 0, err


# ========================================================================================
# class 2: the arm's cross-field rules (periods, mount, mass rule, reach, room), 12 cases

PARITY_ARM = [
    (["stiffness.values=[1e7]"], "stiffness.values[0]: k_e = 1e+07 N/m on a 0.25 kg surface body"),
    (["stiffness.values=[10000.0, 1e6]", "stiffness.times=[1.0]"], "stiffness.values[1]"),
    (["arm.physics_dt=0.01"], "arm.control_dt"),
    (["arm.physics_dt=0.002", "arm.control_dt=0.002", "controller.T=0.004", "arm.mount.contact_timeconst=0.003"], "arm.mount.contact_timeconst"),
    (["controller.T=0.0015"], "controller.T: 0.0015 s must be a whole multiple of arm.control_dt = 0.001 s"),
    (["arm.surface_center=[2.0, 0.0]"], "path.start"),
    (["surface.size=[1.5, 1.5]"], "surface.size: the surface"),
    (["seed=9223372036854775807", "arm.sensor.seed=1"], "seed: seed + arm.sensor.seed"),
    (["arm.mass_rule='keep'", "controller.m=1.0"], "controller.m: m = 1 kg is too small"),
    (["duration=0.0005"], "shorter than one control period"),
    (["arm.record_every=5000"], "arm.record_every"),
]  # fmt: skip


@pytest.mark.parametrize(("sets", "needle"), PARITY_ARM, ids=[" ".join(s) for s, _ in PARITY_ARM])
def test_parity_arm(capsys, sets, needle):
    args = [a for s in sets for a in ("--set", s)]
    line = refused(capsys, "validate", "arm-plane", *args)
    assert needle in line, line


def test_arm_refusal_is_the_same_in_run_and_compare(capsys, tmp_path):
    """One arm case through run and compare as well (the others share the code path)."""
    bad = tmp_path / "bad.toml"
    from avic.scenario import all_scenarios, dumps

    scn = all_scenarios()["arm-plane"]
    bad.write_text(dumps(scn.replace(stiffness=scn.stiffness.replace(values=(1e7,)))))
    suite = tmp_path / "suite.toml"
    suite.write_text('scenarios = ["bad.toml"]\n')
    for argv, src in ((["validate", str(bad)], bad), (["run", str(bad), "--out", str(tmp_path / "o")], bad),
                      (["compare", "--suite", str(suite), "--out", str(tmp_path / "c")], suite)):  # fmt: skip
        line = refused(capsys, *argv)
        assert "stiffness.values[0]" in line, line
        assert str(src) in line, line
    assert not (tmp_path / "o").exists()
    assert not (tmp_path / "c").exists()


# ========================================================================================
# class 3: bounded input files, 15 cases


def _files(tmp: Path) -> dict[str, tuple[Path, str]]:
    big = tmp / "big.toml"
    big.write_text("# " + "x" * (2 << 20) + "\n")
    nested = tmp / "nested.toml"
    nested.write_text("v = " + "[" * 5000 + "]" * 5000 + "\n")
    deep = tmp / "deep.toml"
    deep.write_text("v = " + "[" * 13 + "]" * 13 + "\n")
    binary = tmp / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    fifo = tmp / "fifo.toml"
    os.mkfifo(fifo)
    link = tmp / "link.toml"
    link.symlink_to("/dev/zero")
    folder = tmp / "folder.toml"
    folder.mkdir()
    bad_toml = tmp / "bad.toml"
    bad_toml.write_text("[controller\nkind = 1\n")
    dangling = tmp / "dangling.toml"
    dangling.symlink_to(tmp / "nowhere.toml")
    return {
        "dev-zero": (Path("/dev/zero"), "is a device"),
        "dev-null": (Path("/dev/null"), "is a device"),
        "fifo": (fifo, "is a FIFO"),
        "symlink-to-device": (link, "is a device"),
        "too-large": (big, "may have at most 1048576 bytes"),
        "nesting-5000": (nested, "allowed at most 12 levels"),
        "nesting-13": (deep, "allowed at most 12 levels"),
        "not-utf8": (binary, "not UTF-8"),
        "folder": (folder, "is a folder"),
        "missing": (tmp / "missing.toml", "no such file"),
        "dangling-symlink": (dangling, "no such file"),
        "not-toml": (bad_toml, "not valid TOML"),
    }


FILE_CASES = ["dev-zero", "dev-null", "fifo", "symlink-to-device", "too-large", "nesting-5000",
              "nesting-13", "not-utf8", "folder", "missing", "dangling-symlink", "not-toml"]  # fmt: skip


@pytest.mark.parametrize("case", FILE_CASES)
def test_bad_scenario_file(capsys, tmp_path, case):
    path, needle = _files(tmp_path)[case]
    t0 = time.monotonic()
    line = refused(capsys, "validate", str(path))
    assert needle in line, line
    assert time.monotonic() - t0 < 5.0  # no hang on a FIFO, no reading /dev/zero


@pytest.mark.parametrize("case", ["fifo", "too-large"])
def test_bad_suite_file(capsys, tmp_path, case):
    path, needle = _files(tmp_path)[case]
    line = refused(capsys, "compare", "--suite", str(path),
                                  "--out", str(tmp_path / "c"))  # fmt: skip
    assert needle in line, line


# ========================================================================================
# class 4: other bounds (integers, memory, job counts, surfaces), 15 cases


@pytest.mark.parametrize(("env", "needle"), [
    ("1M", "above the memory budget of 1 MiB"),
    ("lots", "AVIC_MEMORY_BUDGET: 'lots' is not a size"),
])  # fmt: skip
def test_memory_budget_is_configurable(capsys, monkeypatch, env, needle):
    monkeypatch.setenv("AVIC_MEMORY_BUDGET", env)
    line = refused(capsys, "validate", "plane-constant")
    assert needle in line, line


def test_memory_budget_raised_admits_the_run(capsys, monkeypatch):
    monkeypatch.setenv("AVIC_MEMORY_BUDGET", "16G")
    assert cli(capsys, "validate", "plane-constant", "--set", "duration=1000")[0] == 0


def test_memory_estimate_is_an_upper_bound():
    """The estimate against the measured peak (``resource.getrusage`` of a child)."""
    code = textwrap.dedent("""
        import resource, json
        from avic.scenario import all_scenarios
        from avic.envs.scenario import estimate_memory
        from avic.runner import run
        import avic.plots  # everything a run imports, before the baseline
        s = all_scenarios()["plane-constant"].replace(duration=20.0)
        run(s.replace(duration=0.01))
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        run(s)
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        print(json.dumps([estimate_memory(s) - estimate_memory(s.replace(duration=0.01)), after - before]))
    """)  # fmt: skip
    est, grew = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True,
                                          text=True, check=True, timeout=120).stdout)  # fmt: skip
    assert est >= grew, (est, grew)  # what the run adds to the process, 400 000 steps
    assert est < 50 * max(grew, 4 << 20)  # and not absurdly pessimistic


def test_too_many_jobs(capsys, tmp_path):
    suite = tmp_path / "s.toml"
    suite.write_text(f"scenarios = ['plane-constant']\nseeds = {list(range(100_001))}\n")
    line = refused(capsys, "compare", "--suite", str(suite),
                                  "--out", str(tmp_path / "c"))  # fmt: skip
    assert "allowed at most 100000" in line, line


@pytest.mark.parametrize(("sets", "needle"), [
    (["surface.kind='freeform'", "surface.n_modes=4097"], "surface.n_modes"),
    (["surface.kind='freeform'", "surface.resolution=[5000, 5000]"], "surface.resolution"),
    (["surface.kind='freeform'", "surface.seed=-1"], "surface.seed"),
])  # fmt: skip
def test_surface_integer_bounds(capsys, sets, needle):
    args = [a for s in sets for a in ("--set", s)]
    line = refused(capsys, "validate", "arm-plane", *args)
    assert needle in line, line


@pytest.mark.parametrize("sets", [
    ["surface.n_modes=4096"],  # the documented maximum at the default size: accepted
    ["surface.n_modes=4096", "surface.size=[1.2, 0.8]"],
])  # fmt: skip
def test_largest_freeform_surface_is_checked_in_well_under_a_second(capsys, sets):
    """4096 modes took four minutes to refuse, then were refused beyond ~135 modes; the
    checks are now matrix products (separable sums): accepted, in CPU time well under a
    second (CPU time: the wall clock of a shared machine says little)."""
    from avic.geometry.surfaces.freeform import _curvature, freeform_modes

    freeform_modes.cache_clear()
    _curvature.cache_clear()
    assert cli(capsys, "validate", "arm-plane")[0] == 0  # imports and the built-ins: warm
    args = [a for x in sets for a in ("--set", x)]
    t0 = time.process_time()
    code, _, err = cli(capsys, "validate", "arm-freeform", *args)
    assert code == 0, err
    assert time.process_time() - t0 < 1.0


@pytest.mark.parametrize(("sets", "needle"), [
    # the checks would cost more than the budget: refused before they run, naming the modes
    (["surface.n_modes=4096", "surface.size=[2.0, 2.0]"],
     "surface.n_modes: 4096 modes over a 2 × 2 m patch"),
    (["surface.n_modes=4096", "surface.correlation_length=0.005"], "allowed at most about"),
    # too many correlation lengths across for any number of modes: the size
    (["surface.n_modes=1", "surface.size=[10.0, 10.0]"], "surface.size: a 10 × 10 m patch"),
    # an automatic height field beyond the sample limit: known before any curvature
    (["surface.size=[20.0, 20.0]"], "surface.size: a 20 × 20 m height field needs cells"),
])  # fmt: skip
def test_too_costly_surface_is_refused_at_once(capsys, sets, needle):
    args = [a for x in sets for a in ("--set", x)]
    t0 = time.process_time()
    line = refused(capsys, "validate", "arm-freeform", *args)
    assert needle in line, line
    assert time.process_time() - t0 < 1.0


def test_freeform_checks_do_not_apply_on_the_1d_level(capsys):
    """The 1-D model needs only heights along the path: no curvature, no height field."""
    assert cli(capsys, "validate", "plane-constant", "--set", "surface.kind='freeform'",
               "--set", "surface.n_modes=4096", "--set", "surface.size=[20.0, 20.0]",
               "--set", "surface.correlation_length=0.005")[0] == 0  # fmt: skip


# ========================================================================================
# class 5: messages and the command line, 39 cases

ARGV_CASES = [
    (["bogus"], "invalid choice: 'bogus'"),
    (["rnu", "plane-constant"], "did you mean 'run'?"),
    (["run"], "the following arguments are required: scenario"),
    (["list", "scenario"], "did you mean 'scenarios'?"),
    (["run", "plane-constant", "--levl", "arm"], "did you mean --level?"),
    (["run", "plane-constant", "--level", "3d"], "invalid choice: '3d'"),
    (["compare", "-j", "abc"], "invalid int value"),
    (["train-anfis", "--epochs", "0"], "0 is out of range; allowed [1, 10000]"),
    (["train-anfis", "--mfs", "99"], "99 is out of range; allowed [2, 15]"),
    (["run", "plane-constnt"], "did you mean 'plane-constant'?"),
    (["run", "plane-constant", "--controller", "pid_p_avi"], "did you mean 'pid_p_avic'?"),
    (["validate", "plane-constant", "--set", "controller.sgma=0.1"], "did you mean 'sigma'?"),
    (["validate", "plane-constant", "--set", "controler.sigma=0.1"], "did you mean 'controller'?"),
    (["validate", "plane-constant", "--set", "surface.kind='sinusiod'"], "did you mean 'sinusoid'?"),
    (["compare", "--controllers", "aic,pid_p_avc"], "did you mean 'pid_p_avic'?"),
    (["validate", "plane-constant", "--set", "duration=1\nseed=5"], "a value must be one line"),
    (["validate", "plane-constant", "--set", "duration=1\r"], "a value must be one line"),
    (["validate", "plane-constant", "--set", "=3"], "expected a dotted key"),
    (["validate", "plane-constant", "--set", "a b=3"], "expected a dotted key"),
    (["validate", "plane-constant", "--set", "duration"], "expected key=value"),
    (["validate", "plane-constant", "--set", "duration=" + "9" * 20000], "longer than 10000"),
    (["validate", "plane-constant", "--set", "duration=" + "[" * 100 + "]" * 100], "nested"),
    (["compare", "--seeds", "x"], "seeds"),
    (["compare", "--suite", "nope"], "neither a built-in suite nor a file"),
    (["compare", "--address", "h:1", "--executor", "local"], "--address needs --executor ray"),
    # an option of another command: named as such, with the command's own help
    (["compare", "--set", "duration=1"], "avic compare: error: unrecognized arguments: --set duration=1; --set is not an option of avic compare (see avic compare --help)"),
    (["run", "plane-constant", "-j", "2"], "avic run: error: unrecognized arguments: -j 2; -j is not an option of avic run (see avic run --help)"),
    (["reproduce", "--contrllers", "aic"], "avic reproduce: error: unrecognized arguments: --contrllers aic; did you mean --controllers?"),
    # a prefix of an option is a typo, not that option (argparse would take --resum as --resume)
    (["compare", "--resum"], "avic compare: error: unrecognized arguments: --resum; did you mean --resume?"),
    (["run", "plane-constant", "--no-plot"], "did you mean --no-plots?"),
    (["train-anfis", "--qui"], "unrecognized arguments: --qui"),
    # a field that did nothing was removed (issue 10): it stays refused, not silently ignored
    (["validate", "arm-plane", "--set", "arm.sensor.sensor_frame='tool'"], "arm.sensor.sensor_frame: unknown key"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "needle"), ARGV_CASES, ids=[" ".join(a)[:60] for a, _ in ARGV_CASES]
)
def test_command_line_mistake_is_one_line(capsys, argv, needle):
    line = refused(capsys, *argv)
    assert needle in line, line


@pytest.mark.parametrize(("suite", "scenario", "needle"), [
    # a field of the scenario file: the scenario file is what to edit
    ("scenarios = ['bad.toml']\n", "[oned]\ndt = 0.003\n",
     "{d}/bad.toml: oned.dt: controller.T = 0.005 s must be a whole multiple of oned.dt = 0.003 s"),
    ("scenarios = ['bad.toml']\nlevels = ['arm']\n", "[stiffness]\nvalues = [1e7]\n",
     "{d}/bad.toml: stiffness.values[0]: k_e = 1e+07 N/m"),
    # the seed the suite sets: the suite's seeds
    ("scenarios = ['bad.toml']\nseeds = [9223372036854775807]\n",
     "level = 'arm'\n[arm.sensor]\nseed = 5\n",
     "{d}/suite.toml: seeds: seed: seed + arm.sensor.seed = 9223372036854775812 exceeds"),
])  # fmt: skip
def test_suite_job_error_names_the_file_to_edit(capsys, tmp_path, suite, scenario, needle):
    (tmp_path / "suite.toml").write_text(suite)
    (tmp_path / "bad.toml").write_text('name = "bad"\n' + scenario)
    line = refused(capsys, "compare", "--suite", str(tmp_path / "suite.toml"),
                   "--out", str(tmp_path / "c"))  # fmt: skip
    assert needle.format(d=tmp_path) in line, line
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize(("text", "needle"), [
    ('[surface]\nkind = "sinusiod"\n', "got 'sinusiod' (did you mean 'sinusoid'?)"),
    ('[surface]\nkind = "Freeform"\n', "got 'Freeform' (did you mean 'freeform'?)"),
])  # fmt: skip
def test_surface_kind_did_you_mean_in_a_file(capsys, tmp_path, text, needle):
    f = tmp_path / "s.toml"
    f.write_text(text)
    line = refused(capsys, "validate", str(f))
    assert line.startswith(f"avic validate: error: {f}: surface"), line
    assert needle in line, line


def test_no_numpy_warning_reaches_stderr(tmp_path):
    """A run allowed to be unstable overflows numpy; nothing of it on stderr (a real process,
    without the test runner's warning filters)."""
    p = proc("run", "plane-constant", "--set", "controller.sigma=5.0", "--set",
             "controller.allow_unstable=true", "--no-plots", "--out", str(tmp_path / "o"))  # fmt: skip
    assert "Warning" not in p.stderr, p.stderr
    assert "Traceback" not in p.stderr, p.stderr


def test_top_level_help_has_examples_for_every_command():
    p = proc("--help")
    assert p.returncode == 0
    for cmd in ("avic list", "avic run", "avic validate", "avic compare", "avic reproduce",
                "avic train-anfis", "--rerun", "--resume", "--address", "--set"):  # fmt: skip
        assert cmd in p.stdout, cmd
    assert all(len(line) <= 80 for line in p.stdout.splitlines())


# ========================================================================================
# class 6: file-system errors, 19 cases


def _fs_cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    afile = tmp / "afile"
    afile.write_text("x")
    return {
        "out-is-a-file": (["run", "plane-constant", "--out", str(afile)], "exists and is not a folder"),
        "out-under-a-file": (["run", "plane-constant", "--out", str(afile / "sub")], "Not a directory"),
        "out-in-proc": (["run", "plane-constant", "--out", "/proc/self/x"], "cannot create the folder"),
        "out-in-sys": (["run", "plane-constant", "--out", "/sys/kernel/avic"], "cannot create the folder"),
        "name-too-long": (["run", "plane-constant", "--out", str(tmp / ("a" * 300))], "File name too long"),
        "compare-out-is-a-file": (["compare", "--out", str(afile)], "exists and is not a folder"),
        "compare-out-in-proc": (["compare", "--out", "/proc/self/x"], "cannot create the folder"),
        "reproduce-out-is-a-file": (["reproduce", "--out", str(afile)], "exists and is not a folder"),
        "train-out-is-a-file": (["train-anfis", "--out", str(afile)], "exists and is not a folder"),
        "rerun-save-to-folder": (["run", "plane-constant", "--out", str(tmp / "r"), "--rerun", f"save={tmp}"], "save"),
    }  # fmt: skip


FS_CASES = ["out-is-a-file", "out-under-a-file", "out-in-proc", "out-in-sys", "name-too-long",
            "compare-out-is-a-file", "compare-out-in-proc", "reproduce-out-is-a-file",
            "train-out-is-a-file", "rerun-save-to-folder"]  # fmt: skip


@pytest.mark.parametrize("case", FS_CASES)
def test_file_system_mistake_is_one_line(capsys, tmp_path, case):
    argv, needle = _fs_cases(tmp_path)[case]
    t0 = time.monotonic()
    code, _, err = cli(capsys, *argv)
    line = one_line(err, code)
    assert needle in line, line
    assert time.monotonic() - t0 < 20  # found before any simulation


@pytest.mark.parametrize(("err", "want"), [
    (errno.ENOSPC, 1), (errno.EIO, 1), (errno.EACCES, 2), (errno.EROFS, 2),
])  # fmt: skip
def test_write_error_after_the_run_is_one_line(capsys, tmp_path, monkeypatch, err, want):
    """A disk that fills (or a folder made read-only) during the write: one line, the right
    status, no staging folder left, no half folder."""
    import avic.runner as runner

    def boom(path: Path, trace: Any) -> None:
        raise OSError(err, os.strerror(err), str(path))

    monkeypatch.setattr(runner, "write_trace", boom)
    out = tmp_path / "out"
    code, _, e = cli(capsys, "run", "plane-constant", "--out", str(out), "--no-plots")
    line = one_line(e, code, want)
    assert os.strerror(err) in line
    assert not out.exists()
    assert not list(tmp_path.iterdir())


def test_full_disk_at_the_probe_leaves_no_folder(capsys, tmp_path, monkeypatch):
    """A disk already full: refused before the run (exit 1) and the folders the probe
    created are removed again (an empty --out was left before)."""
    import avic.core.io as io

    def full(*a: Any, **k: Any) -> Any:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(io.tempfile, "mkstemp", full)
    out = tmp_path / "a" / "b"
    line = refused(capsys, "run", "plane-constant", "--out", str(out), want=1)
    assert f"{out}: --out: cannot write into the folder: No space left on device" in line, line
    assert list(tmp_path.iterdir()) == []


def test_full_disk_stops_a_compare_with_one_line(capsys, tmp_path, monkeypatch):
    """The disk fills during a compare: one line, exit 1, at the first run that cannot be
    written (it was a failed row for every run, and a summary)."""
    import avic.runner as runner

    calls = []

    def full(res: Any, out: Path, *a: Any, **k: Any) -> None:
        calls.append(out)
        e = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        raise fs_error(e, out / "trace.parquet", "cannot write the run")  # as write_run does

    monkeypatch.setattr(runner, "write_run", full)
    out = tmp_path / "c"
    line = refused(capsys, "compare", "--out", str(out), "--controllers", "aic", "-j", "1",
                   "--no-plots", "--quiet", want=1)  # fmt: skip
    assert "trace.parquet: cannot write the run: No space left on device" in line, line
    assert len(calls) == 1
    assert not (out / "summary.md").exists()


# ========================================================================================
# class 7: output folders of what was run (issue 16.1), 16 cases


def test_default_run_folders_encode_what_ran(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runs = tmp_path / "results" / "runs"
    base = ["run", "plane-constant", "--no-plots", "--set", "duration=0.05"]
    assert cli(capsys, *base)[0] == 0
    assert cli(capsys, *base, "--controller", "aic")[0] == 0
    assert cli(capsys, *base, "--set", "controller.k_p=4.5")[0] == 0
    names = sorted(p.name for p in runs.iterdir())
    assert len(names) == 3, names
    assert "plane-constant__pid_p_avic__1d__set-" in names[1] + names[2]
    assert "plane-constant__aic__1d__set-" in names[0]
    # the order of the --set items does not matter
    assert cli(capsys, "run", "plane-constant", "--no-plots", "--set", "controller.k_p=4.5",
               "--set", "duration=0.05")[0] == 0  # fmt: skip
    assert len(list(runs.iterdir())) == 3


def test_default_compare_folders_encode_suite_and_level():
    import argparse

    from avic.batch import paper_suite
    from avic.batch.cli import default_compare_dir

    ns = argparse.Namespace(controllers=None, seeds=None)
    a = default_compare_dir(paper_suite(), ns)
    b = default_compare_dir(paper_suite().override(level="arm"), ns)
    c = default_compare_dir(paper_suite(), argparse.Namespace(controllers="aic", seeds=None))
    assert (a.name, b.name) == ("paper-1d", "paper-arm")
    assert c.name.startswith("paper-1d-")
    assert len({a, b, c}) == 3


@pytest.fixture
def a_run(tmp_path: Path, capsys) -> Path:
    out = tmp_path / "r"
    assert cli(capsys, "run", "plane-constant", "--out", str(out), "--no-plots",
               "--set", "duration=0.05")[0] == 0  # fmt: skip
    return out


def test_explicit_out_of_another_run_needs_force(capsys, a_run):
    argv = ["run", "plane-constant", "--controller", "aic", "--out", str(a_run), "--no-plots",
            "--set", "duration=0.05"]  # fmt: skip
    line = refused(capsys, *argv)
    assert "holds another run (plane-constant · pid_p_avic · 1d); pass --force" in line
    assert json.loads((a_run / MANIFEST).read_text())["controller"] == "pid_p_avic"
    assert cli(capsys, *argv, "--force")[0] == 0
    assert json.loads((a_run / MANIFEST).read_text())["controller"] == "aic"


def test_same_run_again_replaces_its_folder(capsys, a_run):
    before = (a_run / MANIFEST).stat().st_mtime_ns
    assert cli(capsys, "run", "plane-constant", "--out", str(a_run), "--no-plots",
               "--set", "duration=0.05")[0] == 0  # fmt: skip
    assert (a_run / MANIFEST).stat().st_mtime_ns != before
    assert verify_manifest(a_run) == ""


def test_foreign_folder_is_not_written_without_force(capsys, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "results.csv").write_text("my,own\n")
    (mine / "summary.md").write_text("# mine\n")
    argv = ["run", "plane-constant", "--out", str(mine), "--no-plots", "--set", "duration=0.05"]
    line = refused(capsys, *argv)
    assert "not an avic run folder (it holds results.csv, summary.md)" in line
    assert cli(capsys, *argv, "--force")[0] == 0  # written into it, the user's files kept
    assert (mine / "results.csv").read_text() == "my,own\n"
    assert verify_manifest(mine) == ""


@pytest.fixture(scope="module")
def small_compare(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 3-run compare (1-D, no plots) to copy from."""
    d = tmp_path_factory.mktemp("cmp")
    suite = d / "suite.toml"
    suite.write_text('scenarios = ["plane-constant", "slope-constant", "force-change-constant"]\n'
                     'controllers = ["pid_p_avic"]\n')  # fmt: skip
    assert main(["compare", "--suite", str(suite), "--out", str(d / "out"), "-j", "1",
                 "--no-plots", "--quiet"]) == 0  # fmt: skip
    return d


def _copy(small_compare: Path, tmp_path: Path) -> tuple[Path, Path]:
    shutil.copytree(small_compare, tmp_path / "c")
    return tmp_path / "c" / "suite.toml", tmp_path / "c" / "out"


def test_compare_into_another_compare_needs_resume_or_force(capsys, small_compare, tmp_path):
    suite, out = _copy(small_compare, tmp_path)
    other = ["compare", "--suite", str(suite), "--controllers", "aic", "--out", str(out),
             "-j", "1", "--no-plots", "--quiet"]  # fmt: skip
    line = refused(capsys, *other)
    assert "holds the results of another compare" in line
    assert "--resume" in line
    assert cli(capsys, *other, "--resume")[0] == 0


def test_compare_into_foreign_or_run_folder_needs_force(capsys, tmp_path, a_run):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "results.csv").write_text("mine\n")
    for out, needle in ((mine, "not an avic results folder"), (a_run, "an avic run folder")):
        line = refused(capsys, "compare", "--out", str(out))
        assert needle in line, line
    assert (mine / "results.csv").read_text() == "mine\n"


def test_run_into_compare_folder_needs_force(capsys, small_compare, tmp_path):
    _, out = _copy(small_compare, tmp_path)
    line = refused(capsys, "run", "plane-constant", "--out", str(out))
    assert "an avic compare folder" in line


def _holder(kind: str, tmp_path: Path) -> Path:
    """A folder that holds ``kind``: the user's own files, a run, a compare, or the other
    command's results."""
    d = tmp_path / kind
    d.mkdir()
    if kind == "foreign":
        (d / "report.md").write_text("# my own report\n")
    elif kind == "run":
        (d / "metrics.json").write_text("{}")
        (d / "trace.parquet").write_text("")
    elif kind == "compare":
        (d / "avic-compare.json").write_text('{"kind": "compare"}')
    elif kind == "reproduce":
        (d / "report.md").write_text("# Reproduction of the seed paper on the 1-D contact model\n")
    else:
        (d / "avic-train-anfis.json").write_text('{"kind": "train-anfis"}')
    return d


class _Reached(Exception):
    """The stubbed computation was reached: the folder was accepted."""


@pytest.fixture
def stub_reports(monkeypatch: pytest.MonkeyPatch) -> None:
    """reproduce and train-anfis stop where their computation would start."""
    import avic.reproduce
    import avic.sigma_training

    def reached(*a: Any, **k: Any) -> Any:
        raise _Reached

    monkeypatch.setattr(avic.reproduce, "write_report", reached)
    monkeypatch.setattr(avic.sigma_training, "write_training", reached)


@pytest.mark.parametrize(("command", "held", "needle"), [
    ("reproduce", "foreign", "not an avic results folder (it holds report.md)"),
    ("reproduce", "run", "an avic run folder (it holds metrics.json, trace.parquet), not an avic reproduce"),
    ("reproduce", "train-anfis", "an avic train-anfis folder"),
    ("train-anfis", "foreign", "not an avic results folder"),
    ("train-anfis", "compare", "an avic compare folder"),
    ("train-anfis", "reproduce", "an avic reproduce folder (it holds report.md), not an avic train-anfis"),
])  # fmt: skip
def test_reproduce_and_train_anfis_ask_for_force(capsys, tmp_path, stub_reports, command, held,
                                                 needle):  # fmt: skip
    out = _holder(held, tmp_path)
    before = sorted(os.listdir(out))
    line = refused(capsys, command, "--out", str(out))
    assert needle in line, line
    assert "pass --force" in line, line
    assert sorted(os.listdir(out)) == before  # nothing written
    with pytest.raises(_Reached):  # --force: accepted, marked as the command's folder
        main([command, "--out", str(out), "--force"])
    assert f"avic-{command}.json" in os.listdir(out)


@pytest.mark.parametrize("command", ["reproduce", "train-anfis"])
def test_reproduce_and_train_anfis_reuse_their_own_folders(tmp_path, stub_reports, command):
    for d in (tmp_path / "new", _holder(command, tmp_path)):  # a new folder, an earlier one
        with pytest.raises(_Reached):
            main([command, "--out", str(d)])
        with pytest.raises(_Reached):  # and again: now marked
            main([command, "--out", str(d)])


# ========================================================================================
# class 8: a folder appears complete or not at all (staging, interrupts), 11 cases


@pytest.mark.parametrize("where", ["write_trace", "plot_run", "write_manifest", "write_json"])
def test_interrupt_during_write_keeps_the_old_folder(capsys, a_run, monkeypatch, where):
    import avic.plots
    import avic.runner as runner

    old = {p.name: p.read_bytes() for p in a_run.iterdir()}

    def interrupt(*a: Any, **k: Any) -> Any:
        raise KeyboardInterrupt

    target = avic.plots if where == "plot_run" else runner
    monkeypatch.setattr(target, where, interrupt)
    code, _, err = cli(capsys, "run", "plane-constant", "--out", str(a_run), "--force",
                       "--set", "duration=0.05", *([] if where == "plot_run" else ["--no-plots"]))  # fmt: skip
    assert code == 130
    assert "interrupted" in err
    assert {p.name: p.read_bytes() for p in a_run.iterdir()} == old
    assert sorted(p.name for p in a_run.parent.iterdir()) == ["r"]  # no staging folder left


def test_interrupt_of_a_new_run_leaves_nothing(capsys, tmp_path, monkeypatch):
    import avic.runner as runner

    monkeypatch.setattr(runner, "write_trace", lambda *a: (_ for _ in ()).throw(KeyboardInterrupt))
    out = tmp_path / "new"
    assert cli(capsys, "run", "plane-constant", "--out", str(out), "--no-plots")[0] == 130
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


SLOW_WRITE = textwrap.dedent("""
    import sys, time
    import avic.runner as r
    real = r.write_trace
    def slow(path, trace):
        real(path, trace)
        print("writing", flush=True)
        time.sleep(30)
    r.write_trace = slow
    from avic.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def _start_slow_write(script: str, a_run) -> subprocess.Popen:
    """``avic run`` over ``a_run`` in a real process running ``script``, returned once it
    prints "writing" (in the middle of writing the run folder)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    p = subprocess.Popen([sys.executable, "-c", script, "run", "plane-constant", "--out",
                          str(a_run), "--force", "--no-plots", "--set", "duration=0.1"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)  # fmt: skip
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "writing"
    return p


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_a_real_write_keeps_the_old_folder(a_run, sig):
    """Ctrl-C (or a TERM) to a real process in the middle of writing over an earlier run."""
    old = {p.name: p.read_bytes() for p in a_run.iterdir()}
    p = _start_slow_write(SLOW_WRITE, a_run)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert err.strip().splitlines() == ["avic run: interrupted"]
    assert {q.name: q.read_bytes() for q in a_run.iterdir()} == old
    assert sorted(q.name for q in a_run.parent.iterdir()) == ["r"]


SLOW_CLEANUP = SLOW_WRITE.replace(
    "from avic.cli import main",
    textwrap.dedent("""
    import shutil
    real_rm = shutil.rmtree
    def slow_rm(*a, **k):
        print("cleaning", flush=True)
        time.sleep(1.0)
        real_rm(*a, **k)
    shutil.rmtree = slow_rm
    from avic.cli import main"""),
).replace("main(sys.argv[1:])", "main()")


def test_more_interrupts_during_the_clean_up_are_ignored(a_run):
    """Ctrl-C during a write over an earlier run, then Ctrl-C and TERM again while the
    staging folder is being removed: still one line, exit 130, the earlier folder as it
    was, no staging folder left (the clean-up was cut short before)."""
    old = {p.name: p.read_bytes() for p in a_run.iterdir()}
    p = _start_slow_write(SLOW_CLEANUP, a_run)
    p.send_signal(signal.SIGINT)
    assert p.stdout.readline().strip() == "cleaning"
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGINT):
        time.sleep(0.1)
        p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert err.strip().splitlines() == ["avic run: interrupted"]
    assert {q.name: q.read_bytes() for q in a_run.iterdir()} == old
    assert sorted(q.name for q in a_run.parent.iterdir()) == ["r"]


def test_interrupt_between_the_two_renames_waits_for_the_second(capsys, a_run, monkeypatch):
    """Ctrl-C just after the earlier folder was renamed aside: delivered once the new
    folder is in place (it left no folder at --out, the earlier one hidden, before)."""
    import avic.core.io as io

    real = os.rename
    calls = []

    def rename(src: Any, dst: Any) -> None:
        real(src, dst)
        calls.append(dst)
        if len(calls) == 1:
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(io.os, "rename", rename)
    code, _, err = cli(capsys, "run", "plane-constant", "--controller", "aic", "--force",
                       "--out", str(a_run), "--no-plots", "--set", "duration=0.05")  # fmt: skip
    monkeypatch.undo()
    assert code == 130, err
    assert len(calls) == 2  # both renames made
    assert verify_manifest(a_run) == ""  # the new run, complete
    assert json.loads((a_run / MANIFEST).read_text())["controller"] == "aic"
    assert sorted(q.name for q in a_run.parent.iterdir()) == ["r"]


def test_staged_dir_replaces_in_one_step(tmp_path):
    dest = tmp_path / "d"
    dest.mkdir()
    (dest / "old.txt").write_text("old")
    with staged_dir(dest) as stage:
        (stage / "new.txt").write_text("new")
        assert sorted(p.name for p in dest.iterdir()) == ["old.txt"]  # still the old one
    assert sorted(p.name for p in dest.iterdir()) == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_run_files_are_fsynced_only_when_written_in_place(tmp_path, monkeypatch):
    """A run folder written through a staging folder is published whole and vouched for by
    its manifest (a torn file after a power loss fails verify_manifest), so its files are
    not fsync'ed one by one; written in place (into a folder that is not ours), each text
    file is."""
    from avic import runner
    from avic.core import io
    from avic.scenario import all_scenarios

    res = runner.run(all_scenarios()["plane-constant"].replace(duration=0.05))
    synced: list[int] = []
    real = io.os.fsync
    monkeypatch.setattr(io.os, "fsync", lambda fd: (synced.append(fd), real(fd))[1])
    runner.write_run(res, tmp_path / "staged", plots=False)
    assert synced == []
    assert verify_manifest(tmp_path / "staged") == ""
    runner.write_run(res, tmp_path / "inplace", plots=False, in_place=True)
    assert len(synced) == 4  # the writability probe, scenario.toml, metrics.json, manifest
    assert verify_manifest(tmp_path / "inplace") == ""


# ========================================================================================
# class 9: concurrency, 4 cases


def test_two_concurrent_compares_on_one_out(tmp_path):
    """Two real processes: the second is refused at once with one line while the first
    runs; then Ctrl-C stops the first cleanly (exit 130) and its table holds what ran."""
    out = tmp_path / "out"
    suite = tmp_path / "s.toml"
    suite.write_text(f"scenarios = ['plane-constant']\nseeds = {list(range(100))}\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    argv = [sys.executable, "-m", "avic.cli", "compare", "--suite", str(suite), "--out", str(out),
            "-j", "1", "--no-plots", "--quiet"]  # fmt: skip
    first = subprocess.Popen(argv, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                             env=env)  # fmt: skip
    t0 = time.monotonic()
    while not (out / "results.csv").exists():  # the first holds the lock
        assert time.monotonic() - t0 < 60
        assert first.poll() is None
        time.sleep(0.05)
    second = proc(*argv[3:])
    line = one_line(second.stderr, second.returncode)
    assert "another avic compare is writing into it" in line
    assert first.poll() is None  # refused while the first was running
    first.send_signal(signal.SIGINT)  # Ctrl-C: stops submitting, the running run finishes
    _, err = first.communicate(timeout=120)
    assert first.returncode == 130, err
    rows = (out / "results.csv").read_text().splitlines()
    assert 1 <= len(rows) < 101


def test_lock_of_a_killed_compare_is_released(tmp_path):
    """SIGKILL leaves the lock file but not the lock: the next compare runs."""
    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    p = subprocess.Popen([sys.executable, "-m", "avic.cli", "compare", "--out", str(out),
                          "-j", "1", "--no-plots", "--quiet"], env=env,
                         stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)  # fmt: skip
    t0 = time.monotonic()
    while not (out / "avic-compare.json").exists():
        assert time.monotonic() - t0 < 60
        time.sleep(0.05)
    p.kill()
    p.wait()
    from avic.batch.driver import compare_lock

    lock = compare_lock(out)
    lock.acquire()
    lock.release()


def test_sweep_keeps_a_live_writers_temporaries(tmp_path):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        import socket

        host = "".join(c for c in socket.gethostname() if c.isalnum())[:20]
        live = tmp_path / f".x.avic-tmp-{host}-{sleeper.pid}-abc"
        dead = tmp_path / f".y.avic-tmp-{host}-999999999-abc"
        stage = tmp_path / f".z.avic-stage-{host}-999999999-abc"
        live.write_text("")
        dead.write_text("")
        stage.mkdir()
        removed = sweep_stale([tmp_path])
        assert sorted(p.name for p in removed) == sorted([dead.name, stage.name])
        assert live.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_two_runs_in_one_parent_at_once(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    ps = [subprocess.Popen([sys.executable, "-m", "avic.cli", "run", "plane-constant",
                            "--controller", c, "--no-plots", "--set", "duration=0.05"], cwd=tmp_path,
                           env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
          for c in ("aic", "avic")]  # fmt: skip
    for p in ps:
        assert p.wait(timeout=120) == 0
    runs = tmp_path / "results" / "runs"
    names = sorted(d.name for d in runs.iterdir())
    assert [n.split("__set-")[0] for n in names] == ["plane-constant__aic__1d",
                                                     "plane-constant__avic__1d"]  # fmt: skip
    assert all(verify_manifest(d) == "" for d in runs.iterdir())


# ========================================================================================
# class 10: resume verifies, 15 cases


def _edit_record(d: Path, **changes: Any) -> None:
    rec = json.loads((d / "metrics.json").read_text())
    rec.update(changes)
    (d / "metrics.json").write_text(json.dumps(rec))


def _edit_manifest(d: Path, **changes: Any) -> None:
    man = json.loads((d / MANIFEST).read_text())
    man.update(changes)
    (d / MANIFEST).write_text(json.dumps(man))


def _rehash(d: Path) -> None:
    """Make the manifest match edited files again (a 'careful' edit)."""
    from avic.core.io import write_manifest

    man = json.loads((d / MANIFEST).read_text())
    files = list(man.pop("files"))
    write_manifest(d, files, **{k: v for k, v in man.items() if k != "schema"})


TAMPER = {
    "truncated-trace": (lambda d: (d / "trace.parquet").write_bytes((d / "trace.parquet").read_bytes()[:500]), "trace.parquet has"),
    "garbage-trace-same-size": (lambda d: (d / "trace.parquet").write_bytes(b"\0" * (d / "trace.parquet").stat().st_size), "SHA-256"),
    "garbage-trace-rehashed": (lambda d: ((d / "trace.parquet").write_bytes(b"\0" * 99), _rehash(d)), "trace.parquet unreadable"),
    "trace-deleted": (lambda d: (d / "trace.parquet").unlink(), "trace.parquet is missing"),
    "manifest-deleted": (lambda d: (d / MANIFEST).unlink(), "no valid manifest"),
    "manifest-not-json": (lambda d: (d / MANIFEST).write_text("{"), "no valid manifest"),
    "metrics-not-json": (lambda d: ((d / "metrics.json").write_text("{"), _rehash(d)), "metrics.json unreadable"),
    "scenario-changed": (lambda d: (_edit_record(d, scenario="other"), _rehash(d)), "metrics.json scenario"),
    "status-changed": (lambda d: (_edit_record(d, status="failed"), _rehash(d)), "status 'failed'"),
    "seed-changed": (lambda d: (_edit_record(d, seed=7), _rehash(d)), "seed"),
    "controller-changed": (lambda d: (_edit_manifest(d, controller="aic"), _rehash(d)), "manifest controller"),
    "key-changed": (lambda d: (_edit_record(d, key="0" * 16), _rehash(d)), "key"),
    "version-changed": (lambda d: (_edit_record(d, version="0.0.0"), _rehash(d)), "version"),
    "samples-changed": (lambda d: (_edit_record(d, samples=3), _rehash(d)), "rows, metrics.json says 3"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(TAMPER))
def test_resume_recomputes_what_does_not_verify(capsys, small_compare, tmp_path, case):
    suite, out = _copy(small_compare, tmp_path)
    victim = sorted((out / "runs").iterdir())[1]
    tamper, needle = TAMPER[case]
    tamper(victim)
    code, _, err = cli(capsys, "compare", "--suite", str(suite), "--out", str(out), "--resume",
                       "-j", "1", "--no-plots")  # fmt: skip
    assert code == 0, err
    assert "recomputing 1 run whose files do not verify" in err, err
    assert needle in err, err
    assert verify_manifest(victim) == ""  # recomputed
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 4
    assert all(",ok," in r for r in rows[1:])


def test_resume_sweeps_temporaries_of_killed_jobs(capsys, small_compare, tmp_path):
    suite, out = _copy(small_compare, tmp_path)
    run = sorted((out / "runs").iterdir())[0]
    junk = [run / ".trace.parquet.avic-tmp-host-1-x", out / "runs" / ".r.avic-stage-host-1-y"]
    junk[0].write_text("half")
    junk[1].mkdir()
    old = time.time() - 2 * 86400  # another host's, two days old
    for j in junk:
        os.utime(j, (old, old))
    assert cli(capsys, "compare", "--suite", str(suite), "--out", str(out), "--resume", "-j", "1",
               "--no-plots", "--quiet")[0] == 0  # fmt: skip
    assert not any(j.exists() for j in junk)


# ========================================================================================
# class 11: models, 6 cases


def _model(tmp: Path, edit: Any) -> Path:
    from avic.controllers.anfis_rate import builtin_model_path

    data = json.loads(builtin_model_path().read_text())
    edit(data)
    p = tmp / "m.json"
    p.write_text(json.dumps(data))
    return p


MODEL_CASES = {
    "width-1e-300": (lambda d: d["inputs"][0]["mf"]["sigma"].__setitem__(0, 1e-300), "inputs[0].mf"),
    "width-1e-200-another-mf": (lambda d: d["inputs"][0]["mf"]["sigma"].__setitem__(3, 1e-200), "inputs[0].mf"),
    "consequent-1e308": (lambda d: d["consequents"][5].__setitem__(0, 1e308), "consequents"),
    "second-coefficient-minus-1e308": (lambda d: d["consequents"][0].__setitem__(1, -1e308), "non-finite"),
    "negative-width": (lambda d: d["inputs"][0]["mf"]["sigma"].__setitem__(0, -1.0), "inputs[0].mf.sigma"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(MODEL_CASES))
def test_model_reader_refuses_non_finite_models(tmp_path, case):
    from avic.anfis import Anfis

    edit, needle = MODEL_CASES[case]
    with pytest.raises(ModelFileError) as e:
        Anfis.load(_model(tmp_path, edit))
    assert needle in str(e.value), e.value


def test_bad_model_is_refused_when_the_scenario_is_loaded(capsys, tmp_path):
    m = _model(tmp_path, MODEL_CASES["width-1e-300"][0])
    line = refused(capsys, "validate", "plane-constant", "--controller",
                                  "pid_p_anfis_avic", "--set", f"controller.model='{m}'")  # fmt: skip
    assert "controller.model" in line, line
    assert "non-finite" in line, line


# ========================================================================================
# class 12: Ray, 4 cases


@pytest.mark.parametrize(("address", "needle", "want"), [
    ("nonsense", "expected HOST:PORT", 2),
    ("ray://h:70000", "port 70000 is out of range", 2),
    ("127.0.0.1:1", "cannot reach the Ray head", 1),
])  # fmt: skip
def test_ray_address_is_checked(capsys, tmp_path, address, needle, want):
    t0 = time.monotonic()
    code, _, err = cli(capsys, "compare", "--address", address, "--out", str(tmp_path / "c"),
                       "--controllers", "aic")  # fmt: skip
    line = one_line(err, code, want)
    assert needle in line, line
    assert time.monotonic() - t0 < 30


def test_ray_head_that_does_not_answer(capsys, tmp_path, monkeypatch):
    """An address whose TCP port answers but which is not a Ray head that replies (here:
    a local socket that accepts and says nothing): refused when the probe's time runs out,
    in one line, exit status 1."""
    import socket

    import avic.batch.cli as bcli

    monkeypatch.setattr(bcli, "RAY_PROBE_TIMEOUT", 3.0)
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen()
        port = srv.getsockname()[1]
        t0 = time.monotonic()
        with pytest.raises(EnvironmentFault, match=r"does not answer|cannot connect"):
            bcli.check_ray_address(f"ray://127.0.0.1:{port}", probe_timeout=3.0)
        assert time.monotonic() - t0 < 15


# ========================================================================================
# the count per class in docs/robustness.md


def test_docs_count_matches(request):
    """docs/robustness.md's table of classes adds up to the cases collected here."""
    text = (ROOT / "docs" / "robustness.md").read_text()
    import re

    table = dict(re.findall(r"^\| (\d+)\. [^|]+\| (\d+) \|", text, flags=re.M))
    assert table, "docs/robustness.md has no count table"
    n_here = len([i for i in request.session.items if i.fspath == request.node.fspath])
    total = int(re.search(r"\*\*total\*\* \| \*\*(\d+)\*\*", text).group(1))
    assert sum(int(v) for v in table.values()) == total
    if n_here > 100:  # the whole module was selected (not a -k subset)
        assert total == n_here - 1, (total, n_here)  # this test is not a case


def test_read_input_text_limit(tmp_path):
    p = tmp_path / "f"
    p.write_text("x" * 100)
    assert read_input_text(p, limit=100) == "x" * 100
    with pytest.raises(Exception, match="at most 99 bytes"):
        read_input_text(p, limit=99)


# ========================================================================================
# class 13: validate accepts ⇔ a run starts (hypothesis, across the documented ranges), 2


class _Started(Exception):
    """Raised by the patched loop: the run got past every check to its first step."""


def _starts(scn: Any) -> tuple[bool, str]:
    """Whether a run of ``scn`` without the preflight gets to its loop (and why not): the
    level's environment is reset (every check of the run has passed), then the run is
    stopped."""
    from unittest import mock

    from avic import runner
    from avic.core.errors import AvicError
    from avic.envs.arm.run import ArmEnv
    from avic.envs.oned import OneDEnv

    def stop_after(real: Any) -> Any:
        def reset(self: Any, *a: Any, **k: Any) -> Any:
            real(self, *a, **k)
            raise _Started

        return reset

    with mock.patch.object(OneDEnv, "reset", stop_after(OneDEnv.reset)), \
            mock.patch.object(ArmEnv, "reset", stop_after(ArmEnv.reset)):  # fmt: skip
        try:
            runner.run(scn, check=False)
        except _Started:
            return True, ""
        except (AvicError, ValueError, ArithmeticError) as e:
            return False, str(e)
    return True, ""  # it ran to the end


POLICY = ("memory budget", "shorter than one control period", "keeps fewer than 2",
          "reaches under the robot", "steps, more than")  # fmt: skip
"""Refusals of rules the run itself does not need (it would start, and be useless or
harmful): validate refuses them, and so does `avic run` (it calls the same preflight)."""


def _check_property(scn: Any) -> None:
    from avic.scenario import preflight

    try:
        preflight(scn)
        why = ""
    except ConfigError as e:
        why = str(e)
    event("accepted" if not why else f"refused: {why.split(':')[0]}")
    if any(p in why for p in POLICY):
        return  # a rule of ours, not of the run (which would start, at a cost)
    starts, err = _starts(scn)
    if not why:
        assert starts, f"validate accepted it but the run refused: {err}"
    else:
        assert not starts, f"validate refused ({why}) but the run started"


_DTS = [1e-7, 1e-6, 1e-5, 2.5e-5, 5e-5, 1e-4, 2.5e-4, 5e-4, 1e-3, 3e-3, 1e-2]


@settings(max_examples=80, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
@given(
    dt=st.sampled_from(_DTS) | st.sampled_from(_DTS) | st.floats(1e-7, 1e-2),
    ratio=st.integers(1, 200) | st.integers(1, 20) | st.floats(0.5, 3000.0),
    periods=st.integers(1, 200) | st.integers(1, 20) | st.floats(0.01, 1e6),
    every=st.integers(1, 50) | st.integers(1, 5) | st.integers(1, 1_000_000),
    kind=st.sampled_from(["impedance", "aic", "avic", "pid_p_avic", "pid_p_anfis_avic"]),
    sigma=st.just(0.01) | st.floats(0.0, 0.02) | st.floats(-1.0, 10.0),
    m=st.just(1.0) | st.floats(1e-3, 1e6),
    k_p=st.just(4.0) | st.floats(1e-3, 1e4),
    seed=st.integers(0, 2**63 - 1),
    eta=st.floats(-0.9, 10.0),
)
def test_property_validate_iff_run_starts_1d(dt, ratio, periods, every, kind, sigma, m, k_p,
                                             seed, eta):  # fmt: skip
    """Loop period, adaptation period (a whole multiple or not), run length (whole periods
    or not), recording, controller kind and gains, seed and η across their documented
    ranges: what validate accepts starts."""
    from avic.core.config import from_dict, to_dict
    from avic.scenario import Scenario, all_scenarios

    os.environ["AVIC_MEMORY_BUDGET"] = "350M"  # accepted runs stay small (a patched loop)
    try:
        T = min(1.0, max(1e-5, dt * ratio))
        d = to_dict(all_scenarios()["complex-constant"].with_controller(kind))
        d.update(duration=min(3600.0, T * periods), seed=seed, eta=eta)
        d["oned"].update(dt=dt, record_every=every)
        d["controller"].update(T=T, m=m, k_p=k_p)
        if "sigma" in d["controller"]:
            d["controller"]["sigma"] = sigma
        try:
            scn = from_dict(Scenario, d)
        except ConfigError as e:
            event(f"refused at parse: {e.field}")
            return  # refused by a field's own range: parse-time, the same for both
        _check_property(scn)
    finally:
        os.environ.pop("AVIC_MEMORY_BUDGET", None)


@settings(max_examples=8, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
@given(
    k_e=st.sampled_from([1e3, 1e4, 2e5, 1e6, 1e7]),
    physics_dt=st.sampled_from([1e-4, 5e-4, 1e-3, 2e-3]),
    ticks=st.integers(1, 4),
    center=st.tuples(st.floats(0.35, 0.65), st.floats(-0.2, 0.2))
    | st.tuples(st.floats(-0.2, 1.2), st.floats(-0.6, 0.6)),
    size=st.tuples(st.floats(0.1, 2.0), st.floats(0.1, 2.0)),
)
def test_property_validate_iff_run_starts_arm(k_e, physics_dt, ticks, center, size):
    from avic.core.config import from_dict, to_dict
    from avic.scenario import Scenario, all_scenarios

    d = to_dict(all_scenarios()["arm-plane"])
    d["stiffness"]["values"] = [k_e]
    d["arm"].update(physics_dt=physics_dt, control_dt=physics_dt * ticks,
                    surface_center=list(center))  # fmt: skip
    d["surface"]["size"] = list(size)
    d["controller"]["T"] = physics_dt * ticks * 5
    try:
        scn = from_dict(Scenario, d)
    except ConfigError as e:
        event(f"refused at parse: {e.field}")
        return
    _check_property(scn)


@pytest.mark.parametrize("where", ["runs", "plots", "results.csv"])
def test_compare_output_slot_taken(capsys, tmp_path, where):
    """A file where runs/ or plots/ should be, a folder where results.csv should be: one
    error before anything runs (it was 8 failed rows, or a traceback after the runs)."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "avic-compare.json").write_text("{}")
    if where == "results.csv":
        (out / where).mkdir()
    else:
        (out / where).write_text("x")
    line = refused(capsys, "compare", "--out", str(out), "--controllers", "aic", "--force")
    assert where in line, line
    assert not (out / "runs").is_dir()
