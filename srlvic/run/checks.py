"""The value checks that `config_checks.RULES` is built from: each returns None if a value is
fine, else the text "must be ..." describing what is allowed. Imports nothing from srlvic."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

# A check returns None if the value is fine, else the text "must be ..." describing what is allowed.
Check = Callable[[Any], "str | None"]


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def open_interval(lo: float, hi: float) -> Check:
    return lambda v: None if _is_number(v) and lo < v < hi else f"must be in ({lo:g}, {hi:g})"


def closed_interval(lo: float, hi: float) -> Check:
    return lambda v: None if _is_number(v) and lo <= v <= hi else f"must be in [{lo:g}, {hi:g}]"


def positive(v: Any) -> str | None:
    return None if _is_number(v) and v > 0 else "must be a number > 0"


def non_negative(v: Any) -> str | None:
    return None if _is_number(v) and v >= 0 else "must be a number >= 0"


def negative(v: Any) -> str | None:
    return None if _is_number(v) and v < 0 else "must be a number < 0"


def positive_int(v: Any) -> str | None:
    return None if _is_int(v) and v >= 1 else "must be an integer >= 1"


def non_negative_int(v: Any) -> str | None:
    return None if _is_int(v) and v >= 0 else "must be an integer >= 0"


def boolean(v: Any) -> str | None:
    return None if isinstance(v, bool) else "must be True or False"


def one_of(*allowed: Any) -> Check:
    text = "must be one of " + ", ".join(repr(a) for a in allowed)
    return lambda v: None if v in allowed else text


def number_tuple(n: int, check: Check) -> Check:
    text = f"must be a tuple of {n} numbers; each {check(float('nan'))}"
    return lambda v: text if not isinstance(v, (tuple, list)) or len(v) != n or any(
        check(x) for x in v) else None
