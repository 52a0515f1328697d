"""Cost of the simulation's pieces on this machine.

    .venv/bin/python benchmarks/bench_step.py [--scenario NAME] [--substeps N] [--json FILE]

Measures: one plant step (one control period with its sub-steps), one controller step
(median and 99th percentile over a closed-loop run), and simulated seconds per wall second
of the scenario (default: the default scenario), plus the library floor (one dynamics and
one kinematics evaluation of the 7-DOF arm). ``--substeps`` overrides the scenario's
integrator steps per period (all of it: plant with and without friction).
"""

from __future__ import annotations

import argparse
import platform

import numpy as np
import pinocchio as pin
from timing import report, stats, time_calls

from opspace.sim.scenario import REFERENCE_SCENARIO, load_scenario
from opspace.sim.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=REFERENCE_SCENARIO)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--substeps", type=int, default=None)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    extra = [] if a.substeps is None else [f"substeps={a.substeps}"]
    sc = load_scenario(a.scenario, [f"duration={a.duration}", *extra])
    b = sc.build()
    res = simulate(b.plant, b.controller, a.duration, impedance=b.impedance,
                   fused=False)  # the per-period loop: each step a controller.step() call
    out = {"scenario": a.scenario, "python": platform.python_version(),
           "pinocchio": pin.__version__, "Ts": sc.data["Ts"], "substeps": sc.data["substeps"]}
    out["controller_step"] = stats(res.ctrl_time[10:] * 1e6)
    out["sim_s_per_wall_s"] = a.duration / res.meta["wall_time_s"]

    plant = b.plant
    plant.reset()
    tau = b.truth.gravity(plant.q)
    out["plant_step"] = stats(time_calls(lambda: plant.advance(tau), 2000))
    b2 = load_scenario(a.scenario, ["plant.friction=true", *extra]).build()
    out["plant_step_friction"] = stats(time_calls(lambda: b2.plant.advance(tau), 2000))
    m = b.belief
    q, qd = np.full(m.n, 0.1), np.full(m.n, 0.2)
    out["floor_rnea"] = stats(time_calls(lambda: m.inverse_dynamics(q, qd, qd), 5000))
    out["floor_kinematics"] = stats(time_calls(lambda: m.kinematics(q, qd), 5000))
    report(out, a.json)


if __name__ == "__main__":
    main()
