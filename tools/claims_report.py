"""Print the thesis's claims as measured: the claims table of docs/claims.md, and every check.

    .venv/bin/python tools/claims_report.py               # table + checks
    .venv/bin/python tools/claims_report.py --write-docs  # also replace the table in docs/claims.md

Every number comes from :mod:`opspace.studies.claims`, the same functions ``tests/test_claims.py``
asserts on; ``tests/test_claims.py::test_docs_claims_table_matches_the_report`` fails when
the guide's table and this report disagree beyond rounding.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from opspace.studies.claims import CLAIMS, table

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the tools' shared helpers
import doc_blocks  # noqa: E402

BLOCK = "claims"
BEGIN, END = doc_blocks.markers(BLOCK)


def docs_table(text: str) -> str:
    """The claims table of a guide's text (between the markers)."""
    return doc_blocks.between(text, BEGIN, END)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write-docs", action="store_true",
                    help=f"replace the claims table in {doc_blocks.BLOCKS[BLOCK]} with this "
                         "report's")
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
    if a.write_docs:
        path = doc_blocks.write_block(BLOCK, t)
        print(f"wrote the claims table into {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
