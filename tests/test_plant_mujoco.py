"""The plant against an independent engine: MuJoCo, loaded from the same URDF.

Free motion of yumi_left under gravity for 0.5 s (zero torque, no friction, no end stop
touched), from rest and from a moving start: the plant at its default integration settings
must stay within 1e-4 rad of MuJoCo integrated with RK4 at a fine step.
"""

import numpy as np
import pinocchio as pin
import pytest

from opspace.plant import Plant
from opspace.plant.mujoco_plant import mujoco_model
from opspace.robots import ROBOTS, load_robot
from opspace.sim.scenario import TOP

mujoco = pytest.importorskip("mujoco")

Ts, T = 0.001, 0.5
#: a configuration whose 0.5 s free fall (from rest and at 0.5 rad/s) stays > 0.17 rad inside
#: every joint limit, so no end stop (0.03 rad past the limits) is ever near
Q0 = np.array([0.4, -1.0, -0.4, -0.9, 1.6, 1.1, -1.8])
#: the accuracy the plant promises at its default settings [rad]
TOL = 1e-4


def _mujoco_model(dt: float):
    """yumi_left's URDF as MuJoCo reads it (:func:`opspace.plant.mujoco_plant.mujoco_model`:
    no visuals, fixed links kept as bodies, the URDF's inertials as given; no joint damping,
    armature, friction loss, limits or contacts); RK4 at ``dt``."""
    return mujoco_model(ROBOTS["yumi_left"].urdf, timestep=dt, integrator="rk4")


def _mujoco_run(mj, q0, qd0) -> np.ndarray:
    """Joint positions at the end of every 1 ms period over T, (500, 7)."""
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:] = q0, qd0
    per = round(Ts / mj.opt.timestep)
    out = np.empty((round(T / Ts), mj.nq))
    for k in range(out.shape[0]):
        mujoco.mj_step(mj, d, nstep=per)
        out[k] = d.qpos
    return out


def _plant_run(model, q0, qd0, substeps=None) -> np.ndarray:
    kw = {} if substeps is None else {"substeps": substeps}
    p = Plant(model, Ts, q0=q0, qd0=qd0, hold_initial=False, friction=False, **kw)
    out = np.empty((round(T / Ts), model.n))
    for k in range(out.shape[0]):
        p.advance(np.zeros(model.n))
        out[k] = p.q
    assert p.events == []  # no end stop touched
    return out


@pytest.fixture(scope="module")
def setup():
    model = load_robot("yumi_left", with_friction=False)
    mj = _mujoco_model(2e-5)
    # the same robot: joints in the same order, same gravity, nothing added
    names = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(mj.njnt)]
    assert names == model.joint_names
    np.testing.assert_array_equal(mj.opt.gravity, model.model.gravity.linear)
    # and the same dynamics at one state: MuJoCo's inverse dynamics, qacc = 0 and unit
    # vectors, give the bias C qd + g and the columns of B (agreement to rounding)
    q, qd = Q0, np.full(7, 0.3)
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:] = q, qd

    def inverse(qacc):
        d.qacc[:] = qacc
        mujoco.mj_inverse(mj, d)
        return d.qfrc_inverse.copy()

    bias = inverse(np.zeros(7))
    B = np.column_stack([inverse(e) - bias for e in np.eye(7)])
    np.testing.assert_allclose(B, model.mass_matrix(q), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(bias, pin.nonLinearEffects(model.model, model.data, q, qd),
                               rtol=1e-9, atol=1e-10)
    return model, mj


@pytest.mark.parametrize("qd0", [0.0, 0.5], ids=["from_rest", "moving"])
def test_default_plant_matches_mujoco(setup, qd0):
    """Max |q_plant - q_mujoco| over 0.5 s <= 1e-4 rad at the plant's default sub-steps and
    at the scenarios' default. The reference is checked converged: MuJoCo at 2e-5 s and at
    4e-5 s agree to < 1e-9 rad (RK4: the error ratio is 16, so the 2e-5 s run is ~1e-10
    from the exact motion)."""
    model, mj = setup
    qd = np.full(7, qd0)
    ref = _mujoco_run(mj, Q0, qd)
    coarse = _mujoco_run(_mujoco_model(4e-5), Q0, qd)
    assert np.abs(ref - coarse).max() < 1e-9
    clearance = min((ref - model.q_min).min(), (model.q_max - ref).min())
    assert clearance > 0.1  # far from every stop
    scenario_default = next(f.default for f in TOP if f.name == "substeps")
    for substeps in sorted({Plant.DEFAULT_SUBSTEPS, scenario_default}):
        err = np.abs(_plant_run(model, Q0, qd, substeps) - ref).max()
        assert err <= TOL, (substeps, err)
    # the constructor's default is the one checked first
    np.testing.assert_array_equal(_plant_run(model, Q0, qd),
                                  _plant_run(model, Q0, qd, Plant.DEFAULT_SUBSTEPS))
