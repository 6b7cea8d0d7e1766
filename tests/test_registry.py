"""The controller registry (avic.controllers.registry), function by function: specs and their
checks, registering, the plug-in entry points (fake ones, no package installed), lookups
and the unknown-kind error, build, the live CONFIG_KINDS view and the period check.

Every expected list and message is written here, not read from the code under test.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, ClassVar

import pytest
from avic.controllers import (
    CONFIG_KINDS,
    AICConfig,
    AVICConfig,
    ControllerConfig,
    ControllerSpec,
    ImpedanceConfig,
    ImpedanceController,
    PIDPANFISAVICConfig,
    PIDPAVICConfig,
    registry,
)
from avic.controllers.registry import ConfigKinds, build, check_period, get, register, specs
from avic.core.config import param
from avic.core.errors import ConfigError

# our kinds in their listing order (the order avic.controllers registers them)
OURS = ["impedance", "aic", "avic", "pid_p_avic", "pid_p_anfis_avic"]
OUR_CONFIGS = {
    "impedance": ImpedanceConfig,
    "aic": AICConfig,
    "avic": AVICConfig,
    "pid_p_avic": PIDPAVICConfig,
    "pid_p_anfis_avic": PIDPANFISAVICConfig,
}


@dataclass(frozen=True, kw_only=True)
class MineConfig(ControllerConfig):
    """Test controller: holds e0.

    A second line that the listing leaves out.
    """

    KIND: ClassVar[str] = "mine"
    dt: float = param(1e-3, lo=1e-7, hi=1.0, unit="s", doc="loop period")


@dataclass(frozen=True, kw_only=True)
class OtherConfig(ControllerConfig):
    KIND: ClassVar[str] = "other-kind_2"
    dt: float = param(1e-3, lo=1e-7, hi=1.0, unit="s", doc="loop period")


OtherConfig.__doc__ = None  # no docstring at all (dataclass would write its signature)


class Hold:
    def __init__(self, config: Any) -> None:
        self.config = config
        self.dt = config.dt

    def reset(self, e0: float = 0.0) -> None:
        self.e = e0

    def step(self, f_d: float, f_e: float) -> float:
        return self.e


def _hold(config: Any) -> Hold:
    return Hold(config)


class FakeEntryPoint:
    """What importlib.metadata.entry_points yields: name, value, dist, load()."""

    def __init__(self, name: str, obj: Any, dist: str | None = "my-dist", value: str = "") -> None:
        self.name = name
        self.value = value or f"my_pkg:{name.upper()}"
        self.dist = None if dist is None else SimpleNamespace(name=dist)
        self._obj = obj

    def load(self) -> Any:
        if isinstance(self._obj, BaseException):
            raise self._obj
        return self._obj


@pytest.fixture
def plugins(monkeypatch):
    """A private registry (ours registered, entry points not loaded yet) whose entry points
    are the list the test sets; ``calls`` counts the groups asked for."""
    eps: list[FakeEntryPoint] = []
    calls: list[str] = []

    def entry_points(*, group: str) -> list[FakeEntryPoint]:
        calls.append(group)
        return list(eps) if group == "avic.controllers" else []

    ours = {k: v for k, v in registry._SPECS.items() if k in OURS}
    monkeypatch.setattr(registry, "_SPECS", ours)
    monkeypatch.setattr(registry, "_loaded", False)
    monkeypatch.setattr(registry, "md", SimpleNamespace(entry_points=entry_points))
    return SimpleNamespace(eps=eps, calls=calls)


def _error(fn: Any, *args: Any, **kw: Any) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        fn(*args, **kw)
    return info.value


# ----------------------------------------------------------------------------------------
# ControllerSpec


def test_a_spec_keeps_what_it_is_given() -> None:
    spec = ControllerSpec(kind="mine", config=MineConfig, factory=_hold)
    assert (spec.kind, spec.config, spec.factory, spec.summary, spec.origin) == (
        "mine", MineConfig, _hold, "", "avic")  # fmt: skip
    with pytest.raises(AttributeError):
        spec.kind = "x"  # type: ignore[misc]  # frozen


@pytest.mark.parametrize("kind", ["mine", "a_b", "a-b", "other-kind_2", "K9"])
def test_kind_names_of_letters_digits_underscore_and_dash_are_accepted(kind: str) -> None:
    @dataclass(frozen=True, kw_only=True)
    class C(ControllerConfig):
        KIND: ClassVar[str] = kind
        dt: float = 1e-3

    assert ControllerSpec(kind=kind, config=C, factory=_hold).kind == kind


@pytest.mark.parametrize("kind", ["", "a b", "a.b", "a/b", "a:b", "_", "-", "é!"])
def test_other_kind_names_are_refused(kind: str) -> None:
    err = _error(ControllerSpec, kind=kind, config=MineConfig, factory=_hold, origin="pkg")
    assert err.field == "kind"
    assert str(err) == (
        f"kind: controller kind {kind!r} (pkg): a kind is letters, digits, '_' and '-'"
    )


def test_a_kind_that_is_not_a_string_is_refused() -> None:
    err = _error(ControllerSpec, kind=3, config=MineConfig, factory=_hold)  # type: ignore[arg-type]
    assert str(err) == "kind: controller kind 3 (avic): a kind is letters, digits, '_' and '-'"


class NotAConfig:
    KIND = "mine"
    dt = 1e-3


class PlainConfigBase(ControllerConfig):  # derives, but not a dataclass
    KIND: ClassVar[str] = "mine"


@dataclass(frozen=True)
class NotDerived:
    KIND: ClassVar[str] = "mine"
    dt: float = 1e-3


@pytest.mark.parametrize(
    "config", [NotAConfig, PlainConfigBase, NotDerived, MineConfig(), "MineConfig", None]
)
def test_config_must_be_a_controllerconfig_dataclass(config: Any) -> None:
    err = _error(ControllerSpec, kind="mine", config=config, factory=_hold)
    assert err.field == "kind"
    assert str(err) == (
        "kind: controller kind 'mine' (avic): config must be a dataclass deriving from "
        "avic.controllers.registry.ControllerConfig"
    )


def test_config_kind_must_equal_the_kind() -> None:
    err = _error(ControllerSpec, kind="yours", config=MineConfig, factory=_hold, origin="p")
    assert str(err) == "kind: controller kind 'yours' (p): MineConfig.KIND is 'mine'"

    @dataclass(frozen=True, kw_only=True)
    class NoKind(ControllerConfig):
        dt: float = 1e-3

    err = _error(ControllerSpec, kind="nokind", config=NoKind, factory=_hold)
    assert str(err) == "kind: controller kind 'nokind' (avic): NoKind.KIND is ''"


def test_config_must_have_a_dt_field() -> None:
    @dataclass(frozen=True, kw_only=True)
    class NoDt(ControllerConfig):
        KIND: ClassVar[str] = "nodt"
        period: float = 1e-3

    err = _error(ControllerSpec, kind="nodt", config=NoDt, factory=_hold)
    assert err.field == "kind"
    assert str(err) == "kind: controller kind 'nodt' (avic): NoDt has no field 'dt'"


@pytest.mark.parametrize("factory", [None, 3, "Hold"])
def test_factory_must_be_callable(factory: Any) -> None:
    err = _error(ControllerSpec, kind="mine", config=MineConfig, factory=factory)
    assert err.field == "kind"
    assert str(err) == "kind: controller kind 'mine' (avic): factory is not callable"


def test_a_class_is_a_factory() -> None:
    assert ControllerSpec(kind="mine", config=MineConfig, factory=Hold).factory is Hold


def test_line_is_the_summary_or_the_docstrings_first_line() -> None:
    doc = ControllerSpec(kind="mine", config=MineConfig, factory=_hold)
    assert doc.line() == "Test controller: holds e0."
    given = ControllerSpec(kind="mine", config=MineConfig, factory=_hold,
                           summary="First.\nSecond.")  # fmt: skip
    assert given.line() == "First."
    assert ControllerSpec(kind="other-kind_2", config=OtherConfig, factory=_hold).line() == ""

    @dataclass(frozen=True, kw_only=True)
    class Indented(ControllerConfig):
        """
        After a blank first line.
        """

        KIND: ClassVar[str] = "ind"
        dt: float = 1e-3

    assert ControllerSpec(kind="ind", config=Indented, factory=_hold).line() == (
        "After a blank first line."
    )


# ----------------------------------------------------------------------------------------
# register / unregister


def test_register_adds_a_kind_and_returns_the_spec(plugins) -> None:
    spec = ControllerSpec(kind="mine", config=MineConfig, factory=_hold)
    assert register(spec) is spec
    assert get("mine") is spec
    assert list(specs()) == [*OURS, "mine"]
    assert register(spec) is spec  # the same spec again: no conflict
    assert list(specs()) == [*OURS, "mine"]


def test_a_second_spec_of_a_kind_is_refused_unless_replacing(plugins) -> None:
    first = register(ControllerSpec(kind="mine", config=MineConfig, factory=_hold, origin="a"))
    second = ControllerSpec(kind="mine", config=MineConfig, factory=Hold, origin="b")
    err = _error(register, second)
    assert err.field == "kind"
    assert str(err) == "kind: controller kind 'mine' of b is already registered by a"
    assert get("mine") is first
    assert register(second, replace=True) is second
    assert get("mine") is second
    ours = ControllerSpec(kind="aic", config=AICConfig, factory=_hold, origin="c")
    assert str(_error(register, ours)) == (
        "kind: controller kind 'aic' of c is already registered by avic"
    )
    assert get("aic").factory is ImpedanceController


def test_unregister_removes_a_kind_and_ignores_an_unknown_one(plugins) -> None:
    register(ControllerSpec(kind="mine", config=MineConfig, factory=_hold))
    registry.unregister("mine")
    assert list(specs()) == OURS
    registry.unregister("mine")  # not there: nothing happens
    registry.unregister("never-registered")
    assert list(specs()) == OURS


def test_specs_is_a_copy(plugins) -> None:
    got = specs()
    got.clear()
    assert list(specs()) == OURS


# ----------------------------------------------------------------------------------------
# plug-ins: the entry-point group "avic.controllers"


def test_entry_points_of_the_group_are_registered_once_after_ours(plugins) -> None:
    mine = ControllerSpec(kind="mine", config=MineConfig, factory=_hold, summary="Mine.")
    other = ControllerSpec(kind="other-kind_2", config=OtherConfig, factory=Hold, origin="x")
    plugins.eps += [FakeEntryPoint("mine", mine), FakeEntryPoint("other-kind_2", other)]
    got = specs()
    assert plugins.calls == ["avic.controllers"]
    assert list(got) == [*OURS, "mine", "other-kind_2"]
    # a spec with the default origin takes the distribution's name; the rest is its own
    m = got["mine"]
    assert (m.kind, m.config, m.factory, m.summary, m.origin) == (
        "mine", MineConfig, _hold, "Mine.", "my-dist")  # fmt: skip
    assert mine.origin == "avic"  # the plug-in's object is not changed
    assert got["other-kind_2"] is other  # an origin of its own is kept
    assert list(specs()) == list(got)
    assert len(CONFIG_KINDS) == 7
    assert get("mine") is m
    assert plugins.calls == ["avic.controllers"]  # loaded once only


def test_a_plugin_without_a_distribution_is_named_by_its_entry_point(plugins) -> None:
    mine = ControllerSpec(kind="mine", config=MineConfig, factory=_hold)
    plugins.eps.append(FakeEntryPoint("mine", mine, dist=None, value="loose:SPEC"))
    assert specs()["mine"].origin == "?"
    plugins.eps[0] = FakeEntryPoint("mine", ImportError("no module named 'loose'"), dist=None,
                                    value="loose:SPEC")  # fmt: skip
    registry._loaded = False
    registry.unregister("mine")
    err = _error(specs)
    assert str(err) == (
        "controller: controller plug-in 'mine' of ? (loose:SPEC) does not load: "
        "ImportError: no module named 'loose'"
    )


def test_a_plugin_that_does_not_load_is_a_one_line_project_error(plugins) -> None:
    plugins.eps.append(FakeEntryPoint("broken", ZeroDivisionError("division by zero")))
    err = _error(specs)
    assert isinstance(err, ConfigError)
    assert err.field == "controller"
    assert str(err) == (
        "controller: controller plug-in 'broken' of my-dist (my_pkg:BROKEN) does not load: "
        "ZeroDivisionError: division by zero"
    )
    assert err.__cause__ is None
    assert err.__suppress_context__
    assert len(str(err).splitlines()) == 1


def test_a_plugin_that_is_not_a_spec_is_refused(plugins) -> None:
    plugins.eps.append(FakeEntryPoint("mine", MineConfig()))
    assert str(_error(specs)) == (
        "controller: controller plug-in 'mine' of my-dist (my_pkg:MINE) is a MineConfig, "
        "not an avic.controllers.registry.ControllerSpec"
    )


def test_a_plugin_whose_kind_is_not_its_name_is_refused(plugins) -> None:
    mine = ControllerSpec(kind="mine", config=MineConfig, factory=_hold)
    plugins.eps.append(FakeEntryPoint("yours", mine, value="p:SPEC"))
    err = _error(get, "yours")
    assert err.field == "controller"
    assert (
        str(err)
        == "controller: controller plug-in 'yours' of my-dist (p:SPEC) declares kind 'mine'"
    )


def test_a_plugin_reusing_a_kind_is_refused(plugins) -> None:
    aic = ControllerSpec(kind="aic", config=AICConfig, factory=_hold)
    plugins.eps.append(FakeEntryPoint("aic", aic, value="p:AIC"))
    err = _error(specs)
    assert err.field == "controller"
    assert (
        str(err)
        == "controller: controller plug-in 'aic' of my-dist (p:AIC) reuses the kind of avic"
    )
    assert get("aic").factory is ImpedanceController


def test_a_plugin_already_registered_from_python_is_not_a_conflict(plugins) -> None:
    mine = register(ControllerSpec(kind="mine", config=MineConfig, factory=_hold, origin="me"))
    plugins.eps.append(FakeEntryPoint("mine", mine))
    assert specs()["mine"] is mine


def test_no_plugins_leaves_our_kinds(plugins) -> None:
    assert specs() == {k: registry._SPECS[k] for k in OURS}
    assert plugins.calls == ["avic.controllers"]


# ----------------------------------------------------------------------------------------
# lookups


def test_get_finds_our_kinds_without_loading_plugins(plugins) -> None:
    for kind, cls in OUR_CONFIGS.items():
        spec = get(kind)
        assert (spec.kind, spec.config, spec.factory, spec.origin) == (
            kind, cls, ImpedanceController, "avic")  # fmt: skip
    assert plugins.calls == []  # known kinds need no entry points


def test_get_loads_the_plugins_for_a_kind_it_does_not_know(plugins) -> None:
    mine = ControllerSpec(kind="mine", config=MineConfig, factory=_hold, origin="p")
    plugins.eps.append(FakeEntryPoint("mine", mine))
    assert get("mine") is mine
    assert plugins.calls == ["avic.controllers"]


def test_an_unknown_kind_names_the_field_and_every_kind(plugins) -> None:
    mine = ControllerSpec(kind="mine", config=MineConfig, factory=_hold, origin="p")
    plugins.eps.append(FakeEntryPoint("mine", mine))
    err = _error(get, "pid_p_avik")
    assert err.field == "controller"
    assert str(err) == (
        "controller: unknown controller 'pid_p_avik' (did you mean 'pid_p_avic'?); allowed "
        "impedance, aic, avic, pid_p_avic, pid_p_anfis_avic, mine"
    )
    assert str(_error(get, "zzzz")) == (
        "controller: unknown controller 'zzzz'; allowed "
        "impedance, aic, avic, pid_p_avic, pid_p_anfis_avic, mine"
    )


def test_controllerconfig_kinds_is_every_kind(plugins) -> None:
    assert ControllerConfig.kinds() == OUR_CONFIGS
    assert list(ControllerConfig.kinds()) == OURS
    registry._loaded = False  # a plug-in installed meanwhile (a new process)
    plugins.eps.append(FakeEntryPoint("mine", ControllerSpec(kind="mine", config=MineConfig,
                                                             factory=_hold)))  # fmt: skip
    assert ControllerConfig.kinds() == {**OUR_CONFIGS, "mine": MineConfig}
    assert list(ControllerConfig.kinds()) == [*OURS, "mine"]


# ----------------------------------------------------------------------------------------
# build


def test_build_calls_the_kinds_factory(plugins) -> None:
    made: list[Any] = []

    def factory(config: Any) -> Hold:
        made.append(config)
        return Hold(config)

    register(ControllerSpec(kind="mine", config=MineConfig, factory=factory))
    cfg = MineConfig(dt=2e-3)
    ctl = build(cfg)
    assert isinstance(ctl, Hold)
    assert ctl.config is cfg
    assert made == [cfg]
    imp = build(AICConfig())
    assert type(imp) is ImpedanceController
    assert imp.config == AICConfig()


def test_build_refuses_a_config_of_another_class_with_a_known_kind(plugins) -> None:
    @dataclass(frozen=True, kw_only=True)
    class FakeAIC(ControllerConfig):
        KIND: ClassVar[str] = "aic"
        dt: float = 1e-3

    err = _error(build, FakeAIC())
    assert err.field == "controller"
    assert str(err) == "controller: a FakeAIC is not a AICConfig (kind 'aic')"


def test_build_of_an_unknown_or_missing_kind(plugins) -> None:
    assert str(_error(build, MineConfig())).startswith("controller: unknown controller 'mine';")
    assert str(_error(build, object())).startswith("controller: unknown controller '';")


# ----------------------------------------------------------------------------------------
# ConfigKinds, the live view


def test_config_kinds_is_a_live_read_only_view(plugins) -> None:
    view = ConfigKinds()
    assert dict(view) == OUR_CONFIGS
    assert list(view) == OURS
    assert len(view) == 5
    assert view["pid_p_avic"] is PIDPAVICConfig
    assert repr(view) == (
        "ConfigKinds(['impedance', 'aic', 'avic', 'pid_p_avic', 'pid_p_anfis_avic'])"
    )
    with pytest.raises(KeyError) as info:
        view["nope"]
    assert info.value.args == ("nope",)
    assert "nope" not in view
    register(ControllerSpec(kind="mine", config=MineConfig, factory=_hold))
    assert view["mine"] is MineConfig
    assert len(view) == 6
    with pytest.raises(TypeError):
        view["x"] = MineConfig  # type: ignore[index]


def test_config_kinds_finds_a_plugin_by_name(plugins) -> None:
    plugins.eps.append(FakeEntryPoint("mine", ControllerSpec(kind="mine", config=MineConfig,
                                                             factory=_hold)))  # fmt: skip
    view = ConfigKinds()
    assert view["aic"] is AICConfig
    assert plugins.calls == []  # a known kind needs no entry points
    assert view["mine"] is MineConfig
    assert plugins.calls == ["avic.controllers"]


# ----------------------------------------------------------------------------------------
# check_period


class WithDt:
    def __init__(self, dt: Any) -> None:
        self.dt = dt


class WithConfigDt:
    def __init__(self, dt: Any) -> None:
        self.config = SimpleNamespace(dt=dt)


@pytest.mark.parametrize("ctl_dt", [5e-5, 5e-5 * (1 + 5e-10), 5e-5 * (1 - 5e-10)])
def test_a_controller_of_the_loops_period_passes(ctl_dt: float) -> None:
    # rel 1e-9: the period is compared with a tolerance (dt read back from TOML, sums)
    assert check_period(WithDt(ctl_dt), 5e-5, where="model's dt") is None
    assert check_period(WithConfigDt(ctl_dt), 5e-5, where="model's dt") is None


def test_a_period_exactly_at_the_tolerance_passes() -> None:
    # |1e9 + 1 − 1e9| = 1 = 1e-9 · 1e9, all exact in binary: the edge belongs to "equal"
    assert 1e-9 * 1e9 == 1.0
    assert check_period(WithDt(1e9 + 1.0), 1e9, where="x") is None
    with pytest.raises(ConfigError, match="differs"):
        check_period(WithDt(1e9 + 2.0), 1e9, where="x")


def test_an_integer_period_is_a_number() -> None:
    check_period(WithDt(1), 1.0, where="x")
    with pytest.raises(ConfigError, match="period dt = 2 s differs"):
        check_period(WithDt(2), 1.0, where="x")


@pytest.mark.parametrize("ctl_dt", [5e-5 * (1 + 2e-9), 5e-5 * (1 - 2e-9), 1e-4, 0.0, -5e-5])
def test_a_controller_of_another_period_is_refused(ctl_dt: float) -> None:
    for ctl in (WithDt(ctl_dt), WithConfigDt(ctl_dt)):
        err = _error(check_period, ctl, 5e-5, where="model's dt")
        assert err.field == "controller.dt"
        assert str(err) == (
            f"controller.dt: the controller's period dt = {ctl_dt:g} s differs from the "
            "model's dt = 5e-05 s; build it with dt = 5e-05"
        )


def test_the_controllers_own_dt_comes_before_its_configs() -> None:
    ctl = WithConfigDt(1e-3)
    ctl.dt = 5e-5  # type: ignore[attr-defined]
    check_period(ctl, 5e-5, where="x")
    ctl.dt = None  # type: ignore[attr-defined]  # not stated: the config's is used
    with pytest.raises(ConfigError, match=r"period dt = 0\.001 s differs"):
        check_period(ctl, 5e-5, where="x")


def test_a_controller_stating_no_period_is_taken_as_it_is() -> None:
    assert check_period(object(), 5e-5, where="x") is None
    assert check_period(SimpleNamespace(config=None), 5e-5, where="x") is None
    assert check_period(WithDt(None), 5e-5, where="x") is None
    assert check_period(WithConfigDt(None), 5e-5, where="x") is None


@pytest.mark.parametrize("ctl_dt", [True, False, "5e-5", [5e-5], 5e-5j])
def test_a_period_that_is_not_a_number_is_refused(ctl_dt: Any) -> None:
    err = _error(check_period, WithDt(ctl_dt), 5e-5, where="arm's control_dt")
    assert err.field == "controller.dt"
    assert str(err) == (
        f"controller.dt: the WithDt's period dt is {ctl_dt!r}, not a number of seconds "
        "(the arm's control_dt is 5e-05 s)"
    )
    err = _error(check_period, WithConfigDt(ctl_dt), 1e-3, where="y")
    assert str(err) == (
        f"controller.dt: the WithConfigDt's period dt is {ctl_dt!r}, not a number of seconds "
        "(the y is 0.001 s)"
    )
