"""The garbage collector paused around a timed loop (a collection inside a control step is
its longest tail)."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def paused(collect: bool = False) -> Iterator[None]:
    """Within the block the objects that existed at its start are frozen out of the
    collector (after a full collection first when ``collect``) and the collector is off;
    afterwards both are as they were. For loops that make no reference cycles (what they
    allocate is freed by reference counting meanwhile)."""
    was = gc.isenabled()
    if collect:
        gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
        gc.unfreeze()
