"""Print the torque-filter bandwidth sweep as a markdown table and save its plot.

    .venv/bin/python tools/bandwidth_report.py                       # 8 cutoffs, 3 s runs
    .venv/bin/python tools/bandwidth_report.py --json runs/bandwidth.json
    .venv/bin/python tools/bandwidth_report.py --cutoffs 5 50 500 --duration 1 \\
        --controllers smpc_ignore smpc_fl

Every number comes from :func:`opspace.studies.bandwidth.bandwidth_sweep` (the function
``tests/test_bandwidth.py`` asserts on); ``--from-json`` re-prints a saved sweep without
running it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from opspace.studies.bandwidth import (
    CONTROLLERS,
    DEFAULT_CUTOFFS,
    DEFAULT_DURATION,
    RMS_LOST,
    Row,
    bandwidth_sweep,
    lowest_holding_cutoff,
    plot,
    table,
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cutoffs", type=float, nargs="+", default=list(DEFAULT_CUTOFFS),
                    metavar="C", help="filter cutoffs c [rad/s] of c / (s + c) "
                    f"(default: {' '.join(f'{c:g}' for c in DEFAULT_CUTOFFS)})")
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS),
                    choices=list(CONTROLLERS), metavar="NAME",
                    help=f"controllers (default: all: {', '.join(CONTROLLERS)})")
    ap.add_argument("--duration", type=float, default=DEFAULT_DURATION,
                    help=f"simulated seconds per run (default {DEFAULT_DURATION:g})")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--plot", default="runs/bandwidth.png",
                    help="where to save the plot (default runs/bandwidth.png; '' for none)")
    ap.add_argument("--json", default=None, help="save the rows as JSON here")
    ap.add_argument("--from-json", default=None,
                    help="print and plot rows saved by --json instead of running")
    ap.add_argument("--quiet", action="store_true", help="no progress display")
    a = ap.parse_args(argv)
    if a.from_json:
        rows = [Row.from_dict(d) for d in json.loads(Path(a.from_json).read_text())["rows"]]
    else:
        try:
            rows = bandwidth_sweep(a.cutoffs, a.controllers, a.duration, workers=a.workers,
                                   progress=not a.quiet)
        except ValueError as exc:
            print(f"bandwidth_report: error: {exc}", file=sys.stderr)
            return 2
    print(table(rows))
    print()
    print(f"lost: verdict not ok, or rms impedance error >= {RMS_LOST:g} m "
          "(see opspace.studies.bandwidth.RMS_LOST)")
    for k, c in lowest_holding_cutoff(rows).items():
        print(f"  {k}: " + ("loses the impedance at every cutoff up to the highest"
                            if c is None else f"holds from {c:g} rad/s on"))
    for r in rows:
        if not r.holds:
            print(f"  lost: {r.controller} c = {r.cutoff:g}: {r.why_lost}")
    if a.json:
        p = Path(a.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps({"rms_lost": RMS_LOST, "rows": [r.to_dict() for r in rows]},
                                indent=1) + "\n")
        print(f"wrote {p}", file=sys.stderr)
    if a.plot:
        print(f"wrote {plot(rows, a.plot)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
