"""The fast control step against the reference step (issue 12), on the states of every
scenario in the catalogue.

The fast paths all live in the task stack's solve (``TaskStack.closed_form``): the clip that
answers an identity task under bounds only, and the null-space (QR) solution of the
lexicographic step 1 when its bounds are inactive. Everything else in a step is shared code,
a function of the stack's ``v``. So the comparison is made where the paths differ, on the
same state: at every step of a scenario's run (150 periods) each stack's solve is evaluated
both ways on the same rows, and

* wherever a closed form answered, its ``v`` must equal an independent, slow and accurate
  reference to 1e-10 (relative to ``max(1, |v|)``): for the clip, the QP chain through daqp
  (exact there); for step 1, the same equality-constrained problem solved by SciPy's SVD
  null space and least squares (``scipy.linalg.null_space``, ``lstsq``), a different
  algorithm;
* the QP chain (``closed_form = False``, the code path the closed forms replace) must agree
  with it to daqp's own accuracy, 1e-8: daqp meets the rows to ~1e-11 absolute (measured:
  4e-12 to 7e-12 where the QR solution meets them to 2e-15), which through ``cond(E)`` up to
  ~5e3 on these runs moves ``v`` by up to ~1e-9 relative;
* both give the same relaxation state (``relaxed``, ``fallback``).

Why not compare the torques of two whole runs: a switching function (sign, super-twisting)
turns a 1e-15 difference of ``sigma`` near zero into a different sign, so two runs of exactly
equal-to-rounding implementations part after some steps even in open loop; the state must
be the same for the comparison to mean something.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl

from opspace.control.stack import TaskStack
from opspace.scenario import catalogue, load_scenario
from opspace.simulate import simulate

STEPS = 150  # control periods per scenario (0.15 s at 1 ms): past the start transients
TOL = 1e-10  # fast vs the accurate reference (issue 12)
TOL_QP = 1e-8  # fast vs the QP chain: daqp's own accuracy (module docstring)


def _stacks(obj, seen=None, depth=0):
    """Every TaskStack reachable from ``obj`` through attributes, lists and dicts."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 6:
        return []
    seen.add(id(obj))
    if isinstance(obj, TaskStack):
        return [obj]
    if isinstance(obj, list | tuple):
        items = obj
    elif isinstance(obj, dict):
        items = list(obj.values())
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith("opspace"):
        items = list(vars(obj).values())
    else:
        return []
    out = []
    for v in items:
        out += _stacks(v, seen, depth + 1)
    return out


def _svd_equality_optimum(st: TaskStack, s) -> np.ndarray:
    """Step 1's equality-constrained minimiser by SciPy's SVD (the reference)."""
    rows = [(t, *t.rows(s)) for t in st.tasks]
    top = st.tasks[0].priority
    eq = [r for r in rows if r[0].priority == top] + [(c, *c.rows(s)) for c in st.constraints]
    lower = [r for r in rows if r[0].priority != top]
    H, g = st._lower_cost(lower) if lower else (np.eye(st.n), np.zeros(st.n))
    E = np.vstack([A for _, A, _ in eq])
    e = np.concatenate([b for _, _, b in eq])
    vp = sl.lstsq(E, e)[0]  # the minimum-norm solution of E v = e
    Z = sl.null_space(E)
    if Z.shape[1] == 0:
        return vp
    w = sl.lstsq(Z.T @ H @ Z, -(Z.T @ (H @ vp + g)))[0]
    return vp + Z @ w


def _compare(st: TaskStack, log: list):
    """Wrap ``st.solve``: both paths on the same rows, the fast one's answer returned."""
    solve = st.solve

    def both(s):
        st.closed_form = False
        x_qp = solve(s)
        ref_state = (st.relaxed, st.fallback)
        st.closed_form = True
        hits = st.closed_hits
        x = solve(s)
        if st.closed_hits > hits:
            exact = x_qp if st.clip_form else _svd_equality_optimum(st, s)
            scale = max(1.0, float(np.abs(exact).max()))
            log.append((float(np.abs(x - exact).max()) / scale,
                        float(np.abs(x - x_qp).max()) / scale,
                        ref_state == (st.relaxed, st.fallback), s.t))
        return x

    st.solve = both


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_fast_step_matches_the_reference_step(name):
    sc = load_scenario(name, [])
    b = sc.build()
    log: list = []
    for st in _stacks(b.controller):
        _compare(st, log)
    res = simulate(b.plant, b.controller, STEPS * sc.data["Ts"])
    assert res.meta["success"], res.meta.get("message")
    if not log:
        return  # no closed form applies in this scenario (nothing to compare)
    err, err_qp, same, t = (np.array(c) for c in zip(*log, strict=True))
    assert err.max() <= TOL, f"{name}: fast vs reference {err.max():.3g} at t = {t[err.argmax()]}"
    assert err_qp.max() <= TOL_QP, f"{name}: fast vs the QP chain {err_qp.max():.3g}"
    assert same.all(), f"{name}: relaxation state differs at t = {t[~same][0]}"


@pytest.mark.parametrize("name", ["fig3_4_predictive_smc", "yumi_f2_smpc_fl", "panda_smpc",
                                  "contact_wall_press"])
def test_the_closed_forms_answer_in_the_runs_compared(name):
    """The joint-space SMC's limit QP (a clip) and the op-space SMPC's step 1 are answered
    in closed form on a good share of these runs' steps: the comparison above is not
    vacuous (the rest: a bound active, or step 1 not applicable, e.g. the impedance giving
    way)."""
    sc = load_scenario(name, [])
    b = sc.build()
    simulate(b.plant, b.controller, STEPS * sc.data["Ts"])
    hits = sum(st.closed_hits for st in _stacks(b.controller))
    assert hits >= STEPS // 5, f"{name}: {hits} closed-form solves in {STEPS} steps"
