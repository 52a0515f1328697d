"""Comparing a guide's numbers with a report's up to the rounding of the printed digits
(the tests of the generated blocks in docs/: tests/test_claims.py, tests/test_showcase.py)."""

from __future__ import annotations

import re

_NUM = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def _ulp(token: str) -> float:
    """One unit in the last printed digit of ``token`` (e.g. "0.031" -> 0.001, "2.8e4" -> 1e3)."""
    mant, _, exp = token.lower().partition("e")
    dec = len(mant.split(".")[1]) if "." in mant else 0
    if dec == 0 and not exp:  # an integer: 1547 to 4 digits (ulp 1), 1500 to 2 (ulp 100)
        digits = mant.lstrip("+-")
        return 10.0 ** (len(digits) - len(digits.rstrip("0")))
    return 10.0 ** (-dec + (int(exp) if exp else 0))


def agree(shown: str, report: str) -> list[str]:
    """Differences between two renderings beyond rounding: the text around the numbers must be
    equal, and each pair of numbers within one unit of the last printed digit."""
    a, b = _NUM.split(shown), _NUM.split(report)
    if a != b:
        return [f"text differs: {x!r} vs {y!r}" for x, y in zip(a, b, strict=False) if x != y][:3] \
            or ["text differs in length"]
    out = []
    for x, y in zip(_NUM.findall(shown), _NUM.findall(report), strict=True):
        if abs(float(x) - float(y)) > max(_ulp(x), _ulp(y)) * (1 + 1e-9):
            out.append(f"{x} vs {y}")
    return out
