"""The JSON Schemas of the task's data files (D-LAY-2): `<kind>.schema.json` for the layouts, the
perturbation sets and the scenarios.

`problem(kind, spec)` validates a parsed file with jsonschema and returns its most relevant error
(jsonschema's `best_match`) as the one line a user reads, or None. A subschema's `description`
completes "PATH=VALUE must be ...", so it is the documentation and the message at once
("segments[1].turn='up' must be 'left' or 'right'"); a wrong set of keys reads "missing key(s)
..." or "unknown key(s) ... (allowed: ...)". Numbers must be finite (Python's json reads NaN and
Infinity) and integers must be ints, not 2.0, as the hand-written checks had them. What a schema
cannot state (the geometry, keys that depend on the task config, an order between two values)
stays in the loader's code.
"""

from __future__ import annotations

import functools
import json
import math
import numbers
import pathlib
from typing import Any

from jsonschema import validators
from jsonschema.exceptions import ValidationError, best_match

SCHEMA_DIR = pathlib.Path(__file__).parent
KINDS = ("layout", "perturbation", "scenario")


@functools.cache
def schema(kind: str) -> dict:
    """The parsed schema `tasks/schemas/<kind>.schema.json`."""
    return json.loads((SCHEMA_DIR / f"{kind}.schema.json").read_text())


def _finite_number(checker, value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def _integer(checker, value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


@functools.cache
def validator(kind: str):
    """A jsonschema validator of the schema's draft, with finite numbers and strict integers."""
    base = validators.validator_for(schema(kind))
    types = base.TYPE_CHECKER.redefine_many({"number": _finite_number, "integer": _integer})
    return validators.extend(base, type_checker=types)(schema(kind))


def _path(parts) -> str:
    """'segments[1].turn' from the instance path ['segments', 1, 'turn']."""
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else f".{part}" if out else str(part)
    return out


def _keys_problem(error: ValidationError, where: str) -> str | None:
    """The line for missing or unknown keys, or None if the error is about a value."""
    prefix = f"{where}." if where else ""
    if error.validator == "required":
        missing = [k for k in error.validator_value if k not in error.instance]
        return "missing key(s) " + ", ".join(repr(prefix + k) for k in missing)
    if error.validator == "additionalProperties":
        allowed = list(error.schema.get("properties", {}))
        unknown = sorted(set(error.instance) - set(allowed))
    elif list(error.absolute_schema_path)[-2:-1] == ["propertyNames"]:
        allowed, unknown = error.validator_value, [error.instance]
    else:
        return None
    return (f"unknown key(s) {', '.join(repr(prefix + k) for k in unknown)} "
            f"(allowed: {', '.join(allowed)})")


def describe(error: ValidationError) -> str:
    """One line for a jsonschema error (module docstring)."""
    where = _path(error.absolute_path)
    keys = _keys_problem(error, where)
    if keys is not None:
        return keys
    expected = error.schema.get("description") if isinstance(error.schema, dict) else None
    if expected is None:
        return f"{where}: {error.message}" if where else error.message
    return f"{where}={error.instance!r} must be {expected}" if where else f"must be {expected}"


def problem(kind: str, spec: Any) -> str | None:
    """The first problem of `spec` against the `kind` schema as one line, or None."""
    error = best_match(validator(kind).iter_errors(spec))
    return None if error is None else describe(error)
