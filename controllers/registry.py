"""The controller kinds a scenario can name: ours, and any other package's.

A *kind* is a name (``[controller] kind = "pid_p_avic"`` in a scenario file, ``avic run
--controller``, ``avic compare --controllers``), a config class and a factory::

    kind          config class (a frozen ControllerConfig dataclass)   factory(config) -> controller

Our kinds register themselves when :mod:`avic.controllers` is imported. Another package
adds its own without editing ours, through the entry-point group ``avic.controllers`` in
its ``pyproject.toml``::

    [project.entry-points."avic.controllers"]
    mine = "my_package:SPEC"          # SPEC = ControllerSpec(kind="mine", config=..., ...)

The entry points are loaded the first time the kinds are listed or an unknown kind is
looked up (``docs/python-api.md`` shows a whole plug-in package, ``examples/plugin/``).
In one process, :func:`register` does the same from Python.

A config class is a frozen, keyword-only dataclass deriving from :class:`ControllerConfig`
with a ``KIND`` equal to its kind and a float field ``dt`` (the loop period [s], which
each level sets to its own); the factory builds a :class:`avic.controllers.base.ForceController`
from it, whose ``dt`` is that period.
"""

from __future__ import annotations

import importlib.metadata as md
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, fields, is_dataclass
from typing import Any

from avic.controllers.base import ForceController
from avic.core.config import OpenKind
from avic.core.errors import ConfigError

ENTRY_POINT_GROUP = "avic.controllers"


class ControllerConfig(OpenKind):
    """Base of every controller config; a scenario's ``controller`` is any registered kind.

    Subclasses are frozen keyword-only dataclasses with ``KIND`` and a float field ``dt``.
    """

    dt: float  # [s] the loop period (every config declares it as a field)

    @classmethod
    def kinds(cls) -> Mapping[str, type]:
        return {k: spec.config for k, spec in specs().items()}


@dataclass(frozen=True)
class ControllerSpec:
    """One controller kind.

    Attributes:
        kind: the name scenario files and the CLI use (letters, digits, ``_``, ``-``).
        config: its config class (``config.KIND == kind``).
        factory: ``factory(config) -> ForceController``.
        summary: one line for ``avic list controllers`` (default: the config's docstring).
        origin: where it comes from (``avic`` or the distribution of the entry point).
    """

    kind: str
    config: type[ControllerConfig]
    factory: Callable[[Any], ForceController]
    summary: str = ""
    origin: str = "avic"

    def __post_init__(self) -> None:
        cls = self.config
        where = f"controller kind {self.kind!r} ({self.origin})"
        if (
            not isinstance(self.kind, str)
            or not self.kind.replace("_", "").replace("-", "").isalnum()
        ):
            raise ConfigError(f"{where}: a kind is letters, digits, '_' and '-'", field="kind")
        if not (isinstance(cls, type) and issubclass(cls, ControllerConfig) and is_dataclass(cls)):
            raise ConfigError(
                f"{where}: config must be a dataclass deriving from "
                "avic.controllers.registry.ControllerConfig",
                field="kind",
            )
        if getattr(cls, "KIND", "") != self.kind:
            raise ConfigError(
                f"{where}: {cls.__name__}.KIND is {getattr(cls, 'KIND', '')!r}", field="kind"
            )
        if "dt" not in {f.name for f in fields(cls)}:
            raise ConfigError(f"{where}: {cls.__name__} has no field 'dt'", field="kind")
        if not callable(self.factory):
            raise ConfigError(f"{where}: factory is not callable", field="kind")

    def line(self) -> str:
        """The one-line description."""
        doc = self.summary or (self.config.__doc__ or "").strip()
        return doc.splitlines()[0] if doc else ""


_SPECS: dict[str, ControllerSpec] = {}
_loaded = False


def register(spec: ControllerSpec, *, replace: bool = False) -> ControllerSpec:
    """Add a kind (``replace``: allow overriding one of the same name). Returns ``spec``."""
    if spec.kind in _SPECS and not replace and _SPECS[spec.kind] is not spec:
        raise ConfigError(
            f"controller kind {spec.kind!r} of {spec.origin} is already registered "
            f"by {_SPECS[spec.kind].origin}",
            field="kind",
        )
    _SPECS[spec.kind] = spec
    return spec


def unregister(kind: str) -> None:
    """Remove a kind registered from Python (tests)."""
    _SPECS.pop(kind, None)


def _load_entry_points() -> None:
    """Register the kinds other packages declare in the ``avic.controllers`` group, once."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    for ep in md.entry_points(group=ENTRY_POINT_GROUP):
        dist = ep.dist.name if ep.dist is not None else "?"
        origin = f"{dist} ({ep.value})"
        try:
            obj = ep.load()
        except Exception as e:  # a broken plug-in: say which one, in one line
            raise ConfigError(
                f"controller plug-in {ep.name!r} of {origin} does not load: "
                f"{type(e).__name__}: {e}",
                field="controller",
            ) from None
        if not isinstance(obj, ControllerSpec):
            raise ConfigError(
                f"controller plug-in {ep.name!r} of {origin} is a {type(obj).__name__}, "
                "not an avic.controllers.registry.ControllerSpec",
                field="controller",
            )
        if obj.kind != ep.name:
            raise ConfigError(
                f"controller plug-in {ep.name!r} of {origin} declares kind {obj.kind!r}",
                field="controller",
            )
        if obj.kind in _SPECS and _SPECS[obj.kind] is not obj:
            raise ConfigError(
                f"controller plug-in {ep.name!r} of {origin} reuses the kind of "
                f"{_SPECS[obj.kind].origin}",
                field="controller",
            )
        _SPECS[obj.kind] = obj if obj.origin != "avic" else _with_origin(obj, dist)


def _with_origin(spec: ControllerSpec, dist: str) -> ControllerSpec:
    return ControllerSpec(spec.kind, spec.config, spec.factory, spec.summary, dist)


def specs() -> dict[str, ControllerSpec]:
    """Every kind (ours first, then the plug-ins), loading the entry points once."""
    _load_entry_points()
    return dict(_SPECS)


def get(kind: str) -> ControllerSpec:
    """The kind ``kind``; :class:`ConfigError` listing the kinds if there is none."""
    spec = _SPECS.get(kind)
    if spec is None:
        spec = specs().get(kind)
    if spec is None:
        from avic.core.config import did_you_mean

        raise ConfigError(
            f"unknown controller {kind!r}{did_you_mean(kind, specs())}; allowed "
            f"{', '.join(specs())}",
            field="controller",
        )
    return spec


def build(config: Any) -> ForceController:
    """The controller for a config, by the config's kind."""
    spec = get(getattr(config, "KIND", ""))
    if not isinstance(config, spec.config):
        raise ConfigError(
            f"a {type(config).__name__} is not a {spec.config.__name__} (kind {spec.kind!r})",
            field="controller",
        )
    return spec.factory(config)


class ConfigKinds(Mapping[str, type[Any]]):
    """A live read-only view ``kind -> config class`` of the registry (``CONFIG_KINDS``)."""

    def __getitem__(self, kind: str) -> type[Any]:
        spec = _SPECS.get(kind) or specs().get(kind)
        if spec is None:
            raise KeyError(kind)
        return spec.config

    def __iter__(self) -> Iterator[str]:
        return iter(specs())

    def __len__(self) -> int:
        return len(specs())

    def __repr__(self) -> str:
        return f"ConfigKinds({list(self)})"


def check_period(controller: object, dt: float, *, where: str) -> None:
    """Refuse a controller whose period is not the loop's ``dt`` [s] (one-line ConfigError;
    ``where`` names the loop's period, e.g. ``"model's dt"``).

    The period is the controller's ``dt`` (the protocol), else its ``config.dt``; a
    controller that states neither is taken as it is (it cannot be checked).
    """
    ctl_dt = getattr(controller, "dt", None)
    if ctl_dt is None:
        ctl_dt = getattr(getattr(controller, "config", None), "dt", None)
        if ctl_dt is None:
            return
    if isinstance(ctl_dt, bool) or not isinstance(ctl_dt, (int, float)):
        raise ConfigError(
            f"the {type(controller).__name__}'s period dt is {ctl_dt!r}, not a number of "
            f"seconds (the {where} is {dt:g} s)",
            field="controller.dt",
        )
    if abs(float(ctl_dt) - dt) > 1e-9 * dt:
        raise ConfigError(
            f"the controller's period dt = {float(ctl_dt):g} s differs from the {where} = "
            f"{dt:g} s; build it with dt = {dt:g}",
            field="controller.dt",
        )


def scenario_error(e: Exception, dt_name: str) -> ConfigError:
    """A controller config's own error with the scenario's field name: ``dt`` becomes
    ``dt_name`` (the level's loop period, e.g. ``"arm.control_dt"``), another field ``f``
    becomes ``controller.f``, an error that is not a ConfigError (a σ model that cannot
    be read) is ``controller.model``'s."""
    if isinstance(e, ConfigError):
        f = e.field or ""
        if f == "dt":
            return ConfigError(str(e)[len(f) + 2 :], field=dt_name)
        return e.within("controller") if f else ConfigError(str(e), field="controller")
    return ConfigError(str(e), field="controller.model")
