"""Mutation testing with mutmut 3, one module at a time (docs/testing.md).

mutmut copies the source tree to ``mutants/``, rewrites each function of the mutated
module into a trampoline over its mutants, and puts that copy first on ``sys.path``. Our
package ``avic`` is mapped from top-level folders (``[tool.setuptools.package-dir]``),
which mutmut does not follow: it would mutate ``controllers/ntd.py`` while the tests keep
importing the editable ``avic.controllers.ntd``. So each module is staged first: the
package is assembled as ``src/avic/...`` (the layout mutmut expects) in
``.mutation/<module>/`` with a copy of the tests and a pyproject.toml whose
``[tool.mutmut]`` names the module and its fast tests. The mutated copy is then what
``import avic`` finds (mutmut's ``mutants/src`` comes before the editable finder, which
``sys.meta_path`` consults last). ``.mutation/`` is git-ignored and keeps mutmut's cache,
so a second run only re-checks what changed.

    bash scripts/mutation.sh controllers/ntd.py            # run one module
    bash scripts/mutation.sh --all                          # every module of the table
    bash scripts/mutation.sh --table                        # print docs/testing.md's table
    bash scripts/mutation.sh --survivors controllers/ntd.py # the surviving mutants' diffs

Equivalent mutants (no test can tell them from the original) are listed, each with its
reason, in ``scripts/mutation_equivalent.toml``; the score leaves them out. ``--write-docs``
writes the table from this tree's runs and keeps the other modules' rows (figures, date,
the hashes of the module and tests they were made with) from ``scripts/mutation_runs.json``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STAGE = ROOT / ".mutation"
EQUIVALENT = ROOT / "scripts" / "mutation_equivalent.toml"
# every module's last run as docs/testing.md shows it (figures, run date, the hashes of the
# module and its tests then): kept for modules that were not run in this tree
RUNS = ROOT / "scripts" / "mutation_runs.json"
KILLED = ("killed", "timeout", "caught by type check")

# import package -> source folder ([tool.setuptools.package-dir] in pyproject.toml)
PACKAGE_DIR = {
    "avic": "workbench",
    "avic/core": "core",
    "avic/anfis": "anfis",
    "avic/controllers": "controllers",
    "avic/robot_assets": "robot_assets",
    "avic/geometry": "geometry",
    "avic/envs": "envs",
}

# module (source path) -> the fast tests that exercise it (seconds, not minutes: every
# mutant runs the ones that reach the mutated function)
MODULES: dict[str, list[str]] = {
    "controllers/__init__.py": ["tests/test_controllers_1d.py"],
    # the impedance law's arithmetic, shared by one controller and a batch (lockstep)
    "controllers/arith.py": ["tests/test_controller_batch.py", "tests/test_controllers_unit.py"],
    "controllers/base.py": ["tests/test_controllers_unit.py", "tests/test_controller_batch.py"],
    "controllers/batch.py": ["tests/test_controller_batch.py", "tests/test_controllers_unit.py"],
    "controllers/registry.py": [  # its own unit tests (fake plug-ins), then the kinds in use
        "tests/test_registry.py",
        "tests/test_controller_names.py",
        "tests/test_controllers_unit.py",
    ],
    "controllers/anfis_rate.py": ["tests/test_sigma_anfis.py", "tests/test_controllers_unit.py"],
    "controllers/filter.py": [
        "tests/test_filter_and_stability.py",
        "tests/test_controllers_unit.py",
    ],
    "controllers/impedance.py": [  # the law, its fused 1-D loop and ImpedanceBatch (rows)
        "tests/test_controllers_unit.py",
        "tests/test_controllers_1d.py",
        "tests/test_controller_batch.py",
        "tests/test_fastpaths.py",
        "tests/test_oned.py",  # the fused 1-D loop against the stepped one, cap and records
    ],
    "controllers/ntd.py": [  # the NTD also on rows (the lockstep's batch)
        "tests/test_ntd.py",
        "tests/test_controllers_unit.py",
        "tests/test_controller_batch.py",
    ],
    "controllers/rate.py": ["tests/test_controllers_unit.py"],
    "controllers/stability.py": [
        "tests/test_filter_and_stability.py",
        "tests/test_controllers_unit.py",
    ],
    # the 1-D model's own tests only: the controller suites run whole scenarios
    "envs/oned.py": [
        "tests/test_oned.py",
        # OneDEnv (the environment API) against the hand-written loop, gymnasium's checker
        "tests/test_env.py::test_make_obs_is_the_dataclass",
        "tests/test_env.py::test_1d_env_loop_is_the_hand_written_loop",
        "tests/test_env.py::test_1d_env_tool_target_and_done",
        "tests/test_env.py::test_gym_wrapper_passes_gymnasiums_checker",
    ],
    "workbench/metrics.py": [
        "tests/test_metrics_cases.py",
        "tests/test_metrics.py",
        "tests/test_metrics_rules.py",  # no_worse / clearly_better
    ],
    # the Mackey-Glass tests take 12 s: the other Jang checks reach the same code
    "anfis/train.py": [
        "tests/test_anfis.py",
        "tests/test_anfis_train.py",
        "tests/test_anfis_grid.py",
        "-k",
        "not mackey_glass",
    ],
    "envs/arm/faults.py": [
        "tests/test_faults_unit.py",
        "tests/test_faults.py::test_sensor_faults_pure",
    ],
    # the IK: its closed forms and finite differences, the lean DLS against the SVD, the
    # fast step against the general one and against the lockstep rows
    "envs/arm/ik.py": [
        "tests/test_kinematics.py",
        "tests/test_fastpaths.py::test_lean_dls_equals_the_svd_formulation",
        "tests/test_fastpaths.py::test_lean_dls_rows_equals_the_svd_formulation",
        "tests/test_fastpaths.py::test_diffik_servo_command_is_servo_ctrl",
        "tests/test_fastpaths.py::test_diffik_one_call_kinematics_equals_the_three_calls",
        "tests/test_fastpaths.py::test_diffik_measured_base_posture_is_the_command_reset_to_it",
        "tests/test_fastpaths.py::test_diffik_skipped_clamps_are_the_clamps",
        "tests/test_fastpaths.py::test_diffik_fast_step_equals_step",
        "tests/test_lockstep.py::test_ik_rows_equal_diffik_including_near_singular_postures",
    ],
    # the health verdict of every run: its checks by hand-made traces, the arm clearance
    # and the stiffness switch on real runs, the compare's marks end to end
    "workbench/health.py": [
        "tests/test_health.py",
        "tests/test_arm_tick.py::test_health_flags_an_arm_link_near_the_surface",
        "tests/test_stiffness_switch.py",
        "tests/test_batch.py::test_a_blind_sensor_run_is_suspect_in_the_table_and_the_summary",
    ],
    # the desired force and stiffness schedules, the 1-D surfaces' profiles
    "geometry/profiles.py": [
        "tests/test_profiles.py",
        "tests/test_oned.py",
        "tests/test_controllers_1d.py",
    ],
    # the surfaces' heights and normals (the truth the force is projected on)
    "geometry/surfaces/base.py": [
        "tests/test_surface_closed_forms.py",
        "tests/test_surfaces.py",
        "tests/test_surface_kinds.py",
    ],
    "geometry/path.py": ["tests/test_path_geometry.py", "tests/test_path_time_law.py"],
    # the wrench transforms under the F/T sensor model, the surface's spring mount
    "envs/arm/wrench.py": ["tests/test_sensor.py", "tests/test_sensor_model.py"],
    "envs/arm/mount.py": [
        "tests/test_mount.py",
        "tests/test_stiffness.py",
        "tests/test_arm_model.py",
    ],
    "envs/arm/sensor.py": [
        "tests/test_sensor.py",
        "tests/test_sensor_model.py",
        "tests/test_fastpaths.py::test_sensor_update_values_equals_update",
    ],
    "core/config.py": [  # the validation every configuration dataclass inherits
        "tests/test_config.py",
        "tests/test_bad_inputs.py",
        "tests/test_controllers_unit.py",
        "tests/test_registry.py",
        "tests/test_health.py",
        "tests/test_sensor.py",
    ],
    "core/io.py": ["tests/test_io.py"],  # the end-to-end cases: test_robustness, test_batch
    "envs/scenario.py": [  # the schema and its preflight (what a user's mistake meets first)
        "tests/test_bad_inputs.py",
        "tests/test_robustness.py",
        "tests/test_config.py",
        "tests/test_arm_defaults.py",
        "tests/test_surfaces.py",
        "tests/test_scenario_costs.py",
    ],
    # the whole report (tests/test_reproduce.py) takes a minute: its parts on short runs
    "workbench/reproduce.py": [
        "tests/test_reproduce_parts.py",
        "tests/test_reproduce_checks.py",
        "tests/test_reproduce_layout.py",
        "tests/test_reproduce.py::test_fig2_impedance_only_is_the_closed_form_second_order_overshoot",
        "tests/test_reproduce.py::test_fixed_impedance_steady_state_is_the_closed_form",
    ],
}


def _import_path(source: str) -> str:
    """controllers/ntd.py -> src/avic/controllers/ntd.py (the staged copy)."""
    for pkg, folder in sorted(PACKAGE_DIR.items(), key=lambda kv: -len(kv[1])):
        if source == folder or source.startswith(folder + "/"):
            return "src/" + pkg + source[len(folder) :]
    raise SystemExit(f"{source}: not inside a package folder ({', '.join(PACKAGE_DIR.values())})")


def _tests_hash(tests: list[str]) -> str:
    """Hash of the test files a module's selection names, with tests/conftest.py."""
    files = sorted(
        {t.split("::")[0] for t in tests if t.startswith("tests/")} | {"tests/conftest.py"}
    )
    return _tree_hash([ROOT / f for f in files if (ROOT / f).exists()])


def last_run(source: str) -> dict | None:
    """The record of the module's last mutmut run (run.json in its stage), if any."""
    f = STAGE / _slug(source) / "run.json"
    return json.loads(f.read_text()) if f.exists() else None


def run_note(source: str, rec: dict | None = None) -> str:
    """When the module ran and whether its verdicts still hold: "stale" when the module or
    its tests changed since (the hashes the record was made with against today's files),
    "survivors only" when the last run re-checked only those."""
    rec = rec if rec is not None else record(source)
    if rec is None:
        return "(no record)"
    if not rec.get("started_utc"):
        note = "no function to mutate" if rec.get("mutants") == 0 else "(no date)"
    else:
        note = f"{rec['started_utc']} UTC, {rec['minutes']:g} min"
    if rec.get("source_sha256") != _tree_hash([ROOT / source]):
        note += ", **stale: module changed**"
    elif rec.get("tests_sha256") != _tests_hash(MODULES.get(source, [])):
        note += ", **stale: tests changed**"
    if rec.get("survivors_only"):
        note += ", survivors only"
    return note


def _slug(source: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", source.removesuffix(".py")).strip("-")


def _ignore(_dir: str, names: list[str]) -> list[str]:
    return [n for n in names if n == "__pycache__" or n.endswith(".pyc")]


def _tree_hash(paths: list[Path]) -> str:
    h = hashlib.sha256()
    for base in paths:
        files = [base] if base.is_file() else sorted(base.rglob("*"))
        for p in files:
            if p.is_file() and "__pycache__" not in p.parts:
                h.update(str(p.relative_to(ROOT)).encode())
                h.update(p.read_bytes())
    return h.hexdigest()


def _copy_package(dst_root: Path, keep: str | None = None) -> None:
    """Copy the mapped folders into ``dst_root/avic/...``; ``keep``: a staged path
    (src/avic/...) left as it is (mutmut's mutated copy)."""
    for pkg, folder in PACKAGE_DIR.items():
        skip = {p.rsplit("/", 1)[1] for p in PACKAGE_DIR if p.startswith(pkg + "/")}
        top = ROOT / folder
        for src in sorted(top.rglob("*")):
            rel = src.relative_to(top)
            if not src.is_file() or "__pycache__" in rel.parts or src.suffix == ".pyc":
                continue
            if rel.parts[0] in skip and len(rel.parts) > 1:
                continue  # a sub-package, copied from its own folder
            target = dst_root / pkg / rel
            staged = "src/" + pkg + "/" + rel.as_posix()
            if keep is not None and (staged == keep or staged.startswith(keep + "/")):
                continue
            if not target.exists() or target.read_bytes() != src.read_bytes():
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, target)


def stage(source: str, tests: list[str], fresh: bool = False) -> Path:
    """Assemble ``.mutation/<slug>/`` for one module; return its folder.

    The cache (mutmut's verdicts) is kept while the mutated module is unchanged; the rest
    of the package is brought up to date in the stage and in mutmut's copy on every run.
    """
    where = STAGE / _slug(source)
    src_hash = _tree_hash([ROOT / source])
    stamp = where / "source.sha256"
    if where.exists() and (fresh or not stamp.exists() or stamp.read_text() != src_hash):
        shutil.rmtree(where)  # the module changed: mutmut's cached verdicts are void
    _copy_package(where / "src")
    if (where / "mutants" / "src").exists():
        _copy_package(where / "mutants" / "src", keep=_import_path(source))
    if (where / "tests").exists():
        shutil.rmtree(where / "tests")
    shutil.copytree(ROOT / "tests", where / "tests", ignore=_ignore)
    # docs/ too: tests that read it (test_robustness.py's count of cases per class)
    shutil.copytree(ROOT / "docs", where / "docs", ignore=_ignore, dirs_exist_ok=True)
    pyproject = (ROOT / "pyproject.toml").read_text()
    mutated = _import_path(source)
    only = mutated + ("/*" if (ROOT / source).is_dir() else "")
    pyproject += (
        "\n[tool.mutmut]\n"
        'source_paths = ["src/avic"]\n'
        'also_copy = ["docs"]\n'
        f"only_mutate = [{only!r}]\n"
        f"pytest_add_cli_args_test_selection = {tests!r}\n"
        # -p no:cacheprovider: no .pytest_cache inside the copies; -x: first failure kills
        'pytest_add_cli_args = ["-p", "no:cacheprovider", "-x", "-q"]\n'
    ).replace("'", '"')
    (where / "pyproject.toml").write_text(pyproject)
    stamp.write_text(src_hash)
    return where


def _mutmut(where: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    return subprocess.run(
        ["nice", "-n", "15", sys.executable, "-m", "mutmut", *args],
        cwd=where,
        env=env,
        text=True,
        capture_output=True,
        check=False,
    )


def run(source: str, children: int, fresh: bool = False, survivors_only: bool = False) -> None:
    tests = MODULES.get(source)
    if tests is None:
        raise SystemExit(f"{source}: add it with its fast tests to MODULES in {__file__}")
    missing = [
        t for t in tests if t.startswith("tests/") and not (ROOT / t.split("::")[0]).exists()
    ]
    if missing:
        print(f"   (not there yet, left out: {' '.join(missing)})")
        tests = [t for t in tests if t not in missing]
    where = stage(source, tests, fresh)
    print(f"== {source}: mutmut in {where.relative_to(ROOT)} (tests: {' '.join(tests)})")
    names: list[str] = []
    if survivors_only:  # re-check only what survived last time (after new tests)
        eq = equivalents()
        names = [n for n, st in (statuses(source) or {}).items()
                 if st in ("survived", "no tests") and n not in eq]  # fmt: skip
        if not names:
            return
    started, load0, t0 = (
        time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        os.getloadavg()[0],
        time.time(),
    )
    res = _mutmut(where, "run", "--max-children", str(children), *names)
    if res.returncode != 0 and "could not find any test case for any mutant" in res.stdout:
        # e.g. controllers/__init__.py: only module-level code, which mutmut does not mutate
        print(f"    no mutant of {source} is reached by its tests: nothing to run")
    elif res.returncode != 0:
        print(res.stdout, res.stderr)
        raise SystemExit(f"mutmut failed on {source} (exit {res.returncode})")
    record = {
        "started_utc": started,
        "minutes": round((time.time() - t0) / 60.0, 1),
        "load": [round(load0, 1), round(os.getloadavg()[0], 1)],
        "children": children,
        "fresh": fresh,
        "survivors_only": survivors_only,
        "tests_sha256": _tests_hash(tests),
    }
    (where / "run.json").write_text(json.dumps(record, indent=1))
    # the last frame of mutmut's progress line, and its speed
    lines = [ln.rsplit("\r", 1)[-1].strip() for ln in res.stdout.splitlines() if ln.strip()]
    print("   ", "\n    ".join(lines[-2:]))


@dataclass
class Row:
    module: str
    mutants: int
    killed: int
    equivalent: int
    survived: int
    other: int  # not run: no tests reached the function / not checked

    @property
    def score(self) -> float:
        live = self.mutants - self.equivalent
        return 100.0 * self.killed / live if live else 100.0


def equivalents() -> dict[str, str]:
    """Mutant name -> why it is equivalent (scripts/mutation_equivalent.toml)."""
    if not EQUIVALENT.exists():
        return {}
    return {k: str(v) for k, v in tomllib.loads(EQUIVALENT.read_text()).items()}


def statuses(source: str) -> dict[str, str] | None:
    where = STAGE / _slug(source)
    if not (where / "mutants").exists():
        return None
    res = _mutmut(where, "results", "--all", "true")
    out: dict[str, str] = {}
    for line in res.stdout.splitlines():
        name, sep, status = line.strip().rpartition(": ")
        if sep:
            out[name] = status
    return out


def _from_cache(source: str) -> dict | None:
    """The record of the module's run in this tree (run.json and mutmut's verdicts in its
    stage), with its figures, equivalents and the hashes of the module and its tests."""
    rec = last_run(source)
    stamp = STAGE / _slug(source) / "source.sha256"
    if rec is None or not stamp.exists():
        return None
    st = statuses(source)
    if st is None:
        return None
    eq = equivalents()
    killed = sum(s in KILLED for s in st.values())
    judged = {n: eq[n] for n in sorted(st) if n in eq and st[n] not in KILLED}
    survived = sum(1 for n, s in st.items() if s == "survived" and n not in eq)
    import mutmut

    return {
        **rec,
        "source_sha256": stamp.read_text(),
        "mutmut": mutmut.__version__,
        "mutants": len(st),
        "killed": killed,
        "equivalent": len(judged),
        "survived": survived,
        "not_run": len(st) - killed - len(judged) - survived,
        "equivalents": judged,
    }


def kept_records() -> dict[str, dict]:
    """The records docs/testing.md was last written from (scripts/mutation_runs.json)."""
    return json.loads(RUNS.read_text()) if RUNS.exists() else {}


def record(source: str, kept: dict[str, dict] | None = None) -> dict | None:
    """The module's last run: this tree's (its cache) or the kept one, whichever is newer."""
    here = _from_cache(source)
    old = (kept_records() if kept is None else kept).get(source)
    if here is None or (old is not None and old["started_utc"] > here["started_utc"]):
        return old
    return here


def row(source: str, rec: dict | None = None) -> Row | None:
    rec = rec if rec is not None else record(source)
    if rec is None:
        return None
    return Row(source, rec["mutants"], rec["killed"], rec["equivalent"], rec["survived"],
               rec["not_run"])  # fmt: skip


def table(sources: list[str], recs: dict[str, dict | None] | None = None) -> str:
    recs = recs if recs is not None else {s: record(s) for s in sources}
    lines = [
        "| module | mutants | killed | equivalent | survived | not run | score | run |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for s in sources:
        r = row(s, recs[s]) if recs[s] is not None else None
        if r is None:
            lines.append(f"| `{s}` | (not run) | | | | | | |")
            continue
        lines.append(
            f"| `{s}` | {r.mutants} | {r.killed} | {r.equivalent} | {r.survived} "
            f"| {r.other} | {r.score:.1f} % | {run_note(s, recs[s])} |"
        )
    return "\n".join(lines)


def write_docs(sources: list[str]) -> None:
    """Replace the table between the markers of docs/testing.md, with the equivalents.

    A module run in this tree gives its row from the cache; any other keeps the row of its
    last run from scripts/mutation_runs.json (its figures, date and the hashes of the
    module and tests it was made with, so that a later change still marks it stale).
    The file is updated with the rows written."""
    doc = ROOT / "docs" / "testing.md"
    text = doc.read_text()
    start, end = "<!-- mutation-table -->", "<!-- /mutation-table -->"
    i, j = text.index(start) + len(start), text.index(end)
    kept = kept_records()
    recs = {s: record(s, kept) for s in sources}
    here = sorted(s for s, r in recs.items() if r is not None and r is not kept.get(s))
    runs = [r for r in recs.values() if r is not None and r.get("started_utc")]
    total = sum(r["minutes"] for r in runs)
    loads = [x for r in runs for x in r.get("load", [])]
    versions = sorted({str(r.get("mutmut", "?")) for r in runs})
    lines = [
        "",
        f"Generated by `bash scripts/mutation.sh --write-docs` (mutmut {', '.join(versions)}) "
        "from each module's last run; the run column says when it started (UTC), how long it "
        "took and whether the module or its tests changed since (stale). A module not run in "
        "the tree that writes the table keeps its row from `scripts/mutation_runs.json` (the "
        "records of the rows, with the hashes of the module and of its selected tests they "
        "were made with), so a row is as old as its date says. Regenerate with",
        "",
        "    bash scripts/mutation.sh --children 2 MODULE          # re-run one module",
        "    bash scripts/mutation.sh --all --fresh --children 2   # every module, from scratch",
        "    bash scripts/mutation.sh --write-docs                 # this block",
        "",
        "(A run that is not `--fresh` re-checks only what mutmut forgot since the module's "
        "previous run, so its minutes are not the module's whole cost. "
        f"{total:.0f} min for these last runs on the shared 2-core machine, niced, load "
        f"{min(loads, default=0):g}–{max(loads, default=0):g} where recorded.)",
        "",
        table(sources, recs),
        "",
        'score = killed / (mutants − equivalent); killed includes timeouts; "not run" (no '
        "test of the selection reaches the function) counts against the score.",
        "",
        "Equivalent mutants (`scripts/mutation_equivalent.toml`; a kept row lists those of "
        "its run):",
        "",
    ]
    for s in sources:
        for name, why in sorted((recs[s] or {}).get("equivalents", {}).items()):
            lines.append(f"- `{name}`: {why}")
    lines.append("")
    doc.write_text(text[:i] + "\n".join(lines) + text[j:])
    kept.update({s: r for s, r in recs.items() if r is not None})
    RUNS.write_text(json.dumps(dict(sorted(kept.items())), indent=1, ensure_ascii=False) + "\n")
    print(f"wrote the table of {len(sources)} modules into {doc.relative_to(ROOT)} "
          f"(from this tree's runs: {', '.join(here) or 'none'}; the rest kept)")  # fmt: skip


def survivors(source: str) -> None:
    st = statuses(source) or {}
    eq = equivalents()
    where = STAGE / _slug(source)
    for name, status in sorted(st.items()):
        if status in ("killed", "timeout", "caught by type check"):
            continue
        tag = f"equivalent: {eq[name]}" if name in eq else status
        print(f"### {name} ({tag})")
        if name not in eq:
            print(_mutmut(where, "show", name).stdout)


def main() -> None:
    try:
        import mutmut  # noqa: F401
    except ImportError:
        raise SystemExit('no mutmut: pip install -c constraints.txt -e ".[dev,mutation]"') from None
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("modules", nargs="*", help="source paths, e.g. controllers/ntd.py")
    ap.add_argument("--all", action="store_true", help="every module of MODULES")
    ap.add_argument("--table", action="store_true", help="print the score table (no run)")
    ap.add_argument(
        "--write-docs", action="store_true", help="put the table into docs/testing.md (no run)"
    )
    ap.add_argument("--survivors", action="store_true", help="show surviving mutants (no run)")
    ap.add_argument("--fresh", action="store_true", help="forget the cached verdicts first")
    ap.add_argument(
        "--rerun-survivors", action="store_true", help="re-check only the last run's survivors"
    )
    ap.add_argument("--children", type=int, default=1, help="parallel mutant workers (1)")
    a = ap.parse_args()
    mods = list(MODULES) if a.all or not a.modules else a.modules
    expanded: list[str] = []
    for m in mods:
        m = m.rstrip("/")
        if (ROOT / m).is_dir():
            expanded += sorted(k for k in MODULES if k.startswith(m + "/"))
        else:
            expanded.append(m)
    if a.write_docs:
        write_docs(expanded)
    elif a.table:
        print(table(expanded))
    elif a.survivors:
        for m in expanded:
            survivors(m)
    else:
        for m in expanded:
            run(m, a.children, a.fresh, a.rerun_survivors)
        print(table(expanded))


if __name__ == "__main__":
    main()
