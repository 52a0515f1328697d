"""The plant's integrator: cost per control period and accuracy, by sub-steps per period.

    .venv/bin/python benchmarks/bench_plant.py [--substeps 1 2 4] [--json FILE]

For yumi_left at Ts = 1 ms, without and with friction:

* cost of one ``Plant.advance`` (median and 99th percentile, us): holding the arm at rest
  against gravity ("hold", what bench_step.py measures) and in free fall from a moving start
  ("moving", zero torque, the joints crossing the friction band);
* accuracy over 0.5 s of free fall (zero torque, no end stop near) from rest and from
  qd0 = 0.5 rad/s: without friction the max joint error against MuJoCo (RK4 at 2e-5 s, the
  URDF loaded by tests/test_plant_mujoco.py; skipped if mujoco is not installed), with
  friction against the plant itself at 128 sub-steps (self-convergence: no independent
  engine has this friction model).
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
from timing import report, stats, time_calls

from opspace.plant import Plant
from opspace.robots import load_robot

Ts, T = 0.001, 0.5
Q0 = np.array([0.4, -1.0, -0.4, -0.9, 1.6, 1.1, -1.8])  # as in tests/test_plant_mujoco.py


def free_fall(model, substeps, qd0, friction):
    p = Plant(model, Ts, substeps, q0=Q0, qd0=np.full(7, qd0), hold_initial=False,
              friction=friction)
    out = np.empty((round(T / Ts), 7))
    for k in range(out.shape[0]):
        p.advance(np.zeros(7))
        out[k] = p.q
    return out


def mujoco_reference(qd0):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    try:
        import test_plant_mujoco as t
    except Exception:  # mujoco (or pytest) missing: no independent reference
        return None
    return t._mujoco_run(t._mujoco_model(2e-5), Q0, np.full(7, qd0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--substeps", type=int, nargs="+", default=[1, Plant.DEFAULT_SUBSTEPS, 4])
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    substeps = sorted(set(a.substeps))
    out = {"python": platform.python_version(), "pinocchio": pin.__version__, "Ts": Ts,
           "default_substeps": Plant.DEFAULT_SUBSTEPS, "cost_us": {}, "accuracy_rad": {}}
    for friction in (False, True):
        model = load_robot("yumi_left", with_friction=friction)
        tag = "friction" if friction else "no_friction"
        refs = {}
        for qd0 in (0.0, 0.5):
            refs[qd0] = (free_fall(model, 128, qd0, True) if friction
                         else mujoco_reference(qd0))
        for s in substeps:
            key = f"{tag}_substeps_{s}"
            hold = Plant(model, Ts, s, q0=Q0, friction=friction)
            tau = model.gravity(Q0)
            mov = Plant(model, Ts, s, q0=Q0, qd0=np.full(7, 0.5), hold_initial=False,
                        friction=friction)
            zero = np.zeros(7)

            def moving(mov=mov, zero=zero):
                if mov.k >= 500:
                    mov.reset()
                mov.advance(zero)

            def holding(hold=hold, tau=tau):
                hold.advance(tau)

            out["cost_us"][key] = {"hold": stats(time_calls(holding, 2000)),
                                   "moving": stats(time_calls(moving, 2000))}
            acc = {}
            for qd0, ref in refs.items():
                if ref is not None:
                    acc[f"qd0={qd0}"] = float(np.abs(free_fall(model, s, qd0, friction)
                                                     - ref).max())
            out["accuracy_rad"][key] = acc
    out["accuracy_reference"] = {"no_friction": "MuJoCo RK4 at 2e-5 s",
                                 "friction": "the plant at 128 sub-steps"}
    report(out, a.json)


if __name__ == "__main__":
    main()
