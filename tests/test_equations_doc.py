"""The project's account of its equations, ``docs/equations.md``, and the code that cites it:
the page exists, every module it names exists and names the page back, every section cited
(in the code or on the page itself) is a section of the page, and the sources cite no
document outside the repository."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "equations.md"
CITATION = "docs/equations.md"
#: the places whose files must cite only what the repository holds
PLACES = ("src", "tests", "tools", "benchmarks")
#: files read as text (a script without a suffix included); compiled files are skipped
SUFFIXES = {".py", ".toml", ".hpp", ".cpp", ".h", ".txt", ".md", ".json", ".cfg", ".sh", ""}
#: a module path the page names
MODULE = re.compile(r"\bsrc/[\w/]+\.py\b")
#: a section heading: "## 3. The plant", "### 3.1 Equation of motion"
HEADING = re.compile(r"^#{2,4} (\d+(?:\.\d+)*)\.? ", re.MULTILINE)
#: a cited section, "§8.7", or a range of them, "§6-7"
SECTION = re.compile(r"§(\d+(?:\.\d+)*)(?:-(\d+(?:\.\d+)*))?")
#: names of documents outside the repository, built so that this file does not hold them
OUTSIDE = ("".join(["SPEC", ".md"]), "".join(["..", "/shared"]))


def _text() -> str:
    return DOC.read_text(encoding="utf-8")


def _sections() -> set[str]:
    return set(HEADING.findall(_text()))


def _named_modules() -> list[str]:
    return sorted(set(MODULE.findall(_text())))


def _files(places=PLACES):
    for place in places:
        for path in sorted((ROOT / place).rglob("*")):
            if (path.is_file() and path.suffix in SUFFIXES
                    and "__pycache__" not in path.parts):
                yield path


def _cited(line: str) -> list[str]:
    """The sections a line cites after its first mention of the page (ranges expanded to
    their two ends)."""
    i = line.find(CITATION)
    rest = line[i + len(CITATION):] if i >= 0 else line
    out = []
    for a, b in SECTION.findall(rest):
        out.append(a)
        if b:
            out.append(b)
    return out


def test_the_page_exists_and_is_numbered():
    assert DOC.is_file(), f"{DOC.relative_to(ROOT)} is missing"
    secs = _sections()
    assert {str(i) for i in range(1, 18)} <= secs, sorted(secs)


def test_every_module_the_page_names_exists():
    named = _named_modules()
    assert len(named) >= 40, named
    missing = [m for m in named if not (ROOT / m).is_file()]
    assert not missing, missing


def test_every_module_the_page_names_cites_it():
    silent = [m for m in _named_modules()
              if CITATION not in (ROOT / m).read_text(encoding="utf-8")]
    assert not silent, f"modules named in {CITATION} that do not cite it: {silent}"


def test_every_cited_section_exists():
    secs = _sections()
    bad = []
    for path in _files():
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if CITATION in line:
                bad += [f"{path.relative_to(ROOT)}:{i}: §{s}" for s in _cited(line)
                        if s not in secs]
    for i, line in enumerate(_text().splitlines(), 1):  # the page's own cross-references
        bad += [f"{CITATION}:{i}: §{s}" for s in _cited(line) if s not in secs]
    assert not bad, "\n".join(bad[:20])


def test_no_citation_of_a_document_outside_the_repository():
    hits = []
    for path in _files():
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if any(name in line for name in OUTSIDE):
                hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()[:80]}")
    assert not hits, "\n".join(hits[:20])
