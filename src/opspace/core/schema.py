"""Declarative validation of scenario sections: every field has a kind, a default and bounds.

Errors are :class:`~opspace.core.errors.ScenarioError`: one line naming the dotted field, the
value and what is allowed. Unknown keys are errors.

Numbers: a "float" field takes any finite number (a TOML integer too); an "int" field only
a TOML integer (``2.5``, ``1e400``, ``inf``, ``nan`` and booleans are refused). Bounds are
declared per field (``check``, ``minimum``, ``maximum``, ``also``), and every value that sets
an allocation or a loop count has a ``maximum``.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from .errors import ScenarioError

_FLOAT_MAX = sys.float_info.max

# -- limits on values that set an allocation or a loop count --------------------------------
#: control steps of one run (duration / Ts): the log holds ~600 bytes per step for a 7-joint
#: arm, so 1e6 steps are ~0.6 GB (plus the metrics' copies) and ~1000 s at Ts = 1 ms
MAX_STEPS = 1_000_000
#: torque delay and the controller's delay estimate [control steps]: a ring buffer and a
#: d-step prediction every step; 1000 steps are 1 s at 1 ms, 25x the thesis's largest delay
MAX_DELAY_STEPS = 1000
#: integrator sub-steps per control period: a loop per control step
MAX_SUBSTEPS = 1000
#: order of a torque filter {num, den} (a state per order and joint, an expm per order^2)
MAX_FILTER_ORDER = 10
#: a random seed: the largest TOML integer
MAX_SEED = 2**63 - 1
N = "n"  # placeholder length (or maximum): the robot's number of joints


@dataclass(frozen=True)
class Field:
    """One scenario key.

    kind: "float", "int", "bool", "str", "vector" (numbers; ``length`` fixed int or ``N``;
    a scalar broadcasts when ``broadcast``; ``integer`` makes its elements integers;
    ``min_length``, ``max_length`` bound a free length), "strlist", "table" (free-form
    sub-table handled by the caller), "any" (a string or a table), "tables" (a list of tables,
    each naming its ``type``, one of ``items``: ``(type, fields)`` pairs, each entry validated
    like a section of those fields, at most ``max_length`` entries; errors name
    ``path[i].key``).
    Bounds of a number (of every element of a vector): ``check`` "positive" (> 0) or
    "nonnegative" (>= 0), or ``minimum`` (inclusive); ``maximum`` (inclusive; ``N``: the
    number of joints); ``also``: single values allowed besides the range, each a number or
    a (number, meaning) pair, e.g. ``((-1, "the plant's delay"),)``. choices: allowed
    strings. The unit, if any, is the ``[...]`` in doc.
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
    minimum: float | None = None
    maximum: float | str | None = None
    also: tuple = ()
    integer: bool = False
    min_length: int | None = None
    max_length: int | None = None
    items: tuple[tuple[str, tuple[Field, ...]], ...] = ()

    @property
    def numeric(self) -> bool:
        return self.kind in ("float", "int", "vector")

    @property
    def is_integer(self) -> bool:
        return self.kind == "int" or (self.kind == "vector" and self.integer)

    def lower(self) -> tuple[float | None, bool]:
        """(lower bound, strict) of a number of this field; (None, False): unbounded."""
        if self.minimum is not None:
            return self.minimum, False
        if self.check == "positive":
            return 0, True
        if self.check == "nonnegative":
            return 0, False
        return None, False

    def upper(self, n: int | None = None) -> float | None:
        """Inclusive upper bound of a number of this field (None: unbounded)."""
        if self.maximum == N:
            return n
        return self.maximum

    def allows(self, x, n: int | None = None) -> bool:
        """Whether the single number ``x`` is allowed (type, finiteness and bounds)."""
        if isinstance(x, bool) or not isinstance(x, int | float):
            return False
        if self.is_integer and not isinstance(x, int):
            return False
        if not isinstance(x, int) and not math.isfinite(x):
            return False
        if not self.is_integer and abs(x) > _FLOAT_MAX:  # a TOML integer beyond any float
            return False
        if x in self._also_values:
            return True
        lo, strict = self.lower()
        if lo is not None and (x <= lo if strict else x < lo):
            return False
        hi = self.upper(n)
        return hi is None or x <= hi

    def rule(self, n: int | None = None) -> str:
        """What a number of this field may be, e.g. 'an integer between 0 and 1000'."""
        noun = "an integer" if self.is_integer else "a finite number"
        lo, strict = self.lower()
        hi = self.upper(n)
        if lo is not None and hi is not None and not strict:
            rng = f" between {_num(lo)} and {_num(hi)}"
        else:
            parts = ([f"{'>' if strict else '>='} {_num(lo)}"] if lo is not None else []) \
                + ([f"<= {_num(hi)}"] if hi is not None else [])
            rng = " " + " and ".join(parts) if parts else ""
        also = "".join(f"{_num(a[0])} ({a[1]}) or " if isinstance(a, tuple) else
                       f"{_num(a)} or " for a in self.also)
        return f"{also}{noun}{rng}{self.unit}"

    @property
    def _also_values(self) -> tuple:
        return tuple(a[0] if isinstance(a, tuple) else a for a in self.also)

    @property
    def unit(self) -> str:
        m = re.search(r"\[[^\]]+\]", self.doc)
        return f" {m.group(0)}" if m else ""


def _num(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def check_value(path: str, f: Field, v, n: int | None):
    """The value ``v`` of the field ``f`` at ``path``, checked and normalised (a float
    field's int as a float, a broadcast vector's number as the list of its length); None
    when absent and optional; a bad value: a one-line :class:`~opspace.core.errors.ScenarioError`.
    ``n``: the robot's joint count (the length of an ``N`` vector) or None."""
    if v is None:
        if f.optional or f.kind == "table":
            return None
        raise ScenarioError(path, v, f"required ({f.doc or f.kind})")
    if f.kind in ("float", "int"):
        if not f.allows(v, n):
            raise ScenarioError(path, v, f"must be {f.rule(n)}")
        return float(v) if f.kind == "float" else v
    if f.kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(path, v, "must be true or false")
        return v
    if f.kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(path, v, "must be a string")
        if f.choices is not None and v not in f.choices:
            raise ScenarioError(path, v, f"one of {', '.join(f.choices)}")
        return v
    if f.kind == "strlist":
        if not isinstance(v, list) or not all(isinstance(s, str) for s in v) or not v:
            raise ScenarioError(path, v, "must be a non-empty list of strings")
        if f.choices is not None:
            bad = [s for s in v if s not in f.choices]
            if bad or len(set(v)) != len(v):
                raise ScenarioError(path, v, f"distinct names from {', '.join(f.choices)}")
        return list(v)
    if f.kind == "vector":
        return _check_vector(path, f, v, n)
    if f.kind == "table":
        if not isinstance(v, dict):
            raise ScenarioError(path, v, "must be a table")
        return v
    if f.kind == "any":
        return v
    if f.kind == "tables":
        return _check_tables(path, f, v, n)
    raise AssertionError(f"field {path}: unknown kind {f.kind!r}")  # a declaration bug


def _check_vector(path: str, f: Field, v, n: int | None) -> list:
    L = n if f.length == N else f.length
    if _is_number(v) and f.broadcast:
        v = [v] * (L if L is not None else 1)
    if not isinstance(v, list) or not all(_is_number(x) for x in v):
        noun = "integers" if f.integer else "numbers"
        want = f"a list of {L} {noun}" if L is not None else f"a list of {noun}"
        if f.broadcast and L is not None:
            want = f"{'an integer' if f.integer else 'a number'} or {want}"
        raise ScenarioError(path, v, f"must be {want}")
    if L is not None and len(v) != L:
        raise ScenarioError(path, v, f"expected {L} values, got {len(v)}")
    if f.max_length is not None and len(v) > f.max_length:
        raise ScenarioError(path, v, f"at most {f.max_length} values, got {len(v)}")
    if f.min_length is not None and len(v) < f.min_length:
        raise ScenarioError(path, v, f"at least {f.min_length} values, got {len(v)}")
    if not all(f.allows(x, n) for x in v):
        raise ScenarioError(path, v, f"every value must be {f.rule(n)}")
    return [int(x) for x in v] if f.integer else [float(x) for x in v]


def _check_tables(path: str, f: Field, v, n: int | None) -> list[dict]:
    """A list of typed tables (kind "tables"): each entry's ``type`` one of ``f.items``, its
    other keys validated like a section; an optional key left at None is omitted."""
    types = dict(f.items)
    known = ", ".join(types) or "none"
    if not isinstance(v, list) or not all(isinstance(e, dict) for e in v):
        raise ScenarioError(path, v, f"must be a list of tables, each with a type ({known})")
    if f.max_length is not None and len(v) > f.max_length:
        raise ScenarioError(path, v, f"at most {f.max_length} entries, got {len(v)}")
    out = []
    for i, e in enumerate(v):
        where = f"{path}[{i}]"
        t = e.get("type")
        if not isinstance(t, str) or t not in types:
            raise ScenarioError(f"{where}.type", t, f"one of {known}")
        fields = (Field("type", "str", t, "the entry's type", choices=tuple(types)),
                  *types[t])
        entry = validate_section(where, e, fields, n)
        out.append({k: x for k, x in entry.items() if x is not None})
    return out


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
        out[f.name] = check_value(_join(path, f.name), f, v, n)
    return out


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def require(cond: bool, path: str, value, allowed: str) -> None:
    """Raise a ScenarioError unless ``cond``."""
    if not cond:
        raise ScenarioError(path, value, allowed)


Builder = Callable[..., Any]
