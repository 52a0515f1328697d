"""The Franka table of docs/runtime.md: opspace's SMPC (``fr3_impedance``) beside franka_ros's
Cartesian impedance law (``fr3_cartesian_impedance``) on the FR3, against franky-sim through
the Franka driver and simulated (the own plant, and under the thesis's conditions), by
:mod:`opspace.studies.franka_study` (the functions ``tests/test_franka_sim.py`` asserts on).

Writes ``benchmarks/results/franka.json`` and the guide's block between
``<!-- franka-table:begin -->`` and ``<!-- franka-table:end -->``.

    .venv/bin/python tools/franka_report.py [--no-docs]

Starts franky-sim itself (a child process on 127.0.0.2..5, one per run); about 3 minutes on
an idle 2-core machine. Run it on an idle machine: the robot's runs are timed on the wall
clock.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "tools"))

import doc_blocks  # noqa: E402

from opspace.runtime.franky_sim import FrankySim  # noqa: E402
from opspace.studies import franka_study as fs  # noqa: E402

BLOCK = "franka-table"
BEGIN, END = doc_blocks.markers(BLOCK)
OUT = ROOT / "benchmarks" / "results" / "franka.json"
DURATION = 10.0  # s of the robot's runs and their simulated twins
LAWS = {"smpc": "opspace SMPC (`fr3_impedance`)",
        "franka_ros": "franka_ros Cartesian impedance (`fr3_cartesian_impedance`)"}


def measure() -> dict:
    out: dict = {"machine": f"{platform.machine()}, {platform.python_version()}",
                 "date": time.strftime("%Y-%m-%d"), "duration_s": DURATION, "laws": {}}
    for i, (law, sc) in enumerate(fs.SCENARIOS.items()):
        print(f"{law}: franky-sim run ...", flush=True)
        push_ov = fs.OBSERVER if law == "smpc" else ()
        with FrankySim(f"127.0.0.{2 + 2 * i}", max_time=300.0):
            robot = fs.on_robot(f"127.0.0.{2 + 2 * i}", sc, duration=DURATION)
        print(f"{law}: franky-sim push ...", flush=True)
        with FrankySim(f"127.0.0.{3 + 2 * i}", pushes=fs.push_schedule(), max_time=300.0):
            push = fs.on_robot(f"127.0.0.{3 + 2 * i}", sc, push_ov,
                               duration=fs.PUSH_OFF + 0.5, push=True)
        print(f"{law}: simulated ...", flush=True)
        own = fs.on_simulation(sc, (), DURATION)
        thesis = fs.on_simulation(sc, fs.THESIS, DURATION)
        own_push = fs.on_simulation(sc, push_ov, fs.PUSH_OFF + 0.5, push=True)
        thesis_push = fs.on_simulation(sc, (*fs.THESIS, *push_ov), fs.PUSH_OFF + 0.5,
                                       push=True)
        out["laws"][law] = {"scenario": sc, "robot": robot, "robot_push": push, "own": own,
                            "thesis": thesis, "own_push": own_push,
                            "thesis_push": thesis_push}
    return out


def _mm(tr) -> str:
    return "n/a" if not tr else f"{tr['rms_worst'] * 1e3:.2f}"


def _k(v, ended: str = "completed") -> str:
    k = "n/a" if v is None or not np.isfinite(v) else f"{v:.0f}"
    return k if ended == "completed" else f"{k} (the run ended {ended})"


def _steps(ts) -> str:
    return "n/a" if not ts else f"{ts['share']:.2%} ({ts['max']:.2f})"


def table(res: dict) -> str:
    """The guide's block from the measurements."""
    rows = ["| law | where | updates [Hz] median / longest gap [ms] | the law's step / the "
            "runtime around it, median [us] | torque steps > 1 N m "
            "(largest, N m) | limiters acted: runtime / robot / the law's own [periods] | "
            "tracking rms, worst axis [mm] | stiffness revealed [N/m] (asked 200) |",
            "|---|---|---|---|---|---|---|---|"]
    for law, r in res["laws"].items():
        rb, lim = r["robot"], r["robot"]["limits"]
        own = lim["controller_rate"]
        rows.append(
            f"| {LAWS[law]} | franky-sim | {rb['update']['rate_hz_median']:.0f} / "
            f"{rb['update']['longest_gap_s'] * 1e3:.1f} | {rb['step_s']['median'] * 1e6:.0f} / "
            f"{rb['overhead_s']['median'] * 1e6:.0f} | {_steps(rb['torque_steps'])} | "
            f"{lim['runtime_rate'] + lim['runtime_clip']} / {lim['robot_changed']} / "
            f"{'-' if own is None else own} | {_mm(rb['tracking'])} (simulated on MuJoCo: "
            f"{_mm(rb['simulated']['tracking'])}, ratio "
            f"{rb['simulated']['ratio_rms']:.2f})"
            + ("" if rb["ended"] == "completed" else f" (the run ended {rb['ended']})")
            + f" | {_k(r['robot_push']['stiffness'], r['robot_push']['ended'])} |")
        for key, where in (("own", "own plant"), ("thesis", "own plant, thesis's "
                                                          "conditions")):
            s, p = r[key], r[f"{key}_push"]
            rows.append(f"| {LAWS[law]} | {where} | lock-step | - | {_steps(s['torque_steps'])}"
                        f" | - | {_mm(s['tracking'])} | {_k(p['stiffness'])} |")
    robots = [(law, r["robot"]) for law, r in res["laws"].items()]
    runs = "; ".join(
        f"{law}: state interval median {rb['state_interval_s']['median'] * 1e3:.2f} ms, "
        f"{rb['superseded_states']} states superseded of {rb['control_periods']} under "
        f"control, command age {rb['command_age_s'] * 1e3:.0f} ms" for law, rb in robots)
    return "\n".join(rows) + (
        f"\n\nOn franky-sim ({runs}). Measured {res['date']} on {res['machine']} (2 cores), "
        f"{res['duration_s']:g} s per run, by `.venv/bin/python tools/franka_report.py`.")


def docs_block(text: str) -> str:
    """The Franka table of a guide's text as it stands."""
    return doc_blocks.between(text, BEGIN, END)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-docs", action="store_true", help="only the JSON")
    a = ap.parse_args(argv)
    res = measure()
    OUT.write_text(json.dumps(res, indent=2, default=float) + "\n")
    print(f"wrote {OUT}")
    if not a.no_docs:
        print(f"wrote the table into {doc_blocks.write_block(BLOCK, table(res))}")
    print(table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
