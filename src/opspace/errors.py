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
        super().__init__(f"{field} = {value!r}: {allowed}")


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
