"""The Franka study: opspace's op-space SMPC beside the law Franka users run today (franka_ros's
Cartesian impedance example, :mod:`opspace.control.cartesian_impedance`), each on the FR3,

* against **franky-sim** (the vendor protocol's simulator) through the Franka driver
  (:func:`on_robot`): the controller's update rate, the longest gap between torque updates,
  the command's age, the torque steps before any limiter, how often each limiter acted, the
  impedance tracking error and the stiffness a force step on the hand reveals;
* **simulated** (:func:`on_simulation`): the same scenario on the own plant or MuJoCo, and
  under the thesis's conditions (:data:`THESIS`: model error, a 2-step delay, joint friction).

The stiffness a force step reveals (:func:`revealed_stiffness`): a constant force ``F`` on
the hand from ``t_on`` to ``t_off``; the mean position along the force over the last
``settle`` seconds before ``t_on`` and before ``t_off`` (the arm at rest in both); ``K =
F / (y_during - y_before)``.

Every figure of docs/runtime.md's Franka table comes from these functions
(``tools/franka_report.py``); the tests assert on them (``tests/test_franka_sim.py``).
Equations: docs/equations.md §16.4.
"""

from __future__ import annotations

import numpy as np

from ..runtime.franky_sim import Push
from ..runtime.realtime import PHASES
from ..runtime.session import compare_simulated, robot_metrics, run_on_franka
from ..sim.simulate import run_scenario

#: the two laws on the FR3, by their scenarios
SCENARIOS = {"smpc": "fr3_impedance", "franka_ros": "fr3_cartesian_impedance"}
#: the thesis's conditions on the own plant, on top of the scenarios' own truth (the FR3 as
#: franky-sim simulates it: joint friction, drive inertia): the belief's N 10 % off (N_hat =
#: 0.9 N) and a 2-step torque delay (the SMPC's predictor bridges the plant's)
THESIS = ("model.n_scale=0.9", "plant.delay=2")
#: the SMPC's wrench for a push: the momentum observer (without one it rejects the push)
OBSERVER = ('plant.measurement.wrench="observer"',)
#: the force step: on y [N], from t_on to t_off [s] after the controller's start, settled
#: over the last SETTLE [s] of each window
PUSH_FORCE, PUSH_ON, PUSH_OFF, SETTLE = 20.0, 4.0, 8.0, 0.5
#: the axis the force pushes along (y)
PUSH_AXIS = 1


def revealed_stiffness(t: np.ndarray, x: np.ndarray, t_on: float, t_off: float,
                       force: float, settle: float = SETTLE) -> float:
    """The stiffness [N/m] a force step reveals (module docstring): ``t`` (K,) [s], ``x``
    (K,) the position along the force [m]; NaN if a window holds no sample."""
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    before = (t > t_on - settle) & (t <= t_on)
    during = (t > t_off - settle) & (t <= t_off)
    if not before.any() or not during.any():
        return float("nan")
    return float(force / (np.mean(x[during]) - np.mean(x[before])))


def _tracking(metrics: dict | None) -> dict | None:
    tr = (metrics or {}).get("tracking")
    if not tr:
        return None
    return {"rms": [float(v) for v in tr["rms"]], "max_abs": [float(v) for v in tr["max_abs"]],
            "rms_worst": float(np.max(tr["rms"]))}


def on_simulation(scenario: str, overrides=(), duration: float = 5.0,
                  push: bool = False) -> dict:
    """The scenario simulated (``overrides``: e.g. ``plant.engine="mujoco"``, or
    :data:`THESIS`): tracking, torque steps, verdict; with ``push`` the force step on the
    hand (``plant.wrench``) and the stiffness it reveals."""
    ov = [*overrides, f"duration={float(duration)!r}"]
    if push:
        ov += [f"plant.wrench.value={[0.0, PUSH_FORCE, 0.0, 0.0, 0.0, 0.0]!r}",
               f"plant.wrench.t_on={PUSH_ON!r}", f"plant.wrench.t_off={PUSH_OFF!r}"]
    res, built = run_scenario(scenario, ov)
    m = res.meta["metrics"]
    out = {"scenario": scenario, "overrides": list(overrides), "duration": float(duration),
           "verdict": m.get("verdict", {}).get("status") if isinstance(m.get("verdict"), dict)
           else m.get("verdict"), "tracking": None if push else _tracking(m),
           "torque_steps": m.get("torque_steps")}
    if push:
        out["stiffness"] = revealed_stiffness(res.t, res.pose[:, PUSH_AXIS], PUSH_ON,
                                              PUSH_OFF, PUSH_FORCE)
    return out


def on_robot(host: str, scenario: str, overrides=(), duration: float = 5.0,
             push: bool = False, compare: str | None = "mujoco") -> dict:
    """The scenario against the Franka at ``host`` (franky-sim started by the caller with
    the study's push when ``push``: :func:`push_schedule`): the runtime's figures, the
    tracking (and with ``compare`` the same scenario simulated on that engine beside it),
    or with ``push`` the stiffness the force step reveals."""
    runner, sc = run_on_franka(host, scenario, overrides, duration=duration)
    metrics = robot_metrics(runner, sc)  # the tracking of the robot's run
    r = runner.report
    out = {"scenario": scenario, "overrides": list(overrides), "duration": float(duration),
           "ended": r["ended"], "update": r["update"], "compute_s": r["compute_s"],
           "step_s": r["step_s"], "overhead_s": r["overhead_s"],
           "missed_deadlines": r["missed_deadlines"], "command_age_s": r["command_age_s"],
           "state_interval_s": r["state_interval_s"], "control_periods": r["control_periods"],
           "superseded_states": r["superseded_states"],
           "delay": r["delay"], "torque_steps": r["torque_steps"],
           "limits": {"runtime_rate": r["limits"]["torque_rate_acted"],
                      "runtime_clip": r["limits"]["torque_clip_acted"],
                      "robot_changed": r["driver"]["unmatched_states"],
                      "controller_rate": _controller_rate_limited(runner.sup.c)},
           "tracking": None}
    if push:
        a = runner.log.arrays()
        ctrl = a["phase"] == PHASES.index("control")
        t = a["t"] - a["t"][np.flatnonzero(np.isfinite(a["sent"]))[0]]  # from the first command
        model = runner.sup.c.model
        y = np.array([model.pose(q)[PUSH_AXIS] for q in a["q"][ctrl]])
        out["stiffness"] = revealed_stiffness(t[ctrl], y, PUSH_ON, PUSH_OFF, PUSH_FORCE)
    else:
        out["tracking"] = _tracking(metrics)
        if compare:
            sim = compare_simulated(scenario, overrides, duration, compare, metrics)
            out["simulated"] = {"engine": compare, "tracking": _tracking(
                {"tracking": sim.get("tracking")}), "ratio_rms": sim.get("ratio_rms")}
    return out


def push_schedule():
    """The study's force step for franky-sim (:class:`~opspace.runtime.franky_sim.Push`,
    from the first command on: the warm-up's 0.1 s precede the controller's start)."""
    force = [0.0, 0.0, 0.0]
    force[PUSH_AXIS] = PUSH_FORCE
    return (Push(PUSH_ON, PUSH_OFF, tuple(force)),)


def _controller_rate_limited(c) -> int | None:
    """Periods in which a controller's own torque-rate limit acted (the baseline's
    ``delta_tau_max``), through the wrappers; None for a controller without one."""
    for _ in range(10):
        n = getattr(c, "rate_limited_steps", None)
        if n is not None:
            return int(n)
        c = getattr(c, "inner", None)
        if c is None:
            return None
    return None
