"""Control step of the reference scenario's controller (yumi_f2_smpc_fl) vs the floor of
unavoidable library calls.

    .venv/bin/python benchmarks/bench_controller.py [--scenario NAME] [--json FILE]

In the same run: the controller's step time over a closed-loop simulation (median, 99th
percentile), and the floor made of the calls it cannot avoid, timed on the states of that
run: one dynamics evaluation (RNEA), one Jacobian + ``Jd qd`` (forward kinematics with
velocity, joint Jacobians, frame Jacobian, classical frame acceleration) and one bare daqp
solve of a QP of the same size (the controller's own last QP). ``bench_speed.py`` imports
:func:`step_vs_floor`.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
from timing import scenario_main, stats

from opspace.control.qp import get_solver
from opspace.sim.scenario import REFERENCE_SCENARIO


def floor_times(ctrl, res, qp, kinematics: bool = True) -> dict:
    """The floor's calls timed on every 10th state ``(q, qd)`` of the run ``res`` of
    ``ctrl``: one RNEA, (``kinematics``) one Jacobian + ``Jd qd`` pass and (``qp`` not None)
    one bare daqp solve of ``qp`` (the controller's last QP); each part's times [us] by
    name, and their sum as ``"total"``."""
    m = ctrl.model
    md, d, f = m.model, m.data, m.frame_id
    qs, qds = res.q[::10], res.qd[::10]
    z = np.zeros(m.n)
    t_dyn, t_kin, t_qp = [], [], []
    solver = get_solver("daqp")
    perf = time.perf_counter
    for q, qd in zip(qs, qds, strict=True):
        t0 = perf()
        pin.rnea(md, d, q, qd, z)
        t1 = perf()
        if kinematics:
            pin.forwardKinematics(md, d, q, qd, z)
            pin.computeJointJacobians(md, d, q)
            pin.updateFramePlacement(md, d, f)
            pin.getFrameJacobian(md, d, f, pin.LOCAL_WORLD_ALIGNED)
            pin.getFrameClassicalAcceleration(md, d, f, pin.LOCAL_WORLD_ALIGNED)
        t2 = perf()
        if qp is not None:
            solver._solve(qp.H, qp.g, qp.lb, qp.ub, qp.A, qp.lbA, qp.ubA)
        t3 = perf()
        t_dyn.append(t1 - t0)
        t_kin.append(t2 - t1)
        t_qp.append(t3 - t2)
    us = 1e6
    out = {"dynamics": np.array(t_dyn) * us}
    if kinematics:
        out["jacobian_jdqd"] = np.array(t_kin) * us
    if qp is not None:
        out["qp_daqp"] = np.array(t_qp) * us
    out["total"] = sum(out.values())
    return out


def step_vs_floor(ctrl, res, qp, kinematics: bool = True) -> dict:
    """The controller's step times of the run ``res`` (the first 10 steps skipped) and the
    floor (:func:`floor_times`) on its states, as stats [us], and median step / median
    floor."""
    parts = floor_times(ctrl, res, qp, kinematics)
    out = {"controller": ctrl.name}
    if qp is not None:
        out["qp_rows"] = int(qp.m)
    out["controller_step"] = stats(res.ctrl_time[10:] * 1e6)
    out.update({f"floor_{k}": stats(v) for k, v in parts.items()})
    out["ratio_median"] = out["controller_step"]["median_us"] / out["floor_total"]["median_us"]
    return out


def main() -> None:
    scenario_main(__doc__, REFERENCE_SCENARIO,
                  lambda b, res: step_vs_floor(b.controller, res, b.controller.qp))


if __name__ == "__main__":
    main()
