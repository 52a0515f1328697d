"""Feedback-linearising torque (thesis 5.14): analytic vs numerical rate terms on one robot.

    .venv/bin/python benchmarks/bench_fl.py [--robot yumi_left] [--reps 2000] [--json FILE]

Times ``FeedbackLinearization.torque`` (median, 99th percentile over ``reps`` calls after a
warm-up, cycling through 200 random states) with ``method="analytic"`` (Pinocchio's RNEA
derivatives) and ``method="numerical"`` (central differences along the motion), for an exact
belief (n_scale 1: one RNEA-derivatives call resp. two RNEA calls) and the thesis's
``n_scale = 0.9`` belief with friction (two resp. four calls plus the friction terms). As a
floor, one bare ``pin.rnea`` and one bare ``pin.computeRNEADerivatives`` on the same states.
Also the largest relative difference between the two methods' torques.
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin
from timing import report, stats, time_calls

from opspace.control.feedback_linearization import METHODS, FeedbackLinearization
from opspace.robots import load_robot

ALPHA, BETA = 74.93, 72.9  # the thesis's F1(s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="yumi_left")
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    truth = load_robot(a.robot)
    rng = np.random.default_rng(0)
    n = truth.n
    states = []
    for _ in range(200):
        q = rng.uniform(np.maximum(truth.q_min, -2.0), np.minimum(truth.q_max, 2.0))
        states.append((q, rng.uniform(-1, 1, n), rng.uniform(-3, 3, n),
                       rng.uniform(-5, 5, n), rng.uniform(-50, 50, n)))
    beliefs = {"exact": (truth.replace(friction=None), False),
               "n_scale_0.9_friction": (truth.perturbed(n_scale=0.9), True)}
    out: dict = {"robot": a.robot, "reps": a.reps, "torque": {}}
    rows = []
    for bname, (model, friction) in beliefs.items():
        fls = {m: FeedbackLinearization(model, ALPHA, BETA, method=m, friction=friction)
               for m in METHODS}
        diff = max(np.abs(fls["numerical"].torque(*s) - fls["analytic"].torque(*s)).max()
                   / np.abs(fls["analytic"].torque(*s)).max() for s in states)
        out["torque"][bname] = {"max_rel_diff_numerical_vs_analytic": float(diff)}
        for m, fl in fls.items():
            it = iter(range(10**9))

            def call(fl=fl, it=it):
                fl.torque(*states[next(it) % len(states)])

            time_calls(call, 200)  # warm-up
            st = stats(time_calls(call, a.reps))
            out["torque"][bname][m] = st
            rows.append((bname, m, st["median_us"], st["p99_us"]))
    md, d = truth.model, truth.data
    for name, fn in (("pin.rnea", pin.rnea), ("pin.computeRNEADerivatives",
                                               pin.computeRNEADerivatives)):
        it = iter(range(10**9))

        def call(fn=fn, it=it):
            q, qd, qdd = states[next(it) % len(states)][:3]
            fn(md, d, q, qd, qdd)

        time_calls(call, 200)
        st = stats(time_calls(call, a.reps))
        out.setdefault("floor", {})[name] = st
        rows.append(("floor", name, st["median_us"], st["p99_us"]))
    print(f"{'belief':<22} {'method':<28} {'median us':>10} {'p99 us':>10}")
    for b, m, med, p99 in rows:
        print(f"{b:<22} {m:<28} {med:>10.1f} {p99:>10.1f}")
    report(out, a.json)


if __name__ == "__main__":
    main()
