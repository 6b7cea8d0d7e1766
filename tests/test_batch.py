"""`avic compare` (avic.batch): suites, executors, failures, resume, interrupts, outputs.

Small 1-D suites only (a run takes ~0.1-0.2 s). The Ray test starts one local instance for
the module. Interrupts are real SIGINTs to a `compare` subprocess.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from avic import batch, paper, runner
from avic import metrics as M
from avic.controllers import PIDPANFISAVICConfig, build
from avic.controllers.anfis_rate import builtin_model_path
from avic.core.errors import AvicError, OutputError, ScenarioError
from avic.envs.arm.faults import FaultConfig
from avic.envs.oned import simulate
from avic.reproduce import CellResult, controller_config
from avic.scenario import arm_scenarios, dumps, paper_scenarios

ROOT = Path(__file__).resolve().parents[1]

PAPER_CONTROLLERS = {"aic", "avic", "pid_p_avic", "pid_p_anfis_avic"}

SUITE4 = """\
name = "four"
scenarios = ["plane-constant", "force-change-sine"]
controllers = ["aic", "pid_p_avic"]
paper_ntd = true
"""


# ----------------------------------------------------------------------------------------
# helpers


def _table(out: Path) -> list[dict[str, str]]:
    """results.csv without the wall-time column."""
    rows = batch.read_results_csv(out / batch.RESULTS_CSV)
    for r in rows:
        del r["wall_s"]
    return rows


def _cli(*args: str) -> list[str]:
    """The command line of `avic compare ARGS` (the CLI's own entry point, no fallback)."""
    return [sys.executable, "-m", "avic.cli", "compare", *args]


def _namespace(*args: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    batch.add_compare_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["compare", *args])


def _same_number(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def _metrics_mtimes(out: Path) -> dict[str, int]:
    return {p.parent.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*/metrics.json")}


def _check_no_partial_files(out: Path) -> None:
    for p in out.rglob("*"):
        if p.name == ".avic-compare.lock":  # the lock file stays (filelock: unlocked, not removed)
            continue
        assert not p.name.startswith("."), f"temporary file left: {p}"
        assert not p.name.endswith(".tmp"), f"temporary file left: {p}"
    for d in (out / "runs").iterdir():
        if (d / "metrics.json").exists():
            assert (d / "trace.parquet").exists(), d
            assert (d / "scenario.toml").exists(), d


def _wait_for_rows(path: Path, n: int, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and len(path.read_text().splitlines()) >= n + 1:
            return
        assert proc.poll() is None, "compare ended before the first result"
        time.sleep(0.01)
    raise AssertionError("no result appeared in results.csv")


# ----------------------------------------------------------------------------------------
# fixtures


@pytest.fixture(scope="module")
def suite4(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("suite") / "four.toml"
    p.write_text(SUITE4)
    return p


@pytest.fixture(scope="module")
def reference(suite4: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 4-job suite run in this process (-j 1), with plots."""
    out = tmp_path_factory.mktemp("ref")
    res = batch.run_suite(batch.load_suite(suite4).jobs(), out, workers=1, suite_name="four")
    assert not res.interrupted
    assert res.count("ok") == 4
    return out


@pytest.fixture(scope="module")
def long_suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """8 jobs of ~0.5 s (an 8-s plane run) for the interrupt tests."""
    d = tmp_path_factory.mktemp("long")
    scn = paper_scenarios()["plane-constant"].replace(name="long-plane", duration=8.0)
    (d / "long.toml").write_text(dumps(scn))
    (d / "suite.toml").write_text(
        'scenarios = ["long.toml"]\n'
        'controllers = ["aic", "avic", "pid_p_avic", "pid_p_anfis_avic"]\n'
        "seeds = [0, 1]\n"
    )
    return d / "suite.toml"


# ----------------------------------------------------------------------------------------
# suites and jobs


def test_paper_suite_is_tables_2_to_7_times_four_controllers() -> None:
    jobs = batch.paper_suite().jobs()
    assert len(jobs) == 48
    names = {j.scenario.name for j in jobs}
    # Tables 2-7 and the paper's four controllers, written here (not read from the code)
    cases = {f"{s}-{f}" for s in ("plane", "slope", "sinusoid", "complex", "stiffness-change",
                                  "force-change") for f in ("constant", "sine")}  # fmt: skip
    assert names == cases == set(batch.paper_case_names())
    assert {j.scenario.controller.KIND for j in jobs} == PAPER_CONTROLLERS
    assert {j.scenario.level for j in jobs} == {"1d"}
    assert len({j.key for j in jobs}) == 48
    for j in jobs:  # the baselines without the NTD, as in the paper's tables
        kind = j.scenario.controller.KIND
        assert j.scenario.controller.ntd.enabled == (kind not in ("aic", "avic"))
    assert jobs[0].dirname == f"plane-constant__aic__1d__s0__{jobs[0].key}"


def test_overrides_and_job_order(suite4: Path) -> None:
    suite = batch.load_suite(suite4).override(controllers=["avic"], level="1d", seeds=[3, 4])
    jobs = suite.jobs()
    assert [(j.scenario.name, j.scenario.seed) for j in jobs] == [
        ("plane-constant", 3), ("plane-constant", 4),
        ("force-change-sine", 3), ("force-change-sine", 4),
    ]  # fmt: skip
    assert all(j.scenario.controller.KIND == "avic" for j in jobs)
    # the arm scenario keeps its own (arm-tuned) controller config when the kind matches
    arm = arm_scenarios()["arm-plane"]
    same = batch.job_scenario(arm, level=None, controller="pid_p_avic", seed=None)
    assert same.controller == arm.controller


def test_bad_suite_files_name_the_file_and_key(tmp_path: Path) -> None:
    cases = {
        "unknown_key.toml": ('scenarios = ["plane-constant"]\ncontrolers = ["aic"]\n', "'controlers'"),
        "no_scenarios.toml": ('controllers = ["aic"]\n', "scenarios"),
        "bad_ctl.toml": ('scenarios = ["plane-constant"]\ncontrollers = ["pid"]\n', "controllers"),
        "bad_seed.toml": ('scenarios = ["plane-constant"]\nseeds = [-1]\n', "seeds"),
        "bad_level.toml": ('scenarios = ["plane-constant"]\nlevels = ["2d"]\n', "level"),
        "bad_name.toml": ('scenarios = ["plane-cnstant"]\n', "plane-cnstant"),
        "missing.toml": ('scenarios = ["nope.toml"]\n', "nope.toml"),
        "not_toml.toml": ("scenarios = [\n", "not valid TOML"),
    }  # fmt: skip
    for name, (text, key) in cases.items():
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(ScenarioError) as e:
            batch.cmd_compare(_namespace("--suite", str(p), "--out", str(tmp_path / "o")))
        assert str(p) in str(e.value), (name, str(e.value))
        assert key in str(e.value), (name, str(e.value))
    with pytest.raises(ScenarioError, match="built-in suites: paper"):
        batch.cmd_compare(_namespace("--suite", "papr"))
    with pytest.raises(AvicError, match="unknown 'pid'"):
        batch.cmd_compare(_namespace("--controllers", "aic,pid", "--out", str(tmp_path / "o")))
    with pytest.raises(AvicError, match="seeds"):
        batch.cmd_compare(_namespace("--seeds", "0,x", "--out", str(tmp_path / "o")))
    with pytest.raises(AvicError, match="--level: got '2d'; allowed 1d, arm"):
        batch.cmd_compare(_namespace("--level", "2d", "--out", str(tmp_path / "o")))
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        batch.cmd_compare(_namespace("--out", str(a_file)))
    assert not (tmp_path / "o").exists()  # nothing ran


def test_cli_error_is_one_line_exit_2(tmp_path: Path) -> None:
    p = tmp_path / "suite.toml"
    p.write_text('scenarios = ["plane-constant"]\nwhat = 1\n')
    proc = subprocess.run(_cli("--suite", str(p), "--out", str(tmp_path / "o")),
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "Traceback" not in proc.stderr
    assert str(p) in proc.stderr
    assert "'what'" in proc.stderr


def test_parser_options_and_examples() -> None:
    parser = argparse.ArgumentParser(prog="avic")
    p = batch.add_compare_parser(parser.add_subparsers(dest="command"))
    assert "examples:" in p.epilog
    assert "avic compare --resume" in p.epilog
    # the help lists every controller kind (written here, not read from the registry)
    for kind in ("impedance", "aic", "avic", "pid_p_avic", "pid_p_anfis_avic"):
        assert kind in p.format_help()
    a = _namespace()
    assert (a.suite, a.out, a.plots, a.resume, a.jobs, a.executor) == (
        "paper", "", True, False, None, None)  # fmt: skip  # "": results/compare/SUITE-LEVEL
    a = _namespace("--no-plots", "-j", "2", "--level", "arm", "--executor", "ray")
    assert (a.plots, a.jobs, a.level, a.executor) == (False, 2, "arm", "ray")


# ----------------------------------------------------------------------------------------
# results


def test_batch_equals_plain_loop(reference: Path, suite4: Path) -> None:
    rows = {
        (r["scenario"], r["controller"]): r
        for r in batch.read_results_csv(reference / "results.csv")
    }
    jobs = batch.load_suite(suite4).jobs()
    assert len(rows) == len(jobs) == 4
    for job in jobs:
        res = runner.run(job.scenario)
        row = rows[(job.scenario.name, job.scenario.controller.KIND)]
        assert row["status"] == "ok"
        assert row["error"] == ""
        assert row["key"] == job.key
        for prefix, met in (("true_", res.metrics_true), ("meas_", res.metrics_meas)):
            for k, v in met.as_dict(prefix).items():
                got = float(row[k]) if row[k] != "" else math.nan
                assert _same_number(got, v), (k, got, v)
        assert (reference / row["run_dir"] / "metrics.json").exists()


def test_paper_numbers_equal_reproduce(reference: Path) -> None:
    """The paper suite's rule (baselines without the NTD) gives `avic reproduce`'s numbers."""
    rows = {
        (r["scenario"], r["controller"]): r
        for r in batch.read_results_csv(reference / "results.csv")
    }
    names = {v[0].name + v[1]: k for k, v in batch.paper_case_names().items()}
    for case in paper.table_cases():
        scn = names[case.name + case.force_kind]
        for ctl in ("aic", "pid_p_avic"):
            if (scn, ctl) not in rows:
                continue
            tr = simulate(case.config, build(controller_config(ctl, case.config.dt)))
            met = M.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact, tr.breakpoints).as_dict()
            for _row, key in case.cells:
                # equal to rounding: the scenario's x_e comes through the path and surface
                assert float(rows[(scn, ctl)][f"true_{key}"]) == pytest.approx(
                    met[key], rel=1e-9, abs=1e-12
                )


def test_outputs_summary_and_plots(reference: Path) -> None:
    header = (reference / "results.csv").read_text().splitlines()[0].split(",")
    assert header[: len(batch.ID_COLUMNS)] == list(batch.ID_COLUMNS)
    assert header[-4:] == list(batch.TAIL_COLUMNS)
    assert "true_overshoot" in header
    assert "meas_seg1_overshoot" in header
    assert (
        header.index("true_overshoot")
        < header.index("true_seg0_overshoot")
        < header.index("meas_overshoot")
    )
    summary = (reference / "summary.md").read_text()
    assert "## Table 2: plane — maximum overshoot [N]" in summary
    assert "## Table 7: force change — maximum overshoot [N]" in summary
    assert "| plane | AIC | **7.91** | 7.65 | — | — |" in summary  # the paper's names
    html = (reference / "report.html").read_text()  # beside it, tables and figures in one file
    assert "<h2>Table 7: force change — maximum overshoot [N]</h2>" in html
    assert html.count("data:image/png;base64,") == 2
    for scn in ("plane-constant", "force-change-sine"):
        assert (reference / "plots" / f"{scn}.png").stat().st_size > 10_000
        assert f"(plots/{scn}.png)" in summary
    for d in (reference / "runs").iterdir():  # no per-run PNGs by default
        assert sorted(p.name for p in d.iterdir()) == [
            "manifest.json",
            "metrics.json",
            "scenario.toml",
            "trace.parquet",
        ]


def test_paper_tables_show_missing_and_failed_cells() -> None:
    from avic.reproduce import paper_tables_markdown

    case = next(c for c in paper.table_cases() if c.name == "plane" and c.force_kind == "constant")
    cells = [CellResult(case.table, case.name, case.label, "", "constant", ctl, 0.25,
                        paper.paper_value(case, "", ctl), 0.3, 0.05)
             for ctl in ("aic", "pid_p_avic")]  # fmt: skip
    text = "\n".join(paper_tables_markdown(cells, notes={("plane", "constant", "aic"): "failed"}))
    aic = next(line for line in text.splitlines() if "| AIC |" in line)
    pidp = next(line for line in text.splitlines() if "| PID-P-AVIC |" in line)
    assert "| failed |" in aic
    assert "**0.25**" in pidp
    assert "| — | 0.30 |" in pidp  # no sinusoidal run: a dash beside the paper's number
    assert "## Table 2: plane" in text


def test_generic_table_for_other_scenarios() -> None:
    row = {"scenario": "my-scn", "level": "arm", "controller": "aic", "status": "stopped",
           "true_overshoot": 1.5, "true_rmse": 0.25, "meas_overshoot": 2.0}  # fmt: skip
    text = batch.summary_markdown([row, {**row, "status": "failed", "error": "X: y", "seed": 1}])
    assert "## Other scenarios" in text
    assert "| my-scn | arm | AIC | 2 | 1 stopped, 1 failed | 1.50 |" in text
    assert "## Failed runs" in text
    assert "X: y" in text


def test_summary_marks_the_suspect_runs_and_only_them() -> None:
    """A run whose health verdict is suspect (avic.health: contact loss, spikes, a blind
    sensor, ...) is marked ⚠ with its checks and reason in summary.md, in the paper's tables
    and in the generic table alike; a healthy run of the same table is not."""
    base = {"level": "arm", "status": "ok", "seed": 0, "true_overshoot": 1.5,
            "true_settling_time": 0.4, "true_ss_error": 0.05, "true_rmse": 0.25}  # fmt: skip
    healthy = {"health": "healthy", "health_checks": "", "health_reasons": ""}
    sick = {"health": "suspect", "health_checks": "contact_loss,spikes",
            "health_reasons": "out of contact 1.2 % of the samples"}  # fmt: skip
    rows = [{**base, "scenario": scn, "controller": ctl, **(sick if ctl == "pid_p_avic" else healthy)}
            for scn in ("my-scn", "plane-constant") for ctl in ("aic", "pid_p_avic")]  # fmt: skip
    text = batch.summary_markdown(rows)
    lines = text.splitlines()

    def line_of(start: str) -> str:
        (hit,) = [ln for ln in lines if ln.startswith(start)]
        return hit

    # the generic table: the status column and the "what happened" column
    generic_sick = line_of("| my-scn | arm | PID-P-AVIC |")
    assert "| ok ⚠ suspect: contact_loss, spikes |" in generic_sick
    assert "suspect: contact_loss, spikes (out of contact 1.2 % of the samples)" in generic_sick
    assert "⚠" not in line_of("| my-scn | arm | AIC |")
    assert "⚠: the run's health verdict is not ok" in text
    # Table 2 (plane, constant f_d): the cell and the last column
    paper_sick = line_of("| plane | PID-P-AVIC |")
    assert "**1.50** ⚠" in paper_sick
    assert "⚠ suspect — constant: contact_loss, spikes (out of contact 1.2 % of the samples)" in (
        paper_sick
    )
    assert "⚠" not in line_of("| plane | AIC |")


def test_a_blind_sensor_run_is_suspect_in_the_table_and_the_summary(tmp_path: Path) -> None:
    """End to end: an arm run whose F/T sensor drops out for 15 ms (blind 10 ms beyond the
    5 ms freshness limit, below the 20 ms timeout: the run goes on) comes out of a compare
    with health "suspect" and the check named in results.csv, and marked ⚠ with its reason in
    summary.md; the same run without the dropout is healthy and unmarked."""
    plane = arm_scenarios()["arm-plane"].replace(duration=0.8)
    blind = plane.replace(name="blind-plane",
                          arm=plane.arm.replace(faults=FaultConfig(dropout=((0.6, 0.615),))))  # fmt: skip
    (tmp_path / "clean.toml").write_text(dumps(plane.replace(name="clean-plane")))
    (tmp_path / "blind.toml").write_text(dumps(blind))
    (tmp_path / "suite.toml").write_text(
        'scenarios = ["clean.toml", "blind.toml"]\ncontrollers = ["aic"]\n'
    )
    out = tmp_path / "out"
    res = batch.run_suite(batch.load_suite(tmp_path / "suite.toml").jobs(), out, workers=1,
                          plots=False, quiet=True)  # fmt: skip
    assert res.count("ok") == 2
    rows = {r["scenario"]: r for r in batch.read_results_csv(out / batch.RESULTS_CSV)}
    assert rows["clean-plane"]["health"] == "healthy"
    assert rows["blind-plane"]["health"] == "suspect"
    assert rows["blind-plane"]["health_checks"] == "sensor_blind"
    assert "sensor blind" in rows["blind-plane"]["health_reasons"]
    text = (out / batch.SUMMARY_MD).read_text()
    (sick,) = [ln for ln in text.splitlines() if ln.startswith("| blind-plane | arm | AIC |")]
    (well,) = [ln for ln in text.splitlines() if ln.startswith("| clean-plane | arm | AIC |")]
    assert "| ok ⚠ suspect: sensor_blind |" in sick
    assert "sensor blind (NaN or older than 5 ms)" in sick
    assert "⚠" not in well


# ----------------------------------------------------------------------------------------
# executors


def _run_files(out: Path) -> dict[str, bytes]:
    """The traces, scenarios and plots of a compare (what holds no wall time)."""
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.suffix in (".parquet", ".toml", ".png")}  # fmt: skip


def test_local_pool_equals_in_process(reference: Path, suite4: Path, tmp_path: Path) -> None:
    """-j 2 (the overlay plots drawn on the workers while runs go on) writes what -j 1 does."""
    res = batch.run_suite(batch.load_suite(suite4).jobs(), tmp_path, workers=2,
                          suite_name="four")  # fmt: skip
    assert res.count("ok") == 4
    assert _table(tmp_path) == _table(reference)
    assert [p.relative_to(tmp_path) for p in res.plots] == [
        Path("plots/plane-constant.png"), Path("plots/force-change-sine.png")]  # fmt: skip
    files = _run_files(tmp_path)
    assert len(files) == 4 * 2 + 2
    assert files == _run_files(reference)
    strip = re.compile(r", [0-9.]+ s\.")  # the wall time in the summary's first lines
    assert strip.sub("", (tmp_path / "summary.md").read_text()) == strip.sub(
        "", (reference / "summary.md").read_text())  # fmt: skip


class _DeadPlotWorker:
    """A plot pool whose worker fails every plot (a worker that died, a broken install)."""

    def __init__(self) -> None:
        self.submitted: list[int] = []
        self._done: list[tuple[int, Path | BaseException]] = []

    def submit_plot(self, index: int, plot: Any) -> None:
        self.submitted.append(index)
        self._done.append((index, RuntimeError("the plot worker died")))

    def plots_done(self) -> list[tuple[int, Path | BaseException]]:
        out, self._done = self._done, []
        return out

    def plots_in_flight(self) -> list[int]:
        return [k for k, _ in self._done]

    def poll(self, timeout: float) -> None:
        time.sleep(min(timeout, 0.01))

    def cancel_pending(self) -> None:
        pass

    def abort(self) -> None:
        pass

    def close(self) -> None:
        pass


def test_plots_that_fail_on_their_worker_are_drawn_here(
    reference: Path, suite4: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """-j 2 with the overlay plots on a pool of their own whose worker fails every plot:
    the compare says so, one line per plot, draws them in the driver, and writes the same
    PNGs as -j 1 (no plot lost, none counted as drawn by a worker)."""
    from avic.batch import driver

    dead = _DeadPlotWorker()
    monkeypatch.setattr(driver, "plots_apart", lambda executor, run_plots: True)
    monkeypatch.setattr(driver, "_plot_pool", lambda *a, **k: dead)
    res = batch.run_suite(batch.load_suite(suite4).jobs(), tmp_path, workers=2,
                          suite_name="four", quiet=False)  # fmt: skip
    assert res.count("ok") == 4
    assert sorted(dead.submitted) == [0, 1]  # both plots went to the pool first
    assert res.plots_on_workers == 0
    err = capsys.readouterr().err
    for name in ("plane-constant", "force-change-sine"):
        assert (
            f"compare: plot {name} failed on a worker (the plot worker died); drawing it here"
            in err
        )
    assert [p.relative_to(tmp_path) for p in res.plots] == [
        Path("plots/plane-constant.png"), Path("plots/force-change-sine.png")]  # fmt: skip
    pngs = {k: v for k, v in _run_files(tmp_path).items() if k.endswith(".png")}
    assert pngs == {k: v for k, v in _run_files(reference).items() if k.endswith(".png")}
    assert len(pngs) == 2


@pytest.mark.parametrize("start", ["fork", "forkserver"])
def test_cli_pool_writes_what_in_process_does(
    start: str, reference: Path, suite4: Path, tmp_path: Path
) -> None:
    """The console script's -j 2 forks its workers from the driver (once the simulation
    modules are imported; AVIC_POOL_START=forkserver: from the fork server; forked, the
    overlay plots are drawn by one plot process of their own, also forked from the driver)
    and writes, byte for byte, what -j 1 does; its last line is printed although it ends
    without the interpreter's teardown (exit status 0)."""
    from avic.batch.executors import POOL_START_ENV, TIMELINE_ENV

    out, timeline = tmp_path / "out", tmp_path / "timeline.jsonl"
    env = {**os.environ, TIMELINE_ENV: str(timeline), POOL_START_ENV: start}
    proc = subprocess.run(_cli("--suite", str(suite4), "--out", str(out), "-j", "2", "--quiet"),
                          env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("compare: 4 of 4 runs: 4 ok")
    assert _table(out) == _table(reference)
    assert _run_files(out) == _run_files(reference)
    events = [json.loads(ln) for ln in timeline.read_text().splitlines()]
    driver = {e["pid"] for e in events if e["kind"] == "driver"}
    workers = {(e["pid"], e["ppid"]) for e in events if e["kind"] == "job"}
    plotters = {(e["pid"], e["ppid"]) for e in events if e["kind"] == "plot"}
    assert len(driver) == 1
    assert workers
    assert plotters
    assert not {p for p, _ in workers | plotters} & driver
    assert ({pp for _, pp in workers} == driver) == (start == "fork")
    if start == "fork":  # the plots apart: one process, not a job worker, the driver's child
        assert len(plotters) == 1
        assert not {p for p, _ in plotters} & {p for p, _ in workers}
        assert {pp for _, pp in plotters} == driver
    else:  # the job workers draw the plots (from the fork server, as they are)
        assert {p for p, _ in plotters} <= {p for p, _ in workers}


_PLOT_PROCESS_SCRIPT = """
import json, sys, time
from pathlib import Path
from avic.batch import executors as E

proc = E.prestart_plot_process()  # first thing, as `avic compare` does
assert proc is not None, "a fresh interpreter may fork"
import mujoco, pinocchio  # then this process goes on importing the simulator
from avic import batch
from avic.batch.jobs import verify_run
from avic.batch.summary import overlay_plots

out = Path(sys.argv[2])
rows = [verify_run(job, out)[0] for job in batch.load_suite(Path(sys.argv[1])).jobs()]
plots = overlay_plots(rows)
taken = E.take_plot_process(out)
for k, plot in enumerate(plots):
    taken.submit_plot(k, plot)
done = []
t0 = time.monotonic()
while taken.plots_in_flight() and time.monotonic() - t0 < 120:
    taken.poll(0.2)
    done += taken.plots_done()
maps = {pid: Path(f"/proc/{pid}/maps").read_text() for pid in (taken.pid, E.os.getpid())}
taken.close()
print(json.dumps({"same": taken is proc, "pid": taken.pid, "alive": taken._proc.is_alive(),
                  "done": [[k, str(r)] for k, r in sorted(done)],
                  "maps": {str(p): m for p, m in maps.items()}}))
"""


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="reads /proc/PID/maps")
def test_the_prestarted_plot_process_holds_only_the_plots(
    reference: Path, suite4: Path, tmp_path: Path
) -> None:
    """The plot process ``avic compare`` starts first thing draws the overlay plots that
    -j 1 draws, byte for byte, and has mapped matplotlib's renderer but neither MuJoCo nor
    Pinocchio, which the driver imported after it (so the tree holds no second copy of the
    simulator, nor an idle fork server); closed, it is gone."""
    out = tmp_path / "out"
    shutil.copytree(reference, out)
    for png in (out / "plots").glob("*.png"):
        png.unlink()
    proc = subprocess.run([sys.executable, "-c", _PLOT_PROCESS_SCRIPT, str(suite4), str(out)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout.splitlines()[-1])
    assert res["same"]
    assert res["done"] == [[0, str(out / "plots/plane-constant.png")],
                           [1, str(out / "plots/force-change-sine.png")]]  # fmt: skip
    for name in ("plane-constant.png", "force-change-sine.png"):
        assert (out / "plots" / name).read_bytes() == (reference / "plots" / name).read_bytes()
    plotter = res["maps"].pop(str(res["pid"]))
    (driver,) = res["maps"].values()
    for lib in ("mujoco", "pinocchio"):
        assert lib in driver
        assert lib not in plotter
    assert "_backend_agg" in plotter
    assert not res["alive"]


def test_plots_of_a_non_drawing_executor_go_to_a_pool(
    reference: Path, suite4: Path, tmp_path: Path
) -> None:
    """The lockstep executor draws no plots: with -j 2 they are drawn by a pool of their
    own, side by side, and are the files -j 1 writes (the 1-D jobs take the normal path)."""
    res = batch.run_suite(batch.load_suite(suite4).jobs(), tmp_path, workers=2,
                          executor="lockstep", suite_name="four")  # fmt: skip
    assert res.count("ok") == 4
    assert res.plots_on_workers == 2 == len(res.plots)
    assert _table(tmp_path) == _table(reference)
    assert _run_files(tmp_path) == _run_files(reference)
    one = batch.run_suite(batch.load_suite(suite4).jobs(), tmp_path / "one", workers=1,
                          executor="lockstep", suite_name="four")  # fmt: skip
    assert one.plots_on_workers == 0  # -j 1: drawn in this process
    assert [p.read_bytes() for p in one.plots] == [p.read_bytes() for p in res.plots]


def test_submission_order_interleaves_the_last_groups_only() -> None:
    """With workers drawing the plots, the jobs of the last `workers` groups are submitted
    in turn (their plots then start together); the others keep job order; one worker or
    one group: job order (orders written out by hand)."""
    g = ["a"] * 3 + ["b"] * 2 + ["c"] * 3 + ["d"] * 3
    assert batch.submission_order(range(11), g, 2) == [0, 1, 2, 3, 4, 5, 8, 6, 9, 7, 10]
    assert batch.submission_order(range(11), g, 3) == [0, 1, 2, 3, 5, 8, 4, 6, 9, 7, 10]
    assert batch.submission_order(range(11), g, 1) == list(range(11))
    assert batch.submission_order([3, 4, 7, 9, 10], g, 2) == [3, 4, 7, 9, 10]  # c has one job left
    assert batch.submission_order([0, 1], g, 2) == [0, 1]
    assert batch.submission_order([], g, 2) == []


@pytest.mark.parametrize("name", ["arm-sinusoid", "arm-plane"])
def test_the_scene_the_suite_check_compiled_runs_as_a_new_one(name: str) -> None:
    """The arm check (preflight) leaves the scene it compiled to the runs of its process
    (and of a pool forked from it): the run takes it, compiles none, and gives the trace of
    a run on a new scene bit for bit (same code, same inputs)."""
    from avic.envs import scenario as S
    from avic.envs.arm import run as arm_run

    scn = arm_scenarios()[name].replace(duration=0.4)
    S._GEOMETRY_OK.clear()
    S._arm_geometry.cache_clear()
    arm_run._SCENES.clear()
    S.preflight(scn)
    (checked,) = arm_run._SCENES[arm_run.scene_key(scn)]
    trace = runner.run(scn, check=False).trace
    assert arm_run._SCENES[arm_run.scene_key(scn)] == [checked]  # taken and given back
    assert trace.equals(arm_run.simulate_arm(scn, scene=arm_run.build_scene(scn)))


# the Ray executor: tests/test_ray_cluster.py (a real two-node cluster, no shared storage)


# ----------------------------------------------------------------------------------------
# failures


def test_failed_run_is_a_row_and_the_others_go_on(tmp_path: Path) -> None:
    """A job that fails at run time, on the process pool: its ANFIS model file is corrupted
    after the suite was checked (a model that is corrupt already is refused up front:
    tests/test_robustness.py)."""
    model = tmp_path / "model.json"
    model.write_bytes(builtin_model_path().read_bytes())
    scn = paper_scenarios()["plane-constant"].replace(
        name="bad-model", controller=PIDPANFISAVICConfig(model=str(model))
    )
    (tmp_path / "bad-model.toml").write_text(dumps(scn))
    suite = tmp_path / "suite.toml"
    suite.write_text('scenarios = ["plane-constant", "bad-model.toml", "force-change-constant"]\n')
    out = tmp_path / "out"
    jobs = batch.load_suite(suite).jobs()
    model.write_text('{"schema": "something else"}')
    res = batch.run_suite(jobs, out, workers=2)
    assert res.count("failed") == 1
    rows = batch.read_results_csv(out / "results.csv")
    assert [(r["scenario"], r["status"]) for r in rows] == [
        ("plane-constant", "ok"), ("bad-model", "failed"), ("force-change-constant", "ok")]  # fmt: skip
    assert rows[1]["error"].startswith(f"ModelFileError: {model}: ")
    assert "\n" not in rows[1]["error"]
    assert rows[1]["run_dir"] == ""
    assert rows[1]["true_overshoot"] == ""
    summary = (out / "summary.md").read_text()
    assert "## Failed runs" in summary
    assert "bad-model" in summary


def test_failed_run_in_process(
    monkeypatch: pytest.MonkeyPatch, suite4: Path, tmp_path: Path
) -> None:
    real = runner.run

    def flaky(scn: Any, observer: Any = None, **kw: Any) -> runner.RunResult:
        if scn.name == "force-change-sine" and scn.controller.KIND == "aic":
            raise RuntimeError("boom\nsecond line")
        return real(scn, observer, **kw)

    monkeypatch.setattr(runner, "run", flaky)
    res = batch.run_suite(batch.load_suite(suite4).jobs(), tmp_path, workers=1, plots=False)
    assert [r["status"] for r in res.rows] == ["ok", "ok", "failed", "ok"]
    assert res.rows[2]["error"] == "RuntimeError: boom second line"


# ----------------------------------------------------------------------------------------
# resume and interrupts


def test_resume_reruns_only_what_is_missing_or_stale(
    reference: Path, suite4: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    shutil.copytree(reference, out, copy_function=shutil.copy2)
    jobs = batch.load_suite(suite4).jobs()
    stale, gone = batch.run_dir_of(jobs[1], out), batch.run_dir_of(jobs[2], out)
    text = (stale / "metrics.json").read_text()
    (stale / "metrics.json").write_text(text.replace('"version": "', '"version": "0.0.0-old'))
    shutil.rmtree(gone)
    before = _metrics_mtimes(out)
    res = batch.run_suite(jobs, out, workers=1, resume=True, plots=False)
    assert res.resumed == 2
    assert res.count("ok") == 4
    after = _metrics_mtimes(out)
    for name, t in before.items():
        assert (after[name] == t) == (name != stale.name), name
    assert _table(out) == _table(reference)


def test_sigint_stops_cleanly_and_resume_continues(long_suite: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(_cli("--suite", str(long_suite), "--out", str(out), "-j", "2"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    _wait_for_rows(out / "results.csv", 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert "interrupted" in last
    assert "--resume" in last
    assert "of 8 runs finished" in last
    _check_no_partial_files(out)
    assert not (out / "summary.md").exists()
    rows = batch.read_results_csv(out / "results.csv")
    finished = {p.parent.name for p in (out / "runs").glob("*/metrics.json")}
    assert 1 <= len(rows) < 8
    assert {Path(r["run_dir"]).name for r in rows} == finished
    jobs = batch.load_suite(long_suite).jobs()
    order = [j.key for j in jobs]
    assert [r["key"] for r in rows] == sorted((r["key"] for r in rows), key=order.index)

    before = _metrics_mtimes(out)
    rc = batch.cmd_compare(_namespace("--suite", str(long_suite), "--out", str(out), "-j", "2",
                                      "--resume", "--no-plots", "--quiet"))  # fmt: skip
    assert rc == 0
    after = _metrics_mtimes(out)
    assert all(after[k] == t for k, t in before.items())
    assert len(after) == 8
    fresh = tmp_path / "fresh"
    batch.run_suite(jobs, fresh, workers=2, plots=False)
    assert _table(out) == _table(fresh)


def test_second_sigint_aborts_running_jobs(long_suite: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(_cli("--suite", str(long_suite), "--out", str(out), "-j", "2"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    _wait_for_rows(out / "results.csv", 1, proc)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    _check_no_partial_files(out)
    rows = batch.read_results_csv(out / "results.csv")
    assert all(r["status"] == "ok" for r in rows)
    assert {Path(r["run_dir"]).name for r in rows} == {
        p.parent.name for p in (out / "runs").glob("*/metrics.json")}  # fmt: skip


def test_results_table_is_rewritten_atomically(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every state of results.csv is a table of finished runs (checked after each write)."""
    seen: list[int] = []
    real = batch.write_results_csv

    def spy(path: Path, rows: Any) -> None:
        real(path, rows)
        seen.append(len(batch.read_results_csv(path)))
        assert not [
            p
            for p in path.parent.iterdir()
            if p.name.startswith(".") and p.name != ".avic-compare.lock"
        ]

    monkeypatch.setattr(batch.driver, "write_results_csv", spy)  # where the driver looks it up
    jobs = batch.paper_suite().override(controllers=["pid_p_avic"]).jobs()[:3]
    batch.run_suite(jobs, tmp_path, workers=1, plots=False)
    assert seen == [0, 1, 2, 3, 3]
    assert os.listdir(tmp_path / "runs")
    assert (tmp_path / "summary.md").exists()
