"""Declared structure: the attributes of a part that a compiled kernel copies when it is
built (a controller's switching function and surfaces, a task's weight, a constraint's
poles, the joint limits, the model's ``n_scale`` ...), as opposed to its state (integrals,
buffers) and the inputs a kernel reads at every step (gains, target).

A class declares such an attribute with :class:`Structure`; assigning it (in the
constructor or at any later time) advances one process-wide :func:`revision`. A kernel built
at revision ``r`` is up to date while ``revision() == r``: one integer compared per step,
instead of comparing every part it copied. Arrays count by assignment: change a declared
array by assigning a new one, not in place.
"""

from __future__ import annotations

import itertools

_counter = itertools.count(1)  # (next() on it is atomic under the GIL: no two changes share
_revision = 0                  # a number, so a revision read before a change differs after)


def revision() -> int:
    """The count of declared changes in this process (any part, any thread)."""
    return _revision


def changed() -> None:
    """Declare a change that is no assignment (e.g. a Pinocchio model edited in place,
    :meth:`opspace.core.model.RobotModel.model_changed`)."""
    global _revision
    _revision = next(_counter)


_MISSING = object()
#: where a declared attribute's value lives in the instance's ``__dict__``: this + its name
SLOT_PREFIX = "_declared_"


class Structure:
    """A declared attribute (a data descriptor): reads return the instance's value (or the
    class's ``default`` where none was assigned), assignments store it and call
    :func:`changed`."""

    def __init__(self, default=_MISSING):
        self.default = default

    def __set_name__(self, owner, name: str) -> None:
        self.name, self.slot = name, SLOT_PREFIX + name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self if self.default is _MISSING else self.default
        try:
            return obj.__dict__[self.slot]
        except KeyError:
            if self.default is _MISSING:
                raise AttributeError(f"{type(obj).__name__!r} object has no attribute "
                                     f"{self.name!r}") from None
            return self.default

    def __set__(self, obj, value) -> None:
        obj.__dict__[self.slot] = value
        changed()
