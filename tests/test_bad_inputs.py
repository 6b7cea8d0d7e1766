"""Every bad input a user can give is one line naming the thing, exit status 2, no
traceback, no output written (docs/robustness.md)."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w
from avic.cli import main
from avic.core.config import to_dict
from avic.core.errors import AvicError, ScenarioError
from avic.scenario import Scenario, all_scenarios, dumps, from_mapping
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

GOOD = to_dict(all_scenarios()["plane-constant"])
GOOD_ARM = to_dict(all_scenarios()["arm-sinusoid"])


def _doc(base: dict, **changes) -> str:
    """TOML text of ``base`` with dotted-key changes (``controller__sigma=0.7``)."""
    d = json.loads(json.dumps(base))
    for key, value in changes.items():
        node = d
        parts = key.split("__")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return tomli_w.dumps(_no_none(d))


def _no_none(x):
    """TOML has no null: an unset optional field (None) is left out, as ``dumps`` does."""
    if isinstance(x, dict):
        return {k: _no_none(v) for k, v in x.items() if v is not None}
    return [_no_none(v) for v in x] if isinstance(x, list) else x


# (id, scenario text, extra CLI args, substring the message must contain)
SCENARIO_CASES = [
    ("unknown-key", _doc(GOOD, speed=3), [], "speed: unknown key"),
    ("unknown-nested-key", _doc(GOOD, controller__sgma=0.1), [], "controller.sgma: unknown key"),
    ("wrong-type", _doc(GOOD, duration="long"), [], "duration: expected a number"),
    ("bool-for-number", _doc(GOOD, controller__m=True), [], "controller.m: expected a number"),
    ("list-for-number", _doc(GOOD, controller__b=[1, 2]), [], "controller.b: expected a number"),
    ("negative-stiffness", _doc(GOOD, stiffness__values=[-100.0]), [], "stiffness.values[0]"),
    ("empty-stiffness", _doc(GOOD, stiffness__values=[]), [], "stiffness.values"),
    ("nan", _doc(GOOD, eta=float("nan")), [], "eta: must be finite"),
    ("inf", _doc(GOOD, controller__k=float("inf")), [], "controller.k: must be finite"),
    ("sigma-unstable", _doc(GOOD, controller__sigma=0.7), [], "Routh-Hurwitz bounds"),
    ("zero-sample-time", _doc(GOOD, controller__T=0.0), [], "controller.T"),
    ("negative-dt", _doc(GOOD, oned__dt=-1e-5), [], "oned.dt"),
    ("T-not-multiple", _doc(GOOD, oned__dt=0.003), [], "oned.dt: controller.T = 0.005 s must be a whole multiple"),
    ("controller-dt", _doc(GOOD, controller__dt=0.003), [], "controller.dt: 0.003 s: a scenario's loop period is set by its level"),
    ("control-not-multiple", _doc(GOOD, arm__control_dt=0.0015), [], "arm.control_dt"),
    ("zero-duration", _doc(GOOD, duration=0.0), [], "duration"),
    ("negative-seed", _doc(GOOD, seed=-1), [], "seed"),
    ("unknown-controller-kind", _doc(GOOD, controller__kind="pid"), [], "controller.kind: must be one of"),
    ("unknown-surface-kind", _doc(GOOD, surface__kind="cube"), [], "surface.kind: must be one of 'plane', 'slope', 'sinusoid', 'complex', 'freeform', got 'cube'"),
    ("unknown-level", _doc(GOOD, level="3d"), [], "level"),
    ("force-times-order", _doc(GOOD, force__offset=[20.0, 30.0, 40.0], force__times=[1.0, 0.5]), [], "force.times"),
    ("force-amplitude-length", _doc(GOOD, force__amplitude=[1.0, 2.0]), [], "force.amplitude"),
    ("raster-width", _doc(GOOD, path__kind="raster", path__width=0.01), [], "path.width"),
    ("name-escapes", _doc(GOOD, name="../../etc"), [], "name"),
    ("negative-gap", _doc(GOOD, oned__gap=-0.01), [], "oned.gap"),
    ("zero-k-e-design", _doc(GOOD, controller__k_e_design=0.0), [], "controller.k_e_design"),
    ("fault-interval", _doc(GOOD, arm__faults__nan=[[2.0, 1.0]]), [], "arm.faults.nan[0]"),
    ("fault-shift-too-big", _doc(GOOD, arm__faults__surface_shift=[[1.0, 2.0, 0.5]]), [], "arm.faults.surface_shift[0]"),
    ("hfield-too-fine", _doc(GOOD_ARM, surface__resolution=[2000, 2000]), [], "too fine for the tool"),
    ("missing-model-file", _doc(GOOD, controller__kind="pid_p_anfis_avic", controller__model="nope.json"), [], "controller.model: no such file"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("case", "text", "extra", "needle"), SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES]
)
def test_bad_scenario_file(tmp_path, capsys, case, text, extra, needle):
    f = tmp_path / f"{case}.toml"
    f.write_text(text)
    out = tmp_path / "out"
    for argv in (["validate", str(f)], ["run", str(f), "--out", str(out), *extra]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0, err
        assert needle in err, err
        assert str(f) in err, err  # names the file
    assert not out.exists() or not any(out.iterdir())  # nothing written


def _model_file(tmp_path: Path, change) -> Path:
    from avic.controllers.anfis_rate import builtin_model_path

    data = json.loads(builtin_model_path().read_text())
    text = change(data)
    p = tmp_path / "model.json"
    p.write_text(text if isinstance(text, str) else json.dumps(text))
    return p


OTHER_CASES = [
    ("missing-file", lambda tp: ["run", str(tp / "nope.toml")], "no such file"),
    ("not-toml", lambda tp: ["run", str(_write(tp / "x.toml", "a = = 1"))], "not valid TOML"),
    ("folder-as-scenario", lambda tp: ["validate", str(_mkdir(tp / "d.toml"))], "is a folder"),
    ("unknown-builtin", lambda tp: ["run", "plane-constnat"], "neither a built-in scenario"),
    ("set-without-equals", lambda tp: ["run", "plane-constant", "--set", "controller.sigma"], "expected key=value"),
    ("set-unknown-table", lambda tp: ["run", "plane-constant", "--set", "ctl.sigma=1"], "'ctl' is not a table"),
    ("set-out-of-range", lambda tp: ["run", "plane-constant", "--set", "controller.m=-1"], "controller.m"),
    ("set-nan", lambda tp: ["run", "plane-constant", "--set", "eta=nan"], "eta: must be finite"),
    ("unknown-controller", lambda tp: ["run", "plane-constant", "--controller", "pd"], "unknown controller 'pd'"),
    ("out-is-a-file", lambda tp: ["run", "plane-constant", "--out", str(_write(tp / "f", "x"))], "not a folder"),
    ("rerun-bad-mode", lambda tp: ["run", "plane-constant", "--rerun", "movie", "--out", str(tp / "o")], "movie"),
    ("rerun-save-missing-dir", lambda tp: ["run", "plane-constant", "--rerun", f"save={tp}/no/x.rrd", "--out", str(tp / "o")], "no"),
    ("model-wrong-version", lambda tp: ["run", "plane-constant", "--controller", "pid_p_anfis_avic", "--set",
                                        f'controller.model="{_model_file(tp, lambda d: {**d, "version": 99})}"', "--out", str(tp / "o")], "version"),
    ("model-truncated", lambda tp: ["run", "plane-constant", "--controller", "pid_p_anfis_avic", "--set",
                                    f'controller.model="{_model_file(tp, lambda d: json.dumps(d)[:200])}"', "--out", str(tp / "o")], "model"),
    ("reproduce-unknown-controller", lambda tp: ["reproduce", "--controllers", "foo", "--out", str(tp / "o")], "unknown foo"),
    ("train-zero-epochs", lambda tp: ["train-anfis", "--epochs", "0", "--out", str(tp / "o"), "--quick"], "epochs"),
]  # fmt: skip


def _write(p: Path, text: str) -> Path:
    p.write_text(text)
    return p


def _mkdir(p: Path) -> Path:
    p.mkdir()
    return p


@pytest.mark.parametrize(("case", "argv", "needle"), OTHER_CASES, ids=[c[0] for c in OTHER_CASES])
def test_bad_cli_input(tmp_path, capsys, case, argv, needle):
    assert main(argv(tmp_path)) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    assert needle in err, err
    assert "Traceback" not in err
    out = tmp_path / "o"
    assert not out.exists() or not any(
        p.suffix in (".json", ".parquet", ".md") for p in out.rglob("*")
    )


def test_process_exit_status_and_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(_doc(GOOD, controller__sgma=0.1))
    proc = subprocess.run([sys.executable, "-m", "avic.cli", "run", str(bad)],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1
    assert "controller.sgma" in proc.stderr


def test_scenario_files_are_data_not_code(tmp_path, capsys):
    # TOML is parsed, never evaluated: an expression in a value is just a wrong type
    bad = tmp_path / "eval.toml"
    bad.write_text(_doc(GOOD, duration="__import__('os').system('touch pwned')"))
    assert main(["validate", str(bad)]) == 2
    assert not Path("pwned").exists()
    assert "duration: expected a number" in capsys.readouterr().err


# --------------------------------------------------------------------------- property test

FIELDS = sorted(
    {k for k in to_dict(Scenario())}
    | {"m", "b", "k", "k_p", "sigma", "T", "dt", "values", "times", "offset", "kind", "gap"}
)
scalars = st.one_of(
    st.integers(-10, 10**6), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.text(max_size=8), st.sampled_from(["pid_p_avic", "aic", "plane", "slope", "line", "1d", "arm"]),
)  # fmt: skip
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3),
        st.dictionaries(st.sampled_from(FIELDS), inner, max_size=4),
    ),
    max_leaves=12,
)
documents = st.dictionaries(st.sampled_from(FIELDS), values, max_size=6)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documents)
def test_loader_accepts_valid_or_raises_own_error(doc):
    try:
        scn = from_mapping(doc, source="random.toml")
    except ScenarioError as e:
        assert str(e).startswith("random.toml: ")  # noqa: PT017 - either outcome is valid
        return
    assert isinstance(scn, Scenario)
    assert from_mapping(tomllib.loads(dumps(scn))) == scn  # a valid one round-trips


@settings(max_examples=100, deadline=None)
@given(st.dictionaries(st.sampled_from(FIELDS), values, max_size=4))
def test_arbitrary_errors_are_avic_errors(doc):
    try:
        scn = from_mapping({"controller": doc})
    except AvicError as e:
        assert str(e)  # noqa: PT017 - a message, never a bare error
    else:
        assert isinstance(scn, Scenario)
