"""Speed, side by side in one run: every figure with its floor or peer.

    .venv/bin/python benchmarks/bench_speed.py [--quick] [--json benchmarks/results/speed.json]

All in one run, so each ratio compares two numbers measured minutes apart on the same
machine state. "The default" here is the reference scenario ``yumi_f2_smpc_fl`` (the
reference of the claims; the JSON keeps the label ``default``):

(a) **control step vs its floor**: the default scenario (op-space SMPC through the F1
    filter by feedback linearisation), the joint-space SMC (``fig2_9_smc_sta``) and the
    3rd-order op-space SMPC (``fig5_13_smpc3``). Step time: ``Result.ctrl_time`` over a
    closed-loop ``simulate`` through the per-period Python loop (``fused=False``: each step
    a ``controller.step`` call, as a robot driver makes it; the first 10 steps skipped),
    median and p99. Floor: the library
    calls the step cannot avoid, timed on states of that run, as ``bench_controller.py``
    (RNEA + Jacobian and ``Jd qd`` + one bare daqp solve) and ``bench_controller3.py``
    define it; for the joint SMC one RNEA (+ the bare QP solve if it has joint limits).
(b) **plant step vs MuJoCo's**: one ``Plant.advance`` (one 1 ms period) of the default
    scenario's own plant, with its friction and without, against ``mujoco.mj_step`` (one
    call of ``nstep`` RK4 steps per period) on the same URDF (``mujoco_model``), all three on
    the same motion: free fall under zero torque command from ``bench_plant.Q0`` at 0.5
    rad/s, restarted every 500 periods (the restart untimed). MuJoCo's step is the largest
    ``Ts / k`` whose free-fall error (max joint error over 0.5 s from rest and from 0.5
    rad/s, against MuJoCo RK4 at 2e-5 s, as ``bench_plant.py``) is within 10% of the own
    friction-free plant's at the scenario's sub-steps: equal accuracy, measured in the run.
(c) **the whole loop** of the default scenario at Ts = 1 ms and at 250 Hz (``Ts=0.004``),
    simulated s per wall s from ``Result.meta["wall_time_s"]``: ``simulate`` as it runs by
    default, its periods compiled where they can be (``opspace.sim.fused``), and, for
    comparison, the per-period Python loop of (a) at 1 kHz.
(d) **the 2-DOF loop vs OpenSMC**: opspace's joint SMC + super-twisting on ``planar2``
    (``fig2_9_smc_sta`` with the robot, start and target of ``fig5_4_*``) and OpenSMC's
    2-link arm (its ``TwoLinkArm`` with planar2's parameters, its ``ClassicalSMC`` with
    ``LinearSurface`` + ``SuperTwisting`` per joint, its RK4 ``Simulator``) over the same
    duration at the same 1 ms period, alternated ``repeats`` times (median). OpenSMC not
    installed: recorded as absent (null).

Progress lines go to stderr, the JSON to stdout (and to ``--json FILE``); every key names
its unit. ``tools/perf_report.py`` makes docs/performance.md's table from the JSON.
``--quick``: short runs (< 60 s in all), for a test.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import os
import platform
import shlex
import sys
import time

import numpy as np
import pinocchio as pin
from bench_controller import step_vs_floor
from bench_controller3 import step_vs_floor as step_vs_floor3
from bench_plant import Q0, free_fall, mujoco_reference
from timing import report, stats, time_calls

import opspace
from opspace.robots import ROBOTS, load_robot
from opspace.robots.planar2 import DEFAULT as PLANAR2
from opspace.sim.scenario import REFERENCE_SCENARIO, load_scenario
from opspace.sim.simulate import simulate

CONTROLLERS = {  # label: (scenario, floor)
    "default": (REFERENCE_SCENARIO, "one RNEA + one Jacobian and Jd qd + one bare daqp solve"),
    "joint_smc": ("fig2_9_smc_sta", "one RNEA + one bare daqp solve of its joint-limit QP"),
    "smpc3": ("fig5_13_smpc3", "one RNEA + one RNEA-derivatives + the exact jerk "
              "kinematics + one bare daqp solve"),
}
#: opspace's 2-DOF joint SMC + STA: fig2_9_smc_sta on planar2, fig5_4's start and target
TWO_DOF_SCENARIO = "fig2_9_smc_sta"
TWO_DOF_OVERRIDES = ['robot.name="planar2"', "robot.q0=[-0.5, 1.0]",
                     "controller.q_final=[0.0, 1.5]"]
#: OpenSMC's gains on planar2 (surface slope c [1/s], STA k1, k2, input gain J): chosen so
#: its arm reaches the same target within 2 s; the loop's cost does not depend on them
OPENSMC_GAINS = {"c": 5.0, "k1": 30.0, "k2": 200.0, "J": 1.0}
#: MuJoCo steps tried, as divisors of the period, and "equal accuracy": within this factor
MUJOCO_DIVISORS = (1, 2, 4, 5, 8, 10, 20)
EQUAL_ACCURACY = 1.1
RESTART = 500  # free-fall periods before a restart (0.5 s, no end stop near)


def progress(msg: str) -> None:
    print(f"bench_speed: {msg}", file=sys.stderr, flush=True)


def versions() -> dict:
    def version(name):
        if importlib.util.find_spec(name) is None:
            return None
        return getattr(__import__(name), "__version__", "unknown")

    return {"python": platform.python_version(), "numpy": np.__version__,
            "pinocchio": pin.__version__, "mujoco": version("mujoco"),
            "opensmc": version("opensmc"), "opspace": getattr(opspace, "__version__", None)}


def run(scenario: str, overrides, duration: float, fused: bool = True):
    """Build and simulate ``scenario`` with ``overrides``; ``(built, result)``. ``fused``:
    as ``simulate``'s (False: every period through the Python loop)."""
    b = load_scenario(scenario, [*overrides, f"duration={duration!r}"]).build()
    return b, simulate(b.plant, b.controller, duration, fused=fused)


def third_task(scenario: str) -> list[str]:
    """The override that adds a third task to ``scenario``'s stack: a joint posture task
    toward its start posture below the impedance (fig4_1_smpc_posture's gains and weight)."""
    q0 = load_scenario(scenario, []).data["robot"]["q0"]
    return [f'controller.tasks=[{{type="posture", priority=2, weight=1e-4, kp=25.0, '
            f'kd=10.0, q_p={list(map(float, q0))}}}]']


def loop_speed(res, Ts: float) -> dict:
    """Simulated s per wall s of a run (the periods it completed), and the share of them
    run compiled (``opspace.sim.fused``)."""
    sim = res.meta["steps"] * Ts
    wall = res.meta["wall_time_s"]
    return {"Ts_s": Ts, "simulated_s": sim, "wall_s": wall, "sim_s_per_wall_s": sim / wall,
            "fused_periods": int(res.meta.get("fused_periods", 0)),
            "fused_share": res.meta.get("fused_periods", 0) / max(1, res.meta["steps"]),
            "success": bool(res.meta["success"])}


# -- (a) control step vs floor ---------------------------------------------------------------
def joint_qp(ctrl):
    """The joint SMC's QP if its step solves one (None: no joint limits, or the limits'
    QP is solved in closed form, a clip: ``TaskStack.clip_form``)."""
    if getattr(ctrl, "limits", None) is None:
        return None
    if getattr(getattr(ctrl, "stack", None), "clip_form", False):
        return None
    qp = getattr(ctrl, "qp", None)
    return ctrl.stack.qp if qp is None else qp


def control_step(label: str, duration: float):
    """Step vs floor of one controller; ``(figures, built, result)``."""
    scenario, floor = CONTROLLERS[label]
    progress(f"(a) control step: {scenario}, {duration} s closed loop")
    b, res = run(scenario, [], duration, fused=False)
    ctrl = b.controller
    if label == "smpc3":
        raw = step_vs_floor3(ctrl, res)
    elif label == "joint_smc":
        raw = step_vs_floor(ctrl, res, joint_qp(ctrl), kinematics=False)
    else:
        raw = step_vs_floor(ctrl, res, ctrl.qp)
    step, fl = raw["controller_step"], raw["floor_total"]
    out = {"scenario": scenario, "controller": ctrl.name, "duration_s": duration,
           "floor": floor if label != "joint_smc" or joint_qp(ctrl) is not None
           else "one RNEA (its joint-limit QP is a clip in closed form: no QP solve)"
           if getattr(ctrl, "limits", None) is not None else "one RNEA (no joint limits: no QP)",
           "step_median_us": step["median_us"], "step_p99_us": step["p99_us"],
           "floor_median_us": fl["median_us"], "floor_p99_us": fl["p99_us"],
           "ratio_median_to_floor": step["median_us"] / fl["median_us"],
           "ratio_p99_to_median": step["p99_us"] / step["median_us"],
           "run_success": bool(res.meta["success"]), "detail": raw}
    return out, b, res


# -- (b) plant step vs MuJoCo ----------------------------------------------------------------
def time_periods(advance, restart, reps: int) -> np.ndarray:
    """``reps`` periods [us] of ``advance()``, ``restart()`` (untimed) every RESTART."""
    chunks = []
    while reps > 0:
        restart()
        chunks.append(time_calls(advance, min(reps, RESTART)))
        reps -= RESTART
    return np.concatenate(chunks)


def mujoco_accuracy(substeps: int) -> dict:
    """Free-fall errors [rad] of the own friction-free plant and of MuJoCo RK4 at each
    candidate step, against MuJoCo RK4 at 2e-5 s, and the step of equal accuracy."""
    refs = {qd0: mujoco_reference(qd0) for qd0 in (0.0, 0.5)}  # puts tests/ on sys.path
    import test_plant_mujoco as t

    model = load_robot("yumi_left", with_friction=False)
    own = max(float(np.abs(free_fall(model, substeps, qd0, False) - ref).max())
              for qd0, ref in refs.items())
    errs = {}
    for k in MUJOCO_DIVISORS:
        mj = t._mujoco_model(t.Ts / k)
        errs[k] = max(float(np.abs(t._mujoco_run(mj, Q0, np.full(7, qd0)) - ref).max())
                      for qd0, ref in refs.items())
    ok = [k for k in MUJOCO_DIVISORS if errs[k] <= EQUAL_ACCURACY * own]
    k = min(ok) if ok else max(MUJOCO_DIVISORS)
    return {"own_no_friction": own,
            "mujoco_rk4_by_timestep_s": {f"{t.Ts / j:g}": e for j, e in errs.items()},
            "divisor": k, "timestep_s": t.Ts / k}


def mujoco_period(timestep: float, Ts: float, reps: int) -> dict:
    """One period of raw ``mj_step`` (``nstep`` RK4 steps in one call) on the free fall."""
    import mujoco

    from opspace.plant.mujoco_plant import mujoco_model

    mj = mujoco_model(ROBOTS["yumi_left"].urdf, timestep=timestep, integrator="rk4")
    d = mujoco.MjData(mj)
    nstep = round(Ts / timestep)

    def restart():
        mujoco.mj_resetData(mj, d)
        d.qpos[:], d.qvel[:] = Q0, 0.5

    def advance():
        mujoco.mj_step(mj, d, nstep=nstep)

    return stats(time_periods(advance, restart, reps))


def own_period(friction: bool, reps: int, native: bool = True) -> dict:
    """One ``Plant.advance`` of the default scenario's plant on the free fall; ``native``
    False: the Python period (the reference the compiled one is tested against)."""
    q0 = "robot.q0=[" + ", ".join(repr(float(x)) for x in Q0) + "]"
    plant = load_scenario(REFERENCE_SCENARIO, [f"plant.friction={str(friction).lower()}", q0,
                                             "robot.qd0=0.5"]).build().plant
    plant.native = native
    zero = np.zeros(plant.n)
    out = stats(time_periods(lambda: plant.advance(zero), plant.reset, reps))
    out["compiled_share"] = plant.native_periods / max(plant.k, 1)  # since the last restart
    return out


def replayed_period(built, res, reps: int) -> dict:
    """One ``Plant.advance`` of the default plant replaying the closed-loop torques of the
    default run (the motion the loop pays for)."""
    plant = built.plant
    plant.reset()
    it = iter(res.tau_cmd[:reps])
    return stats(time_calls(lambda: plant.advance(next(it)), min(reps, len(res.tau_cmd))))


def plant_step(reps: int, built, res) -> dict:
    sc = load_scenario(REFERENCE_SCENARIO)
    out = {"Ts_s": sc.data["Ts"], "substeps": sc.data["substeps"],
           "motion": "free fall (zero torque command through the default plant's 2-step "
                     "delay and F2 filter) from tests/test_plant_mujoco.py's Q0 at 0.5 rad/s, "
                     f"restarted every {RESTART} periods", "periods": reps}
    progress("(b) plant step: the default plant, friction on and off")
    own = {"own_default": own_period(True, reps), "own_no_friction": own_period(False, reps),
           "own_default_python": own_period(True, reps, native=False)}
    out["own_default_closed_loop"] = replayed_period(built, res, reps)
    if importlib.util.find_spec("mujoco") is None:
        out.update(own, mujoco=None, mujoco_absent="mujoco is not installed")
        return out
    progress("(b) plant step: accuracy of the own plant and of MuJoCo RK4 steps")
    acc = mujoco_accuracy(sc.data["substeps"])
    h = acc.pop("timestep_s")
    out["accuracy_max_error_rad"] = acc
    out["mujoco"] = {"integrator": "RK4", "timestep_s": h, "steps_per_period": acc["divisor"],
                     "why": f"the largest 1 ms / k whose free-fall error is within "
                            f"{EQUAL_ACCURACY:g}x the own friction-free plant's "
                            f"({sc.data['substeps']} sub-steps)"}
    progress(f"(b) plant step: MuJoCo RK4 at {h:g} s")
    out["mujoco"].update(mujoco_period(h, out["Ts_s"], reps))
    for name, st in own.items():
        out[name] = {**st, "ratio_median_to_mujoco": st["median_us"] / out["mujoco"]["median_us"]}
    return out


# -- (d) the 2-DOF loop vs OpenSMC -----------------------------------------------------------
def opensmc_arm(duration: float, Ts: float) -> dict:
    """OpenSMC's 2-link arm with per-joint SMC + super-twisting, its RK4 simulator."""
    from opensmc.controllers import ClassicalSMC
    from opensmc.core import Controller
    from opensmc.plants import TwoLinkArm
    from opensmc.reaching import SuperTwisting
    from opensmc.simulator import Simulator
    from opensmc.surfaces import LinearSurface

    class PerJoint(Controller):
        """OpenSMC's ClassicalSMC is scalar (x = [q, qd]): one per joint."""

        def __init__(self, ctrls):
            super().__init__()
            self.ctrls = ctrls

        def compute(self, t, x, xref, plant=None, **kw):
            u, s = np.empty(2), np.empty(2)
            for i, c in enumerate(self.ctrls):
                u[i], info = c.compute(t, x[2 * i:2 * i + 2], xref[2 * i:2 * i + 2])
                s[i] = info["s"]
            return u, {"s": s}

        def reset(self):
            for c in self.ctrls:
                c.reset()

    g, P = OPENSMC_GAINS, PLANAR2
    arm = TwoLinkArm(m1=P.m1, m2=P.m2, l1=P.a1, l2=P.a2, lc1=P.l1, lc2=P.l2, I1=P.I1,
                     I2=P.I2, g=P.g0)
    ctrl = PerJoint([ClassicalSMC(surface=LinearSurface(c=g["c"]), J=g["J"],
                                  reaching=SuperTwisting(k1=g["k1"], k2=g["k2"], dt=Ts))
                     for _ in range(2)])
    ref = np.array([0.0, 0.0, 1.5, 0.0])  # [q1, qd1, q2, qd2]: fig5_4's target
    t0 = time.perf_counter()
    r = Simulator(dt=Ts, T=duration, method="rk4").run(
        ctrl, arm, ref_fn=lambda t: ref, x0=np.array([-0.5, 0.0, 1.0, 0.0]))
    wall = time.perf_counter() - t0
    err = float(np.abs(r["x"][-1, [0, 2]] - ref[[0, 2]]).max())
    return {"sim_s_per_wall_s": duration / wall, "wall_s": wall, "final_error_rad": err}


def opspace_arm(duration: float, extra=()) -> dict:
    b, res = run(TWO_DOF_SCENARIO, [*TWO_DOF_OVERRIDES, *extra], duration)
    sp = loop_speed(res, b.plant.Ts)
    err = float(np.abs(res.q[-1] - np.array([0.0, 1.5])).max())
    return {"sim_s_per_wall_s": sp["sim_s_per_wall_s"], "wall_s": sp["wall_s"],
            "final_error_rad": err, "success": sp["success"]}


def median_of(runs: list[dict]) -> dict:
    speeds = [r["sim_s_per_wall_s"] for r in runs]
    i = int(np.argsort(speeds)[len(speeds) // 2])
    return {**runs[i], "runs_sim_s_per_wall_s": speeds}


def two_dof(duration: float, repeats: int) -> dict:
    Ts = load_scenario(TWO_DOF_SCENARIO).data["Ts"]
    have = importlib.util.find_spec("opensmc") is not None
    ours, ours1, peer = [], [], []
    for i in range(repeats):
        progress(f"(d) 2-DOF loop {i + 1}/{repeats}: opspace planar2, {duration} s")
        ours.append(opspace_arm(duration))
        ours1.append(opspace_arm(duration, ["substeps=1"]))
        if have:
            progress(f"(d) 2-DOF loop {i + 1}/{repeats}: OpenSMC TwoLinkArm, {duration} s")
            peer.append(opensmc_arm(duration, Ts))
    out = {"duration_s": duration, "Ts_s": Ts, "repeats": repeats,
           "opspace": {"scenario": TWO_DOF_SCENARIO, "overrides": TWO_DOF_OVERRIDES,
                       **median_of(ours)},
           "opspace_substeps_1": {"overrides": [*TWO_DOF_OVERRIDES, "substeps=1"],
                                  **median_of(ours1)}}
    if not have:
        out.update(opensmc=None, opensmc_absent="opensmc is not installed "
                   "(pip install opensmc)", ratio_opspace_to_opensmc=None)
        return out
    out["opensmc"] = {"plant": "opensmc.plants.TwoLinkArm with planar2's parameters",
                      "controller": "ClassicalSMC(LinearSurface, SuperTwisting) per joint",
                      "integrator": "opensmc.simulator.Simulator, RK4, one step per period",
                      "gains": OPENSMC_GAINS, **median_of(peer)}
    for k in ("opspace", "opspace_substeps_1"):
        out[k]["ratio_to_opensmc"] = (out[k]["sim_s_per_wall_s"]
                                      / out["opensmc"]["sim_s_per_wall_s"])
    out["ratio_opspace_to_opensmc"] = out["opspace"]["ratio_to_opensmc"]
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (< 60 s), for a test")
    ap.add_argument("--json", default=None, metavar="FILE", help="also write the JSON here")
    a = ap.parse_args(argv)
    duration, reps, repeats = (0.5, 500, 1) if a.quick else (3.0, 2000, 3)
    argv = sys.argv[1:] if argv is None else list(argv)
    out = {"command": shlex.join([".venv/bin/python", "benchmarks/bench_speed.py", *argv]),
           "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
           "quick": a.quick, "versions": versions(),
           "machine": {"arch": platform.machine(), "cpus": os.cpu_count(),
                       "load_average_1min_start": os.getloadavg()[0]}}
    t0 = time.perf_counter()
    steps = {}
    for label in CONTROLLERS:
        steps[label], b, res = control_step(label, duration)
        if label == "default":
            built, default_res = b, res
    out["control_step"] = steps
    out["plant_step"] = plant_step(reps, built, default_res)
    progress(f"(c) whole loop: {REFERENCE_SCENARIO} at 1 kHz, {duration} s")
    b1k, res1k = run(REFERENCE_SCENARIO, [], duration)
    progress(f"(c) whole loop: {REFERENCE_SCENARIO} at 250 Hz, {duration} s")
    b250, res250 = run(REFERENCE_SCENARIO, ["Ts=0.004"], duration)
    progress(f"(c) whole loop: {REFERENCE_SCENARIO} with a third task at 1 kHz, {duration} s")
    extra = third_task(REFERENCE_SCENARIO)
    b3, res3 = run(REFERENCE_SCENARIO, extra, duration)
    out["loop"] = {"default_1000hz": {"scenario": REFERENCE_SCENARIO,
                                      **loop_speed(res1k, b1k.plant.Ts)},
                   "default_250hz": {"scenario": REFERENCE_SCENARIO, "overrides": ["Ts=0.004"],
                                     **loop_speed(res250, b250.plant.Ts)},
                   "default_1000hz_python_loop": {
                       "scenario": REFERENCE_SCENARIO, "fused": False,
                       **loop_speed(default_res, built.plant.Ts)},
                   "default_1000hz_third_task": {
                       "scenario": REFERENCE_SCENARIO, "overrides": extra,
                       **loop_speed(res3, b3.plant.Ts)}}
    out["two_dof"] = two_dof(duration, repeats)
    out["machine"]["load_average_1min_end"] = os.getloadavg()[0]
    out["bench_wall_s"] = time.perf_counter() - t0
    progress(f"done in {out['bench_wall_s']:.0f} s")
    report(out, a.json)


if __name__ == "__main__":
    main()
