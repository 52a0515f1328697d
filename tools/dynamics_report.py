"""The tables of docs/dynamics-identification.md: `opspace identify-dynamics` on the YuMi's
left arm (noise-free and with encoder noise) and on the Panda, on the own plant, and the
momentum observer's revealed stiffness on the prior's model and on the identified one, by
:func:`opspace.studies.dynamics_study.identify_dynamics` and
:func:`opspace.studies.observer_study.step_run` (the functions tests/test_dynamics_identification.py
asserts on).

Writes ``benchmarks/results/dynamics_id.json`` and the guide's block between
``<!-- dynamics-id:begin -->`` and ``<!-- dynamics-id:end -->``.

    .venv/bin/python tools/dynamics_report.py [--no-docs | --docs-only]

About 2 minutes on a 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "tools"))

import doc_blocks  # noqa: E402

from opspace.studies.dynamics_study import LEVEL, identify_dynamics  # noqa: E402
from opspace.studies.observer_study import step_run  # noqa: E402

BLOCK = "dynamics-id"
BEGIN, END = doc_blocks.markers(BLOCK)
OUT = ROOT / "benchmarks" / "results" / "dynamics_id.json"
#: the runs: name -> (robot, --set overrides)
RUNS = {"yumi_left": ("yumi_left", ()),
        "yumi_left_encoder_noise": ("yumi_left", ("plant.measurement.noise_q=1e-05",)),
        "panda": ("panda", ())}


def _summary(ident) -> dict:
    d = ident.to_dict()
    return {"robot": ident.robot, "overrides": list(ident.overrides),
            "base_parameters": ident.base.r, "parameters": ident.base.p,
            "samples": ident.samples,
            "condition_designed": ident.design.condition,
            "condition_data": ident.estimate.condition,
            "consistent": ident.projection.consistency.ok,
            "gravity_error": ident.gravity_error,
            "gravity_in_interval": ident.gravity_in_interval,
            "residual_std_Nm": ident.estimate.sigma.tolist(),
            "validation_rms_Nm": d["validation_rms_Nm"], "joints": list(ident.joint_names)}


def measure() -> dict:
    out: dict = {"machine": f"{platform.machine()}, {platform.python_version()}",
                 "date": time.strftime("%Y-%m-%d"), "level": LEVEL, "runs": {}}
    model_file = None
    tmp = Path(tempfile.mkdtemp(prefix="opspace-dynamics-"))
    for name, (robot, ov) in RUNS.items():
        print(f"{name} ...", flush=True)
        ident = identify_dynamics(robot, list(ov))
        out["runs"][name] = _summary(ident)
        if name == "yumi_left":
            model_file = ident.model_file().write(tmp / "model.toml")
    print("observer study ...", flush=True)
    obs = {}
    for key, extra in (("prior", ()),
                       ("identified", (f"model.file='{model_file}'", "model.n_scale=1.0"))):
        r = step_run("model_error", "observer", extra=extra)
        obs[key] = {"verdict": r.verdict, "k_ratio": list(r.k_ratio),
                    "k_revealed": list(r.k_revealed), "k_asked": list(r.k_asked)}
    out["observer"] = obs
    return out


def _noisy(run: dict) -> bool:
    """Whether the run's sensor had noise: only then is an interval a statement about the
    estimate (noise-free, it is the width of the processing's deterministic residual)."""
    return any(o.startswith("plant.measurement.noise_") for o in run["overrides"])


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.3g} %"


def table(res: dict) -> str:
    """The guide's block from the measurements."""
    rows = ["| run | base parameters | condition number (designed / data) | physically "
            "consistent | gravity torque error (RMS relative) | with sensor noise: the truth's "
            f"gravity within the {100 * res['level']:.0f} % interval |",
            "|---|---|---|---|---|---|"]
    for r in res["runs"].values():
        cmd = f"`opspace identify-dynamics {r['robot']}" + "".join(
            f" --set {o}" for o in r["overrides"]) + "`"
        rows.append(f"| {cmd} | {r['base_parameters']} of {r['parameters']} | "
                    f"{r['condition_designed']:.3g} / {r['condition_data']:.3g} | "
                    f"{'yes' if r['consistent'] else 'no'} | {_pct(r['gravity_error'])} | "
                    + (f"{_pct(r['gravity_in_interval'])} of the (sample, joint) pairs |"
                       if _noisy(r) else "- (no sensor noise) |"))
    y = res["runs"]["yumi_left"]
    rows += ["", "Torque prediction error on the validation motion (never fitted), RMS per "
             "joint [N m], `opspace identify-dynamics yumi_left`:", "",
             "| joint | identified | prior (N_hat = 0.9 N, friction 5 % off) | truth |",
             "|---|---|---|---|"]
    v = y["validation_rms_Nm"]
    for j, name in enumerate(y["joints"]):
        rows.append(f"| {name} | {v['identified'][j]:.3g} | {v['prior'][j]:.3g} | "
                    f"{v['truth'][j]:.3g} |")
    o = res["observer"]
    rows += ["", "The stiffness the momentum observer's wrench reveals (the observer study's "
             "force step, K = 8 N/m asked on x, y, z; revealed over the ideal impedance's, 1 = "
             "as asked):", "",
             "| controller's model | x | y | z | verdict |", "|---|---|---|---|---|"]
    for key, label in (("prior", "the prior, N_hat = 0.9 N"),
                       ("identified", "identified (`model.file`, `model.n_scale = 1`)")):
        k = o[key]["k_ratio"]
        rows.append(f"| {label} | {k[0]:.3f} | {k[1]:.3f} | {k[2]:.3f} | "
                    f"{o[key]['verdict']} |")
    return "\n".join(rows) + (
        f"\n\nMeasured {res['date']} on {res['machine']} (2 cores) by "
        "`.venv/bin/python tools/dynamics_report.py`.")


def docs_block(text: str) -> str:
    return doc_blocks.between(text, BEGIN, END)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--no-docs", action="store_true", help="measure, do not write the guide")
    g.add_argument("--docs-only", action="store_true",
                   help="re-render the guide's block from the stored measurements")
    a = ap.parse_args()
    if a.docs_only:
        res = json.loads(OUT.read_text())
    else:
        res = measure()
        OUT.write_text(json.dumps(res, indent=1) + "\n")
        print(f"wrote {OUT}")
    print(table(res))
    if not a.no_docs:
        print(f"wrote {doc_blocks.write_block(BLOCK, table(res))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
