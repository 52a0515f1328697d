"""What the command line's modules share: the parser whose argument errors are one line, and
the checks of option values (seconds, bounded integers)."""

from __future__ import annotations

import argparse
import math

from ..core.errors import UsageError


class OneLineErrorParser(argparse.ArgumentParser):
    """An argument error is one line (a UsageError, exit code 2), not usage + message."""

    def error(self, message: str):
        raise UsageError(f"{message} (see `{self.prog} --help`)")


def positive_seconds(text: str) -> float:
    """An argparse ``type``: ``text`` as a finite number of seconds > 0 [s]."""
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number of seconds > 0")
    return v


def duration_option(text: str) -> float:
    """The value of a ``--duration`` option checked after parsing: seconds > 0 [s], else a
    one-line :class:`UsageError`."""
    try:
        return positive_seconds(text)
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"argument --duration: {exc}") from None


def float_option(text, opt: str, lo: float, hi: float) -> float:
    """The value of option ``opt`` as a finite number in ``[lo, hi]``, else a one-line
    :class:`UsageError`."""
    try:
        v = float(str(text).strip())
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and lo <= v <= hi):
        raise UsageError(f"argument {opt}: {text!r}: must be a number in [{lo:g}, {hi:g}]")
    return v


def integer_option(text, opt: str, lo: int, hi: int) -> int | None:
    """The value of option ``opt`` as an integer in ``[lo, hi]`` (None stays None), else a
    one-line :class:`UsageError`."""
    if text is None:
        return None
    try:
        v = int(str(text).strip())
    except ValueError:
        raise UsageError(f"argument {opt}: {text!r}: must be an integer in [{lo}, {hi}]") \
            from None
    if not lo <= v <= hi:
        raise UsageError(f"argument {opt}: {text!r}: must be an integer in [{lo}, {hi}]")
    return v
