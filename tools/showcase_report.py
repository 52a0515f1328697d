"""The showcase's Monte-Carlo study and figures: run it, store it, write docs/showcase.md's parts.

    .venv/bin/python tools/showcase_report.py               # 200 draws on 2 workers
    .venv/bin/python tools/showcase_report.py --write-docs  # also the guide's parts
    .venv/bin/python tools/showcase_report.py --docs-only   # the guide's parts from the stored

Runs ``opspace sweep showcase --draws 200 --workers 2`` (:func:`opspace.studies.sweep.run_study`,
what ``tests/test_sweep.py`` asserts on; the study resumes in ``--out`` if interrupted) and
``opspace run showcase`` (the default run's plots), then stores what the guide shows:
``benchmarks/results/showcase/sweep.json`` and ``draws.csv`` (the study) and
``docs/figures/showcase_*.png`` (the run's errors and torques, the study's histograms).
The guide's table between the showcase-mc markers is :func:`mc_table` of the stored
``sweep.json``; ``tests/test_showcase.py`` compares them and checks the stored study against
the showcase's Monte-Carlo targets (:data:`MC_TARGETS`).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the tools' shared helpers
import doc_blocks  # noqa: E402
from doc_blocks import between  # noqa: E402, F401 (its test reads the guide with it)

ROOT = Path(__file__).resolve().parent.parent
STORE = ROOT / "benchmarks" / "results" / "showcase"
FIGURES = ROOT / "docs" / "figures"
#: the guide's blocks: the Monte-Carlo table and the default run's lines
MC_BLOCK, RUN_BLOCK = "showcase-mc", "showcase-run"
BEGIN, END = doc_blocks.markers(MC_BLOCK)
RUN_BEGIN, RUN_END = doc_blocks.markers(RUN_BLOCK)
#: the guide that holds both
DOC = doc_blocks.path(MC_BLOCK)
assert doc_blocks.path(RUN_BLOCK) == DOC

#: the metrics the guide's table shows, in its order
MC_METRICS = ("tracking_max_abs", "tracking_rms", "orientation_max_dev", "wrist_hf_share_max",
              "hf_share_max", "torque_tv_per_s")
#: a metric the sweep's scalars do not have: the target's joints only
WRIST_HF = ("wrist_hf_share_max", "max over the wrist joints 5-7 of the torque power share "
            "above 10 Hz")
#: the showcase's Monte-Carlo targets: >= 95 % of the draws ok, the 95th-percentile tracking
#: error <= 10 mm
MC_TARGETS = {"ok_share": 0.95, "tracking_p95": 0.010}
#: the study's plots shown in the guide (sweep plot name -> figure name)
MC_PLOTS = {"tracking_max_abs": "showcase_mc_tracking.png",
            "orientation_max_dev": "showcase_mc_held.png"}
RUN_PLOTS = {"errors.png": "showcase_errors.png", "torques.png": "showcase_torques.png"}


def wrist_row(draws: list[dict]) -> dict:
    """The summary row of :data:`WRIST_HF` over the stored draws (the sweep's rows' form)."""
    from opspace.studies.claims import WRIST
    from opspace.studies.sweep import metric_row

    return metric_row(WRIST_HF[1], [
        max(float(d["metrics"]["chattering"]["hf_share"][j - 1]) for j in WRIST)
        if d.get("metrics") else None for d in draws])


def mc_table(summary: dict) -> str:
    """The guide's Monte-Carlo part: the percentiles' table and the targets' lines."""
    from opspace.studies.sweep import markdown_table

    summary = {**summary, "metrics": {**summary["metrics"], **summary["extra_metrics"]}}
    p95 = summary["metrics"]["tracking_max_abs"]["p95"]
    ok = summary["ok_share"]
    targets = (f"the showcase's targets: draws `ok` {100 * ok:.1f} % (target >= "
               f"{100 * MC_TARGETS['ok_share']:.0f} %), 95th-percentile tracking error "
               f"{p95 * 1e3:.2f} mm (target <= {MC_TARGETS['tracking_p95'] * 1e3:.0f} mm); "
               f"the worst draw: #{summary['worst']['index']} (seed "
               f"{summary['worst']['seed']}), `{summary['worst']['verdict']}`, tracking "
               f"{summary['worst']['tracking_max_abs'] * 1e3:.2f} mm")
    t = summary["timing"]
    if t.get("ran"):
        targets += (f"\n\non {summary['engine']['workers']} Dask workers: {t['ran']} draws in "
                    f"{t['run_s']:.0f} s, {t['draw_wall_sum_s']:.0f} s of simulation "
                    f"(a {t['draw_wall_sum_s'] / t['run_s']:.2f}x speed-up over one worker), "
                    f"{t['draw_wall_mean_s']:.1f} s per draw, the cluster started in "
                    f"{t['engine_start_s']:.1f} s")
    return markdown_table(summary, MC_METRICS) + "\n\n" + targets


def run_part(claim) -> str:
    """The guide's lines of the default run: claim S's text
    (:func:`opspace.studies.claims.showcase`)."""
    return claim.text + "."


def run_and_store(a) -> dict:
    """Run the default run's plots and the study (resumed in ``a.out``); store them."""
    from opspace.sim.plots import plot_result
    from opspace.sim.simulate import run_scenario
    from opspace.studies.sweep import format_table, make_study, run_study

    run_dir = ROOT / "runs" / "showcase"
    res, _ = run_scenario("showcase", [])
    plot_result(res, run_dir)
    FIGURES.mkdir(parents=True, exist_ok=True)
    for src, dst in RUN_PLOTS.items():
        shutil.copyfile(run_dir / src, FIGURES / dst)
    out = Path(a.out)
    st = make_study("showcase", a.seed, a.draws, [])
    summary = run_study(st, out, workers=a.workers)
    print(format_table(summary))
    STORE.mkdir(parents=True, exist_ok=True)
    draws = [json.loads(f.read_text()) for f in sorted((out / "draws").glob("*.json"))]
    # with the validated scenario the study ran: a test tells a stale study from the gains
    stored = {**{k: v for k, v in summary.items() if k != "plots"},
              "extra_metrics": {WRIST_HF[0]: wrist_row(draws)},
              "scenario_data": json.loads(json.dumps(st.data))}
    (STORE / "sweep.json").write_text(json.dumps(stored, indent=1) + "\n")
    shutil.copyfile(out / "draws.csv", STORE / "draws.csv")
    for src, dst in MC_PLOTS.items():
        shutil.copyfile(out / "plots" / f"{src}.png", FIGURES / dst)
    return stored


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/showcase_sweep", help="the study's folder")
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--docs-only", action="store_true",
                    help="no study: the guide's parts from the stored sweep.json (its timing "
                         "is the run that computed the draws) and the default run")
    a = ap.parse_args(argv)
    stored = (json.loads((STORE / "sweep.json").read_text()) if a.docs_only
              else run_and_store(a))
    part = mc_table(stored)
    print(part)
    from opspace.studies.claims import showcase

    run_text = run_part(showcase())
    print(run_text)
    if a.write_docs or a.docs_only:
        doc_blocks.write_block(MC_BLOCK, part)
        doc_blocks.write_block(RUN_BLOCK, run_text)
        print(f"wrote the showcase's parts into {DOC}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
