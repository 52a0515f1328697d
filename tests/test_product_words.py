"""The product speaks of itself, not of its development: no issue or stop numbers in the
package, its scenarios, the tools, the benchmarks, the README and the guides under docs/
(their history lives in git)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: "issue 12", "Issue 13's", "stop 21" (not "stop 0.03 rad"), "issue #7"
DEVELOPMENT = re.compile(r"\b(issue|stop)s? #?\d+(?![.\d])", re.IGNORECASE)
PLACES = ("src", "tools", "benchmarks", "scenarios", "docs")
SUFFIXES = {".py", ".toml", ".hpp", ".cpp", ".txt", ".md"}
#: single files checked besides the places
FILES = ("README.md",)


def _files():
    for place in PLACES:
        yield from sorted(p for p in (ROOT / place).rglob("*")
                          if p.suffix in SUFFIXES and p.is_file())
    yield from (ROOT / f for f in FILES)


def test_no_issue_or_stop_numbers_in_the_product():
    hits = []
    for path in _files():
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if DEVELOPMENT.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()[:80]}")
    assert not hits, "\n".join(hits[:20])


def test_the_readme_and_the_guides_are_checked():
    checked = {p.relative_to(ROOT).as_posix() for p in _files()}
    assert "README.md" in checked
    assert {f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md")} <= checked


def test_the_pattern_finds_what_it_should_and_only_that():
    assert DEVELOPMENT.search("the figures of issue 12") and DEVELOPMENT.search("Issue 13's")
    assert DEVELOPMENT.search("(stop 21; item 3)") and DEVELOPMENT.search("issue #7")
    assert not DEVELOPMENT.search("a stiff damped stop 0.03 rad past each limit")
