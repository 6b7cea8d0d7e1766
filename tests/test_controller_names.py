"""One meaning per name: a controller kind is the same controller in `avic run`, `avic compare`
and `avic reproduce`, and every scenario field is used or refused (issue 14 item 5)."""

import json

import pytest
from avic.batch.suite import job_scenario, paper_suite
from avic.cli import main
from avic.core.errors import AvicError
from avic.reproduce import run_tables
from avic.scenario import apply_sets, resolve

# Whether each kind tracks f_d through the NTD, as the paper defines the kinds (EQUATIONS.md
# section 6 and docs/paper-choices.md): the NTD is the paper's contribution, absent from the
# references of AIC (ref. 25) and AVIC (ref. 22). Written here, not read from the code.
NTD_OF_KIND = {"aic": False, "avic": False, "pid_p_avic": True, "pid_p_anfis_avic": True}


@pytest.mark.parametrize("kind", sorted(NTD_OF_KIND))
@pytest.mark.parametrize("scenario", ["plane-constant", "complex-sine", "arm-plane"])
def test_a_kind_is_the_same_controller_in_run_and_compare(scenario: str, kind: str) -> None:
    scn = resolve(scenario)
    as_run = scn.with_controller(kind) if kind != scn.controller.KIND else scn  # avic run
    as_compare = job_scenario(scn, level=None, controller=kind, seed=None, paper_ntd=True)
    assert as_run.controller == as_compare.controller
    if kind != scn.controller.KIND:
        assert as_run.controller.ntd.enabled is NTD_OF_KIND[kind]


def test_run_aic_equals_the_compare_and_reproduce_cell(tmp_path, capsys) -> None:
    # the trap of the issue: run kept the NTD (3.76 N) while compare showed AIC without (7.91)
    out = tmp_path / "aic"
    assert (
        main(["run", "plane-constant", "--controller", "aic", "--no-plots", "--out", str(out)]) == 0
    )
    text = capsys.readouterr().out
    assert "· aic · NTD off ·" in text
    ran = json.loads((out / "metrics.json").read_text())
    assert ran["ntd"] is False
    cells, _ = run_tables(["aic"])
    cell = next(c for c in cells if c.case == "plane" and c.force_kind == "constant")
    assert ran["metrics_true"]["overshoot"] == pytest.approx(cell.ours, rel=1e-9)
    # the paper suite runs the same scenario for this cell
    suite = paper_suite()
    scn = next(s for s in suite.scenarios if s.name == "plane-constant")
    job = job_scenario(scn, level=None, controller="aic", seed=None, paper_ntd=suite.paper_ntd)
    assert job.controller.ntd.enabled is False


def test_ntd_can_still_be_switched_on_explicitly(tmp_path, capsys) -> None:
    out = tmp_path / "aic-ntd"
    argv = ["run", "plane-constant", "--controller", "aic", "--set", "controller.ntd.enabled=true",
            "--no-plots", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert "· aic · NTD on (r 3500, h 0.007) ·" in capsys.readouterr().out
    with_ntd = json.loads((out / "metrics.json").read_text())["metrics_true"]["overshoot"]
    cells, _ = run_tables(["aic"])
    without = next(c for c in cells if c.case == "plane" and c.force_kind == "constant").ours
    assert with_ntd < 0.7 * without  # the NTD slows the commanded force: a smaller impact


def test_controller_dt_in_a_scenario_is_refused_not_ignored() -> None:
    scn = resolve("plane-constant")
    with pytest.raises(AvicError, match=r"controller\.dt.*oned\.dt.*arm\.control_dt"):
        apply_sets(scn, ["controller.dt=1e-4"])
    # the level's own setting is the way, and it is used
    faster = apply_sets(scn, ["oned.dt=2.5e-5"])
    from avic.envs.scenario import oned_config

    one, ctl = oned_config(faster)
    assert one.dt == ctl.dt == 2.5e-5


def test_controller_dt_in_a_scenario_file_is_refused(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('name = "x"\n[controller]\nkind = "pid_p_avic"\ndt = 1e-4\n')
    with pytest.raises(AvicError, match=r"controller\.dt"):
        resolve(str(path))
