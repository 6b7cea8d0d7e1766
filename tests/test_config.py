"""The configuration framework (``avic.core.config``) on small configs of its own.

Every configuration of the project (scenarios, controllers, sensors, surfaces, the health
check) inherits this validation, so its messages are what a user reads for a mistake in a
scenario file. The expected texts are written out by hand from the rules the module's
docstring states (bounds inclusive unless open, NaN never, inf only where allowed, bool is
not a number, unknown keys listed with the allowed ones), not taken from its output.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Literal

import pytest
from avic.core.config import (
    Config,
    OpenKind,
    deferred,
    deferring,
    describe,
    did_you_mean,
    from_dict,
    param,
    range_text,
    to_dict,
)
from avic.core.errors import ConfigError

# ----------------------------------------------------------------------------------------
# configs of the tests' own


@dataclasses.dataclass(frozen=True, kw_only=True)
class Gains(Config):
    """A closed range, an open one, a half-open one, an integer, a flag, a choice."""

    kp: float = param(1.0, lo=0.0, hi=10.0, unit="N/m", doc="stiffness")
    ki: float = param(0.5, lo=0.0, lo_open=True, unit="1/s", doc="integral rate")
    kd: float = param(0.0, lo=-1.0, hi=1.0, hi_open=True)
    steps: int = param(3, lo=1, hi=2**63 - 1)
    on: bool = param(True, doc="X axis on")
    mode: str = param("fast", choices=("fast", "slow"), doc="speed")
    timeout: float = param(math.inf, lo=0.0, allow_inf=True, unit="s")
    order: int = param(2, choices=(1, 2, 4), doc="X order")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Shapes(Config):
    """Tuples (fixed and variadic), an optional value, a literal, a union of scalars."""

    xyz: tuple[float, float, float] = param((0.0, 0.0, 0.0), lo=-1.0, hi=1.0, unit="m")
    weights: tuple[float, ...] = param((1.0,), lo=0.0)
    limit: float | None = param(None, lo=0.0)
    maybe: None | float = param(None, lo=0.0)  # noqa: RUF036  (None first in the union)
    side: Literal["left", "right"] = param("left")
    level: int | str = param(0)
    tag: tuple[int, str] = param((1, "a"))  # a fixed tuple of two types
    scale: tuple[str, float] = param(("m", 1.0))


@dataclasses.dataclass(frozen=True, kw_only=True)
class Plane(Config):
    KIND: ClassVar[str] = "plane"
    height: float = param(0.0, unit="m")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Slope(Config):
    KIND: ClassVar[str] = "slope"
    angle: float = param(10.0, lo=0.0, hi=45.0, unit="deg")


class Law(OpenKind):
    """An open union: its members are known only when ``kinds()`` is asked."""

    @classmethod
    def kinds(cls) -> dict[str, type]:
        return {"p": PLaw, "pi": PiLaw}


@dataclasses.dataclass(frozen=True, kw_only=True)
class PLaw(Law):
    KIND: ClassVar[str] = "p"
    gain: float = param(1.0, lo=0.0)
    dt: float = param(0.01, lo=0.0, lo_open=True, unit="s")

    def check(self) -> None:
        if not deferred("period") and self.dt > 0.1:
            raise ConfigError(f"must be <= 0.1 s, got {self.dt!r}", field="dt")


@dataclasses.dataclass(frozen=True, kw_only=True)
class PiLaw(Law):
    KIND: ClassVar[str] = "pi"
    gain: float = param(1.0, lo=0.0)
    rate: float = param(0.1, lo=0.0)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Setup(Config):
    """Nested: a config, a closed union chosen by ``kind``, an open union, a required field."""

    DEFERS: ClassVar[frozenset[str]] = frozenset({"period"})
    name: str = param(doc="required")
    gains: Gains = param(default_factory=Gains)
    surface: Plane | Slope = param(default_factory=Plane)
    law: Law = param(default_factory=PLaw)

    def check(self) -> None:
        dt = getattr(self.law, "dt", 0.0)
        if dt > 0.5:
            raise ConfigError(f"must be <= 0.5 s within a setup, got {dt!r}", field="law.dt")


def _error(fn, *args, **kwargs) -> ConfigError:
    with pytest.raises(ConfigError) as e:
        fn(*args, **kwargs)
    return e.value


# ----------------------------------------------------------------------------------------
# the allowed range as a user reads it


@pytest.mark.parametrize(
    ("meta", "text"),
    [
        ({"lo": 0.0, "hi": 10.0, "unit": "N/m"}, "[0, 10] N/m"),
        ({"lo": 0.0, "lo_open": True, "unit": "1/s"}, "(0, inf) 1/s"),
        ({"lo": -1.0, "hi": 1.0, "hi_open": True}, "[-1, 1)"),
        ({"hi": 2.5}, "(-inf, 2.5]"),
        ({"lo": 1, "hi": 2**63 - 1}, "[1, 9223372036854775807]"),  # exact, not 9.22337e+18
        ({"lo": 1e-9, "hi": 123456.0}, "[1e-09, 123456]"),
        ({}, "any finite value"),
        ({"unit": "m"}, "any finite value [m]"),
        ({"choices": ("fast", "slow")}, "one of 'fast', 'slow'"),
        ({"choices": (1, 2), "lo": 0.0}, "one of 1, 2"),  # the choices say it all
    ],
)
def test_range_text(meta, text):
    assert range_text(meta) == text


def test_did_you_mean_names_the_closest_option_only_when_close():
    assert did_you_mean("kpp", ["kp", "ki", "mode"]) == " (did you mean 'kp'?)"
    assert did_you_mean("stifness", ["stiffness", "damping"]) == " (did you mean 'stiffness'?)"
    assert did_you_mean("zzz", ["kp", "ki"]) == ""
    assert did_you_mean(3, ["3", "4"]) == ""  # only words get a suggestion


# ----------------------------------------------------------------------------------------
# scalars: type, NaN/inf, bounds (inclusive unless open), choices


def test_defaults_are_valid_and_frozen():
    g = Gains()
    assert (g.kp, g.ki, g.steps, g.mode) == (1.0, 0.5, 3, "fast")
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.kp = 2.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        Gains(1.0)  # type: ignore[misc]  # keyword-only


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"kp": "1"}, "kp: expected a number, got '1'"),
        ({"kp": True}, "kp: expected a number, got True"),  # a bool is not a number
        ({"kp": None}, "kp: expected a number, got None"),
        ({"kp": math.nan}, "kp: must be finite, got nan; allowed [0, 10] N/m"),
        ({"kp": math.inf}, "kp: must be finite, got inf; allowed [0, 10] N/m"),
        ({"kp": -math.inf}, "kp: must be finite, got -inf; allowed [0, 10] N/m"),
        ({"kp": -0.001}, "kp: -0.001 is out of range; allowed [0, 10] N/m"),
        ({"kp": 10.5}, "kp: 10.5 is out of range; allowed [0, 10] N/m"),
        ({"ki": 0.0}, "ki: 0.0 is out of range; allowed (0, inf) 1/s"),  # open lower bound
        ({"ki": -1}, "ki: -1 is out of range; allowed (0, inf) 1/s"),
        ({"kd": 1.0}, "kd: 1.0 is out of range; allowed [-1, 1)"),  # open upper bound
        ({"kd": -1.5}, "kd: -1.5 is out of range; allowed [-1, 1)"),
        ({"steps": 2.0}, "steps: expected an integer, got 2.0"),
        ({"steps": False}, "steps: expected an integer, got False"),
        ({"steps": 0}, "steps: 0 is out of range; allowed [1, 9223372036854775807]"),
        (
            {"steps": 2**63},
            "steps: 9223372036854775808 is out of range; allowed [1, 9223372036854775807]",
        ),
        ({"on": 1}, "on: expected true or false, got 1"),
        ({"on": "yes"}, "on: expected true or false, got 'yes'"),
        ({"mode": "medium"}, "mode: got 'medium'; allowed one of 'fast', 'slow'"),
        ({"mode": 1}, "mode: expected a string, got 1"),
        ({"timeout": math.nan}, "timeout: must be finite, got nan; allowed [0, inf) s"),
        ({"timeout": -math.inf}, "timeout: -inf is out of range; allowed [0, inf) s"),
        ({"order": 3}, "order: got 3; allowed one of 1, 2, 4"),  # a numeric choice
        ({"order": 2.0}, "order: expected an integer, got 2.0"),
    ],
)
def test_a_bad_scalar_names_the_field_and_the_allowed_range(changes, message):
    e = _error(Gains, **changes)
    assert str(e) == message
    assert e.field == next(iter(changes))


@pytest.mark.parametrize(
    "changes",
    [
        {"kp": 0.0},  # closed bounds include their ends
        {"kp": 10.0},
        {"kp": 3},  # an integer is a number
        {"ki": 1e-300},  # just inside an open bound
        {"kd": -1.0},
        {"kd": 0.999999},
        {"steps": 1},
        {"steps": 2**63 - 1},  # compared exactly, not as a float
        {"on": False},
        {"mode": "slow"},
        {"timeout": math.inf},  # allow_inf
        {"timeout": 0.0},
        {"order": 4},
    ],
)
def test_values_at_and_inside_the_bounds_are_accepted(changes):
    g = Gains(**changes)
    ((name, value),) = changes.items()
    assert getattr(g, name) == value


def test_replace_validates_the_copy():
    g = Gains()
    assert g.replace(kp=2.0).kp == 2.0
    assert str(_error(g.replace, kp=-1.0)) == "kp: -1.0 is out of range; allowed [0, 10] N/m"
    assert g.kp == 1.0


# ----------------------------------------------------------------------------------------
# tuples, optionals, literals, unions of scalars


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"xyz": [0.0, 0.0, 0.0]}, "xyz: expected a list, got [0.0, 0.0, 0.0]"),  # a tuple
        ({"xyz": (0.0, 0.0)}, "xyz: expected 3 values, got 2"),
        ({"xyz": (0.0, 2.0, 0.0)}, "xyz[1]: 2.0 is out of range; allowed [-1, 1] m"),
        ({"xyz": (0.0, 0.0, "a")}, "xyz[2]: expected a number, got 'a'"),
        ({"weights": (1.0, 2.0, -3.0)}, "weights[2]: -3.0 is out of range; allowed [0, inf)"),
        ({"weights": 1.0}, "weights: expected a list, got 1.0"),
        ({"limit": -1.0}, "limit: -1.0 is out of range; allowed [0, inf)"),
        ({"limit": "x"}, "limit: expected a number, got 'x'"),  # one member: its own error
        ({"side": "up"}, "side: got 'up'; allowed one of 'left', 'right'"),
        ({"level": 1.5}, "level: expected an integer or a string, got 1.5"),
        ({"maybe": -1.0}, "maybe: -1.0 is out of range; allowed [0, inf)"),
        ({"tag": (1, 2)}, "tag[1]: expected a string, got 2"),
        ({"tag": ("a", "b")}, "tag[0]: expected an integer, got 'a'"),
        ({"tag": (1, "a", "b")}, "tag: expected 2 values, got 3"),
    ],
)
def test_containers_name_the_element_at_fault(changes, message):
    assert str(_error(Shapes, **changes)) == message


def test_containers_accept_their_values():
    s = Shapes(xyz=(1.0, -1.0, 0.5), weights=(), limit=None, side="right", level="x")
    assert (s.weights, s.limit, s.level) == ((), None, "x")
    assert Shapes(weights=(0.0, 1.0, 2.0, 3.0)).weights == (0.0, 1.0, 2.0, 3.0)
    assert Shapes(limit=0.0).limit == 0.0
    assert Shapes(level=7).level == 7


# ----------------------------------------------------------------------------------------
# from_dict: what a scenario file goes through


def test_from_dict_builds_nested_configs_and_converts_integers_to_floats():
    s = from_dict(
        Setup,
        {
            "name": "a",
            "gains": {"kp": 2, "mode": "slow"},
            "surface": {"kind": "slope", "angle": 30},
            "law": {"kind": "pi", "rate": 1},
        },
    )
    assert s.gains == Gains(kp=2.0, mode="slow")
    assert type(s.gains.kp) is float  # TOML's 2 is the float 2.0 of a float field
    assert s.surface == Slope(angle=30.0)
    assert s.law == PiLaw(rate=1.0)
    assert s == from_dict(Setup, to_dict(s))  # the round trip


def test_to_dict_is_plain_data_tagged_by_kind():
    s = Setup(name="a", surface=Slope(angle=5.0))
    d = to_dict(s)
    assert d["surface"] == {"kind": "slope", "angle": 5.0}
    assert d["law"] == {"kind": "p", "gain": 1.0, "dt": 0.01}
    assert d["gains"]["kp"] == 1.0
    assert "kind" not in d  # Setup has no KIND
    assert to_dict(Shapes(xyz=(1.0, 0.0, 0.0)))["xyz"] == [1.0, 0.0, 0.0]  # tuples as lists


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"name": "a", "gain": {}},
            "gain: unknown key (did you mean 'gains'?); allowed keys: gains, law, name, surface",
        ),
        ({"name": "a", "zzz": 1}, "zzz: unknown key; allowed keys: gains, law, name, surface"),
        (
            {"name": "a", "gains": {"kpp": 1.0}},
            "gains.kpp: unknown key (did you mean 'kp'?); allowed keys: kd, ki, kp, mode, on, "
            "order, steps, timeout",
        ),
        ({"name": "a", "gains": {"kp": 11}}, "gains.kp: 11.0 is out of range; allowed [0, 10] N/m"),
        ({"name": "a", "gains": 3}, "gains: expected a table, got 3"),
        (
            {"name": "a", "gains": {"kind": "x"}},
            "gains.kind: unknown key (did you mean 'ki'?); "
            "allowed keys: kd, ki, kp, mode, on, order, steps, timeout",
        ),  # Gains has no KIND: a key
        (
            {"name": "a", "surface": {"angle": 5.0}},
            "surface.kind: missing; must be one of 'plane', 'slope'",
        ),
        (
            {"name": "a", "surface": {"kind": "slop"}},
            "surface.kind: must be one of 'plane', 'slope', got 'slop' (did you mean 'slope'?)",
        ),
        (
            {"name": "a", "surface": {"kind": "slope", "angle": 50.0}},
            "surface.angle: 50.0 is out of range; allowed [0, 45] deg",
        ),
        (
            {"name": "a", "surface": {"kind": "slope", "height": 0.0}},
            "surface.height: unknown key; allowed keys: angle",
        ),
        ({"name": "a", "surface": "plane"}, "surface: expected a table, got 'plane'"),
        (
            {"name": "a", "law": {"kind": "pid"}},
            "law.kind: must be one of 'p', 'pi', got 'pid' (did you mean 'pi'?)",
        ),
        (
            {"name": "a", "law": {"kind": "p", "gain": -1}},
            "law.gain: -1.0 is out of range; allowed [0, inf)",
        ),
        ({"name": 5}, "name: expected a string, got 5"),
        ({"gains": {}}, "missing 1 required keyword-only argument: 'name'"),
    ],
)
def test_from_dict_errors_name_the_dotted_path(data, message):
    e = _error(from_dict, Setup, data)
    assert message in str(e)  # the required-field case carries Python's own wording
    if ":" in message.split(" ")[0]:
        assert e.field == message.split(":")[0]


def test_from_dict_within_a_prefix_and_of_a_non_table():
    e = _error(from_dict, Gains, {"kp": -1}, prefix="controller.gains")
    assert str(e) == "controller.gains.kp: -1.0 is out of range; allowed [0, 10] N/m"
    assert e.field == "controller.gains.kp"
    assert str(_error(from_dict, Gains, [1, 2], prefix="g")) == "g: expected a table, got [1, 2]"
    e = _error(from_dict, Gains, {"nope": 1}, prefix="g")
    assert e.field == "g.nope"


@dataclasses.dataclass(frozen=True, kw_only=True)
class OnPlane(Config):
    plane: Plane = param(default_factory=Plane)


def test_a_kind_key_must_match_the_one_class_it_builds():
    assert from_dict(OnPlane, {"plane": {"kind": "plane", "height": 1}}).plane == Plane(height=1.0)
    assert from_dict(OnPlane, {"plane": {"height": 1}}).plane == Plane(height=1.0)  # optional
    assert str(_error(from_dict, OnPlane, {"plane": {"kind": "slope"}})) == (
        "plane: 'kind' must be 'plane'"
    )
    assert from_dict(Setup, {"name": "a", "surface": {"kind": "plane"}}).surface == Plane()


@dataclasses.dataclass(frozen=True, kw_only=True)
class Odd(Config):
    """Fields the scenario schema has few of: no metadata, metadata without a doc, a union
    of a kinded and a plain table, a mapping, tables in a variadic tuple, an optional table,
    a concrete member of an open union."""

    plain: int = 0
    bare: float = dataclasses.field(default=1.0, metadata={"lo": 0.0})
    either: Gains | Plane = param(default_factory=Gains)
    notes: dict[str, float] = param(default_factory=dict)
    planes: tuple[Plane, ...] = param(())
    extra: Gains | None = param(None)
    fixed: PLaw = param(default_factory=PLaw)
    ends: tuple[Plane, Plane] = param((Plane(), Plane()))
    amount: float | str = param(0.0)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Empty(Config):
    pass


def test_from_dict_converts_lists_of_tables_and_optional_tables():
    o = from_dict(Odd, {"planes": [{"height": 1}, {"kind": "plane", "height": 2.5}],
                        "extra": {"kp": 3}})  # fmt: skip
    assert o.planes == (Plane(height=1.0), Plane(height=2.5))
    assert o.extra == Gains(kp=3.0)
    assert from_dict(Odd, {"amount": 2}).amount == 2  # a union of scalars takes TOML's int
    assert from_dict(Odd, {"amount": "all"}).amount == "all"
    assert from_dict(Odd, {"extra": None}).extra is None
    xyz = from_dict(Shapes, {"xyz": [1, 0.5, 0]}).xyz
    assert xyz == (1.0, 0.5, 0.0)
    assert [type(x) for x in xyz] == [float, float, float]  # TOML's integers in float fields
    tag = from_dict(Shapes, {"tag": [3, "b"]}).tag
    assert tag == (3, "b")
    assert type(tag[0]) is int  # an int field stays int
    scale = from_dict(Shapes, {"scale": ["s", 2]}).scale
    assert scale == ("s", 2.0)
    assert type(scale[1]) is float  # each element as its own type
    assert from_dict(Shapes, {"weights": [2, 3]}).weights == (2.0, 3.0)
    assert type(from_dict(Shapes, {"weights": [2]}).weights[0]) is float


@pytest.mark.parametrize(
    ("cls", "data", "message"),
    [
        (Odd, {"planes": [{"height": 1}, {"height": "x"}]},
         "planes[1].height: expected a number, got 'x'"),
        (Odd, {"planes": [{"height": 1}, 5]}, "planes[1]: expected a table, got 5"),
        (Odd, {"planes": {"height": 1}}, "planes: expected a list, got {'height': 1}"),
        (Odd, {"extra": 3}, "extra: expected a table, got 3"),
        (Odd, {"extra": {"kp": -2}}, "extra.kp: -2.0 is out of range; allowed [0, 10] N/m"),
        (Odd, {"fixed": {"kind": "pi"}}, "fixed: 'kind' must be 'p'"),  # a member: no choice
        (Shapes, {"xyz": 1.0}, "xyz: expected a list, got 1.0"),
        (Shapes, {"xyz": [1, 2]}, "xyz: expected 3 values, got 2"),
        (Shapes, {"tag": [1, 2]}, "tag[1]: expected a string, got 2"),
        (Empty, {"x": 1}, "x: unknown key; allowed keys: (none)"),
        (Odd, {"ends": [{"height": 1}, 5]}, "ends[1]: expected a table, got 5"),
        (Odd, {"ends": [{"height": "x"}, {}]}, "ends[0].height: expected a number, got 'x'"),
    ],
)  # fmt: skip
def test_from_dict_names_the_element_at_fault(cls, data, message):
    assert str(_error(from_dict, cls, data)) == message


def test_from_dict_takes_configs_that_are_built_already():
    law = PiLaw(rate=3.0)
    s = from_dict(Setup, {"name": "a", "law": law, "gains": Gains(kp=2.0),
                          "surface": Slope(angle=1.0)})  # fmt: skip
    assert s.law is law
    assert s.gains == Gains(kp=2.0)
    assert s.surface == Slope(angle=1.0)


def test_a_missing_required_field_is_a_config_error_of_the_enclosing_table():
    e = _error(from_dict, Setup, {}, prefix="run")
    assert e.field == "run"
    assert "missing 1 required keyword-only argument: 'name'" in str(e)


def test_deferred_checks_are_left_to_the_enclosing_config():
    # alone, the law refuses dt > 0.1 s ...
    assert str(_error(PLaw, dt=0.2)) == "dt: must be <= 0.1 s, got 0.2"
    # ... within a Setup (DEFERS "period") it is built, and the Setup checks it its own way
    s = from_dict(Setup, {"name": "a", "law": {"kind": "p", "dt": 0.2}})
    assert s.law.dt == 0.2
    e = _error(from_dict, Setup, {"name": "a", "law": {"kind": "p", "dt": 0.6}})
    assert str(e) == "law.dt: must be <= 0.5 s within a setup, got 0.6"
    # the deferral ends with the block, also after an error
    assert not deferred("period")
    seen = []

    def failing_build() -> None:
        with deferring("period"):
            seen.append((deferred("period"), deferred("other")))
            PLaw(gain=-1.0)

    with pytest.raises(ConfigError):
        failing_build()
    assert seen == [(True, False)]
    assert not deferred("period")
    with deferring("a"), deferring("b"):
        assert deferred("a")
        assert deferred("b")
    assert not deferred("a")


def test_an_open_union_takes_an_instance_of_any_member():
    s = Setup(name="a", law=PiLaw(rate=2.0))
    assert s.law.rate == 2.0  # type: ignore[attr-defined]
    e = _error(Setup, name="a", law=Plane())
    assert str(e) == "law: expected Law, got Plane"
    e = _error(Setup, name="a", surface=PLaw())
    assert (
        str(e) == "surface: expected a table of kind 'plane', 'slope', got PLaw(gain=1.0, dt=0.01)"
    )
    assert str(_error(Setup, name="a", gains=PLaw())) == "gains: expected Gains, got PLaw"


# ----------------------------------------------------------------------------------------
# the documentation rows


def test_describe_rows():
    rows = {r[0]: r[1:] for r in describe(Gains)}
    assert rows["kp"] == ("a number", "1.0", "[0, 10] N/m. stiffness")
    assert rows["ki"] == ("a number", "0.5", "(0, inf) 1/s. integral rate")
    assert rows["kd"] == ("a number", "0.0", "[-1, 1)")
    assert rows["steps"] == ("an integer", "3", "[1, 9223372036854775807]")
    assert rows["on"] == ("true or false", "True", "X axis on")  # no range for a flag
    assert rows["mode"] == ("a string", "'fast'", "one of 'fast', 'slow'. speed")
    assert rows["order"] == ("an integer", "2", "one of 1, 2, 4. X order")  # no X stripped
    setup = {r[0]: r[1:] for r in describe(Setup)}
    assert setup["name"] == ("a string", "(required)", "required")
    assert setup["gains"][:2] == ("a table", "(see below)")
    assert setup["surface"][0] == "a table of kind 'plane', 'slope'"
    assert setup["law"][0] == "a table of kind 'p', 'pi'"
    shapes = {r[0]: r[1:] for r in describe(Shapes)}
    assert shapes["xyz"] == ("a list", "(0.0, 0.0, 0.0)", "[-1, 1] m")
    assert shapes["limit"] == ("a number or NoneType", "None", "[0, inf)")
    assert shapes["side"] == ("one of 'left', 'right'", "'left'", "")
    assert shapes["level"] == ("an integer or a string", "0", "")  # a string: no range
    assert shapes["weights"] == ("a list", "(1.0,)", "[0, inf)")  # a variadic tuple: numeric
    assert shapes["tag"] == ("a list", "(1, 'a')", "")  # a tuple with a string: no range
    assert shapes["maybe"] == ("NoneType or a number", "None", "[0, inf)")
    odd = {r[0]: r[1:] for r in describe(Odd)}
    assert odd["plain"] == ("an integer", "0", "")  # no metadata at all
    assert odd["bare"] == ("a number", "1.0", "[0, inf)")  # metadata without a doc
    assert odd["either"][0] == "a table or 'plane' table"  # not every member has a kind
    assert odd["notes"][0] == "dict[str, float]"  # a type the names do not cover
    assert odd["extra"] == ("a table or NoneType", "None", "")  # not numeric: no range


def test_a_scenario_written_with_integers_is_the_one_written_with_floats():
    """TOML has integers and floats; ``gravity = [0, 0, -9.81]`` and ``[0.0, 0.0, -9.81]``
    are one scenario, with one key (the --resume identity of its runs)."""
    from avic.envs.scenario import Scenario

    ints = {"level": "arm", "duration": 1, "arm": {"sensor": {"gravity": [0, 0, -9.81]},
                                                   "surface_center": [0, 0]}}  # fmt: skip
    floats = {
        "level": "arm",
        "duration": 1.0,
        "arm": {"sensor": {"gravity": [0.0, 0.0, -9.81]}, "surface_center": [0.0, 0.0]},
    }
    a, b = from_dict(Scenario, ints), from_dict(Scenario, floats)
    assert a == b
    assert a.key() == b.key()
    assert to_dict(a) == to_dict(b)
    assert [type(g) for g in a.arm.sensor.gravity] == [float, float, float]
