"""A README's generated blocks: the text between a pair of markers, read and replaced (what
the report tools write, ``tools/*_report.py``, and their README tests compare)."""

from __future__ import annotations


def between(text: str, begin: str, end: str) -> str:
    """The block between the markers ``begin`` and ``end`` (stripped)."""
    return text[text.index(begin) + len(begin):text.index(end)].strip()


def replace_between(text: str, begin: str, end: str, block: str) -> str:
    """``text`` with the block between the markers replaced by ``block``; ValueError if the
    markers are missing or out of order."""
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"no {begin} ... {end} markers")
    return text[:i + len(begin)] + "\n" + block + "\n" + text[j:]
