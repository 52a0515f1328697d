"""Smooth gain and target changes: the measurements of docs/smooth-changes.md.

Every number of that guide's tables comes from :func:`stiffness_change` and
:func:`target_jump` (what ``tests/test_smooth_changes.py`` asserts on;
``tools/smooth_report.py`` prints them), on the catalogue scenario ``smooth_target_jump``
(yumi_left, opspace_smpc, M = 1, D = 40, K = 200 on x, y, z).
"""

from __future__ import annotations

import copy

import numpy as np

from opspace.core.impedance import ideal_response
from opspace.sim.scenario import Scenario, load_raw
from opspace.sim.simulate import simulate

SCENARIO = "smooth_target_jump"
#: the stiffness-change run: a 0.04 m target offset in y taken at once (0.1 m would saturate
#: the QP: relaxed, fallbacks), the change at T_CHANGE while the arm moves
T_CHANGE, K_NEW, RAMP, OFFSET = 0.1, 600.0, 0.3, 0.04
MODES = ("none", "naive", "instant", "ramp")


def _built(limited: bool, offset_y: float | None = None):
    raw, _ = load_raw(SCENARIO)
    raw = copy.deepcopy(raw)
    ctrl = raw["controller"]
    if not limited:
        ctrl.pop("target_v_max")
        ctrl.pop("target_a_max")
    if offset_y is not None:
        ctrl["x_d"] = [ctrl["x_d"][0], ctrl["x_d"][1] - 0.3 + offset_y, ctrl["x_d"][2]]
    return Scenario(raw).build()


def task_energy(res, model, M, K, x_d) -> np.ndarray:
    """``H = sum_i 0.5 M_i xd_i^2 + 0.5 K_i (x_i - x_d,i)^2`` (K,) [J] of a position-task
    run: K, x_d (K, 3) the gains and target in force at each step."""
    xd = np.array([model.kinematics(q, qd).J[:3] @ qd for q, qd in zip(res.q, res.qd,
                                                                        strict=True)])
    e = res.pose[:, :3] - x_d
    return np.sum(0.5 * M * xd * xd + 0.5 * K * e * e, axis=1)


def max_torque_step(res, t0: float, t1: float) -> float:
    """``max |tau_k - tau_{k-1}|`` [N m] over the joints and the steps with t in [t0, t1]."""
    sel = (res.t[1:] >= t0) & (res.t[1:] <= t1)
    return float(np.max(np.abs(np.diff(res.tau_cmd, axis=0))[sel]))


def stiffness_change(mode: str, duration: float = 0.45) -> dict:
    """K 200 -> 600 N/m on x, y, z at ``T_CHANGE`` while the arm moves to a 0.04 m offset.

    mode: "none" (no change, the background), "naive" (``controller.K[:] = 600`` at once:
    what one could do before; the surface's ``K int(x - x_d)`` jumps too), "instant"
    (``set_impedance(ramp=0)`` with an unbounded budget: the QP's ``K (x - x_d)`` jumps, the
    surface is continuous), "ramp" (``set_impedance(ramp=RAMP)``, energy tank, budget 0).
    Returns the result, the largest torque step around the change [N m], the energy H (K,)
    [J] and its largest rise after the change [J]."""
    if mode not in MODES:
        raise ValueError(f"mode {mode!r}: one of {MODES}")
    built = _built(limited=False, offset_y=OFFSET)
    ctrl = built.controller
    step, done = ctrl.step, [False]

    def stepped(meas):
        if not done[0] and meas.t >= T_CHANGE - 1e-12:
            done[0] = True
            if mode == "naive":
                ctrl.K[:] = K_NEW
            elif mode == "instant":
                ctrl.set_impedance(K=K_NEW, ramp=0.0, budget=1e12)
            elif mode == "ramp":
                ctrl.set_impedance(K=K_NEW, ramp=RAMP)
        return step(meas)

    ctrl.step = stepped
    res = simulate(built.plant, ctrl, duration, impedance=built.impedance)
    Kt = np.where(res.t[:, None] >= T_CHANGE - 1e-12, K_NEW if mode != "none" else 200.0,
                  200.0) * np.ones((1, 3))
    xd = np.broadcast_to(ctrl.x_d, (len(res.t), 3))
    hist = ctrl.impedance_history()
    if hist is not None:  # the gains in force at each step, as the controller logged them
        j = np.searchsorted(hist[0], res.t + 1e-12, side="right") - 1
        Kt = np.where((j >= 0)[:, None], hist[2][np.maximum(j, 0)], 200.0)
    H = task_energy(res, ctrl.model, ctrl.M, Kt, xd)
    after = res.t >= T_CHANGE - 1e-12
    k_c = int(np.argmax(after))
    return {"result": res, "controller": ctrl, "H": H, "K": Kt,
            "torque_step": max_torque_step(res, T_CHANGE - 0.005, T_CHANGE + RAMP + 0.05),
            "energy_rise": float(np.max(H[after] - H[k_c - 1]))}


def reference_check(run: dict) -> tuple[float, float]:
    """``(error, moved)`` [m] of a :func:`stiffness_change` run: the largest distance of the
    run from its reference (the ideal with the controller's K(t)) and of that reference from
    the constant-gain ideal (how far the change moves the ideal)."""
    res, ctrl = run["result"], run["controller"]
    built = _built(limited=False, offset_y=OFFSET)
    xd0 = ctrl.model.kinematics(res.q[0], res.qd[0]).J[:3] @ res.qd[0]
    x_const, _ = ideal_response(built.impedance, res.pose[0, :3], xd0, res.t)
    return (float(np.max(np.abs(res.pose[:, :3] - res.reference["x_ref"]))),
            float(np.max(np.abs(res.reference["x_ref"] - x_const))))


def target_jump(limited: bool, duration: float = 1.8) -> dict:
    """The scenario's 0.3 m target jump in y, rate-limited (its 0.25 m/s, 1 m/s^2) or
    taken at once. Returns the result, the peak end-effector speed [m/s] (finite
    differences of the logged position) and the largest tracking error of the ideal
    reference (the same limited target) [m]."""
    built = _built(limited)
    res = simulate(built.plant, built.controller, duration, impedance=built.impedance)
    speed = np.linalg.norm(np.diff(res.pose[:, :3], axis=0), axis=1) / res.Ts
    err = np.abs(res.pose[:, :3] - res.reference["x_ref"])
    return {"result": res, "controller": built.controller, "peak_speed": float(speed.max()),
            "max_tracking_error": float(err.max())}
