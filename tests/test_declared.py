"""Declared structure (opspace.core.declared): an assignment of a declared attribute
advances the process-wide revision; reads and other attributes do not."""

from __future__ import annotations

import copy
import pickle

import pytest

from opspace.core import declared
from opspace.core.declared import Structure


class Part:
    gain = Structure()
    enabled = Structure(True)

    def __init__(self):
        self.gain = 2.0
        self.state = 0.0


def test_assigning_a_declared_attribute_advances_the_revision():
    p = Part()
    r = declared.revision()
    assert p.gain == 2.0 and p.enabled is True and declared.revision() == r
    p.state = 1.0  # not declared
    assert declared.revision() == r
    p.gain = 3.0
    assert p.gain == 3.0 and declared.revision() == r + 1
    p.enabled = False
    assert p.enabled is False and Part.enabled is True and declared.revision() == r + 2
    declared.changed()
    assert declared.revision() == r + 3


def test_an_unassigned_attribute_without_default_is_missing():
    p = Part.__new__(Part)
    with pytest.raises(AttributeError, match="gain"):
        _ = p.gain
    assert getattr(p, "gain", None) is None


def test_copies_keep_the_declared_values():
    p = Part()
    p.gain = 5.0
    for q in (copy.deepcopy(p), pickle.loads(pickle.dumps(p))):
        assert q.gain == 5.0 and q.enabled is True
