"""Truth and belief are built apart.

The plant's model (the truth) and the controller's (the belief) come from the same robot
description, and neither holds an array, a Pinocchio model or a Pinocchio data object of the
other. For every controller type of :data:`opspace.control.registry.CONTROLLERS`:

* no ndarray reachable from the belief (or from the controller) shares memory with one
  reachable from the truth (or from the plant), nor with the robot catalogue's;
* every model quantity of the truth poisoned after building (inertias, friction, joint and
  frame placements, gravity, limits, R_ref, n_scale, every float array it holds) leaves
  the controller's torques for a fixed sequence of measurements bit-identical;
* the belief poisoned the same way leaves the plant's motion under a fixed torque sequence
  bit-identical.

"Bit-identical" (``assert_array_equal``, no tolerance): the compared computations are the
same floating-point operations on the same inputs; any difference means a shared input.
"""

from __future__ import annotations

import inspect
import types
import warnings

import numpy as np
import pinocchio as pin
import pytest

from opspace.control.registry import CONTROLLERS
from opspace.core.declared import SLOT_PREFIX as DECLARED_SLOT
from opspace.core.model import RobotModel
from opspace.robots import ROBOTS
from opspace.sim.scenario import Scenario, load_scenario

#: a small scenario per controller type, chosen to make the belief use as much of the model
#: as the type can: true friction with a scaled friction belief and friction compensation,
#: a mass error, Euler angles relative to the start pose (R_ref), a delay with prediction
FRICTION = ["plant.friction=true", 'model.friction="scaled"', "model.friction_scale=0.95",
            "model.mass_scale=1.1"]
SCENARIOS: dict[str, tuple] = {
    "inverse_dynamics": ("fig2_4b_id_uncertain",
                         [*FRICTION, "controller.friction_compensation=true"]),
    "joint_smc": ("fig3_4_predictive_smc",
                  [*FRICTION, "controller.friction_compensation=true"]),
    "opspace_smpc": ("fig4_14_smpc_friction", ["model.mass_scale=1.1"]),
    "joint_smc3": ("fig5_5_smc3", ["model.mass_scale=1.1", 'plant.filter="F2"',
                                   'model.filter="F1"']),
    "opspace_smpc3": ("fig5_15_smpc3_friction", ["model.mass_scale=1.1"]),
    "gravity_compensation": ({"name": "float", "robot": {"name": "yumi_left"},
                              "plant": {"friction": True, "delay": 1},
                              "model": {"n_scale": 0.9, "friction": "scaled"},
                              "controller": {"type": "gravity_compensation"}}, []),
    "cartesian_impedance": ("panda_cartesian_impedance", ["model.mass_scale=1.1"]),
}
#: more cases: a reduced (frozen-joint) model from example-robot-data, locked joints
EXTRA = {
    "opspace_smpc/panda_frozen_fingers": ("panda_smpc", ["model.mass_scale=1.1"]),
    "opspace_smpc/locked_joints": ("fig4_5_smpc_delay_locked", []),
    "opspace_smpc/filter_fl": ("fig5_7_smpc_fl", ["model.mass_scale=1.1"]),
}
STEPS = 40  # control steps of the fixed sequences: past the delay line and the predictor's
#             start-up, with the reference moving


def _build(source, overrides):
    if isinstance(source, dict):
        return Scenario(source).build()
    return load_scenario(source, overrides).build()


# -- walking an object graph for its arrays -------------------------------------------------
_SCALARS = (str, bytes, bool, int, float, complex, type(None), np.generic, type,
            types.ModuleType)


class _Arrays(list):
    """A list of ``(path, array)`` that keeps the objects walked alive (``keep``)."""

    keep: dict


def _is_pinocchio(obj) -> bool:
    return type(obj).__module__.startswith("pinocchio")


def arrays(root, max_depth: int = 8) -> list[tuple[str, np.ndarray]]:
    """Every ndarray reachable from ``root`` through instance attributes, dataclass fields,
    dicts, lists and tuples, and the (non-callable) attributes and items of Pinocchio
    objects, as ``(path, array)``. Pinocchio returns a new wrapper (and a new numpy view of
    the C++ memory) at every access, so its objects are walked to ``max_depth``; every object
    visited is kept alive in ``keep`` so that no address is reused while the lists are
    compared."""
    out = _Arrays()
    seen: dict[int, object] = {}

    def walk(obj, path, depth):
        if isinstance(obj, np.ndarray):
            if obj.dtype == object:
                for i, x in enumerate(obj.flat):
                    walk(x, f"{path}[{i}]", depth + 1)
            else:
                out.append((path, obj))
            return
        if isinstance(obj, _SCALARS) or inspect.isroutine(obj) or depth > max_depth \
                or id(obj) in seen:
            return
        seen[id(obj)] = obj
        if isinstance(obj, dict):
            for k, v in obj.items():
                walk(v, f"{path}[{k!r}]", depth + 1)
        elif isinstance(obj, list | tuple | set | frozenset):
            for i, v in enumerate(obj):
                walk(v, f"{path}[{i}]", depth + 1)
        elif _is_pinocchio(obj):
            if hasattr(obj, "__len__") and hasattr(obj, "__getitem__"):
                for i in range(len(obj)):
                    walk(obj[i], f"{path}[{i}]", depth + 1)
            for name in dir(obj):
                if name.startswith("_"):
                    continue
                try:
                    with warnings.catch_warnings():  # deprecated aliases (Frame.parent...)
                        warnings.simplefilter("ignore", DeprecationWarning)
                        v = getattr(obj, name)
                except Exception:  # noqa: BLE001 - a property that needs arguments etc.
                    continue
                walk(v, f"{path}.{name}", depth + 1)
        elif hasattr(obj, "__dict__"):
            for k, v in vars(obj).items():  # (a declared attribute by its own name)
                walk(v, f"{path}.{k.removeprefix(DECLARED_SLOT)}", depth + 1)
    walk(root, "", 0)
    out.keep = seen  # the visited objects live as long as the list (see the docstring)
    return out


def _bounds(a: np.ndarray) -> tuple[int, int]:
    return np.lib.array_utils.byte_bounds(a)


def shared(a_list, b_list) -> list[tuple[str, str]]:
    """Pairs ``(path in a, path in b)`` of arrays that share memory (``np.shares_memory``,
    exact), checked only for pairs whose byte ranges overlap (the rest cannot share)."""
    a_list = [(p, a) for p, a in a_list if a.size]
    b_list = [(p, b) for p, b in b_list if b.size]
    if not a_list or not b_list:
        return []
    blo, bhi = np.array([_bounds(b) for _, b in b_list]).T
    pairs = []
    for pa, a in a_list:
        lo, hi = _bounds(a)
        for j in np.flatnonzero((blo < hi) & (lo < bhi)):
            if np.shares_memory(a, b_list[j][1]):
                pairs.append((pa, b_list[j][0]))
    return pairs


def test_the_walker_finds_shared_memory():
    """The checks below are only as good as the walker: it must reach the arrays of the
    Pinocchio model (limits, inertias, placements) and see a view as shared."""
    m = ROBOTS["planar2"].load()
    got = dict(arrays(m))
    for path in (".model.lowerPositionLimit", ".model.effortLimit", ".model.inertias[1].lever",
                 ".model.jointPlacements[1].translation", ".model.frames[1].placement.rotation",
                 ".model.gravity.linear", ".R_ref", ".friction_params.tc"):
        assert path in got, path
    other = {"view": m.R_ref[1:], "limits": m.model.effortLimit}
    found = {p for _, p in shared(arrays(m), arrays(other))}
    assert found == {"['view']", "['limits']"}
    assert not shared(arrays(m), arrays(ROBOTS["planar2"].load()))


# -- poisoning ------------------------------------------------------------------------------
def poison(model: RobotModel) -> None:
    """Overwrite every model quantity of ``model`` in place with NaN: the Pinocchio model's
    inertias (mass, lever; the rotational inertia times 1e6), joint placements, frame
    placements, gravity, position/velocity/effort limits, then every float array reachable
    from the model (its friction parameters and friction model, R_ref, the Pinocchio model's
    and data's arrays), and n_scale."""
    m, nan = model.model, np.nan
    for i in range(1, m.njoints):
        I = m.inertias[i]
        # Pinocchio refuses a NaN rotational inertia (not symmetric): a wrong finite one
        m.inertias[i] = pin.Inertia(nan, I.lever * nan, I.inertia * 1e6)
        m.jointPlacements[i] = pin.SE3(m.jointPlacements[i].rotation * nan,
                                       m.jointPlacements[i].translation * nan)
    for f in m.frames:
        f.placement = pin.SE3(f.placement.rotation * nan, f.placement.translation * nan)
    m.gravity = pin.Motion(np.full(3, nan), np.full(3, nan))
    for name in ("lowerPositionLimit", "upperPositionLimit", "velocityLimit", "effortLimit"):
        setattr(m, name, np.full(m.nv, nan))
    for _, a in arrays(model):
        if a.dtype.kind == "f" and a.flags.writeable:
            a[...] = nan
    model.n_scale = nan
    model.model_changed()  # the compiled twin is a copy: rebuilt from the poisoned model


def _assert_poisoned(model: RobotModel, q: np.ndarray) -> None:
    qd = np.full(model.n, 0.3)
    assert not np.any(np.isfinite(model.nonlinear_effects(q, qd)))
    assert not np.any(np.isfinite(model.mass_matrix(q)))
    assert not np.any(np.isfinite(model.pose(q)))
    for lim in (model.q_min, model.q_max, model.qd_max, model.effort_max, model.R_ref):
        assert not np.any(np.isfinite(lim))
    if model.friction is not None:
        assert not np.any(np.isfinite(model.friction_torque(q, qd)))


def _closed_loop(built):
    """A fixed sequence of measurements and torques: ``STEPS`` steps of the built closed
    loop, started as :func:`opspace.sim.simulate.simulate` starts it. Also the plant's motion:
    (q, qd, tau_m) after each step."""
    plant, ctrl = built.plant, built.controller
    plant.reset()
    m0 = plant.measure()
    ctrl.reset(m0)
    meas, taus, motion = [], [], []
    for _ in range(STEPS):
        m = plant.measure()
        tau = ctrl.step(m)
        plant.advance(tau)
        meas.append(m)
        taus.append(tau.copy())
        motion.append(np.concatenate([plant.q, plant.qd, plant.tau_m]))
    assert np.all(np.isfinite(taus)) and np.all(np.isfinite(motion))
    return m0, meas, np.array(taus), np.array(motion)


CASES = {**{k: SCENARIOS.get(k) for k in CONTROLLERS}, **EXTRA}


@pytest.fixture(params=sorted(CASES), scope="module")
def case(request):
    if CASES[request.param] is None:
        pytest.fail(f"controller type {request.param!r} has no scenario in "
                    "tests/test_truth_belief.py SCENARIOS: add one")
    return CASES[request.param]


def test_belief_and_truth_share_no_array(case):
    built = _build(*case)
    truth, belief = built.truth, built.belief
    assert built.plant.model is truth and built.controller.model is belief
    assert belief.model is not truth.model and belief.data is not truth.data
    t_arr, b_arr = arrays(truth), arrays(belief)
    assert len(t_arr) > 100 and len(b_arr) > 100  # the walk reached Pinocchio's arrays
    assert not shared(b_arr, t_arr)
    # nor does the controller (its own arrays, its tasks, constraints, predictor...) with
    # the plant (which holds the truth), nor either with the catalogue's robot
    assert not shared(arrays(built.controller), arrays(built.plant))
    spec = ROBOTS[truth.name]
    assert not shared(arrays(built.plant) + arrays(built.controller), arrays(spec))


def test_poisoned_truth_leaves_the_controller_unchanged(case):
    clean = _build(*case)
    m0, meas, taus, _ = _closed_loop(clean)
    spec_friction = ROBOTS[clean.truth.name].friction
    spec_before = None if spec_friction is None else spec_friction.tc.copy()

    built = _build(*case)
    assert not shared(arrays(built.controller), arrays(built.plant))  # before poisoning
    poison(built.truth)
    _assert_poisoned(built.truth, meas[0].q)
    ctrl = built.controller
    ctrl.reset(m0)
    again = np.array([ctrl.step(m) for m in meas])
    np.testing.assert_array_equal(again, taus)
    if spec_friction is not None:  # the catalogue's friction is not the truth's either
        np.testing.assert_array_equal(spec_friction.tc, spec_before)


def test_poisoned_belief_leaves_the_plant_unchanged(case):
    clean = _build(*case)
    _, _, taus, motion = _closed_loop(clean)

    built = _build(*case)
    assert not shared(arrays(built.plant), arrays(built.controller))
    poison(built.belief)
    _assert_poisoned(built.belief, built.plant.q0)
    plant = built.plant
    plant.reset()
    again = []
    for tau in taus:
        plant.measure()
        plant.advance(tau)
        again.append(np.concatenate([plant.q, plant.qd, plant.tau_m]))
    np.testing.assert_array_equal(np.array(again), motion)


def test_built_models_are_not_mutated_descriptions():
    """The truth is complete when built: its R_ref is the start pose's orientation when
    ``robot.euler_reference = "initial"`` and its friction model is the plant's choice; the
    belief has the same R_ref (its own copy) and the friction the scenario gives it, also
    when the plant has none."""
    sc = load_scenario("fig4_14_smpc_friction", ["plant.friction=false"])
    b = sc.build()
    q0 = np.asarray(sc.data["robot"]["q0"])
    R0 = b.truth.replace().kinematics(q0).R
    np.testing.assert_array_equal(b.truth.R_ref, R0)
    np.testing.assert_array_equal(b.belief.R_ref, R0)
    assert b.truth.R_ref is not b.belief.R_ref
    assert b.truth.friction is None and b.truth.friction_params is None
    assert b.plant.friction is None
    np.testing.assert_array_equal(b.belief.friction_params.tc,
                                  0.95 * ROBOTS["yumi_left"].friction.tc)
    world = load_scenario("fig4_14_smpc_friction", ['robot.euler_reference="world"']).build()
    np.testing.assert_array_equal(world.truth.R_ref, np.eye(3))
    assert world.truth.friction is not None


def test_replace_returns_a_new_model_with_its_own_arrays(yumi):
    R = yumi.kinematics(np.full(7, 0.2)).R
    m = yumi.replace(R_ref=R, friction=None, name="other")
    assert m is not yumi and m.model is not yumi.model and m.data is not yumi.data
    assert m.friction is None and m.name == "other" and yumi.friction is not None
    np.testing.assert_array_equal(m.R_ref, R)
    assert not np.shares_memory(m.R_ref, R)
    np.testing.assert_array_equal(yumi.R_ref, np.eye(3))
    same = yumi.replace()
    q, qd = np.full(7, 0.1), np.full(7, -0.2)
    np.testing.assert_array_equal(same.nonlinear_effects(q, qd), yumi.nonlinear_effects(q, qd))
    np.testing.assert_array_equal(same.friction_torque(q, qd), yumi.friction_torque(q, qd))
    assert not shared(arrays(same), arrays(yumi))
    with pytest.raises(TypeError):
        yumi.replace(mass=2.0)


def test_perturbed_keeps_the_description(yumi):
    """The belief describes the same robot: frame, name, R_ref, frozen joints (a copy)."""
    red = yumi.with_frozen_joints(["yumi_joint_7_l"], [0.3])
    b = red.perturbed(n_scale=0.9, mass_scale=1.1, friction_scale=0.95)
    assert (b.name, b.ee_frame, b.n) == (red.name, red.ee_frame, 6)
    assert b.frozen == red.frozen == {"yumi_joint_7_l": 0.3} and b.frozen is not red.frozen
    a, b2 = (RobotModel(red.model, red.ee_frame) for _ in range(2))
    assert a.frozen == {} and a.frozen is not b2.frozen
    assert not shared(arrays(b), arrays(red))
