"""Tune a scenario's gains, check the best on held-out draws, write benchmarks/results/tune.json.

    .venv/bin/python tools/tune_report.py            # fig4_14_smpc_friction, 20 x 4 x 1.5 s
    .venv/bin/python tools/tune_report.py --trials 10 --draws 2 --duration 1

Every number comes from :func:`opspace.studies.tune.run_tuning` and
:func:`opspace.studies.tune.evaluate` (what ``tests/test_tune.py`` asserts on;
``opspace tune`` runs the same). Besides the study,
the best gains and the scenario's own are run on ``--holdout`` fresh draws (seeds the study
never saw), so the report says whether the tuned gains beat the scenario's beyond the draws
they were tuned on; and one trial's draws run once on the sweep's Dask engine
(``--engine-workers``) to compare its wall time with the serial trials'.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

from opspace.studies.tune import evaluate, format_summary, make_tuning, run_tuning


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fig4_14_smpc_friction")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--draws", type=int, default=4)
    ap.add_argument("--duration", type=float, default=1.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--holdout", type=int, default=8, help="held-out draws (0: none)")
    ap.add_argument("--engine-workers", type=int, default=2,
                    help="workers of the engine timing run (0: skip it)")
    ap.add_argument("--out", default="runs/tune_report", help="the study folder")
    ap.add_argument("--json", default="benchmarks/results/tune.json")
    a = ap.parse_args(argv)

    over = [f"duration={a.duration!r}"]
    command = (f"opspace tune {a.scenario} --trials {a.trials} --draws {a.draws} "
               f"--duration {a.duration:g} --seed {a.seed} --out {a.out}")
    load0 = os.getloadavg()
    tn = make_tuning(a.scenario, a.seed, a.draws, over)
    t0 = time.perf_counter()
    s = run_tuning(tn, a.trials, Path(a.out), progress=True)
    study_s = time.perf_counter() - t0
    print(format_summary(s))
    report = {
        "command": command, "scenario": a.scenario, "trials": a.trials, "draws": a.draws,
        "duration_s": a.duration, "seed": a.seed, "cost_formula": s["cost_formula"],
        "space": s["settings"]["space"], "weights": s["settings"]["weights"],
        "best": s["best"], "baseline": s["baseline"], "scenario_gains": s["scenario_gains"],
        "best_overrides": s["best_overrides"],
        "trial_costs": [t["cost"] for t in s["trials"] if t["state"] == "COMPLETE"],
        "timing": {
            "study_wall_s": study_s, "trials_run": s["timing"]["ran"],  # this invocation
            "trial_wall_sum_s": sum(t["wall_s"] for t in s["trials"]
                                    if t["state"] == "COMPLETE"),  # all stored trials
            "trial_wall_mean_s": s["trial_wall_mean_s"],
            "trial_wall_s": [t["wall_s"] for t in s["trials"] if t["state"] == "COMPLETE"],
            "cpu_count": os.cpu_count(), "loadavg_at_start": load0,
            "loadavg_at_end": os.getloadavg(), "machine": platform.machine(),
            "python": platform.python_version()},
    }
    best = s["best"]["params"]
    if a.holdout:
        seed = a.seed + 1_000_000  # far from the study's seeds a.seed .. a.seed + draws - 1
        hold = make_tuning(a.scenario, seed, a.holdout, over)
        rows = {"seed": seed, "draws": a.holdout, "best": evaluate(hold, best)}
        if tn.baseline is not None:
            rows["scenario_gains"] = evaluate(hold, tn.baseline)
        report["holdout"] = rows
        print(f"held-out draws ({a.holdout}, seeds {seed}..): best cost "
              f"{rows['best']['cost']:.4g}" + (f", the scenario's gains "
                                              f"{rows['scenario_gains']['cost']:.4g}"
                                              if "scenario_gains" in rows else ""))
    if a.engine_workers:
        from opspace.studies.sweep import DrawEngine

        serial = evaluate(tn, best)  # the same trial serially, just before, for the timing
        with DrawEngine(a.engine_workers, None) as eng:
            first = evaluate(tn, best, engine=eng)  # the workers import opspace here
            r = evaluate(tn, best, engine=eng)
            report["engine"] = {"kind": eng.kind, "workers": eng.workers,
                                "start_s": eng.start_s, "first_trial_wall_s": first["wall_s"],
                                "trial_wall_s": r["wall_s"], "cost": r["cost"],
                                "serial_trial_wall_s": serial["wall_s"],
                                "loadavg": os.getloadavg(),
                                "same_cost_as_serial": r["cost"] == s["best"]["cost"]
                                == serial["cost"] == first["cost"]}
        print(f"the best trial again on the {eng.kind} engine ({eng.workers} workers): "
              f"{r['wall_s']:.2f} s (first {first['wall_s']:.2f} s, "
              f"+{eng.start_s:.2f} s start) vs "
              f"{serial['wall_s']:.2f} s serially just before; same cost: "
              f"{report['engine']['same_cost_as_serial']}")
    out = Path(a.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
