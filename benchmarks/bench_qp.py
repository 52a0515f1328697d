"""Cost of one QP solve per backend on the sizes this project solves.

    .venv/bin/python benchmarks/bench_qp.py [--reps 2000] [--json FILE]

Cases (random but seeded data of realistic magnitude):

- ``n7_bounds``: n = 7, bounds only (acceleration limits);
- ``n7_eq3``: n = 7, 3 equality rows + bounds;
- ``n7_thesis``: n = 7, impedance task (3 rows, weight 1e10) + velocity task (``Ts I``,
  weight 1) in the cost, 3 equality rows (orientation hold) + 3 locked-joint equalities,
  bounds (docs/equations.md §8.7);
- ``n2_bounds``: n = 2, bounds only.

Each row times ``SafeQPSolver.solve`` (the call a controller makes: input checks, backend,
residual check) for a backend and formulation, or the bare backend (``get_solver(name).solve``,
formulation "bare"), after a warm-up, and reports the median and the
99th percentile [us], plus the largest deviation from a reference answer over the timed runs'
problem (daqp on the factored formulation for ``n7_thesis``; daqp otherwise). Building the
problem (``reset`` + ``add_*``) is timed separately, once per case.

With ``--reliability N`` it also solves, untimed, ``N`` seeded variants of ``n7_thesis`` (and of
the same QP with the velocity task ``I`` instead of ``Ts I``) and ``N`` random n = 7 problems
(PD Hessian, 0-3 equalities, 4 inequality rows, bounds around a feasible point) with every
backend and formulation, and reports per row how often ``SafeQPSolver`` returned ``ok``, which
fallback stages it used otherwise, and the largest relative error of the ``ok`` answers against
an independent reference (null space + ``lstsq`` on the square-root cost for the thesis QPs,
quadprog for the random ones).
"""

from __future__ import annotations

import argparse
import json
import platform
from collections import Counter

import numpy as np
from timing import stats, time_calls

from opspace.control.qp import QP, SOLVERS, SafeQPSolver, get_solver


def _builders(seed: int = 0, Ts: float = 1e-3) -> dict:
    """Case name -> function filling a QP (reset first), and n. ``Ts`` scales the velocity task
    of ``n7_thesis``."""
    rng = np.random.default_rng(seed)
    n = 7
    M = rng.standard_normal((n, n))
    B = M @ M.T + n * np.eye(n)  # an inertia-like PD matrix
    v_eq = 5.0 * rng.standard_normal(n)
    J = rng.standard_normal((3, n))
    JA = rng.standard_normal((3, n))
    b_imp = 10.0 * rng.standard_normal(3)
    b_ori = rng.standard_normal(3)
    qd = 0.5 * rng.standard_normal(n)
    lock = np.eye(n)[4:7]
    b_lock = rng.standard_normal(3)
    lb, ub = -20.0 * np.ones(n), 20.0 * np.ones(n)

    def n7_bounds(qp: QP) -> None:
        qp.reset()
        qp.add_task(np.eye(n), v_eq)
        qp.set_bounds(lb, ub)

    def n7_eq3(qp: QP) -> None:
        qp.reset()
        qp.add_task(B, B @ v_eq)
        qp.add_equality(JA, b_ori)
        qp.set_bounds(lb, ub)

    def n7_thesis(qp: QP) -> None:
        qp.reset()
        qp.add_task(J, b_imp, 1e10)
        qp.add_task(Ts * np.eye(n), -qd, 1.0)
        qp.add_equality(JA, b_ori)
        qp.add_equality(lock, b_lock)
        qp.set_bounds(10 * lb, 10 * ub)

    def n2_bounds(qp: QP) -> None:
        qp.reset()
        qp.add_task(np.eye(2), v_eq[:2])
        qp.set_bounds(lb[:2], ub[:2])

    return {
        "n7_bounds": (n7_bounds, n),
        "n7_eq3": (n7_eq3, n),
        "n7_thesis": (n7_thesis, n),
        "n2_bounds": (n2_bounds, 2),
    }


def _thesis_reference(qp: QP) -> np.ndarray:
    """Minimiser of the square-root cost on the equalities (null space + lstsq; no bound is
    active in ``n7_thesis``)."""
    E, e = qp.A[qp.is_equality], qp.lbA[qp.is_equality]
    vp = np.linalg.lstsq(E, e, rcond=None)[0]
    Z = np.linalg.svd(E)[2][np.linalg.matrix_rank(E) :].T
    w = np.linalg.lstsq(qp.F @ Z, qp.f - qp.F @ vp, rcond=None)[0]
    return vp + Z @ w


def _random_problem(seed: int, n_eq: int, n: int = 7) -> QP:
    """PD H (smallest eigenvalue >= 0.1), 4 inequality rows and bounds around a feasible x0."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    qp = QP(n)
    qp.add_cost(M @ M.T + 0.1 * np.eye(n), 5.0 * rng.standard_normal(n))
    x0 = rng.uniform(-1.0, 1.0, n)
    if n_eq:
        E = rng.standard_normal((n_eq, n))
        qp.add_equality(E, E @ x0)
    C = rng.standard_normal((4, n))
    lo, hi = C @ x0 - rng.uniform(0.0, 1.0, 4), C @ x0 + rng.uniform(0.0, 1.0, 4)
    lo[rng.random(4) < 0.3] = -np.inf
    hi[rng.random(4) < 0.3] = np.inf
    qp.add_inequality(C, lo, hi)
    qp.set_bounds(x0 - rng.uniform(0.1, 1.0, n), x0 + rng.uniform(0.1, 1.0, n))
    return qp


def reliability(count: int) -> list[dict]:
    """Outcome counts and accuracy per case, backend and formulation over ``count`` seeds."""
    cases = {}
    for case, Ts in (("n7_thesis", 1e-3), ("n7_thesis_vel_I", 1.0)):
        probs = []
        for seed in range(count):
            qp = QP(7)
            _builders(seed, Ts)["n7_thesis"][0](qp)
            probs.append((qp, _thesis_reference(qp)))
        cases[case] = probs
    probs = []
    for seed in range(count):
        qp = _random_problem(seed, seed % 4)
        probs.append((qp, SafeQPSolver("quadprog").solve(qp).x))
    cases["n7_random"] = probs
    rows = []
    for case, probs in cases.items():
        for formulation in ("normal", "factored"):
            if formulation == "factored" and case == "n7_random":
                continue  # no cost factors (add_cost)
            for name in SOLVERS:
                layer = SafeQPSolver(name, formulation=formulation)
                n_ok, stages, err = 0, Counter(), 0.0
                for qp, ref in probs:
                    res = layer.solve(qp)
                    if res.ok:
                        n_ok += 1
                        dev = np.max(np.abs(res.x - ref)) / (1.0 + np.max(np.abs(ref)))
                        err = max(err, float(dev))
                    else:
                        stages[f"{res.fallback} ({res.message.split(';')[0]})"] += 1
                rows.append({"case": case, "solver": name, "formulation": formulation,
                             "n": len(probs), "ok": n_ok, "max_rel_err_ok": err,
                             "fallbacks": dict(stages)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=2000, help="timed solves per row")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    ap.add_argument("--reliability", type=int, default=0, metavar="N",
                    help="also count outcomes over N seeded problems per case (untimed)")
    args = ap.parse_args()

    rows = []
    for case, (build, n) in _builders().items():
        qp = QP(n)
        build(qp)
        t_build = stats(time_calls(lambda b=build, q=qp: b(q), args.reps))
        form_ref = "factored" if case == "n7_thesis" else "normal"
        ref = SafeQPSolver("daqp", formulation=form_ref).solve(qp).x
        for formulation in ("bare", "normal", "factored"):
            for name in SOLVERS:
                if formulation == "bare":  # the backend alone, no checks
                    layer = get_solver(name)
                else:
                    layer = SafeQPSolver(name, formulation=formulation)
                res = layer.solve(qp)
                for _ in range(200):  # warm-up
                    layer.solve(qp)
                us = time_calls(lambda la=layer, q=qp: la.solve(q), args.reps)
                rows.append(
                    {
                        "case": case,
                        "solver": name,
                        "formulation": formulation,
                        **stats(us),
                        "ok": bool(res.status == "optimal" and res.fallback is None),
                        "fallback": res.fallback,
                        "max_dev_from_ref": float(np.max(np.abs(res.x - ref))),
                        "build_median_us": t_build["median_us"],
                    }
                )

    head = (
        f"{'case':<10} {'solver':<10} {'formulation':<9} {'median':>8} {'p99':>8}  "
        f"{'ok':<5} {'|x - ref|':>9}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['case']:<10} {r['solver']:<10} {r['formulation']:<11} {r['median_us']:>8.1f} "
            f"{r['p99_us']:>8.1f}  {str(r['ok']):<5} {r['max_dev_from_ref']:>9.1e}"
        )
    print("\nbuild (reset + add_*) median [us]:")
    for case in dict.fromkeys(r["case"] for r in rows):
        build_us = next(r["build_median_us"] for r in rows if r["case"] == case)
        print(f"  {case:<10} {build_us:6.1f}")
    rel = reliability(args.reliability) if args.reliability else []
    if rel:
        print(f"\nreliability over {args.reliability} seeds per case (SafeQPSolver; error of the "
              "ok answers relative to 1 + |ref|):")
        for r in rel:
            fb = ", ".join(f"{v} x {k}" for k, v in r["fallbacks"].items()) or "-"
            print(f"  {r['case']:<16} {r['solver']:<10} {r['formulation']:<9} "
                  f"ok {r['ok']:>4}/{r['n']:<4} max err {r['max_rel_err_ok']:8.1e}  "
                  f"fallbacks: {fb}")
    if args.json:
        meta = {"python": platform.python_version(), "machine": platform.machine()}
        with open(args.json, "w") as fh:
            json.dump({"meta": meta, "reps": args.reps, "rows": rows, "reliability": rel},
                      fh, indent=2)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
