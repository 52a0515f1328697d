"""The stiffness a force step reveals with the momentum observer's wrench vs the exact sensor
vs no wrench, on the reference controller (yumi_f2_smpc_fl), its effects added one at a time:
a markdown table, ``benchmarks/results/observer.json`` and ``docs/figures/
observer_stiffness.png``.

    .venv/bin/python tools/observer_report.py                  # 5 conditions x 3, 6.5 s runs
    .venv/bin/python tools/observer_report.py --conditions exact model_error --wrenches observer
    .venv/bin/python tools/observer_report.py --from-json benchmarks/results/observer.json

Every number comes from :func:`opspace.studies.observer_study.observer_study` (the runs
``tests/test_observer_study.py`` asserts on) and :func:`opspace.studies.observer_study.
phantom_stiffness` (the closed form).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from opspace.studies.observer_study import (
    CONDITIONS,
    DURATION,
    STEP,
    STUDY_Q0,
    WRENCHES,
    StepRun,
    as_json,
    observer_study,
    overrides,
    phantom_stiffness,
)

ROOT = Path(__file__).resolve().parents[1]
COLORS = {"observer": "tab:orange", "observer_f1": "tab:red", "exact": "tab:blue",
          "none": "tab:gray"}


def closed_form() -> dict:
    """``K_ph`` [N/m] (3, 3) of the default's model error at the study pose."""
    from opspace.sim.scenario import REFERENCE_SCENARIO, load_scenario

    b = load_scenario(REFERENCE_SCENARIO, overrides("model_error", "observer")).build()
    K_ph = phantom_stiffness(b.truth, b.belief, np.asarray(STUDY_Q0))
    return {"K_ph": K_ph.tolist(), "diag": np.diag(K_ph).tolist(),
            "eig_K_plus_K_ph": np.linalg.eigvalsh(8.0 * np.eye(3)
                                                  + 0.5 * (K_ph + K_ph.T)).tolist()}


def compact(obj, digits: int = 4, every: int = 4):
    """``obj`` with floats to ``digits`` significant digits and the runs' time series
    (``t``, ``dx``, ``dx_ideal``, 20 ms apart) every ``every``-th sample: ~0.2 MB."""
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}") if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: compact(v[::every], digits, 1) if k in ("t", "dx", "dx_ideal")
                else compact(v, digits, every) for k, v in obj.items()}
    if isinstance(obj, list):
        return [compact(v, digits, every) for v in obj]
    return obj


def table(rows: list[StepRun]) -> str:
    out = ["| condition | wrench | verdict | revealed / asked stiffness x, y, z | "
           "revealed K [N/m] x, y, z |", "|---|---|---|---|---|"]
    for r in rows:
        ratio = ", ".join(f"{v:.3g}" for v in r.k_ratio)
        k = ", ".join(f"{v:.3g}" for v in r.k_revealed)
        out.append(f"| {r.condition} | {r.wrench} | {r.verdict} | {ratio} | {k} |")
    return "\n".join(out)


def plot(rows: list[StepRun], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = list(dict.fromkeys(r.condition for r in rows))
    fig = plt.figure(figsize=(3.0 * len(conds), 7.0))
    gs = fig.add_gridspec(2, len(conds), height_ratios=[1.0, 1.0])
    h_over_k = np.asarray(STEP) / 8.0
    for j, c in enumerate(conds):
        ax = fig.add_subplot(gs[0, j])
        ideal_drawn = False
        for r in (r for r in rows if r.condition == c):
            t, dz = np.asarray(r.t), np.asarray(r.dx)[:, 2]
            lab = r.wrench if r.verdict == "ok" else f"{r.wrench} ({r.verdict})"
            ax.plot(t, dz * 100, color=COLORS[r.wrench], label=lab)
            if not ideal_drawn:
                ax.plot(t, np.asarray(r.dx_ideal)[:, 2] * 100, "k--", lw=1, label="ideal")
                ideal_drawn = True
        ax.set_ylim(-1.0, 2.5 * h_over_k[2] * 100)
        ax.set_xlim(-0.5, max(np.asarray(r.t)[-1] for r in rows))
        ax.set_title(c)
        ax.set_xlabel("t from the step [s]")
        if j == 0:
            ax.set_ylabel("z displacement [cm]")
        ax.legend(fontsize=7)
    ax = fig.add_subplot(gs[1, :])
    shown = [r for r in rows if r.wrench != "none"]
    width = 0.8 / max(len(shown) // max(len(conds), 1), 1) / 3
    for r in shown:
        ci = conds.index(r.condition)
        wi = [s for s in shown if s.condition == r.condition].index(r)
        for a in range(3):
            x = ci + (wi * 3 + a - 2.5) * width
            v = r.k_ratio[a]
            lost = r.verdict != "ok"
            ax.bar(x, np.clip(v, -1.0, 3.0) if np.isfinite(v) else 0.0, width,
                   color=COLORS[r.wrench], alpha=0.45 + 0.25 * a,
                   hatch="//" if lost else None, edgecolor="k" if lost else None,
                   label=f"{r.wrench} {'xyz'[a]}" if ci == 0 else None)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axhspan(0.95, 1.05, color="g", alpha=0.15, label="within 5 %")
    ax.set_xticks(range(len(conds)), conds)
    ax.set_ylim(-1.0, 3.0)
    ax.set_ylabel("revealed / asked stiffness (clipped to [-1, 3])")
    ax.set_title("stiffness a 0.4, -0.2, 0.3 N step reveals (hatched: run lost); "
                 "no wrench: the SMC rejects the force (>100, not drawn)", fontsize=9)
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=CONDITIONS)
    ap.add_argument("--wrenches", nargs="+", default=list(WRENCHES), choices=WRENCHES)
    ap.add_argument("--duration", type=float, default=DURATION)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks/results/observer.json")
    ap.add_argument("--plot", type=Path, default=ROOT / "docs/figures/observer_stiffness.png")
    ap.add_argument("--from-json", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.from_json:
        data = json.loads(a.from_json.read_text())
        rows = [StepRun(**{k: v for k, v in d.items() if k != "command"})
                for d in data["runs"]]
    else:
        rows = observer_study(a.conditions, a.wrenches, a.duration, workers=a.workers)
        data = {"step_N": list(STEP), "q0": list(STUDY_Q0), "duration_s": a.duration,
                "closed_form": closed_form(), "runs": as_json(rows)}
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(compact(data)) + "\n")
    print(table(rows))
    cf = data["closed_form"]
    print("\nphantom stiffness K_ph diag [N/m] (N_hat = 0.9 N, study pose):",
          ", ".join(f"{v:.3g}" for v in cf["diag"]),
          "; eig(K + K_ph):", ", ".join(f"{v:.3g}" for v in cf["eig_K_plus_K_ph"]))
    plot(rows, a.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
