"""Validated, frozen configuration dataclasses.

Every configuration object in the project is a ``@dataclass(frozen=True, kw_only=True)``
that derives from :class:`Config` and declares its fields with :func:`param`. The field
metadata (range, allowed values, unit, one-line doc) drives three things at once:

* validation in ``__post_init__`` (wrong type, NaN, out of range -> :class:`ConfigError`
  naming the field and the allowed range);
* loading from plain dictionaries (TOML) with :func:`from_dict`, where unknown keys are
  errors that list the allowed keys;
* the field-by-field documentation of scenarios (:func:`describe`).

Tagged unions (a surface is a plane *or* a slope ...) are classes that carry a
``KIND: ClassVar[str]``; in a dictionary they are chosen by the ``kind`` key. A union is
either closed (``A | B | C``) or open: a field typed with an abstract subclass of
:class:`OpenKind` takes any config its :meth:`OpenKind.kinds` lists at run time (the
controllers, which other packages extend).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
import types
import typing
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar, Literal, TypeVar, get_args, get_origin

from avic.core.errors import ConfigError

T = TypeVar("T")

_MISSING = dataclasses.MISSING


def param(
    default: Any = _MISSING,
    *,
    default_factory: Any = _MISSING,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[Any, ...] | None = None,
    allow_inf: bool = False,
    unit: str = "",
    doc: str = "",
) -> Any:
    """A dataclass field with validation metadata.

    Args:
        default: default value (or use ``default_factory``).
        lo, hi: inclusive bounds unless ``lo_open``/``hi_open``; for tuples, per element.
        choices: allowed values.
        allow_inf: accept +-inf for floats (NaN is never accepted).
        unit: SI unit shown in messages and docs, e.g. ``"N"``, ``"m"``, ``"s"``.
        doc: one line for the scenario documentation.
    """
    meta = {
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "choices": choices,
        "allow_inf": allow_inf,
        "unit": unit,
        "doc": doc,
    }
    if default_factory is not _MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def range_text(meta: Mapping[str, Any]) -> str:
    """Human-readable allowed range of a field, e.g. ``"(0, inf) N"``."""
    if meta.get("choices"):
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        return "any finite value" + (f" [{meta['unit']}]" if meta.get("unit") else "")
    left = "(" if (lo is None or meta.get("lo_open")) else "["
    right = ")" if (hi is None or meta.get("hi_open")) else "]"
    lo_s = "-inf" if lo is None else _num(lo)
    hi_s = "inf" if hi is None else _num(hi)
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    return f"{left}{lo_s}, {hi_s}{right}{unit}"


def _num(x: float) -> str:
    """A bound as text: integers exactly (``9223372036854775807``), floats with ``%g``."""
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    return f"{x:g}"


def did_you_mean(word: Any, options: Any) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``options`` (difflib), or ``""``."""
    import difflib

    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, [str(o) for o in options], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


_DEFERRED: contextvars.ContextVar[frozenset[str]] = contextvars.ContextVar(
    "avic_deferred_checks", default=frozenset()
)


def deferred(check: str) -> bool:
    """Whether the cross-field check named ``check`` is left to an enclosing config that is
    being built (a scenario checks a controller's period T against its level's loop
    period, not against the controller's placeholder ``dt``)."""
    return check in _DEFERRED.get()


@contextlib.contextmanager
def deferring(*checks: str) -> Iterator[None]:
    """Within the block, the named checks are :func:`deferred`."""
    token = _DEFERRED.set(_DEFERRED.get() | frozenset(checks))
    try:
        yield
    finally:
        _DEFERRED.reset(token)


class Config:
    """Mixin: validates every field declared with :func:`param` after construction."""

    KIND: ClassVar[str] = ""
    DEFERS: ClassVar[frozenset[str]] = frozenset()
    """Checks of the configs in its fields that this config makes itself, with more
    context (:func:`deferred`), while :func:`from_dict` builds them."""

    def __post_init__(self) -> None:
        validate(self)
        self.check()

    def check(self) -> None:
        """Cross-field checks; subclasses override and raise :class:`ConfigError`."""

    def replace(self: T, **changes: Any) -> T:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


class OpenKind(Config):
    """Base of an open tagged union, whose members are known only at run time.

    A field annotated with an *abstract* subclass ``B`` (one that is not itself a
    dataclass) takes an instance of any class in ``B.kinds()``; in a dictionary the
    ``kind`` key chooses the class. Subclasses override :meth:`kinds`.
    """

    @classmethod
    def kinds(cls) -> Mapping[str, type]:
        """Kind name -> config class, in listing order."""
        return {}


def _open_kind(tp: Any) -> bool:
    """Whether ``tp`` is the abstract base of an open tagged union."""
    return isinstance(tp, type) and issubclass(tp, OpenKind) and not dataclasses.is_dataclass(tp)


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _type_name(tp: Any) -> str:
    if _open_kind(tp):
        return "a table of kind " + ", ".join(repr(k) for k in tp.kinds())
    if isinstance(tp, type):
        if dataclasses.is_dataclass(tp):
            kind = getattr(tp, "KIND", "")
            return f"{kind!r} table" if kind else "a table"
        return {
            "float": "a number",
            "int": "an integer",
            "bool": "true or false",
            "str": "a string",
        }.get(tp.__name__, tp.__name__)
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        return "a list"
    if origin in (typing.Union, types.UnionType):
        names = [_type_name(a) for a in get_args(tp)]
        if all(n.endswith(" table") and n != "a table" for n in names):
            return "a table of kind " + ", ".join(n[: -len(" table")] for n in names)
        return " or ".join(names)
    return str(tp)


def _check_scalar(name: str, value: Any, tp: Any, meta: Mapping[str, Any]) -> None:
    """Type and range check of one scalar value."""
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"expected a number, got {value!r}", field=name)
        v = float(value)
        if math.isnan(v) or (math.isinf(v) and not meta.get("allow_inf")):
            raise ConfigError(
                f"must be finite, got {value!r}; allowed {range_text(meta)}", field=name
            )
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"expected an integer, got {value!r}", field=name)
        v = value  # compared exactly (float(2**63 - 1) > 2**63 - 1)
    elif tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"expected true or false, got {value!r}", field=name)
        return
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"expected a string, got {value!r}", field=name)
        if meta.get("choices") and value not in meta["choices"]:
            raise ConfigError(f"got {value!r}; allowed {range_text(meta)}", field=name)
        return
    else:
        return
    if meta.get("choices") and value not in meta["choices"]:
        raise ConfigError(f"got {value!r}; allowed {range_text(meta)}", field=name)
    lo, hi = meta.get("lo"), meta.get("hi")
    bad = (lo is not None and (v < lo or (meta.get("lo_open") and v == lo))) or (
        hi is not None and (v > hi or (meta.get("hi_open") and v == hi))
    )
    if bad:
        raise ConfigError(f"{value!r} is out of range; allowed {range_text(meta)}", field=name)


def _check_value(name: str, value: Any, tp: Any, meta: Mapping[str, Any]) -> None:
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                _check_value(name, value, a, meta)
                return
            except ConfigError as e:
                errors.append(e)
        raise (
            errors[0]
            if len(errors) == 1
            else ConfigError(f"expected {_type_name(tp)}, got {value!r}", field=name)
        )
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(f"got {value!r}; allowed {_type_name(tp)}", field=name)
        return
    if origin is tuple:
        if not isinstance(value, tuple):
            raise ConfigError(f"expected a list, got {value!r}", field=name)
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            for i, v in enumerate(value):
                _check_value(f"{name}[{i}]", v, args[0], meta)
        else:
            if len(value) != len(args):
                raise ConfigError(f"expected {len(args)} values, got {len(value)}", field=name)
            for i, (v, a) in enumerate(zip(value, args, strict=True)):
                _check_value(f"{name}[{i}]", v, a, meta)
        return
    if (isinstance(tp, type) and dataclasses.is_dataclass(tp)) or _open_kind(tp):
        if not isinstance(value, tp):
            raise ConfigError(f"expected {tp.__name__}, got {type(value).__name__}", field=name)
        return
    _check_scalar(name, value, tp, meta)


def validate(obj: Any) -> None:
    """Check every field of a dataclass instance against its type and metadata."""
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        _check_value(f.name, getattr(obj, f.name), hints[f.name], f.metadata)


# ----------------------------------------------------------------------------------------
# dictionaries (TOML) <-> dataclasses


def _union_members(tp: Any) -> list[type]:
    return [a for a in get_args(tp) if isinstance(a, type) and dataclasses.is_dataclass(a)]


def _by_kind(name: str, value: Any, kinds: Mapping[str, type]) -> Any:
    """The config of the class that ``value['kind']`` names among ``kinds``."""
    if not isinstance(value, Mapping):
        raise ConfigError(f"expected a table, got {value!r}", field=name)
    kind = value.get("kind")
    if not isinstance(kind, str) or kind not in kinds:
        allowed = ", ".join(repr(k) for k in kinds)
        raise ConfigError(
            f"must be one of {allowed}, got {kind!r}{did_you_mean(kind, kinds)}"
            if "kind" in value
            else f"missing; must be one of {allowed}",
            field=f"{name}.kind" if name else "kind",
        )
    body = {k: v for k, v in value.items() if k != "kind"}
    return from_dict(kinds[kind], body, prefix=name)


def _convert(name: str, value: Any, tp: Any) -> Any:
    if _open_kind(tp):
        return value if isinstance(value, tp) else _by_kind(name, value, tp.kinds())
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        members = _union_members(tp)
        if value is None and type(None) in get_args(tp):
            return None
        if members and isinstance(value, tuple(members)):
            return value  # built already
        others = [a for a in get_args(tp) if a is not type(None)]
        if len(others) == 1:  # an optional value: as its type (a table needs no kind key)
            return _convert(name, value, others[0])
        if members:
            return _by_kind(name, value, {getattr(m, "KIND", ""): m for m in members})
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"expected a list, got {value!r}", field=name)
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(f"{name}[{i}]", v, args[0]) for i, v in enumerate(value))
        if len(value) != len(args):  # the validation says how many are expected
            return tuple(value)
        # element by element, as a variadic tuple: [0, 0, -9.81] is (0.0, 0.0, -9.81), the
        # same scenario (and key) as one written with floats
        pairs = zip(value, args, strict=True)
        return tuple(_convert(f"{name}[{i}]", v, a) for i, (v, a) in enumerate(pairs))
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"expected a table, got {value!r}", field=name)
        body = dict(value)
        kind = getattr(tp, "KIND", "")
        if kind and "kind" in body and body.pop("kind") != kind:
            raise ConfigError(f"'kind' must be {kind!r}", field=name)
        return from_dict(tp, body, prefix=name)
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def from_dict(cls: type[T], data: Mapping[str, Any], *, prefix: str = "") -> T:
    """Build a validated ``cls`` from a plain mapping (as parsed from TOML).

    Unknown keys, wrong types and out-of-range values raise :class:`ConfigError` whose
    field is the dotted path (``prefix.key``).
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"expected a table, got {data!r}", field=prefix)
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = [k for k in data if k not in fields]
    if unknown:
        where = f"{prefix}.{unknown[0]}" if prefix else str(unknown[0])
        raise ConfigError(
            f"unknown key{did_you_mean(unknown[0], fields)}; allowed keys: "
            f"{', '.join(sorted(fields)) or '(none)'}",
            field=where,
        )
    kwargs = {}
    with deferring(*getattr(cls, "DEFERS", ())):
        for key, value in data.items():
            name = f"{prefix}.{key}" if prefix else key
            kwargs[key] = _convert(name, value, hints[key])
    try:
        return cls(**kwargs)
    except ConfigError as e:
        raise (e.within(prefix) if prefix else e) from None
    except TypeError as e:  # a missing required field
        raise ConfigError(str(e), field=prefix) from None


def to_dict(obj: Any) -> dict[str, Any]:
    """Plain-data form of a config dataclass (tuples as lists, unions tagged by ``kind``)."""
    out: dict[str, Any] = {}
    if getattr(obj, "KIND", ""):
        out["kind"] = obj.KIND
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        out[f.name] = _plain(v)
    return out


def _plain(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return to_dict(v)
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def _is_numeric(tp: Any) -> bool:
    if tp in (int, float):
        return True
    if get_origin(tp) is tuple:
        return all(_is_numeric(a) for a in get_args(tp) if a is not Ellipsis)
    if get_origin(tp) in (typing.Union, types.UnionType):
        return all(_is_numeric(a) for a in get_args(tp) if a is not type(None))
    return False


def describe(cls: type) -> list[tuple[str, str, str, str]]:
    """Rows ``(field, type, default, allowed range and doc)`` for documentation."""
    hints = _hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        if f.default is not _MISSING:
            default = repr(f.default)
        elif f.default_factory is not _MISSING:
            default = "(see below)"
        else:
            default = "(required)"
        numeric = _is_numeric(hints[f.name])
        allowed = (
            range_text(f.metadata) if f.metadata and (numeric or f.metadata.get("choices")) else ""
        )
        doc = f.metadata.get("doc", "") if f.metadata else ""
        rows.append((f.name, _type_name(hints[f.name]), default, f"{allowed}. {doc}".strip(". ")))
    return rows
