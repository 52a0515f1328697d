"""The fast control step against the reference step on the states of every scenario: the fast
step is the default (every compiled path on: the op-space SMPC's whole step, the kinematics
pass, the task stack's step 1 and step 2, the joint-limit bounds, the filtered channel's
whole step), the reference the same controller with every compiled path that has a Python
reference off
(:func:`opspace.core.native.reference_path`: the Python code, with step 1's closed form by
its readable reference, tests/stack_reference.py, which tests/test_native_stack.py compares
with the compiled one and tests/test_step_reference.py's independent references check, and
daqp's QP chain for step 2).

At every step of a scenario's run (closed loop, 150 periods) the controller is copied just
before the step and the copy steps on the same measurement with the compiled paths off. The
run goes on with the fast step (two whole runs would part: a switching function turns a
rounding difference of ``sigma`` near zero into another sign, see test_step_reference). A
composite whose parts cannot be copied (the experiment's hand-over holds a Ruckig
generator once it runs) is compared from then on through the controllers inside it.

At every step the two torques agree to 1e-10 relative to ``max(1, |tau|)``, and the same
rows give way: where the QP's exact layers answer (step 1), and where the step goes to
daqp's weighted QP or relaxes a constraint (the compiled step hands these back: both are the
Python step, on kinematics that differ by rounding). Where the fast step answers step 2 in
closed form (the impedance giving way under the bounds, ``TaskStack._step_two``) the
reference solves it by daqp's weighted QP: the fast step's active set is certified as the
optimum's in exact arithmetic on the reference's rows, and the torques agree to daqp's
accuracy, 1e-8 (test_step_reference's ``TOL_QP``); where daqp failed that problem (a
constraint given way, or the last resort) there is nothing of the same problem to compare.
The one exemption: a step-2 state whose weighted optimum is set by the rounding of its rows,
detected as test_step_reference does, if the two part beyond the bound on it; at most 3 a
run (2 % of its steps: a sanity cap, each exempt state is checked to be one)."""

from __future__ import annotations

import copy
import threading

import numpy as np
import pytest
from stack_reference import StepOneReference
from test_step_reference import _stacks

from opspace.control.base import Controller
from opspace.core import native
from opspace.sim.scenario import catalogue, load_scenario
from opspace.sim.simulate import simulate

STEPS = 150  # control periods per scenario, as tests/test_step_reference.py
TOL = 1e-10  # fast vs reference torques, on the exact layers' steps
#: scenarios whose compared controller starts late [s]: the experiment's SMPC takes over
#: from the hand-over at 2.42 s
LATE_START = {"fig6_4_experiment": 2.45}



def _inner_controllers(ctrl):
    return [v for v in vars(ctrl).values() if isinstance(v, Controller)]


def _relaxed(ctrl) -> tuple:
    """The rows the controller's last QP gave way on (its stack's, if it has one)."""
    st = getattr(ctrl, "stack", None)
    return () if st is None else (tuple(st.relaxed), bool(st.fallback))


def _compare(ctrl, log, log_failed):
    fast_step = ctrl.step

    def both(meas):
        try:
            ref = copy.deepcopy(ctrl)
        except TypeError:  # a part that does not copy: compare the controllers inside
            ctrl.step = fast_step
            for c in _inner_controllers(ctrl):
                _compare(c, log, log_failed)
            return fast_step(meas)
        st_fast = getattr(ctrl, "stack", None)
        fast_twos = getattr(st_fast, "step_two_hits", 0)
        tau = fast_step(meas)
        st = getattr(ref, "stack", None)
        seen = {}
        if st is not None:  # the reference's QP state, for the conditioning test below
            solve = st.solve

            def spy(s_):
                seen["s"] = s_
                return solve(s_)

            st.solve = spy
        compiled_before = getattr(ref, "compiled_steps", 0)
        for st_ref in _stacks(ref):  # step 1 by its readable reference (the product's: QP)
            st_ref._step_one = StepOneReference(st_ref).step_one
        with native.reference_path():
            tau_ref = type(ref).step(ref, meas)
        # the reference really is the Python step: no compiled step, no core built (its
        # filtered channel, compiled only, is the channel's kernels either way)
        assert getattr(ref, "compiled_steps", 0) == compiled_before
        assert getattr(getattr(ref, "_kernel", None), "core", None) is None
        scale = max(1.0, float(np.abs(tau_ref).max()))
        err = float(np.abs(np.asarray(tau) - tau_ref).max()) / scale
        rel_ref, rel_fast = _relaxed(ref), _relaxed(ctrl)
        bounded, tol, same = True, TOL, rel_ref == rel_fast
        if st is not None and st_fast.step_two_hits > fast_twos and (err > TOL or not same):
            # the fast step answered step 2 in closed form, the reference by daqp's weighted
            # QP: the fast answer certified on the reference's rows in exact arithmetic
            # (test_step_reference._exact_step_two), then compared to daqp's accuracy,
            # exempt where that weighted problem is set by rounding; where daqp failed it
            # (a constraint gave way, or the last resort) there is no answer of the same
            # problem to compare with
            from test_step_reference import TOL_QP, _exact_step_two
            well = _exact_step_two(st_fast, seen["s"])[1]
            if rel_ref[1] and not rel_fast[1]:
                err, same = 0.0, True
                log_failed.append(meas.t)
            bounded, tol = well, TOL_QP
        log.append((err, bounded, same, meas.t, tol))
        return tau

    ctrl.step = both


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_fast_step_torques_match_the_reference_step(name):
    sc = load_scenario(name, [])
    b = sc.build()
    ctrl = b.controller
    log: list = []
    failed: list = []  # stamps where daqp failed the step 2 the fast step answered
    _compare(ctrl, log, failed)
    res = simulate(b.plant, ctrl, LATE_START.get(name, 0.0) + STEPS * sc.data["Ts"])
    assert res.meta["success"], res.meta.get("message")
    assert len(log) >= STEPS // 2, f"{name}: {len(log)} steps compared"
    err, bounded, same, t, tol = (np.array(c) for c in zip(*log, strict=True))
    assert same.all(), f"{name}: the rows that gave way differ at t = {t[~same][0]}"
    e = err[bounded] / tol[bounded]
    worst = int(e.argmax())
    assert e[worst] <= 1.0, (f"{name}: fast vs reference {err[bounded][worst]:.3g} "
                             f"(allowed {tol[bounded][worst]:.3g}) at t = {t[bounded][worst]}")
    assert (~bounded).sum() <= 3, f"{name}: {(~bounded).sum()} steps exempt"


@pytest.mark.parametrize("name", ["yumi_f2_smpc_fl", "showcase", "fig4_14_smpc_friction",
                                  "panda_smpc", "fig4_1_smpc_posture"])
def test_the_compiled_whole_step_answers_most_steps(name):
    """The op-space SMPC's compiled step (``OpSpaceSMPC._step_compiled``) answers a good
    share of the steps of these runs (the rest: a step that needs the QP, handed back to
    the Python step): the comparison above is not vacuous for them."""
    from opspace.control.opspace_smpc import OpSpaceSMPC

    sc = load_scenario(name, [])
    b = sc.build()
    ctrl = b.controller
    simulate(b.plant, ctrl, STEPS * sc.data["Ts"])
    smpc = [c for c in (ctrl, getattr(ctrl, "inner", None)) if isinstance(c, OpSpaceSMPC)]
    assert smpc, f"{name}: no op-space SMPC"
    assert smpc[0].compiled_steps >= STEPS // 5, (name, smpc[0].compiled_steps)


def _panda_smpc(**kw):
    """The panda_smpc scenario's plant with an op-space SMPC built here (position task)."""
    from opspace.control.opspace_smpc import OpSpaceSMPC
    from opspace.control.switching import Saturation

    b = load_scenario("panda_smpc", []).build()
    c = b.controller
    x_d = c.model.position(b.plant.q) + np.array([0.05, 0.0, -0.03])
    ctrl = OpSpaceSMPC(c.model, c.Ts, [0, 1, 2], 1.0, 20.0, 100.0, x_d,
                       Saturation(np.full(c.n, 5.0), 0.1), **kw)
    return b.plant, ctrl


def test_extra_constraints_take_the_python_step():
    """A constraint given as an extra (not by ``locked`` / ``hold_orientation``) is composed
    by the Python step: the compiled one takes only the constraints its constructor made."""
    from opspace.control.constraints import LockedJoints

    plant, ctrl = _panda_smpc(extra_constraints=(LockedJoints([6], 7, 3.0, 2.0, priority=0),))
    res = simulate(plant, ctrl, 0.05)
    assert res.meta["success"] and ctrl.compiled_steps == 0
    plant, ctrl = _panda_smpc()
    simulate(plant, ctrl, 0.05)
    assert ctrl.compiled_steps > 0  # the same controller without the extra: compiled


def test_a_velocity_task_of_another_period_takes_the_python_step():
    """The compiled step builds the velocity task's rows from the controller's period: a
    task whose ``Ts`` differs (set before the first step, or between steps) is left to the
    Python step, which uses the task's own rows."""
    plant, ctrl = _panda_smpc()
    ctrl.stack.tasks[-1].Ts = 2 * ctrl.Ts
    simulate(plant, ctrl, 0.02)
    assert ctrl.compiled_steps == 0
    plant, ctrl = _panda_smpc()
    fast_step = ctrl.step

    def step(meas):
        if abs(meas.t - 0.01) < 1e-9:
            ctrl.stack.tasks[-1].Ts = 2 * ctrl.Ts
        return fast_step(meas)

    ctrl.step = step
    simulate(plant, ctrl, 0.02)
    assert ctrl.compiled_steps == 10, ctrl.compiled_steps


def test_a_replaced_part_is_followed_by_the_compiled_step():
    """The compiled core copies the switching function's gains, the null-space surface, ...:
    a part replaced between steps rebuilds it, so the torques still equal the reference's."""
    from opspace.control.switching import Sign

    plant, ctrl = _panda_smpc()
    log: list = []
    fast_step = ctrl.step

    def step(meas):
        if abs(meas.t - 0.02) < 1e-9:
            ctrl.switching, ctrl.null_space = Sign(np.full(7, 5.0)), "none"
        ref = copy.deepcopy(ctrl)
        tau = fast_step(meas)
        compiled_before = ref.compiled_steps
        with native.reference_path():
            tau_ref = type(ref).step(ref, meas)
        assert ref.compiled_steps == compiled_before and ref._kernel.core is None
        log.append(float(np.abs(tau - tau_ref).max()) / max(1.0, float(np.abs(tau_ref).max())))
        return tau

    ctrl.step = step
    simulate(plant, ctrl, 0.04)
    assert ctrl.compiled_steps >= 30 and max(log) <= TOL, (ctrl.compiled_steps, max(log))


def _hold_poles(ctrl, l1: float) -> None:
    """The orientation hold's first pole, in the controller and its constraint alike (the
    compiled core takes the hold only where the two agree)."""
    ctrl.l1 = ctrl.stack.constraints[-1].l1 = l1


#: declared changes (opspace.core.declared) of parts the compiled core copies, each by
#: assignment between two steps
DECLARED_CHANGES = {
    "switching gains": lambda c: setattr(c.switching, "K", c.switching.K * 2.0),
    "the joint-velocity task's weight": lambda c: setattr(c.stack.tasks[1], "weight", 3.0),
    "the orientation hold's poles": lambda c: _hold_poles(c, 5.0),
    "the model's n_scale": lambda c: setattr(c.model, "n_scale", 0.8),
    "the null-space surface": lambda c: setattr(c, "null_space", "one_step"),
}


def _smpc3():
    """fig5_13_smpc3's plant and 3rd-order SMPC (its torques through the filtered channel's
    compiled pieces)."""
    b = load_scenario("fig5_13_smpc3", []).build()
    return b.plant, b.controller


#: changes of the 3rd-order SMPC: the model's n_scale is copied by the channel's core too
DECLARED_CHANGES_3 = {
    "the model's n_scale (order 3)": lambda c: setattr(c.model, "n_scale", 0.8),
    "the channel's outer loop (order 3)": lambda c: setattr(c.channel, "discrete", False),
    "the 3rd-order impedance (order 3)": lambda c: (setattr(c, "T", c.T * 2.0),
                                                    setattr(c.stack.tasks[0], "T", c.T)),
}


@pytest.mark.parametrize("change", [*DECLARED_CHANGES, *DECLARED_CHANGES_3])
def test_a_declared_change_rebuilds_the_core_and_nothing_else_does(change):
    """The compiled core is built once for a run (no step declares a change) and again
    after a declared attribute is assigned; the step after the change is the reference's
    step of the changed controller (for the 3rd-order law, whose torque is the filtered
    channel's, the channel's compiled pieces follow the change too)."""
    order3 = change in DECLARED_CHANGES_3
    plant, ctrl = _smpc3() if order3 else _panda_smpc(hold_orientation=True)
    # (fig5_13_smpc3's first 30 ms are answered by step 2: the change comes after them)
    t_change, t_end = (0.045, 0.06) if order3 else (0.015, 0.03)
    log: list = []
    fast_step = ctrl.step

    def step(meas):
        if abs(meas.t - t_change) < 1e-9:
            {**DECLARED_CHANGES, **DECLARED_CHANGES_3}[change](ctrl)
        ref = copy.deepcopy(ctrl)
        builds, compiled = ctrl._kernel.builds, ctrl.compiled_steps
        twos = ctrl.stack.step_two_hits
        tau = fast_step(meas)
        # (a step 2 answered in closed form is compared with daqp's in the catalogue test)
        if ctrl.compiled_steps > compiled and ctrl.stack.step_two_hits == twos:
            with native.reference_path():
                tau_ref = type(ref).step(ref, meas)
            err = float(np.abs(tau - tau_ref).max()) / max(1.0, float(np.abs(tau_ref).max()))
            log.append((meas.t, ctrl._kernel.builds - builds, err))
        return tau

    ctrl.step = step
    simulate(plant, ctrl, t_end)
    rebuilt = [t for t, b, _ in log if b]
    assert ctrl._kernel.builds == 2 and len(log) >= 10, (ctrl._kernel.builds, len(log))
    # (the first build at t = 0 is logged where that step was compiled)
    assert len(rebuilt) <= 2 and abs(rebuilt[-1] - t_change) < 1e-9, rebuilt
    assert max(e for _, _, e in log) <= TOL, log


def test_the_reference_path_is_scoped_to_its_block_and_context():
    """``native.reference_path()`` turns the compiled paths off inside its block only, and
    only in the context that opened it: another thread keeps them, and after the block
    (left normally, by an exception or nested) the same controller steps compiled again."""
    plant, ctrl = _panda_smpc()
    assert native.enabled()
    in_thread = []
    with native.reference_path():
        assert not native.enabled()
        with native.reference_path():
            assert not native.enabled()
        assert not native.enabled()  # the outer block still holds
        worker = threading.Thread(target=lambda: in_thread.append(native.enabled()))
        worker.start()
        worker.join()
        simulate(plant, ctrl, 0.01)
    assert in_thread == [True]
    assert ctrl.compiled_steps == 0 and ctrl._kernel.core is None
    assert native.enabled()
    with pytest.raises(RuntimeError), native.reference_path():
        raise RuntimeError
    assert native.enabled()
    simulate(plant, ctrl, 0.01)
    assert ctrl.compiled_steps > 0
