"""The fast control step against the reference step, on the states of every scenario in the
catalogue.

The fast paths of the task stack's solve (``TaskStack.closed_form``): the clip that answers an
identity task under bounds only, and the null-space (QR) solution of the lexicographic step 1
with its active bounds (or its proof that step 1 is infeasible), compiled
(``opspace._native.step_one``) by default. The op-space SMPC's compiled whole step, which
does step 1 itself, is switched off here (it is compared in tests/test_native_step.py).
Everything else in a step is shared code, a function of the stack's ``v``. So the
comparison is made where the paths differ, on the same state: at every step of a
scenario's run (150 periods) each stack's solve is evaluated both ways on the same rows, and

* wherever a closed form answered, its ``v`` must equal an independent, slow and accurate
  reference to 1e-10 (relative to ``max(1, |v|)``), or for step 1 to the problem's own
  sensitivity where that is larger (:func:`_step_one_sensitivity`: rows perturbed by one
  rounding move the exact optimum by up to ``cond(E) (1 + |g| / |v|) eps`` relative, which
  on fig5_13_smpc3 reaches 1.6e-9 with the lower level's ``|g|`` 1.6e6 against ``|v|``
  1e3, and there the closed form is 1.3e-10 from the exact optimum, SciPy's SVD 0.9e-10;
  a wrong active set or formula moves ``v`` by far more); for the clip, the QP chain through daqp
  (exact there); for step 1, the same equality-constrained problem solved by SciPy's SVD
  null space and least squares (``scipy.linalg.null_space``, ``lstsq``), a different
  algorithm, and where the two part by more than 1e-10, in exact rational arithmetic
  (:func:`_exact_step_one`), the arbiter;
* the QP chain (``closed_form = False``, the code path the closed forms replace) must agree
  with it to daqp's own accuracy, 1e-8: daqp meets the rows to ~1e-11 absolute (measured:
  4e-12 to 7e-12 where the QR solution meets them to 2e-15), which through ``cond(E)`` up to
  ~5e3 on these runs moves ``v`` by up to ~1e-9 relative;
* both give the same relaxation state (``relaxed``, ``fallback``);
* where the closed form proved step 1 infeasible (its QP skipped), the QP chain's step 1
  failed as well: both answer by the later steps, with the impedance (or a constraint)
  giving way, and agree;
* where step 2 then answered in closed form (``TaskStack._step_two``), its active set is
  certified as the weighted optimum's by the KKT conditions in exact rational arithmetic;
  where the problem is well conditioned in double precision (:func:`_exact_step_two`) its
  ``v`` equals that exact optimum to 1e-10, and daqp's factored weighted QP to 1e-8 unless
  daqp failed it (and let a constraint give way: the QP chain's fallback, not an answer of
  the same problem). Ill-conditioned steps (a direction of the answer set by rounding)
  must stay the exception.

Why not compare the torques of two whole runs: a switching function (sign, super-twisting)
turns a 1e-15 difference of ``sigma`` near zero into a different sign, so two runs of exactly
equal-to-rounding implementations part after some steps even in open loop; the state must
be the same for the comparison to mean something.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
from conftest import exact_weighted_optimum, stacked_rows, weighted_factor

from opspace.control.opspace_smpc import OpSpaceSMPC
from opspace.control.stack import TaskStack
from opspace.sim.scenario import catalogue, load_scenario
from opspace.sim.simulate import simulate


@pytest.fixture(autouse=True)
def _through_the_stack(monkeypatch):
    """The op-space SMPC's compiled whole step bypasses ``TaskStack.solve`` (it has its own
    comparison, tests/test_native_step.py): off here, so every step goes through the solve
    compared below (whose step 1 is the compiled ``step_one``)."""
    monkeypatch.setattr(OpSpaceSMPC, "native_step", False)


STEPS = 150  # control periods per scenario (0.15 s at 1 ms): past the start transients
TOL = 1e-10  # fast vs the accurate reference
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


def _step_one_rows(st: TaskStack, s) -> tuple[list, list]:
    """Step 1's rows at ``s``: the equalities (the top level's tasks and the constraints) and
    the lower levels, each a list of ``(part, A, b)``."""
    rows = [(t, *t.rows(s)) for t in st.tasks]
    top = st.tasks[0].priority
    eq = [r for r in rows if r[0].priority == top] + [(c, *c.rows(s)) for c in st.constraints]
    return eq, [r for r in rows if r[0].priority != top]


def _svd_equality_optimum(st: TaskStack, s) -> np.ndarray:
    """Step 1's minimiser by SciPy's SVD (the reference): the equalities plus the bounds the
    closed form held active (``st.active``) as equalities, then certified as the bounded
    problem's optimum by its KKT conditions checked here: every bound met, and the
    multipliers (SciPy's least squares on the stationarity equations) of the active bounds
    of the right sign. (The cost is strictly convex on the equalities' null space, so a KKT
    point is the unique optimum; a wrong active set fails the certificate.)"""
    eq, lower = _step_one_rows(st, s)
    H, g = st._lower_cost(lower) if lower else (np.eye(st.n), np.zeros(st.n))
    lb, ub = st._bounds(s)
    E = np.vstack([A for _, A, _ in eq])
    e = np.concatenate([b for _, _, b in eq])
    k0 = len(e)
    for i, side in st.active:
        E = np.vstack([E, np.eye(st.n)[i]])
        e = np.append(e, lb[i] if side == "lower" else ub[i])
    vp = sl.lstsq(E, e)[0]  # the minimum-norm solution of E v = e
    Z = sl.null_space(E)
    v = vp if Z.shape[1] == 0 else vp + Z @ sl.lstsq(Z.T @ H @ Z, -(Z.T @ (H @ vp + g)))[0]
    if st.active:
        scale = 1.0 + float(np.abs(v).max())
        assert (lb - v).max() <= 1e-12 * scale and (v - ub).max() <= 1e-12 * scale
        r = -(H @ v + g)
        nu = sl.lstsq(E.T, r)[0]
        assert np.abs(E.T @ nu - r).max() <= 1e-9 * (1.0 + np.abs(r).max())  # stationary
        sign = np.array([-1.0 if side == "lower" else 1.0 for _, side in st.active])
        assert (nu[k0:] * sign).min() >= -1e-9 * (1.0 + np.abs(r).max()), "a multiplier"
    return v


def _step_one_sensitivity(st: TaskStack, s, v: np.ndarray) -> float:
    """How far one rounding of step 1's rows (relative ``eps``) can move its optimum ``v``,
    relative to ``max(1, |v|)``: ``cond(E) (1 + |g| / max(1, |v|)) eps``, ``E`` the equalities
    with the active bounds, ``g`` the lower levels' linear cost (the null-space projection of
    ``g`` turns with ``E``'s null space, by ``cond(E) eps``)."""
    eq, lower = _step_one_rows(st, s)
    g = st._lower_cost(lower)[1] if lower else np.zeros(st.n)
    E = np.vstack([A for _, A, _ in eq] + [np.eye(st.n)[i] for i, _ in st.active])
    scale = max(1.0, float(np.abs(v).max()))
    return float(np.linalg.cond(E) * (1.0 + np.abs(g).max() / scale) * np.finfo(float).eps)


def _exact_step_one(st: TaskStack, s) -> np.ndarray:
    """Step 1's minimiser in exact rational arithmetic (``conftest.exact_weighted_optimum``
    on the lower levels' factor, the equalities plus the active bounds), certified by its
    KKT conditions: the arbiter where the closed form and SciPy's SVD solution part by more
    than 1e-10 (measured: SciPy's off by 1.9e-10 on fig5_13_smpc3 at cond(E) = 4.4e3, the
    closed form by 4e-12)."""
    eq, lower = _step_one_rows(st, s)
    # (no lower level: the regularisation 1/2 ||v||^2)
    F, f = weighted_factor(lower) if lower else (np.eye(st.n), np.zeros(st.n))
    E, e = stacked_rows(eq, st.n)
    lb, ub = st._bounds(s)
    v, certified = exact_weighted_optimum(F, f, E, e, st.active, lb, ub)
    assert certified, f"step 1's active set {st.active} is not the optimum's at t = {s.t}"
    return v


def _exact_step_two(st: TaskStack, s) -> tuple[np.ndarray, bool]:
    """Step 2's weighted optimum on the active set the closed form found, in exact rational
    arithmetic (``conftest.exact_weighted_optimum``), certified there by its KKT conditions;
    and whether the problem is well conditioned in double precision: the exact optimum of
    the rows rounded once more (each entry of ``F`` moved, in a fixed pattern of signs, by
    one unit in the last place of its row's largest entry: the size of the rounding in
    computing the rows) stays within 1e-12 of it. (Where the impedance gives way with a
    residual of ~10 while its rows have a direction of almost no weight (a wrist joint that
    does not move the point), the 1e10 weight couples the rounding of those rows, 1e-17,
    into the light velocity task's decision: that direction of the weighted optimum is set
    by rounding, and no two implementations agree on it.)"""
    F, f = weighted_factor([(t, *t.rows(s)) for t in st.tasks])
    E, e = stacked_rows([(c, *c.rows(s)) for c in st.constraints], st.n)
    lb, ub = st._bounds(s)
    v, certified = exact_weighted_optimum(F, f, E, e, st.active, lb, ub)
    assert certified, f"step 2's active set {st.active} is not the optimum's at t = {s.t}"
    signs = np.where(np.arange(F.size).reshape(F.shape) % 3 == 0, 1.0, -1.0)
    Fp = F + signs * np.spacing(np.abs(F).max(axis=1, keepdims=True))
    vp, _ = exact_weighted_optimum(Fp, f, E, e, st.active, lb, ub)
    scale = max(1.0, float(np.abs(v).max()))
    return v, float(np.abs(vp - v).max()) <= 1e-12 * scale


def _compare(st: TaskStack, log: list, ill: list | None = None):
    """Wrap ``st.solve``: both paths on the same rows, the fast one's answer returned."""
    solve = st.solve
    ill = [] if ill is None else ill

    def both(s):
        st.closed_form = False
        x_qp = solve(s)
        ref_state = (st.relaxed, st.fallback)
        st.closed_form = True
        hits, skips, twos = st.closed_hits, st.infeasible_hits, st.step_two_hits
        x = solve(s)
        if st.step_two_hits > twos:  # step 1 proved infeasible, step 2 in closed form
            exact, well = _exact_step_two(st, s)
            scale = max(1.0, float(np.abs(exact).max()))
            # daqp failed the weighted QP the closed form solved (certified above) and let
            # a constraint give way: nothing of daqp's to compare with
            qp_failed = ref_state[1] and not st.fallback
            ill.append(not well)
            log.append((float(np.abs(x - exact).max()) / scale if well else 0.0,
                        0.0 if qp_failed or not well else float(np.abs(x - x_qp).max()) / scale,
                        qp_failed or ref_state == (st.relaxed, st.fallback), s.t, TOL))
        elif st.infeasible_hits > skips:  # step 1 proved infeasible: its QP skipped
            scale = max(1.0, float(np.abs(x_qp).max()))
            # the QP chain's step 1 failed too: it answered by step 2 or later, where the
            # impedance gives way (or a constraint does), and so did the fast path
            log.append((0.0, float(np.abs(x - x_qp).max()) / scale,
                        ref_state == (st.relaxed, st.fallback) and ref_state != ((), False),
                        s.t, TOL))
        elif st.closed_hits > hits:
            exact = x_qp if st.clip_form else _svd_equality_optimum(st, s)
            scale = max(1.0, float(np.abs(exact).max()))
            if not st.clip_form and float(np.abs(x - exact).max()) > TOL * scale:
                exact = _exact_step_one(st, s)  # SciPy's SVD is off, or the closed form
                scale = max(1.0, float(np.abs(exact).max()))
            tol = TOL if st.clip_form else max(TOL, _step_one_sensitivity(st, s, exact))
            log.append((float(np.abs(x - exact).max()) / scale,
                        float(np.abs(x - x_qp).max()) / scale,
                        ref_state == (st.relaxed, st.fallback), s.t, tol))
        return x

    st.solve = both


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_fast_step_matches_the_reference_step(name):
    sc = load_scenario(name, [])
    b = sc.build()
    log: list = []
    ill: list = []  # per closed-form step 2: ill conditioned in double precision
    for st in _stacks(b.controller):
        _compare(st, log, ill)
    res = simulate(b.plant, b.controller, STEPS * sc.data["Ts"])
    assert res.meta["success"], res.meta.get("message")
    if not log:
        return  # no closed form applies in this scenario (nothing to compare)
    err, err_qp, same, t, tol = (np.array(c) for c in zip(*log, strict=True))
    worst = int(np.argmax(err / tol))
    assert err[worst] <= tol[worst], \
        f"{name}: fast vs reference {err[worst]:.3g} (allowed {tol[worst]:.3g}) at t = {t[worst]}"
    assert err_qp.max() <= TOL_QP, f"{name}: fast vs the QP chain {err_qp.max():.3g}"
    assert same.all(), f"{name}: relaxation state differs at t = {t[~same][0]}"
    # the steps set by rounding are the exception (measured: 1 of 34 on contact_collision,
    # 1 of 20 on contact_wiping, none on the 16 other scenarios with a closed-form step 2)
    assert sum(ill) <= max(2, len(ill) // 4), f"{name}: {sum(ill)} of {len(ill)} ill conditioned"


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


def test_the_active_set_and_the_infeasibility_proof_answer_somewhere():
    """Bounds held active and step 1 proved infeasible both occur on the runs above (the
    comparison covers them, not only the free case): fig4_14_smpc_friction holds joint-limit
    bounds active; the default proves step 1 infeasible on some steps, and answers step 2
    in closed form there."""
    counts = {}
    for name in ("fig4_14_smpc_friction", "yumi_f2_smpc_fl"):
        sc = load_scenario(name, [])
        b = sc.build()
        simulate(b.plant, b.controller, 1.0)
        sts = _stacks(b.controller)
        counts[name] = (sum(st.active_hits for st in sts), sum(st.infeasible_hits for st in sts),
                        sum(st.step_two_hits for st in sts))
    assert counts["fig4_14_smpc_friction"][0] >= 10, counts
    assert counts["yumi_f2_smpc_fl"][1] >= 10, counts
    assert counts["yumi_f2_smpc_fl"][2] >= 10, counts  # ... and step 2 answered in closed form
