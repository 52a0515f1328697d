"""Print the thesis's claims as measured: the README's claims table, and every check.

    .venv/bin/python tools/claims_report.py                # table + checks
    .venv/bin/python tools/claims_report.py --write-readme # also replace the README's table

Every number comes from :mod:`opspace.claims`, the same functions ``tests/test_claims.py``
asserts on; ``tests/test_claims.py::test_readme_claims_table_matches_the_report`` fails when
the README's table and this report disagree beyond rounding.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from opspace.claims import CLAIMS, table

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the tools' shared helpers
from readme_blocks import between, replace_between  # noqa: E402

README = Path(__file__).resolve().parent.parent / "README.md"
BEGIN, END = "<!-- claims:begin -->", "<!-- claims:end -->"


def readme_table(text: str) -> str:
    """The claims table of a README text (between the markers)."""
    return between(text, BEGIN, END)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write-readme", action="store_true",
                    help="replace the README's claims table with this report's")
    a = ap.parse_args(argv)
    claims = []
    for cid, fn in CLAIMS.items():
        print(f"{cid} ...", file=sys.stderr, flush=True)
        claims.append(fn())
    t = table(claims)
    print(t)
    print()
    for c in claims:
        print(f"{c.id}: {c.status}")
        for ch in c.checks:
            print(f"  {'' if ch.required else '(thesis, not required) '}{ch}")
    if a.write_readme:
        README.write_text(replace_between(README.read_text(), BEGIN, END, t))
        print(f"wrote the claims table into {README}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
