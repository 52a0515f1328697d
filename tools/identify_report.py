"""The identification numbers of docs/impedance-identification.md:
``opspace.studies.impedance_study.identify`` on the reference scenario and on
impedance_wrench, with the wrench measured and not (the controller then rejects the force
as a disturbance).

    .venv/bin/python tools/identify_report.py [--only LABEL ...]

writes benchmarks/results/identify.json and docs/figures/identify_LABEL.png (several
minutes: the reference scenario's slow pole, 0.88 1/s, makes each pulse 4.6 s long).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from opspace.cli.identify import table
from opspace.sim.identify import plot
from opspace.studies.impedance_study import identify

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "identify.json"
FIGURES = ROOT / "docs" / "figures"

#: label -> (scenario, overrides): what the guide reports
RUNS = {
    "default": ("yumi_f2_smpc_fl", []),
    "default_no_wrench": ("yumi_f2_smpc_fl", ["plant.measurement.wrench='none'"]),
    # which of the default's effects makes it soft: its friction (5 % model error, wrist
    # stick-slip) taken away
    "default_no_friction": ("yumi_f2_smpc_fl", ["plant.friction=false",
                                                "model.friction='none'",
                                                "controller.friction_compensation=false"]),
    "impedance_wrench": ("impedance_wrench", []),
    "impedance_wrench_no_wrench": ("impedance_wrench", ["plant.measurement.wrench='none'"]),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=sorted(RUNS), default=None)
    a = ap.parse_args()
    data = json.loads(RESULTS.read_text()) if RESULTS.exists() else {"runs": {}}
    FIGURES.mkdir(parents=True, exist_ok=True)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    for label in a.only or RUNS:
        scenario, overrides = RUNS[label]
        w0 = time.perf_counter()
        ident = identify(scenario, overrides)
        wall = time.perf_counter() - w0
        cmd = "opspace identify " + scenario + "".join(f" --set {o}" for o in overrides)
        print(f"== {label}: {cmd} ({wall:.0f} s wall)")
        print(table(ident))
        png = FIGURES / f"identify_{label}.png"
        plot(ident, png)
        data["runs"][label] = {"command": cmd, **ident.to_dict()}
        RESULTS.write_text(json.dumps(data, indent=2) + "\n")
        print(f"wrote {png.relative_to(ROOT)}, {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
