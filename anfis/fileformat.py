"""Versioned JSON files for :class:`~anfis.model.Anfis` (no pickle).

Schema ``"avic-anfis"``, version 2::

    {
      "schema": "avic-anfis",
      "version": 2,
      "partition": "grid",              # rules = all MF combinations, last input fastest
      "inputs": [                       # one entry per input, in order
        {"name": "df", "range": [lo, hi],
         "mf": {"kind": "gaussian", "c": [...], "sigma": [...]}},
        {"name": "dr", "range": [lo, hi],
         "mf": {"kind": "gbell", "a": [...], "b": [...], "c": [...]}},
        {"name": "z", "range": [lo, hi],
         "mf": {"kind": "triangular", "vertices": [...]}}
      ],
      "output": {"name": "sigma", "bounds": [lo, hi] | null},
      "consequents": [[p_1, ..., p_d, r], ...]   # (n_rules, n_inputs + 1)
    }

Version history: version 1 named the generalised bell ``"bell"``; version 2 names it
``"gbell"`` (MATLAB's ``gbellmf``). The reader reads both (``READ_VERSIONS``) and takes each
version's own name only; the writer writes version 2.

Floats are written by Python's ``json`` at ``repr`` precision, so a save/load round trip is
bit-exact. Reading is strict: unknown or missing keys, wrong types or shapes, non-finite
numbers (``NaN``, ``Infinity``, ``null``), another schema or version, and files that are not
JSON or are truncated raise :class:`~avic.errors.ModelFileError` naming the key path
(``inputs[1].mf.sigma``) and what was expected.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from avic.anfis.mf import MF_CLASSES, MF_KINDS, InputMFs
from avic.core.errors import ConfigError, ModelFileError
from avic.core.io import write_json

if TYPE_CHECKING:  # the model imports this module, never the other way round
    from avic.anfis.model import Anfis

SCHEMA = "avic-anfis"
VERSION = 2
#: Versions the reader understands, with the MF kind names each one uses.
READ_VERSIONS: dict[int, dict[str, str]] = {
    1: {"gaussian": "gaussian", "bell": "gbell", "triangular": "triangular"},
    2: {k: k for k in MF_KINDS},
}
PARTITION = "grid"

_TOP_KEYS = ("schema", "version", "partition", "inputs", "output", "consequents")
_INPUT_KEYS = ("name", "range", "mf")
_OUTPUT_KEYS = ("name", "bounds")


def model_to_dict(model: Anfis) -> dict[str, Any]:
    """The plain-data (JSON-ready) form of ``model``."""
    return {
        "schema": SCHEMA,
        "version": VERSION,
        "partition": PARTITION,
        "inputs": [
            {"name": name, "range": list(rng), "mf": mfs.to_dict()}
            for name, rng, mfs in zip(
                model.input_names, model.input_ranges, model.inputs, strict=True
            )
        ],
        "output": {
            "name": model.output_name,
            "bounds": None if model.output_bounds is None else list(model.output_bounds),
        },
        "consequents": model.consequents.tolist(),
    }


# ---- strict readers ----------------------------------------------------------------------


def _fail(where: str, message: str) -> ModelFileError:
    return ModelFileError(f"{where}: {message}" if where else message)


def _table(value: Any, where: str, keys: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(where, f"expected an object with keys {', '.join(keys)}, got {_kind(value)}")
    for k in keys:
        if k not in value:
            raise _fail(_join(where, k), "missing key")
    for k in value:
        if k not in keys:
            raise _fail(_join(where, str(k)), f"unknown key; allowed keys: {', '.join(keys)}")
    return value


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, Mapping):
        return "an object"
    return type(value).__name__


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(where, f"expected a finite number, got {_kind(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise _fail(where, f"expected a finite number, got {value!r}")
    return v


def _numbers(value: Any, where: str, n: int | None = None, why: str = "") -> list[float]:
    if not isinstance(value, list):
        raise _fail(where, f"expected a list of numbers, got {_kind(value)}")
    if n is not None and len(value) != n:
        noun = "number" if n == 1 else "numbers"
        raise _fail(where, f"expected {n} {noun}{why}, got {len(value)}")
    return [_number(v, f"{where}[{i}]") for i, v in enumerate(value)]


def _string(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise _fail(where, f"expected a non-empty string, got {_kind(value)}")
    return value


def _pair(value: Any, where: str) -> tuple[float, float]:
    lo, hi = _numbers(value, where, 2)
    if not lo < hi:
        raise _fail(where, f"expected [lo, hi] with lo < hi, got {value!r}")
    return lo, hi


def _mfs(value: Any, where: str, version: int = VERSION) -> InputMFs:
    if not isinstance(value, Mapping):
        raise _fail(where, f"expected an object, got {_kind(value)}")
    kind = value.get("kind")
    names = READ_VERSIONS[version]
    if not isinstance(kind, str) or kind not in names:
        raise _fail(
            _join(where, "kind"),
            f"got {_kind(kind)}; allowed {', '.join(repr(k) for k in names)}"
            + (f" (version {version} file)" if version != VERSION else ""),
        )
    cls = MF_CLASSES[names[kind]]
    body = _table(value, where, ("kind", *cls.param_names))
    first = cls.param_names[0]
    params = {first: _numbers(body[first], _join(where, first))}
    m = len(params[first])
    if m == 0:
        raise _fail(_join(where, first), "expected at least one number, got an empty list")
    for key in cls.param_names[1:]:
        params[key] = _numbers(body[key], _join(where, key), m, f" (one per MF, as {first})")
    try:
        return cls(**params)
    except ConfigError as e:
        raise _fail(_join(where, e.field) if e.field else where, _message(e)) from None


def _message(e: ConfigError) -> str:
    text = str(e)
    return text[len(e.field) + 2 :] if e.field else text


def parse_model_dict(data: Any) -> tuple[list[InputMFs], list[list[float]], dict[str, Any]]:
    """Check :func:`model_to_dict` output strictly: ``(inputs, consequents, keyword
    arguments)`` of the :class:`~avic.anfis.model.Anfis` constructor; ModelFileError naming
    the key path if it does not fit (:meth:`Anfis.from_dict` builds the model)."""
    if not isinstance(data, Mapping):
        raise _fail("", f"expected a JSON object at the top level, got {_kind(data)}")
    schema = data.get("schema")
    if schema != SCHEMA:
        raise _fail("schema", f"expected {SCHEMA!r}, got {_kind(schema)}")
    version = data.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise _fail("version", f"expected an integer version, got {_kind(version)}")
    if version not in READ_VERSIONS:
        newer = " (written by a newer library)" if version > VERSION else ""
        readable = ", ".join(str(v) for v in READ_VERSIONS)
        raise _fail(
            "version", f"unsupported version {version}{newer}; this library reads {readable}"
        )
    _table(data, "", _TOP_KEYS)
    if data["partition"] != PARTITION:
        raise _fail("partition", f"expected {PARTITION!r}, got {_kind(data['partition'])}")

    raw_inputs = data["inputs"]
    if not isinstance(raw_inputs, list) or not raw_inputs:
        raise _fail("inputs", f"expected a non-empty list of inputs, got {_kind(raw_inputs)}")
    inputs, names, ranges = [], [], []
    for i, raw in enumerate(raw_inputs):
        where = f"inputs[{i}]"
        body = _table(raw, where, _INPUT_KEYS)
        names.append(_string(body["name"], f"{where}.name"))
        ranges.append(_pair(body["range"], f"{where}.range"))
        inputs.append(_mfs(body["mf"], f"{where}.mf", version))

    out = _table(data["output"], "output", _OUTPUT_KEYS)
    out_name = _string(out["name"], "output.name")
    bounds = None if out["bounds"] is None else _pair(out["bounds"], "output.bounds")

    d = len(inputs)
    n_rules = math.prod(mfs.n_mfs for mfs in inputs)
    rows = data["consequents"]
    if not isinstance(rows, list):
        raise _fail("consequents", f"expected a list of {n_rules} rows, got {_kind(rows)}")
    if len(rows) != n_rules:
        raise _fail(
            "consequents",
            f"expected {n_rules} rows (one per rule = product of the MF counts), got {len(rows)}",
        )
    why = " (p_1 … p_d, r for d inputs)"
    cons = [_numbers(r, f"consequents[{j}]", d + 1, why) for j, r in enumerate(rows)]

    kwargs = {
        "input_ranges": ranges,
        "input_names": names,
        "output_name": out_name,
        "output_bounds": bounds,
    }
    _check_finite_on_box(inputs, cons, ranges)
    return inputs, cons, kwargs


def _check_finite_on_box(inputs: list[InputMFs], cons: list[list[float]],
                         ranges: list[tuple[float, float]]) -> None:  # fmt: skip
    """Refuse MF parameters or consequents that make the model non-finite on its input
    box: every MF (array and scalar forms) and the output Σ w (p·x + r) / Σ w are
    evaluated on a grid over each input's range (its ends, its MF centres inside it, and
    evenly spaced points; at most ~20 000 grid points in all)."""
    import numpy as np

    d = len(inputs)
    n = max(3, min(33, int(20000 ** (1.0 / d))))
    grids, mus = [], []
    with np.errstate(all="ignore"):
        for i, (mfs, (lo, hi)) in enumerate(zip(inputs, ranges, strict=True)):
            c = np.asarray(mfs.centres(), dtype=float)
            g = np.unique(np.concatenate([np.linspace(lo, hi, n), c[(c >= lo) & (c <= hi)]]))
            where = f"inputs[{i}].mf"
            try:
                mu = np.asarray(mfs.membership(g), dtype=float)  # (len(g), m)
                fn = mfs.scalar_fn()
                mu_s = [fn(float(x)) for x in (lo, hi, float(g[len(g) // 2]))]
            except (ArithmeticError, ValueError) as e:
                raise _fail(where, f"parameters make the MFs non-finite ({type(e).__name__}: "
                                   f"{e}); widths must be well above 0") from None  # fmt: skip
            if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(mu_s))):
                raise _fail(where, "parameters make the MFs non-finite on the input range "
                                   f"[{lo:g}, {hi:g}]; widths must be well above 0")  # fmt: skip
            grids.append(g)
            mus.append(mu)
        k = np.asarray(cons, dtype=float)  # (rules, d + 1)
        w = mus[0]
        for mu in mus[1:]:  # firing strengths over the grid (points, rules), rule order
            w = np.einsum("pa,qb->pqab", w, mu).reshape(w.shape[0] * mu.shape[0], -1)
        x = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, d)  # (points, d)
        f = x @ k[:, :d].T + k[:, d]  # (points, rules)
        y = (w * f).sum(axis=1) / np.maximum(w.sum(axis=1), 1e-300)
    if not np.all(np.isfinite(f)) or not np.all(np.isfinite(y)):
        bad = int(np.flatnonzero(~np.isfinite(y) | ~np.all(np.isfinite(f), axis=1))[0])
        raise _fail("consequents", f"make the output non-finite at input {x[bad].tolist()} "
                                   "inside the input ranges")  # fmt: skip


def constructor_error(e: ConfigError) -> ModelFileError:
    """The ModelFileError for a constructor's ConfigError, naming the file's key path."""
    return _fail(_file_field(e.field), _message(e))


def _file_field(field: str) -> str:
    """Where a constructor's field lives in the file (``input_ranges[1]`` -> ``inputs[1].range``)."""
    m = re.fullmatch(r"input_ranges\[(\d+)\]", field)
    if m:
        return f"inputs[{m.group(1)}].range"
    return {"input_names": "inputs[*].name", "output_bounds": "output.bounds"}.get(field, field)


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name} is not allowed")


def save(model: Anfis, path: str | os.PathLike[str]) -> None:
    """Write ``model`` to ``path`` as indented JSON, atomically."""
    write_json(path, model_to_dict(model))


def read_model_json(path: str | os.PathLike[str]) -> Any:
    """The parsed JSON of a model file; every problem is a ModelFileError naming the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelFileError(f"{path}: no such model file") from None
    except UnicodeDecodeError as e:
        raise ModelFileError(f"{path}: not a UTF-8 text file ({e.reason})") from None
    except OSError as e:
        raise ModelFileError(f"{path}: cannot read model file ({e.strerror or e})") from None
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        hint = " (file truncated?)" if e.pos >= len(text.rstrip()) else ""
        raise ModelFileError(
            f"{path}: not valid JSON{hint}: {e.msg} at line {e.lineno} column {e.colno}"
        ) from None
    except ValueError as e:
        raise ModelFileError(f"{path}: not valid JSON: {e}") from None
    return data
