"""Where an op-space controller's step goes: its parts timed on recorded measurements.

    .venv/bin/python benchmarks/bench_step_parts.py [--scenario NAME] [--steps N] [--json FILE]

A closed-loop run of the scenario records the plant's measurements; a fresh controller of
the same scenario then steps on them alone (no plant in between), with its main parts
wrapped by timers: the prediction, the kinematics pass, the task stack's solve (and inside
it each task's and constraint's rows, the bounds and the closed-form step 1), the sliding
variable, the torque (and inside it the filtered channel's step). Medians
per step [us] and each part's share of the step's median; the first 200 steps are left out
(start transients, first calls). Timers add ~1 us per wrapped call.

The parts are the Python step's (``native_step = False``: the reference, and the path of the
steps the compiled step hands back); the compiled whole step (``OpSpaceSMPC._step_compiled``,
where it applies) is timed first on the same measurements as ``compiled_step_median_us``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from timing import report

from opspace.sim.scenario import REFERENCE_SCENARIO, load_scenario
from opspace.sim.simulate import simulate

SKIP = 200


def recorded(name: str, steps: int):
    """The measurements of a closed-loop run of ``steps`` periods."""
    sc = load_scenario(name, [])
    b = sc.build()
    meas, orig = [], b.plant.measure

    def rec():
        m = orig()
        meas.append(m)
        return m

    b.plant.measure = rec
    simulate(b.plant, b.controller, steps * sc.data["Ts"], fused=False)
    return meas


def timed_parts(controller) -> dict[str, list[float]]:
    """Wrap the controller's parts with timers; returns the dict they append to [s]."""
    times: dict[str, list[float]] = {}

    def wrap(obj, attr, label):
        f = getattr(obj, attr)

        def w(*a, **k):
            t0 = time.perf_counter()
            r = f(*a, **k)
            times.setdefault(label, []).append(time.perf_counter() - t0)
            return r

        setattr(obj, attr, w)

    c = controller
    wrap(c, "_step", "step")
    wrap(c, "_predict", "predict")
    wrap(c.model, "kinematics", "kinematics pass")
    wrap(c, "_x_of", "task coordinates of a state")
    wrap(c, "_sigma", "sigma")
    wrap(c, "_torque", "torque")
    st = c.stack
    wrap(st, "solve", "stack.solve")
    for t in (*st.tasks, *st.constraints):
        wrap(t, "rows", f"stack.solve: rows {t.name}")
    for bd in st.bounds:
        wrap(bd, "bounds", f"stack.solve: bounds {type(bd).__name__}")
    wrap(st, "_step_one", "stack.solve: closed-form step 1")
    ch = getattr(c, "channel", None)
    if ch is not None:
        wrap(ch, "step", "torque: the channel's step")
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=REFERENCE_SCENARIO)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    meas = recorded(a.scenario, a.steps)
    fast = load_scenario(a.scenario, []).build().controller
    fast_times = []
    fast.reset(meas[0])
    for m in meas[1:]:
        t0 = time.perf_counter()
        fast.step(m)
        fast_times.append(time.perf_counter() - t0)
    compiled = float(np.median(fast_times[SKIP:])) * 1e6
    c = load_scenario(a.scenario, []).build().controller
    if not hasattr(c, "stack"):
        raise SystemExit(f"bench_step_parts: {a.scenario}'s controller has no task stack")
    c.native_step = False  # the Python step's parts (an instance switch)
    times = timed_parts(c)
    c.reset(meas[0])
    for m in meas[1:]:
        c.step(m)
    n = len(times["step"])
    step = float(np.median(times["step"][SKIP:])) * 1e6
    parts = {}
    for label, v in times.items():
        per_step = np.array(v) * 1e6
        calls = len(v) / n
        # per step: the sum over its calls, median over the steps (calls per step constant)
        k = max(1, round(calls))
        sums = per_step[: (len(v) // k) * k].reshape(-1, k).sum(axis=1)[SKIP:]
        parts[label] = {"calls_per_step": calls, "median_us_per_step": float(np.median(sums)),
                        "share_of_step_median": float(np.median(sums)) / step}
    report({"scenario": a.scenario, "controller": c.name, "steps": n,
            "compiled_step_median_us": compiled,
            "compiled_steps": int(getattr(fast, "compiled_steps", 0)),
            "step_median_us": step, "parts": parts}, a.json)


if __name__ == "__main__":
    main()
