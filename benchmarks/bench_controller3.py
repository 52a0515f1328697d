"""Control step of the 3rd-order op-space SMPC vs the floor of unavoidable library calls.

    .venv/bin/python benchmarks/bench_controller3.py [--scenario NAME] [--duration S] [--json FILE]

In the same run (as ``bench_controller.py`` for chapter 4): the controller's step time over
a closed-loop simulation (median, 99th percentile), and the floor made of the calls it
cannot avoid, timed on the states ``(q, qd, qdd)`` of that run (every 10th step; ``q, qd``
the plant's, ``qdd`` the controller's own ``qdd_pred``):

- dynamics: one ``pin.rnea`` (one dynamics evaluation, as in the chapter-4 floor; the step
  itself calls CRBA for ``B v`` instead, and ``B`` also comes out of the RNEA derivatives
  as ``d tau / d qdd``, so this part is a conservative addition);
- the rate terms ``Bd qdd + Nd`` of the feedback linearisation (5.14): one
  ``pin.computeRNEADerivatives``. The project makes two when ``n_scale != 1`` (the second at
  ``qdd = 0`` for ``Nd``); one is enough, since ``B qdd + rho N`` is the RNEA of the model
  with gravity ``rho g`` at ``(q, sqrt(rho) qd, qdd)``, so the floor counts one;
- the kinematics of the 3rd-order task: ``J``, ``x'' = J qdd + Jd qd`` and the jerk bias
  ``2 Jd qdd + Jdd qd``. The project takes the bias by a central difference of ``x''``
  (:mod:`opspace.control.jerk_kinematics`: three plain kinematics passes, not exact). The
  one exact library path, counted here, is one ``computeForwardKinematicsDerivatives(q, qd,
  qdd)`` (it also computes the placements, velocities, accelerations and joint Jacobians,
  so no separate ``forwardKinematics`` / ``computeJointJacobians``), ``updateFramePlacement``,
  the frame Jacobian and the classical frame acceleration (``LOCAL_WORLD_ALIGNED``; with
  ``qdd`` in the pass this is ``x''`` itself), and ``getFrameAccelerationDerivatives``,
  ``getFrameVelocity``, ``getFrameAcceleration`` in ``LOCAL`` (the ``LOCAL_WORLD_ALIGNED``
  partials are not the total derivatives): the bias is ``d/dt`` of the classical
  acceleration, ``R [w x (a + w x v) + a_dot + alpha x v + w x a]`` (linear) and
  ``R [w x alpha + alpha_dot]`` (angular) with ``a_dot = da/dq qd + da/dv qdd`` (``qddd = 0``).
  The numpy that assembles it (and the Euler-rate terms) is not counted, as the chapter-4
  floor does not count its Euler conversions. ``jerk_bias_check`` is the largest relative
  difference of the position rows of this bias from the project's
  :func:`~opspace.control.jerk_kinematics.task_jerk` on the same states;
- one bare daqp solve of a QP of the same size (the controller's own last QP).

Not in the floor, timed on the same states for reference: ``kinematics_pass``, one plain pass
as in the chapter-4 floor (``forwardKinematics`` with velocity, joint Jacobians, frame
Jacobian, classical acceleration), of which the step makes four per period (one for the
step, three in ``task_jerk``). ``bench_speed.py`` imports :func:`step_vs_floor`.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
from timing import scenario_main, stats

from opspace.control.jerk_kinematics import task_jerk
from opspace.control.qp import get_solver

LWA, LOCAL = pin.LOCAL_WORLD_ALIGNED, pin.LOCAL


def jerk_bias(R, v, a, da_dq, da_dv, qd, qdd) -> np.ndarray:
    """Geometric jerk bias (6,) (world frame, linear; angular) from the LOCAL frame velocity
    ``v``, acceleration ``a`` and their partials (untimed numpy)."""
    adot = da_dq @ qd + da_dv @ qdd
    w, vl, al, aw = v.angular, v.linear, a.linear, a.angular
    lin = np.cross(w, al + np.cross(w, vl)) + adot[:3] + np.cross(aw, vl) + np.cross(w, al)
    return np.concatenate([R @ lin, R @ (np.cross(w, aw) + adot[3:])])


def step_vs_floor(ctrl, res) -> dict:
    """The controller's step times of the run ``res`` (the first 10 steps skipped) and the
    floor (see the module docstring) timed on its states, as stats [us], the ratio of the
    medians and ``jerk_bias_check``."""
    m = ctrl.model
    md, d, f = m.model, m.data, m.frame_id
    qs, qds, qdds = res.q[::10], res.qd[::10], res.signals["qdd_pred"][::10]
    z = np.zeros(m.n)
    t_dyn, t_der, t_kin, t_qp, t_pass = [], [], [], [], []
    check = 0.0
    qp = ctrl.qp
    solver = get_solver("daqp")
    perf = time.perf_counter
    for q, qd, qdd in zip(qs, qds, qdds, strict=True):
        t0 = perf()
        pin.rnea(md, d, q, qd, qdd)
        t1 = perf()
        pin.computeRNEADerivatives(md, d, q, qd, qdd)
        t2 = perf()
        pin.computeForwardKinematicsDerivatives(md, d, q, qd, qdd)
        pin.updateFramePlacement(md, d, f)
        pin.getFrameJacobian(md, d, f, LWA)
        pin.getFrameClassicalAcceleration(md, d, f, LWA)
        _, da_dq, da_dv, _ = pin.getFrameAccelerationDerivatives(md, d, f, LOCAL)
        v = pin.getFrameVelocity(md, d, f, LOCAL)
        acc = pin.getFrameAcceleration(md, d, f, LOCAL)
        t3 = perf()
        solver._solve(qp.H, qp.g, qp.lb, qp.ub, qp.A, qp.lbA, qp.ubA)
        t4 = perf()
        bias = jerk_bias(d.oMf[f].rotation, v, acc, da_dq, da_dv, qd, qdd)[:3]
        ref = task_jerk(m, q, qd, qdd).bias[:3]
        check = max(check, float(np.abs(bias - ref).max() / max(np.abs(ref).max(), 1e-12)))
        t5 = perf()
        pin.forwardKinematics(md, d, q, qd, z)
        pin.computeJointJacobians(md, d)
        pin.updateFramePlacement(md, d, f)
        pin.getFrameJacobian(md, d, f, LWA)
        pin.getFrameClassicalAcceleration(md, d, f, LWA)
        t6 = perf()
        t_dyn.append(t1 - t0)
        t_der.append(t2 - t1)
        t_kin.append(t3 - t2)
        t_qp.append(t4 - t3)
        t_pass.append(t6 - t5)
    us = 1e6
    t_dyn, t_der, t_kin, t_qp = (np.array(t) * us for t in (t_dyn, t_der, t_kin, t_qp))
    floor = t_dyn + t_der + t_kin + t_qp
    step = res.ctrl_time[10:] * us
    out = {
        "controller": ctrl.name, "qp_rows": int(qp.m),
        "controller_step": stats(step),
        "floor_dynamics_rnea": stats(t_dyn),
        "floor_rnea_derivatives": stats(t_der),
        "floor_kinematics_jerk": stats(t_kin),
        "floor_qp_daqp": stats(t_qp),
        "floor_total": stats(floor),
        "not_in_floor_kinematics_pass": stats(np.array(t_pass) * us),
        "jerk_bias_check": check,
    }
    out["ratio_median"] = out["controller_step"]["median_us"] / out["floor_total"]["median_us"]
    return out


def main() -> None:
    scenario_main(__doc__, "fig5_13_smpc3", lambda b, res: step_vs_floor(b.controller, res))


if __name__ == "__main__":
    main()
