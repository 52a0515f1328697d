"""The README and the guides under docs/: a README a newcomer reads in minutes, every guide
reachable from it, every relative link pointing at a file that exists, and the short
commands they show running as written.

Which commands run (``test_the_short_commands_run_as_written``): every line of a code block
(fenced, or indented by four spaces) in README.md and docs/*.md that starts with
``opspace `` is a command the documentation tells a user to type. It is split as a shell
would split it (``shlex``; a trailing ``# comment`` dropped) and run through the installed
console script (``python -m opspace`` where there is none) in a temporary folder, so that
what it writes (``runs/``) lands there, and must exit 0, when it is cheap by this rule:

* ``opspace --help``, ``opspace COMMAND --help``, ``opspace list`` and ``opspace show ...``;
* a run (``opspace run ...`` or ``opspace NAME ...``) given ``--duration S`` with
  ``S <= 1`` (seconds of simulated time).

Every other command is skipped, with the reason: a synopsis (a placeholder such as
``NAME|FILE``, ``[--set ...]`` or an upper-case ``DIR``), a command of another verb
(``sweep``, ``tune``, ``identify``, ``rt``, ``serve``, ...: minutes, a robot or a cluster), a run
without a short ``--duration``, a command continued over lines with ``\\``.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
#: at most this many lines
README_MAX_LINES = 300
#: the verbs run whatever their arguments, and the longest run the test makes [s]
CHEAP_VERBS = {"list", "show"}
SHORT_RUN_S = 1.0


def _subcommands() -> set[str]:
    """The command line's subcommands (a first word that is none of them names a scenario
    for ``run``)."""
    import argparse

    from opspace.cli.commands import _parser

    sub = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    return set(sub.choices)


SUBCOMMANDS = _subcommands()


def _pages() -> list[Path]:
    return [README, *sorted(DOCS.glob("*.md"))]


# -- the README ------------------------------------------------------------------------------
def test_the_readme_is_short():
    n = len(README.read_text().splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES})"


def _links(text: str) -> list[str]:
    """The targets of the markdown links and images of ``text`` (inline ``[x](target)``)."""
    return re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", text)


def _relative(target: str) -> bool:
    return not re.match(r"^[a-z][a-z0-9+.-]*:", target) and not target.startswith("#")


def test_every_guide_is_linked_from_the_readme():
    linked = {(README.parent / t.split("#")[0]).resolve()
              for t in _links(README.read_text()) if _relative(t)}
    guides = sorted(DOCS.glob("*.md"))
    assert guides, "no guides under docs/"
    missing = [g.name for g in guides if g.resolve() not in linked]
    assert not missing, f"guides the README does not link: {missing}"


def test_every_relative_link_points_to_a_file():
    broken = []
    for page in _pages():
        for target in _links(page.read_text()):
            if not _relative(target):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            if path.exists():
                continue
            broken.append(f"{page.relative_to(ROOT)}: {target}")
    assert not broken, "\n".join(broken)


def test_the_two_commands_are_the_ones_ci_and_users_run():
    text = README.read_text()
    assert ('    python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && '
            '.venv/bin/opspace run\n') in text
    assert "    bash tools/run_tests\n" in text
    assert "bash tools/run_tests" in (ROOT / ".ci" / "run").read_text()


def test_each_generated_block_is_in_its_guide_only():
    """The blocks the report tools write (tools/doc_blocks.py) stand once, in the guide named
    for them; no other page copies one by hand."""
    from conftest import tool_module

    blocks = tool_module("doc_blocks")
    for name, guide in blocks.BLOCKS.items():
        begin, end = blocks.markers(name)
        for page in _pages():
            text = page.read_text()
            n = text.count(begin), text.count(end)
            want = (1, 1) if page.resolve() == (ROOT / guide).resolve() else (0, 0)
            assert n == want, (name, page.name, n)
        assert blocks.read_block(name).strip(), name


def test_the_link_pattern_finds_links_and_images():
    text = "see [a](docs/a.md#x), ![f](figures/f.png) and [w](https://x.org/y) or [h](#top)"
    assert _links(text) == ["docs/a.md#x", "figures/f.png", "https://x.org/y", "#top"]
    assert [t for t in _links(text) if _relative(t)] == ["docs/a.md#x", "figures/f.png"]


# -- the commands ----------------------------------------------------------------------------
def _code_lines(text: str) -> list[str]:
    """The lines of the code blocks of a markdown text (fenced, except Python and TOML, or
    indented by four spaces after a blank line), continuations joined."""
    out, fence, indented, prev_blank = [], None, False, True
    for line in text.splitlines():
        m = re.match(r"^\s*```(\w*)", line)
        if m:
            fence = None if fence is not None else m.group(1)
            continue
        if fence is not None:
            if fence not in ("python", "toml"):
                out.append(line.strip())
            continue
        if line.startswith("    ") and (indented or prev_blank):
            indented = True
            out.append(line.strip())
        else:
            indented = False
        prev_blank = not line.strip()
    joined: list[str] = []
    for line in out:
        if joined and joined[-1].endswith("\\"):
            joined[-1] = joined[-1] + "\n" + line
        else:
            joined.append(line)
    return joined


def commands() -> list[tuple[str, str]]:
    """(where, command) for every ``opspace ...`` line of the README's and guides' code."""
    found = []
    for page in _pages():
        for line in _code_lines(page.read_text()):
            if line.startswith("opspace ") or line == "opspace":
                found.append((page.relative_to(ROOT).as_posix(), line))
    return found


_PLACEHOLDER = re.compile(r"\||^\[|^[A-Z][A-Z_=.,]*$")


def why_skipped(command: str) -> str | None:
    """None if ``command`` is cheap by the module's rule, else the reason it is not run."""
    if "\\\n" in command:
        return "continued over lines"
    try:
        args = shlex.split(command, comments=True)[1:]
    except ValueError as exc:
        return f"not a shell command ({exc})"
    if any(_PLACEHOLDER.search(a) for a in args):
        return "a synopsis (placeholders)"
    if "--help" in args or "-h" in args:
        return None
    verb = args[0] if args and args[0] in SUBCOMMANDS else "run"
    if verb in CHEAP_VERBS:
        return None
    if verb != "run":
        return f"`opspace {verb}` is not cheap"
    if "--duration" in args:
        i = args.index("--duration")
        try:
            if float(args[i + 1]) <= SHORT_RUN_S:
                return None
        except (IndexError, ValueError):
            return "a --duration without a number"
    return f"a run without --duration <= {SHORT_RUN_S:g}"


def _opspace() -> list[str]:
    script = Path(sys.executable).parent / "opspace"
    if script.exists():
        return [str(script)]
    found = shutil.which("opspace")
    return [found] if found else [sys.executable, "-m", "opspace"]


def test_the_rule_runs_cheap_commands_only():
    assert why_skipped("opspace --help") is None and why_skipped("opspace list") is None
    assert why_skipped("opspace list   # the catalogue") is None
    assert why_skipped("opspace show fig2_9_smc_sta") is None
    assert why_skipped("opspace run x --duration 0.5 --set a='\"b\"'") is None
    assert why_skipped("opspace sweep --help") is None
    assert why_skipped("opspace run x --set 'controller.W=[1.0,2.0]' --duration 1") is None
    assert why_skipped("opspace fig2_9_smc_sta --duration 0.2") is None  # `run` is meant
    assert why_skipped("opspace run showcase --replay")  # 3 s of simulation: skipped
    assert why_skipped("opspace run x --duration 2")
    assert why_skipped("opspace sweep x --draws 8 --duration 0.5")
    assert why_skipped("opspace rt x --franka 172.16.0.2")
    assert why_skipped("opspace [run] [NAME|FILE|default] [--duration S]")
    assert why_skipped("opspace show NAME|FILE|default [--set KEY=VALUE]")
    assert why_skipped("opspace tune x --trials 80 \\\n    --set a=1")


def test_the_documentation_shows_commands_and_some_run():
    found = commands()
    run = [c for _, c in found if why_skipped(c) is None]
    assert any(c.split()[:2] == ["opspace", "list"] for c in run), run
    assert any(" --duration " in c for c in run), run
    assert len(found) > len(run)  # the rule skips the long ones


_CMDS = commands()


@pytest.mark.parametrize(("where", "command"), _CMDS,
                         ids=[f"{w}: {c}"[:90] for w, c in _CMDS])
def test_the_short_commands_run_as_written(where, command, tmp_path):
    reason = why_skipped(command)
    if reason:
        pytest.skip(reason)
    args = shlex.split(command, comments=True)[1:]
    out = subprocess.run(_opspace() + args, cwd=tmp_path, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, (f"{where}: `{command}` exited {out.returncode}:\n"
                                 f"{out.stdout[-1500:]}\n{out.stderr[-1500:]}")
