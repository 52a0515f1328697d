"""Exception hierarchy: one root class, each also subclassing the matching built-in."""

from __future__ import annotations


class OpspaceError(Exception):
    """Root of every error raised on purpose by opspace."""


class ScenarioError(OpspaceError, ValueError):
    """A scenario (file or ``--set`` override) is invalid.

    The message is one line naming the field, the value and what is allowed.
    """

    def __init__(self, field: str, value: object, allowed: str):
        self.field, self.value, self.allowed = field, value, allowed
        super().__init__(f"{field} = {_short_repr(value)}: {allowed}")


def _short_repr(value: object, limit: int = 300) -> str:
    """``repr(value)``, cut to ``limit`` characters (and safe for huge integers)."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond sys.get_int_max_str_digits()
        text = f"<an integer of about {int(value.bit_length() * 0.30103)} digits>" \
            if isinstance(value, int) else f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class UnknownNameError(OpspaceError, KeyError):
    """A registry (robot, controller, solver, switching function) has no such name."""

    def __init__(self, kind: str, name: str, known: list[str]):
        self.kind, self.name, self.known = kind, name, known
        super().__init__(f"unknown {kind} {name!r}; known: {', '.join(sorted(known))}")

    def __str__(self) -> str:  # KeyError would add quotes around the message
        return str(self.args[0])


class ModelError(OpspaceError, ValueError):
    """A robot model cannot be built (bad URDF, missing frame, wrong shape)."""


class QPError(OpspaceError, RuntimeError):
    """A QP solver backend failed (infeasible, iteration limit, non-finite result)."""


class UsageError(OpspaceError, ValueError):
    """A command-line argument is invalid (a bad option, a missing or malformed value)."""


class ConfigError(ScenarioError, TypeError):
    """A controller configuration given from Python is invalid: an unknown (misspelt)
    keyword, a value of the wrong type or out of its bounds. One line naming the keyword,
    the value and what is allowed, like a :class:`ScenarioError` (and a ``TypeError``, as
    Python's own error for an unknown keyword argument)."""


class StepContractError(OpspaceError, RuntimeError):
    """The controller step contract is broken: ``step`` before ``reset``, a time stamp that
    does not increase, or a measurement of the wrong shape. One line."""
