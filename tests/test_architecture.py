"""The package layout: one import namespace, no import cycle between files, a MuJoCo-free
1-D model. The layer contracts themselves are import-linter's (scripts/check-imports.sh)."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _package_dirs() -> dict[str, Path]:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    return {pkg: ROOT / folder for pkg, folder in cfg["package-dir"].items()}


def _modules() -> dict[str, Path]:
    """Every module of the package -> its source file, from the package-dir mapping."""
    dirs = _package_dirs()
    out: dict[str, Path] = {}
    for pkg, folder in dirs.items():
        for f in folder.rglob("*.py"):
            rel = f.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join([pkg, *parts])
            # a sub-folder mapped to its own package is listed under that package
            if any(other != pkg and other.startswith(pkg + ".") and name.startswith(other)
                   for other in dirs):  # fmt: skip
                continue
            out[name] = f
    return out


def _imports(path: Path, modules: set[str]) -> set[str]:
    """Our modules that ``path`` imports (module level or inside functions), less the
    imports under ``if TYPE_CHECKING:``, which never run."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for b in node.body for n in ast.walk(b))
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
            names = [n for n in names[:-1] if n in modules] or [node.module]
        else:
            continue
        for n in names:
            while n and n not in modules:
                n = n.rpartition(".")[0]
            if n:
                found.add(n)
    return found


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_between_any_two_files() -> None:
    mods = _modules()
    assert "avic.envs.oned" in mods
    assert "avic.core.errors" in mods
    graph = {m: _imports(p, set(mods)) - {m} for m, p in mods.items()}
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_1d_model_imports_without_mujoco() -> None:
    code = "import avic.envs.oned, sys; assert 'mujoco' not in sys.modules, 'mujoco imported'"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_the_import_names_are_the_installed_package() -> None:
    """From the repository root (cwd on sys.path), `avic` is the installed package, and
    none of the old top-level names is importable."""
    code = (
        "import importlib.util as u, avic.controllers as c\n"
        "assert c.__name__ == 'avic.controllers'\n"
        "for old in ('envs', 'controllers', 'anfis', 'robot_assets', 'core', 'geometry',"
        " 'workbench'):\n"
        "    spec = u.find_spec(old)\n"
        "    assert spec is None or 'site-packages' in (spec.origin or ''), old\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT / "tests")


@pytest.mark.slow
def test_the_wheel_holds_exactly_one_top_level_package(tmp_path: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(tmp_path),
         str(ROOT)],
        check=True, capture_output=True,
    )  # fmt: skip
    (wheel,) = tmp_path.glob("avic_sim-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"avic"}
    assert "avic/controllers/data/sigma_anfis.json" in names
    assert "avic/envs/arm/run.py" in names
    assert "avic/core/errors.py" in names


@pytest.mark.parametrize("control_dt", [0.005, 0.001])
def test_every_loop_runs_the_laws_one_implementation(
    monkeypatch: pytest.MonkeyPatch, control_dt: float
) -> None:
    """One implementation of each control law (issue 15.4, docs/lockstep.md): the arm's
    single-run loop, the 1-D loop and the lockstep rows all run the law's own functions,
    :func:`avic.controllers.impedance.adapt_law` (the adaptive law, σ) and the NTD's
    :func:`avic.controllers.ntd.fhan`, so that an edit of the law is an edit of every run.
    Counted by wrapping both: one call of each per adaptation period T (one per tick at
    200 Hz, every fifth at 1 kHz). A loop with its own copy of the law calls neither."""
    from avic.controllers import impedance, ntd
    from avic.envs.arm.lockstep import simulate_lockstep
    from avic.envs.arm.run import simulate_arm
    from avic.runner import run as run_scenario
    from avic.scenario import arm_scenarios, paper_scenarios

    calls = {"adapt_law": 0, "fhan": 0}

    def counted(mod: object, name: str) -> None:
        real = getattr(mod, name)

        def wrapper(*a: object, **k: object) -> object:
            calls[name] += 1
            return real(*a, **k)

        monkeypatch.setattr(mod, name, wrapper)

    counted(impedance, "adapt_law")
    counted(ntd, "fhan")
    arm = arm_scenarios()["arm-plane"]
    scn = arm.replace(duration=0.1, arm=arm.arm.replace(control_dt=control_dt))
    assert scn.controller.KIND == "pid_p_avic"
    assert scn.controller.ntd.enabled
    n_ticks = round(scn.duration / control_dt)
    per = max(1, round(scn.controller.T / control_dt))  # ticks per adaptation
    want = -(-n_ticks // per)
    for name, run in (("single", lambda: simulate_arm(scn)),
                      ("lockstep", lambda: simulate_lockstep([scn, scn, scn])[0])):  # fmt: skip
        calls.update(adapt_law=0, fhan=0)
        tr = run()
        assert not tr.stop_reason, (name, tr.stop_reason)
        # (the lockstep steps its three rows in one call of each: ``want`` calls in all)
        assert calls == {"adapt_law": want, "fhan": want}, (name, control_dt, calls)
    one = paper_scenarios()["plane-constant"].replace(duration=0.05)  # the fused 1-D loop
    assert one.controller.KIND == "pid_p_avic"
    assert one.controller.ntd.enabled
    calls.update(adapt_law=0, fhan=0)
    run_scenario(one)
    n_1d = round(one.duration / one.oned.dt)
    per_1d = round(one.controller.T / one.oned.dt)
    assert calls["adapt_law"] == calls["fhan"] == -(-n_1d // per_1d), calls
