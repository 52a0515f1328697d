"""The plant protocol and its second engine, :class:`opspace.plant.mujoco_plant.MujocoPlant`.

(1) both plants satisfy :class:`PlantProtocol`; (2) free motion, a wrench and a torque filter
on the two engines agree at their default settings; (3) the default scenario and C1, C6, C7
give the same tracking metrics on both engines, within bounds stated with their reasons; (4)
``plant.engine = "mujoco"`` runs every catalogue scenario (a smoke test).
"""

import numpy as np
import pytest

from opspace.core.errors import ScenarioError
from opspace.plant import (
    NAMED_FILTERS,
    MujocoPlant,
    Plant,
    PlantProtocol,
    TorqueFilter,
    Wrench,
)
from opspace.robots import ROBOTS, load_robot
from opspace.sim.scenario import catalogue, load_scenario
from opspace.sim.simulate import run_scenario

pytest.importorskip("mujoco")

Ts = 0.001
#: as tests/test_plant_mujoco.py: 0.5 s of free fall from here stays > 0.17 rad inside every
#: joint limit, no end stop is touched
Q0 = np.array([0.4, -1.0, -0.4, -0.9, 1.6, 1.1, -1.8])
URDF = ROBOTS["yumi_left"].urdf


@pytest.fixture(scope="module")
def model():
    return load_robot("yumi_left", with_friction=False)


def _pair(model, **kw):
    return (Plant(model, Ts, friction=False, **kw),
            MujocoPlant(model, Ts, urdf=URDF, friction=False, **kw))


def test_both_plants_satisfy_the_protocol(model):
    own, mj = _pair(model)
    assert isinstance(own, PlantProtocol)
    assert isinstance(mj, PlantProtocol)

    class NoAdvance:  # the check is real: a plant without advance() is not one
        Ts, n, t, q, qd, tau_m, events, model = 0.001, 7, 0.0, None, None, None, [], None

        def reset(self): ...

        def measure(self): ...

        def wrench_now(self): ...

    assert not isinstance(NoAdvance(), PlantProtocol)


@pytest.mark.parametrize("qd0", [0.0, 0.5], ids=["from_rest", "moving"])
def test_free_motion_agrees(model, qd0):
    """0.5 s of free fall (zero torque, no friction) at both engines' default settings:
    within 1e-4 rad (the accuracy tests/test_plant_mujoco.py asks of the own plant against a
    converged MuJoCo run). Measured: 2.2e-9 rad from rest, 1.4e-9 moving (MuJoCo RK4 at
    1e-4 s vs the own plant's RK4 at 5e-4 s)."""
    own, mj = _pair(model, q0=Q0, qd0=np.full(7, qd0), hold_initial=False)
    err = 0.0
    for _ in range(500):
        own.advance(np.zeros(7))
        mj.advance(np.zeros(7))
        err = max(err, float(np.abs(own.q - mj.q).max()))
        assert own.t == mj.t
    assert own.events == [] and mj.events == []
    assert err <= 1e-4, err
    np.testing.assert_allclose(mj.qd, own.qd, atol=1e-3)


def _held(model, p, steps=300):
    """``steps`` periods of computed-torque hold of Q0 (no stop near); returns q (steps, 7)."""
    out = np.empty((steps, 7))
    for k in range(steps):
        tau = model.gravity(p.q) + model.mass_matrix(p.q) @ (100 * (Q0 - p.q) - 20 * p.qd) \
            + 0.01 * np.sin(20 * k * Ts)
        p.advance(tau)
        out[k] = p.q
    return out


def test_wrench_delay_and_filter_agree(model):
    """The torque channel and the wrench around MuJoCo are the own plant's: with a constant
    end-effector wrench (force and moment, as ``xfrc_applied`` on the flange's body) the two
    engines agree to 1e-8 rad over 0.3 s (measured 5.9e-11: MuJoCo applies it at every RK4
    stage, as the own plant does); with a 2-step delay and the filter F1 or F2 to 1e-5 rad
    (measured 3.5e-7 and 1.9e-7: MuJoCo holds the filtered torque over each 0.1 ms step at
    its trapezoidal mean, 2nd order, where the own plant evaluates it at every stage)."""
    w = Wrench([4.0, -2.0, 3.0, 0.01, 0.02, -0.01])
    runs = [_held(model, p) for p in _pair(model, q0=Q0, qd0=np.full(7, 0.2), wrench=w,
                                           hold_initial=False)]
    assert np.abs(runs[0] - runs[1]).max() <= 1e-8
    for name in ("F1", "F2"):
        plants = [cls(model, Ts, friction=False, q0=Q0, qd0=np.full(7, 0.2), delay=2,
                      torque_filter=TorqueFilter(*NAMED_FILTERS[name], 7), **kw)
                  for cls, kw in ((Plant, {}), (MujocoPlant, {"urdf": URDF}))]
        runs = [_held(model, p) for p in plants]
        assert np.abs(runs[0] - runs[1]).max() <= 1e-5, name
        assert plants[1].events == []


def test_hold_initial_holds_through_the_delay(model):
    """The torque channel starts full of MuJoCo's own gravity torque at q0: with a 3-step
    delay and zero command the arm does not drop for 3 periods (moves < 1e-9 rad), as on the
    own plant."""
    p = MujocoPlant(model, Ts, urdf=URDF, friction=False, q0=Q0, delay=3)
    for _ in range(3):
        p.advance(np.zeros(7))
    assert np.abs(p.q - Q0).max() < 1e-9
    p.reset()
    assert p.t == 0.0 and np.array_equal(p.q, Q0)


def test_frozen_joints_are_frozen_in_mujoco():
    """A frozen joint is a fixed joint of MuJoCo's robot at its frozen value: yumi_left with
    joints 3 and 5 frozen has the Pinocchio reduced model's mass matrix and bias forces to
    rounding (the Panda's frozen fingers the same, in the smoke test below)."""
    import mujoco

    from opspace.plant.mujoco_plant import mujoco_model

    full = load_robot("yumi_left", with_friction=False)
    red = full.with_frozen_joints([full.joint_names[2], full.joint_names[4]], [0.3, -0.7])
    m = mujoco_model(URDF, red.frozen)
    d = mujoco.MjData(m)
    assert m.nv == 5
    q, qd = np.array([0.4, -1.0, -0.9, 1.1, -1.8]), np.full(5, 0.3)
    d.qpos[:], d.qvel[:] = q, qd
    mujoco.mj_forward(m, d)
    B = np.zeros((5, 5))
    mujoco.mj_fullM(m, d, B)
    np.testing.assert_allclose(B, red.mass_matrix(q), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(d.qfrc_bias, red.nonlinear_effects(q, qd), rtol=1e-9,
                               atol=1e-10)


def test_engine_is_validated():
    with pytest.raises(ScenarioError, match="plant.engine"):
        load_scenario("fig2_4a_id_exact", ['plant.engine="bullet"'])


def _metrics(name, engine, extra):
    res, built = run_scenario(name, [f'plant.engine="{engine}"', *extra])
    assert res.meta["success"], res.meta["message"]
    m = res.meta["metrics"]
    return (np.asarray(m["tracking"]["max_abs"]), np.asarray(m["tracking"]["rms"]),
            m["verdict"], built)


def _verdict(v):
    return v["verdict"] if isinstance(v, dict) else v


def test_default_scenario_agrees_on_both_engines():
    """The default scenario (friction, 2-step delay, SMPC), 1.5 s: tracking max and RMS per
    coordinate within 5% on MuJoCo (the issue asks 20%). Not to rounding: the friction is
    integrated differently (MuJoCo: Euler implicit in the band's slope at 1e-4 s, first
    order; own: ROS34PW2 at 5e-4 s), and the friction-driven wrist chatter is sensitive to
    it; both runs are ~1.5e-4 rad from MuJoCo at 2.5e-5 s. Measured: max 27.90 / 10.53 /
    24.11 mm (own) vs 27.86 / 10.53 / 24.11 mm (MuJoCo), RMS within 0.1%."""
    own = _metrics("fig4_14_smpc_friction", "own", ["duration=1.5"])
    mj = _metrics("fig4_14_smpc_friction", "mujoco", ["duration=1.5"])
    assert isinstance(mj[3].plant, MujocoPlant) and mj[3].plant.integrator == "euler"
    np.testing.assert_allclose(mj[0], own[0], rtol=0.05)
    np.testing.assert_allclose(mj[1], own[1], rtol=0.05)
    assert _verdict(mj[2]) == _verdict(own[2]) == "ok"


@pytest.mark.parametrize("name, duration", [("fig2_4b_id_uncertain", 4.0),
                                            ("fig3_4_predictive_smc", 1.5),
                                            ("fig4_1_smpc_uncertain", 1.5)],
                         ids=["C1", "C6", "C7"])
def test_frictionless_claims_agree_on_both_engines(name, duration):
    """C1, C6, C7 (no friction, no end stop touched): tracking max and RMS within 1e-6
    relative (or 1e-9 absolute). Both engines integrate the same rigid-body model (checked
    to 1e-9 in tests/test_plant_mujoco.py) with RK4 to ~1e-9 rad; measured: agreement to
    < 1e-8 relative on every coordinate."""
    own = _metrics(name, "own", [f"duration={duration}"])
    mj = _metrics(name, "mujoco", [f"duration={duration}"])
    np.testing.assert_allclose(mj[0], own[0], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(mj[1], own[1], rtol=1e-6, atol=1e-9)
    assert _verdict(mj[2]) == _verdict(own[2])


def _no_filter(name):
    return load_scenario(name).data["plant"]["filter"] == "none"


@pytest.mark.parametrize("name", [n for n in catalogue() if _no_filter(n)])
def test_every_scenario_runs_on_mujoco(name):
    """Every catalogue scenario without a torque filter (all of them today) builds and runs
    50 ms on MuJoCo (its robot, frozen joints, wrench, friction) without an error."""
    res, built = run_scenario(name, ['plant.engine="mujoco"', "duration=0.05"])
    assert isinstance(built.plant, MujocoPlant)
    assert res.meta["success"], res.meta["message"]
    assert _verdict(res.meta["metrics"]["verdict"]) not in ("error", "diverged")


@pytest.mark.parametrize("j", [0, 3, 6], ids=["joint1", "joint4", "joint7"])
def test_end_stop_on_mujoco(model, j):
    """A joint leaving its limit at full speed under full effort (gravity compensated) hits
    MuJoCo's joint limit 0.03 rad past it: one contact episode, reported in the own plant's
    format, and a penetration below the own stops' promise OVERSHOOT = 0.02 rad (measured
    2.4e-3, 1.6e-3, 0.018 rad; the own plant: 2.9e-3, 5.9e-3, 1.0e-3)."""
    from opspace.plant.end_stops import OVERSHOOT

    q0 = Q0.copy()
    q0[j] = model.q_max[j]
    qd0 = np.zeros(7)
    qd0[j] = model.qd_max[j]
    p = MujocoPlant(model, Ts, urdf=URDF, friction=False, q0=q0, qd0=qd0)
    pen = -np.inf
    for _ in range(200):
        tau = model.gravity(p.q)
        tau[j] = model.effort_max[j]
        p.advance(tau)
        pen = max(pen, p.q[j] - model.q_max[j] - 0.03)
    assert 0 < pen < OVERSHOOT
    assert len(p.events) == 1
    ev = p.events[0]
    assert set(ev) == {"t", "kind", "joint", "side", "q"}
    assert (ev["kind"], ev["joint"], ev["side"]) == ("end_stop", j, "upper")
