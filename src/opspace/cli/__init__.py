"""The command line ``opspace``: :mod:`.commands` (the parser and ``main``), one module per
family of commands (:mod:`.tune`, :mod:`.identify`, :mod:`.dynamics`, :mod:`.runtime`) and
what they share (:mod:`.common`).
"""

from .commands import main

__all__ = ["main"]
