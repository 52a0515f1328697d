"""Declarative validation of scenario sections: every field has a kind, a default and a check.

Errors are :class:`~opspace.errors.ScenarioError`: one line naming the dotted field, the
value and what is allowed. Unknown keys are errors.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ScenarioError

N = "n"  # placeholder length: the robot's number of joints


@dataclass(frozen=True)
class Field:
    """One scenario key.

    kind: "float", "int", "bool", "str", "vector" (numbers; ``length`` fixed int or ``N``;
    a scalar broadcasts when ``broadcast``), "strlist", "table" (free-form sub-table handled
    by the caller), "any" (a string or a table).
    check: "positive", "nonnegative", or None; choices: allowed strings.
    """

    name: str
    kind: str
    default: Any
    doc: str = ""
    check: str | None = None
    choices: Sequence[str] | None = None
    length: int | str | None = None
    broadcast: bool = True
    optional: bool = False  # default None allowed


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _check_value(path: str, f: Field, v, n: int | None):
    if v is None:
        if f.optional or f.kind == "table":
            return None
        raise ScenarioError(path, v, f"required ({f.doc or f.kind})")
    if f.kind == "float":
        if not _is_number(v) or not np.isfinite(v):
            raise ScenarioError(path, v, "must be a finite number")
        v = float(v)
    elif f.kind == "int":
        if not isinstance(v, int) or isinstance(v, bool):
            raise ScenarioError(path, v, "must be an integer")
    elif f.kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(path, v, "must be true or false")
    elif f.kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(path, v, "must be a string")
        if f.choices is not None and v not in f.choices:
            raise ScenarioError(path, v, f"one of {', '.join(f.choices)}")
        return v
    elif f.kind == "strlist":
        if not isinstance(v, list) or not all(isinstance(s, str) for s in v) or not v:
            raise ScenarioError(path, v, "must be a non-empty list of strings")
        if f.choices is not None:
            bad = [s for s in v if s not in f.choices]
            if bad or len(set(v)) != len(v):
                raise ScenarioError(path, v, f"distinct names from {', '.join(f.choices)}")
        return list(v)
    elif f.kind == "vector":
        L = n if f.length == N else f.length
        if _is_number(v) and f.broadcast:
            v = [float(v)] * (L if L is not None else 1)
        if not isinstance(v, list) or not all(_is_number(x) for x in v):
            want = f"a list of {L} numbers" if L is not None else "a list of numbers"
            if f.broadcast and L is not None:
                want = "a number or " + want
            raise ScenarioError(path, v, f"must be {want}")
        if L is not None and len(v) != L:
            raise ScenarioError(path, v, f"expected {L} values, got {len(v)}")
        if not all(np.isfinite(x) for x in v):
            raise ScenarioError(path, v, "values must be finite")
        v = [float(x) for x in v]
    elif f.kind == "table":
        if not isinstance(v, dict):
            raise ScenarioError(path, v, "must be a table")
        return v
    elif f.kind == "any":
        return v
    vals = np.atleast_1d(np.asarray(v, dtype=float)) if f.kind in ("float", "int", "vector") \
        else None
    if vals is not None and f.check == "positive" and not np.all(vals > 0):
        raise ScenarioError(path, v, "must be > 0")
    if vals is not None and f.check == "nonnegative" and not np.all(vals >= 0):
        raise ScenarioError(path, v, "must be >= 0")
    return v


def validate_section(path: str, data: Any, fields: Sequence[Field],
                     n: int | None = None) -> dict:
    """Fill defaults, reject unknown keys, check every value; return a new dict."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(path or "scenario", data, "must be a table")
    known = {f.name: f for f in fields}
    for key in data:
        if key not in known:
            raise ScenarioError(_join(path, key), data[key],
                                f"unknown key; known keys here: {', '.join(known)}")
    out = {}
    for f in fields:
        v = data.get(f.name, f.default)
        out[f.name] = _check_value(_join(path, f.name), f, v, n)
    return out


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def require(cond: bool, path: str, value, allowed: str) -> None:
    """Raise a ScenarioError unless ``cond``."""
    if not cond:
        raise ScenarioError(path, value, allowed)


Builder = Callable[..., Any]
