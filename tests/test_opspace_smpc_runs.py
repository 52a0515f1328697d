"""Operational-space SMPC on the YuMi arm beyond the claims (those are in test_claims.py):
QP residuals, the infeasible-QP fallback and the hierarchical formulation."""

import numpy as np
from conftest import run_cached

from opspace.control.qp import QP
from opspace.plant import Measurement
from opspace.sim.scenario import load_scenario

run = run_cached


def test_qp_residuals_of_the_controller_are_small():
    """The controller's QP at a mid-run state: the solution satisfies the equality rows
    (orientation hold) to 1e-9 and the KKT stationarity check to 1e-6 relative."""
    sc = load_scenario("fig4_1_smpc_uncertain", ['controller.formulation="normal"'])
    b = sc.build()
    ctrl = b.controller
    q = np.array([0.1, -0.5, 0.1, 0.6, 0.1, 0.2, 0.1])
    qd = np.linspace(-0.2, 0.2, 7)
    ctrl.reset(Measurement(0.0, q, qd))
    ctrl.step(Measurement(0.0, q, qd))
    qp: QP = ctrl.qp
    x = ctrl.signals["v_eq"]
    eq = qp.is_equality
    assert eq.sum() == 3
    np.testing.assert_allclose(qp.A[eq] @ x, qp.lbA[eq], atol=1e-9)
    chk = qp.check(x)
    assert chk["stationarity_signed"] <= 1e-6 * chk["scale"]


def test_infeasible_constraints_fall_back_with_an_event_and_finite_torques():
    """Orientation hold (3 rows) + joints 1-5 locked (5 rows) on 7 joints is over-determined:
    the QP is infeasible once anything moves. The run completes, every torque is finite, and
    the fallback is reported as events."""
    res, m, _ = run("fig4_1_smpc_uncertain", "controller.locked_joints=[1, 2, 3, 4, 5]",
                    "duration=0.5")
    assert res.success
    assert np.all(np.isfinite(res.tau_cmd))
    kinds = {e["kind"] for e in res.meta["events"]}
    assert "qp_fallback" in kinds
    assert res.signals["qp_fallback"].max() == 1.0


def test_hierarchical_formulation_has_the_weighted_optimum():
    """The well-conditioned hierarchical QP (impedance rows as equalities, identity Hessian)
    and the thesis's 1e10-weighted QP solved in factored form give the same v_eq (to 1e-6
    relative) on random states with orientation hold, and the same whole run (q to 1e-8).
    Where the impedance cannot hold (step 1 infeasible) the hierarchical formulation's step
    2 is the weighted problem in closed form; where daqp fails that problem (and the
    factored chain lets the orientation hold give way, or takes its last resort: 3 of the
    20 states) the closed form's answer keeps every constraint and is the exact optimum
    (test_step_reference's exact-arithmetic reference, certified by its KKT conditions) to
    1e-8."""
    from test_step_reference import _exact_step_two
    rng = np.random.default_rng(7)
    builds = {f: load_scenario("fig4_1_smpc_uncertain", [f'controller.formulation="{f}"'])
              .build() for f in ("hierarchical", "factored")}
    st_h = builds["hierarchical"].controller.stack
    solve, seen = st_h.solve, {}

    def spy(s):
        seen["s"] = s
        return solve(s)

    daqp_failed = 0
    for _ in range(20):
        q = rng.uniform(-0.8, 0.8, 7)
        qd = rng.uniform(-0.5, 0.5, 7)
        out, fell_back, answered_two = {}, False, False
        for f, b in builds.items():
            c = b.controller
            # through the stack's solve, to see its state (the compiled step gives the same
            # torques: tests/test_native_step.py)
            c.native_step = False
            c.stack.solve = spy if f == "hierarchical" else c.stack.solve
            c.reset(Measurement(0.0, q, qd))
            twos = c.stack.step_two_hits
            c.step(Measurement(0.0, q, qd))
            out[f] = c.signals["v_eq"].copy()
            if f == "factored":
                fell_back = c.stack.fallback
            else:
                answered_two = c.stack.step_two_hits > twos
        scale = 1 + np.abs(out["factored"]).max()
        if np.abs(out["hierarchical"] - out["factored"]).max() < 1e-6 * scale:
            continue  # (also where both took the same fallback)
        assert fell_back  # otherwise they agree
        daqp_failed += 1
        assert answered_two and not st_h.fallback
        v, _ = _exact_step_two(st_h, seen["s"])  # (certified there)
        assert np.abs(out["hierarchical"] - v).max() < 1e-8 * (1 + np.abs(v).max())
    assert daqp_failed <= 5  # (measured: 3 of 20)
    a = run("fig4_1_smpc_uncertain")[0]
    b = run("fig4_1_smpc_uncertain", 'controller.formulation="factored"')[0]
    assert np.abs(a.q - b.q).max() < 1e-8
