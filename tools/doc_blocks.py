"""The documentation's generated blocks: the text between a pair of markers in one of the
guides under ``docs/``, read and replaced (what the report tools write, ``tools/*_report.py``,
and their tests compare). :data:`BLOCKS` says which guide holds which block."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: block name -> the guide that holds it (its markers: ``<!-- NAME:begin -->``,
#: ``<!-- NAME:end -->``)
BLOCKS = {
    "claims": "docs/claims.md",
    "showcase-run": "docs/showcase.md",
    "showcase-mc": "docs/showcase.md",
    "perf-table": "docs/performance.md",
    "franka-table": "docs/runtime.md",
    "dynamics-id": "docs/dynamics-identification.md",
}


def markers(name: str) -> tuple[str, str]:
    """The begin and end markers of the block ``name``."""
    return f"<!-- {name}:begin -->", f"<!-- {name}:end -->"


def path(name: str, root: Path = ROOT) -> Path:
    """The guide that holds the block ``name`` (KeyError for an unknown block)."""
    return root / BLOCKS[name]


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


def read_block(name: str, root: Path = ROOT) -> str:
    """The block ``name`` as its guide holds it now."""
    return between(path(name, root).read_text(), *markers(name))


def write_block(name: str, block: str, root: Path = ROOT) -> Path:
    """Replace the block ``name`` in its guide with ``block``; the guide's path."""
    p = path(name, root)
    p.write_text(replace_between(p.read_text(), *markers(name), block))
    return p
