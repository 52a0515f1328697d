"""The showcase on held-out draws: its gains and the robust study's best, on 100 plants the
tuning never saw (seeds from 1000000), with the target kept or drawn in a box.

    .venv/bin/python tools/robust_report.py

Runs :func:`opspace.studies.sweep.run_study` per (gains, box) into ``runs/robust/`` (resumed
there) and writes ``benchmarks/results/robust_validation.json``: per case the ``ok`` share
and p50/p95/max of the tracking [m], the held angles [rad] and the wrist's (joints 5-7)
torque power share above 10 Hz, each draw's raw parts as ``opspace tune`` computes them
(:func:`opspace.studies.tune.study_parts`). The robust study's gains are the best of
``benchmarks/results/showcase_search/tune_robust.json`` (``opspace tune showcase --trials
60 --draws 8 --nominal --statistic p90 --target-box 0.05 --chattering-joints 5,6,7 --space
benchmarks/results/showcase_search/space_robust.toml --workers 2``); the study with the
filtered channel's outer-loop gain tuned too, ``tune_robust_k2.json`` (``opspace tune showcase
--trials 120 --draws 16 --nominal --statistic p90 --seed 20 --chattering-joints 5,6,7 --space
benchmarks/results/showcase_search/space_robust_k2.toml --workers 2``). About 3 minutes on the
2-core machine.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from opspace.studies import sweep  # noqa: E402
from opspace.studies.tune import VALIDATION_SEED_OFFSET, study_parts  # noqa: E402

DRAWS = 100
WRIST = (5, 6, 7)
SEARCH = ROOT / "benchmarks" / "results" / "showcase_search"
#: the studies whose best gains are validated, by case name
TUNED = {"robust": SEARCH / "tune_robust.json", "robust_k2": SEARCH / "tune_robust_k2.json"}
OUT = ROOT / "benchmarks" / "results" / "robust_validation.json"
#: (case name, target box [m]): the showcase's own gains, or a study's of TUNED
CASES = (("showcase", 0.0), ("showcase", 0.05), ("robust", 0.0), ("robust", 0.02),
         ("robust", 0.05), ("robust_k2", 0.0), ("robust_k2", 0.02))
#: the gains' names in the table
GAINS = {"showcase": "the showcase's", "robust": "the robust study's best",
         "robust_k2": "the robust study with `k2`, its best"}
#: the held-out targets: the ok share, and the p95 of tracking, held angles, wrist share
TARGETS = {"ok_share": 0.98, "tracking": 0.006, "constraint": 0.03, "chattering": 0.15}


def case(gains: list[str], box: float, folder: Path) -> dict:
    st = sweep.make_study("showcase", VALIDATION_SEED_OFFSET, DRAWS, gains, target_box=box)
    r = study_parts(st, folder, WRIST, workers=2, progress=False, log=lambda *a, **k: None)
    rows = r["parts"]
    met = {"ok_share": r["ok_share"] >= TARGETS["ok_share"],
           **{k: rows[k]["p95"] <= TARGETS[k] for k in rows}}
    return {"gains": gains, "target_box": box, "seed": st.seed, "draws": DRAWS,
            "ok_share": r["ok_share"], "verdicts": r["verdicts"], "parts": rows,
            "targets_met": met, "draw0": r["draw0"]}


def table(stored: dict) -> str:
    """docs/showcase.md's table of the stored cases (markdown)."""
    rows = ["| gains | target | `ok` | tracking p50/p95/max [mm] | held angles p50/p95/max "
            "[rad] | wrist share p50/p95/max |", "|---|---|---|---|---|---|"]
    def cells(p, k, scale, fmt):
        return "/".join(fmt.format(p[k][q] * scale) for q in ("p50", "p95", "max"))

    for c in stored["cases"]:
        p = c["parts"]
        gains = GAINS[c["name"]]
        box = "kept" if c["target_box"] == 0 else f"±{c['target_box'] * 1e3:.0f} mm"
        rows.append(f"| {gains} | {box} | {100 * c['ok_share']:.0f} % | "
                    f"{cells(p, 'tracking', 1e3, '{:.2f}')} | "
                    f"{cells(p, 'constraint', 1, '{:.3f}')} | "
                    f"{cells(p, 'chattering', 1, '{:.3f}')} |")
    return "\n".join(rows)


def main() -> int:
    tuned = {k: json.loads(f.read_text())["best_overrides"] for k, f in TUNED.items()}
    out = {"targets": TARGETS,
           "tuned_from": {k: str(f.relative_to(ROOT)) for k, f in TUNED.items()}, "cases": []}
    for name, box in CASES:
        gains = tuned.get(name, [])
        r = case(gains, box, ROOT / "runs" / "robust" / f"{name}_box{box:g}")
        out["cases"].append({"name": name, **r})
        p = r["parts"]
        print(f"{name:9s} box {box:<5g} ok {100 * r['ok_share']:5.1f} %  tracking p50/p95/max "
              f"{p['tracking']['p50'] * 1e3:.2f}/{p['tracking']['p95'] * 1e3:.2f}/"
              f"{p['tracking']['max'] * 1e3:.2f} mm  held {p['constraint']['p50']:.4f}/"
              f"{p['constraint']['p95']:.4f}/{p['constraint']['max']:.4f} rad  wrist "
              f"{p['chattering']['p50']:.3f}/{p['chattering']['p95']:.3f}/"
              f"{p['chattering']['max']:.3f}  met {r['targets_met']}", flush=True)
    OUT.write_text(json.dumps(out, indent=1) + "\n")
    print(table(out))
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
