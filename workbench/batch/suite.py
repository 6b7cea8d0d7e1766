"""Suites and jobs: a suite is scenarios × levels × controllers × seeds; it expands into
one resolved :class:`Job` per run, keyed by :meth:`Scenario.key`.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from avic.core.errors import ConfigError, ScenarioError

if TYPE_CHECKING:  # the heavy modules are imported where they are used: `avic --help` stays fast
    from avic import paper
    from avic.scenario import Scenario


PAPER_SUITE = "paper"
PAPER_RAW_SUITE = "paper-raw"  # the paper suite on the arm with Table 1's gains as published
BUILTIN_SUITES = (PAPER_SUITE, PAPER_RAW_SUITE)
SUITE_KEYS = ("name", "scenarios", "controllers", "levels", "seeds", "paper_ntd", "arm_rule")

# ----------------------------------------------------------------------------------------
# suites and jobs


@dataclass(frozen=True)
class Suite:
    """Scenarios × levels × controllers × seeds.

    Attributes:
        name: shown in the summary.
        scenarios: resolved scenarios, in order.
        controllers: controller kinds; empty: each scenario's own controller.
        levels: ``"1d"``/``"arm"``; empty: each scenario's own level.
        seeds: seeds; empty: each scenario's own seed.
        paper_ntd: run the baselines without the NTD as the paper's tables do
            (``avic.paper.TABLE_NTD``), so the numbers equal ``avic reproduce``'s.
        arm_rule: a 1-D scenario run on the arm gets its controller mapped by the arm's
            rule (``avic.envs.arm.defaults.apply_arm_rule``, docs/arm.md); False: the
            gains as written (the ``paper-raw`` suite).
        source: where the suite came from (``"paper"`` or the file), for messages.
        files: the scenario file of each scenario (``""`` for a built-in), for messages:
            a job refused for a field of its file names that file.
    """

    name: str
    scenarios: tuple[Scenario, ...]
    controllers: tuple[str, ...] = ()
    levels: tuple[str, ...] = ()
    seeds: tuple[int, ...] = ()
    paper_ntd: bool = False
    source: str = ""
    arm_rule: bool = True
    files: tuple[str, ...] = ()

    def override(
        self,
        *,
        controllers: Sequence[str] | None = None,
        level: str | None = None,
        seeds: Sequence[int] | None = None,
    ) -> Suite:
        """The suite with the command line's ``--controllers``, ``--level``, ``--seeds``."""
        out = self
        if controllers is not None:
            out = dataclasses.replace(out, controllers=tuple(check_controllers(controllers)))
        if level is not None:
            out = dataclasses.replace(out, levels=(check_level(level),))
        if seeds is not None:
            out = dataclasses.replace(out, seeds=tuple(check_seeds(seeds)))
        return out

    def jobs(self) -> list[Job]:
        """The suite's jobs in order (see :func:`make_jobs`)."""
        return make_jobs(self)


@dataclass(frozen=True)
class Job:
    """One run of a suite: a resolved scenario and its key (hash of it and the version)."""

    scenario: Scenario
    key: str

    @classmethod
    def of(cls, scenario: Scenario) -> Job:
        """The job of a resolved scenario."""
        return cls(scenario=scenario, key=scenario.key())

    @property
    def dirname(self) -> str:
        """``<scenario>__<controller>__<level>__s<seed>__<key>`` (safe for any file system)."""
        s = self.scenario
        return f"{_safe(s.name)}__{s.controller.KIND}__{s.level}__s{s.seed}__{self.key}"

    @property
    def label(self) -> str:
        """``scenario · controller · level · seed`` for messages."""
        s = self.scenario
        return f"{s.name} · {s.controller.KIND} · {s.level} · seed {s.seed}"


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip(".") or "scenario"


def check_controllers(names: Sequence[str]) -> list[str]:
    """Controller kinds, validated against ``CONFIG_KINDS``."""
    from avic.controllers import CONFIG_KINDS

    names = [n.strip() for n in names if n.strip()]
    unknown = [n for n in names if n not in CONFIG_KINDS]
    if unknown:
        from avic.core.config import did_you_mean

        raise ConfigError(
            f"unknown {', '.join(repr(n) for n in unknown)}{did_you_mean(unknown[0], CONFIG_KINDS)}"
            f"; allowed {', '.join(CONFIG_KINDS)}",
            field="controllers",
        )
    if not names:
        raise ConfigError("needs at least one controller", field="controllers")
    return names


def check_level(level: str) -> str:
    """A level name."""
    from avic.scenario import LEVELS

    if level not in LEVELS:
        raise ConfigError(f"got {level!r}; allowed {', '.join(LEVELS)}", field="level")
    return level


def check_seeds(seeds: Sequence[Any]) -> list[int]:
    """Seeds: integers in [0, 2**63 - 1]."""
    out = []
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= 2**63 - 1:
            raise ConfigError(f"expected integers in [0, 2**63 - 1], got {s!r}", field="seeds")
        out.append(s)
    if not out:
        raise ConfigError("needs at least one seed", field="seeds")
    return out


def paper_suite() -> Suite:
    """Every case of Tables 2-7 (constant and sinusoidal force) × the four table controllers
    on the 1-D level, the baselines without the NTD as in the paper (= ``avic reproduce``)."""
    from avic import paper
    from avic.scenario import paper_scenarios

    scns = tuple(s for name, s in paper_scenarios().items() if name in paper_case_names())
    return Suite(
        name=PAPER_SUITE,
        scenarios=scns,
        controllers=paper.TABLE_CONTROLLERS,
        levels=("1d",),
        paper_ntd=True,
        source=PAPER_SUITE,
    )


def paper_raw_suite() -> Suite:
    """The paper suite on the arm with Table 1's gains as published (no arm rule: only the
    loop's mass rule), for comparison with the mapped ``paper`` suite (docs/arm.md)."""
    return dataclasses.replace(
        paper_suite(), name=PAPER_RAW_SUITE, levels=("arm",), arm_rule=False,
        source=PAPER_RAW_SUITE,
    )  # fmt: skip


def paper_case_names() -> dict[str, tuple[paper.TableCase, str]]:
    """Built-in scenario name -> (table case, ``"constant"``/``"sinusoidal"``)."""
    from avic import paper

    out = {}
    for case in paper.table_cases():
        kind = "constant" if case.force_kind == "constant" else "sine"
        out[f"{case.name.replace('_', '-')}-{kind}"] = (case, case.force_kind)
    return out


def load_suite(path: str | Path) -> Suite:
    """Read a suite TOML file; errors name the file and the key.

    Keys: ``scenarios`` (built-in names or scenario TOML paths, relative to the suite file's
    folder), optional ``controllers``, ``levels``, ``seeds``, ``name``, ``paper_ntd``,
    ``arm_rule`` (default true).
    """
    from avic.core.io import read_input_text
    from avic.scenario import parse_toml

    p = Path(path)
    if not p.exists() and not p.is_symlink():
        raise ScenarioError(
            f"{p}: no such suite file; built-in suites: {', '.join(BUILTIN_SUITES)}"
        )
    data = parse_toml(read_input_text(p, what="suite file"), str(p))
    return suite_from_mapping(data, source=str(p), base=p.parent, default_name=p.stem)


def suite_from_mapping(
    data: Mapping[str, Any], *, source: str, base: Path, default_name: str = "suite"
) -> Suite:
    """Validate a parsed suite document; relative scenario paths are taken from ``base``."""
    for k in data:
        if k not in SUITE_KEYS:
            raise ScenarioError(f"{source}: unknown key {k!r}; allowed {', '.join(SUITE_KEYS)}")
    if "scenarios" not in data:
        raise ScenarioError(f"{source}: scenarios: missing (a list of scenario names or files)")

    def strings(key: str) -> list[str]:
        v = data[key]
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ScenarioError(f"{source}: {key}: expected a list of strings, got {v!r}")
        if not v:
            raise ScenarioError(f"{source}: {key}: must not be empty")
        return v

    try:
        name = data.get("name", default_name)
        if not isinstance(name, str) or not name:
            raise ConfigError(f"expected a non-empty string, got {name!r}", field="name")
        paper_ntd = data.get("paper_ntd", False)
        if not isinstance(paper_ntd, bool):
            raise ConfigError(f"expected true or false, got {paper_ntd!r}", field="paper_ntd")
        arm_rule = data.get("arm_rule", True)
        if not isinstance(arm_rule, bool):
            raise ConfigError(f"expected true or false, got {arm_rule!r}", field="arm_rule")
        controllers = (
            tuple(check_controllers(strings("controllers"))) if "controllers" in data else ()
        )
        levels = tuple(check_level(x) for x in strings("levels")) if "levels" in data else ()
        seeds: tuple[int, ...] = ()
        if "seeds" in data:
            if not isinstance(data["seeds"], list):
                raise ConfigError(
                    f"expected a list of integers, got {data['seeds']!r}", field="seeds"
                )
            seeds = tuple(check_seeds(data["seeds"]))
    except ConfigError as e:
        raise ScenarioError(f"{source}: {e}") from None
    from avic.scenario import all_scenarios

    builtins = all_scenarios()
    entries = strings("scenarios")
    scns = [_resolve_entry(entry, i, source, base, builtins) for i, entry in enumerate(entries)]
    unique = _unique(scns, source)
    files = {s.name: ("" if e in builtins else str(_entry_path(e, base)))
             for s, e in zip(scns, entries, strict=True)}  # fmt: skip
    return Suite(
        name=name,
        scenarios=unique,
        files=tuple(files[s.name] for s in unique),
        controllers=controllers,
        levels=levels,
        seeds=seeds,
        paper_ntd=paper_ntd,
        arm_rule=arm_rule,
        source=source,
    )


def _resolve_entry(
    entry: str, i: int, source: str, base: Path, builtins: Mapping[str, Scenario]
) -> Scenario:
    if entry in builtins:
        return builtins[entry]
    p = _entry_path(entry, base)
    if p.suffix != ".toml" and not p.exists():
        from avic.core.config import did_you_mean

        hint = did_you_mean(entry, builtins)
        raise ScenarioError(
            f"{source}: scenarios[{i}]: {entry!r} is neither a built-in scenario nor a file "
            f"(paths are relative to the suite file's folder){hint}"
            + ("" if hint else "; `avic list scenarios` names the built-in ones")
        )
    from avic.scenario import load

    try:
        return load(p, check=False)  # checked as jobs, at their level (make_jobs)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: scenarios[{i}]: {e}") from None


def _entry_path(entry: str, base: Path) -> Path:
    p = Path(entry)
    return p if p.is_absolute() else base / p


def _unique(scns: list[Scenario], source: str) -> tuple[Scenario, ...]:
    by_name: dict[str, Scenario] = {}
    for s in scns:
        if s.name in by_name and by_name[s.name] != s:
            raise ScenarioError(
                f"{source}: two different scenarios are named {s.name!r}; give each its own "
                "`name` (tables, plots and run folders are labelled by it)"
            )
        by_name.setdefault(s.name, s)
    return tuple(by_name.values())


def resolve_suite(source: str) -> Suite:
    """A built-in suite by name (``paper``) or a suite TOML file by path."""
    if source == PAPER_SUITE:
        return paper_suite()
    if source == PAPER_RAW_SUITE:
        return paper_raw_suite()
    p = Path(source)
    if p.suffix != ".toml" and not p.exists():
        raise ScenarioError(
            f"--suite {source!r}: neither a built-in suite nor a file; built-in suites: "
            f"{', '.join(BUILTIN_SUITES)}"
        )
    return load_suite(p)


def job_scenario(
    scn: Scenario, *, level: str | None, controller: str | None, seed: int | None,
    paper_ntd: bool = False, arm_rule: bool = True,
) -> Scenario:  # fmt: skip
    """A scenario with a level, controller and seed applied (None: keep the scenario's).

    A 1-D scenario moved to the arm gets the arm's rule (its controller mapped and its path
    started where contact is made: ``avic.envs.arm.defaults.apply_arm_rule``) unless
    ``arm_rule`` is False.

    A controller of the scenario's own kind keeps the scenario's config (its gains); another
    kind gets that kind's defaults with the scenario's T, dt and NTD (``with_controller``).
    With ``paper_ntd`` the kinds in ``avic.paper.TABLE_NTD`` get their NTD switched as there.
    """
    from avic import paper
    from avic.controllers import ImpedanceConfig
    from avic.envs.arm.defaults import apply_arm_rule

    to_arm = level == "arm" and scn.level == "1d"
    if level is not None:
        scn = scn.with_level(level)
    if controller is not None and controller != scn.controller.KIND:
        scn = scn.with_controller(controller)
    kind = scn.controller.KIND
    ctl = scn.controller
    if paper_ntd and kind in paper.TABLE_NTD and isinstance(ctl, ImpedanceConfig):
        scn = scn.replace(
            controller=ctl.replace(ntd=ctl.ntd.replace(enabled=paper.TABLE_NTD[kind]))
        )
    if to_arm and arm_rule and isinstance(scn.controller, ImpedanceConfig):
        # the rule needs the impedance family's gains; a plug-in kind runs as configured
        scn = apply_arm_rule(scn)
    if seed is not None:
        scn = scn.replace(seed=seed)
    return scn


MAX_JOBS = 100_000


def _job_error(e: ConfigError, s: Scenario, suite: Suite, i: int) -> ScenarioError:
    """A refused job as one line naming what the user must edit: the suite's ``seeds``
    for a seed it set, else the scenario file for a scenario from a file, else the suite's
    entry (a built-in cannot be edited: the suite's controllers, levels or seeds can)."""
    src = suite.source or suite.name
    job = f"{s.controller.KIND}, {s.level}, seed {s.seed}"
    file = suite.files[i] if i < len(suite.files) else ""
    if e.field == "seed" and suite.seeds:
        return ScenarioError(f"{src}: seeds: {e} (job {s.name}: {job})")
    if file:
        return ScenarioError(f"{file}: {e} (a job of suite {src}: {job})")
    return ScenarioError(f"{src}: scenarios[{i}] {s.name!r} ({job}): {e}")


def _ready(s: Scenario, suite: Suite, i: int) -> None:
    """Refuse the suite now if a job of it would be refused when it runs."""
    from avic.scenario import preflight

    try:
        preflight(s)
    except ConfigError as e:
        raise _job_error(e, s, suite, i) from None


def make_jobs(suite: Suite) -> list[Job]:
    """Scenarios (outer) × levels × controllers × seeds (inner), duplicates dropped; every
    job checked as its run will check it (:func:`avic.scenario.preflight`), so a suite with
    a job that cannot start is refused before anything runs."""
    jobs: list[Job] = []
    seen: set[str] = set()
    levels: Sequence[str | None] = suite.levels or (None,)
    controllers: Sequence[str | None] = suite.controllers or (None,)
    seeds: Sequence[int | None] = suite.seeds or (None,)
    n_max = len(suite.scenarios) * len(levels) * len(controllers) * len(seeds)
    if n_max > MAX_JOBS:
        raise ScenarioError(
            f"{suite.source or suite.name}: {n_max} jobs (scenarios × levels × controllers × "
            f"seeds); allowed at most {MAX_JOBS}"
        )
    for i, scn in enumerate(suite.scenarios):
        for level in levels:
            for ctl in controllers:
                for seed in seeds:
                    try:
                        s = job_scenario(scn, level=level, controller=ctl, seed=seed,
                                         paper_ntd=suite.paper_ntd,
                                         arm_rule=suite.arm_rule)  # fmt: skip
                    except ConfigError as e:
                        raise _job_error(e, scn, suite, i) from None
                    _ready(s, suite, i)
                    job = Job.of(s)
                    if job.key not in seen:
                        seen.add(job.key)
                        jobs.append(job)
    return jobs
