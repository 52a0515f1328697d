"""The Cartesian impedance baseline (franka_ros's cartesian_impedance_example_controller),
each property against a reference computed apart from the controller: Pinocchio's own frame
placement and finite differences of it for the kinematics, SciPy's rotations for the
orientation error, NumPy's SVD and pseudo-inverse for the null-space projector, a twin
controller without the limiter for the rate limit, and SciPy's root finder on the law's
rest equations for where a run must end."""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import root
from scipy.spatial.transform import Rotation

from opspace.cli.commands import main
from opspace.control.cartesian_impedance import (
    CartesianImpedance,
    orientation_error,
    quat_from_matrix,
)
from opspace.control.config import CartesianImpedanceConfig, config_from_section
from opspace.core.errors import ConfigError, ScenarioError
from opspace.core.measurement import Measurement
from opspace.robots import load_robot
from opspace.sim.scenario import Scenario, load_raw, load_scenario
from opspace.sim.simulate import simulate

Ts = 0.001
Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # the Panda's "ready" pose
X_D = np.array([0.4, 0.1, 0.55])  # panda_smpc's target, 15 cm from the start


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _placement(robot, q):
    """Pinocchio's own placement of the end-effector frame (not the library's pass)."""
    m = robot.model
    d = m.createData()
    pin.framesForwardKinematics(m, d, q)
    M = d.oMf[m.getFrameId(robot.ee_frame)]
    return M.translation.copy(), M.rotation.copy()


def _fd_jacobian(robot, q, h=1e-6):
    """The 6-D world-aligned Jacobian by central differences of the placement: positions,
    and the rotation vector of ``R(q + h) R(q - h)^T``."""
    J = np.zeros((6, robot.n))
    for i in range(robot.n):
        dq = np.zeros(robot.n)
        dq[i] = h
        (p1, R1), (p0, R0) = _placement(robot, q + dq), _placement(robot, q - dq)
        J[:3, i] = (p1 - p0) / (2 * h)
        J[3:, i] = Rotation.from_matrix(R1 @ R0.T).as_rotvec() / (2 * h)
    return J


def _quaternion_error(R, R_d):
    """The example's ``-R vec(q^-1 q_d)`` from SciPy's rotations, on the shortest path (the
    scalar part of ``q^-1 q_d`` is ``q . q_d``: the example's sign flip makes it >= 0)."""
    qe = (Rotation.from_matrix(R).inv() * Rotation.from_matrix(R_d)).as_quat()  # x y z w
    if qe[3] < 0:
        qe = -qe
    return -R @ qe[:3]


def _build(robot, **kw):
    cfg = CartesianImpedanceConfig(**{"x_d": X_D.tolist(), **kw})
    return cfg.build_with_impedance(robot, Ts=Ts, q0=Q0, task=["x", "y", "z"])


# -- (1) the task torque ----------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["quaternion", "axis_angle"])
def test_task_torque_at_rest_is_jt_minus_k_e(panda, kind):
    """qd = 0, no filter, no null space, no limiter: ``tau - g(q) = J^T (-K e)`` with J
    from finite differences of Pinocchio's placement, e from it and SciPy's rotations
    (the target: x_d and the start orientation), K per axis as configured."""
    K_trans, K_rot = [150.0, 200.0, 250.0], [8.0, 10.0, 12.0]
    ctrl, _ = _build(panda, K_trans=K_trans, K_rot=K_rot, nullspace_stiffness=0.0,
                     target_filter=0.0, delta_tau_max=0.0, orientation_error=kind)
    ctrl.reset(Measurement(0.0, Q0, np.zeros(7)))
    _, R0 = _placement(panda, Q0)
    rng = np.random.default_rng(3)
    for k in range(5):
        q = Q0 + 0.15 * rng.standard_normal(7)
        tau = ctrl.step(Measurement((k + 1) * Ts, q, np.zeros(7)))
        p, R = _placement(panda, q)
        if kind == "quaternion":
            e_rot = _quaternion_error(R, R0)
        else:  # the rotation vector of R R_d^T
            e_rot = Rotation.from_matrix(R @ R0.T).as_rotvec()
        e = np.concatenate([p - X_D, e_rot])
        K = np.concatenate([K_trans, K_rot])
        expected = _fd_jacobian(panda, q).T @ (-K * e)
        g = pin.computeGeneralizedGravity(panda.model, panda.model.createData(), q)
        np.testing.assert_allclose(tau - g, expected, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(ctrl.signals["e"], e, rtol=1e-9, atol=1e-12)
        assert abs(np.linalg.norm(e_rot)) > 1e-3  # the orientation part is exercised


def test_the_torque_includes_gravity_and_coriolis(panda):
    """The command is ``tau_d + g(q)`` (opspace's convention: the runtime takes the model's
    gravity off again for a robot that adds it) and ``tau_d`` has ``C(q, qd) qd`` in it
    (the example's ``coriolis``), or not with ``coriolis = false``."""
    on, _ = _build(panda, nullspace_stiffness=0.0, target_filter=0.0, delta_tau_max=0.0)
    off, _ = _build(panda, nullspace_stiffness=0.0, target_filter=0.0, delta_tau_max=0.0,
                    coriolis=False)
    q, qd = Q0 + 0.1, np.linspace(-0.5, 0.5, 7)
    m, d = panda.model, panda.model.createData()
    C_qd = pin.nonLinearEffects(m, d, q, qd) - pin.computeGeneralizedGravity(m, d, q)
    g = pin.computeGeneralizedGravity(m, d, q)
    for c in (on, off):
        c.reset(Measurement(0.0, Q0, np.zeros(7)))
    tau_on = on.step(Measurement(Ts, q, qd))
    tau_off = off.step(Measurement(Ts, q, qd))
    np.testing.assert_allclose(tau_on - tau_off, C_qd, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(tau_off - off.signals["tau_d"], g, rtol=1e-12, atol=1e-12)


# -- (2) the orientation error ----------------------------------------------------------------
@pytest.mark.parametrize("axis", [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, -2.0, 0.5]])
def test_orientation_error_of_a_small_rotation(axis):
    """The target rotated from the end-effector by a small angle ``a`` about the base-frame
    axis ``u``: the example's quaternion error is ``-sin(a/2) u`` (its vector part), i.e.
    ``-(a/2) u`` to first order; the axis-angle variant's ``-a u``. Either sign of either
    quaternion gives the same (the shortest path)."""
    u = np.asarray(axis) / np.linalg.norm(axis)
    R = Rotation.from_euler("zyx", [0.3, -0.7, 1.1]).as_matrix()
    for a in (1e-4, 1e-3, 1e-2, -1e-2):
        R_d = Rotation.from_rotvec(a * u).as_matrix() @ R
        q, q_d = quat_from_matrix(R), quat_from_matrix(R_d)
        for sq, sd in ((1, 1), (-1, 1), (1, -1)):
            e = orientation_error(R, sq * q, sd * q_d, "quaternion")
            np.testing.assert_allclose(e, -np.sin(a / 2) * u, atol=1e-15)
            np.testing.assert_allclose(e, -(a / 2) * u, atol=abs(a) ** 3)
            e = orientation_error(R, sq * q, sd * q_d, "axis_angle")
            np.testing.assert_allclose(e, -a * u, atol=1e-14)


def test_orientation_error_on_the_arm(panda):
    """On the Panda: joint 7 turned by ``d`` from the start turns the flange by ``d`` about
    joint 7's axis (Pinocchio's joint placement); the start orientation, the target, is
    then the end-effector's rotated by ``-d``: the controller's error is ``+(d/2) u``
    (quaternion) and ``+d u`` (axis-angle), to first order."""
    m = panda.model
    d = m.createData()
    pin.forwardKinematics(m, d, Q0)
    u = d.oMi[7].rotation[:, 2]  # panda_joint7 turns about its z axis
    delta = 1e-3
    q = Q0.copy()
    q[6] += delta
    for kind, gain in (("quaternion", 0.5), ("axis_angle", 1.0)):
        ctrl, _ = _build(panda, orientation_error=kind, target_filter=0.0)
        ctrl.reset(Measurement(0.0, Q0, np.zeros(7)))
        ctrl.step(Measurement(Ts, q, np.zeros(7)))
        np.testing.assert_allclose(ctrl.signals["e"][3:], gain * delta * u, atol=delta ** 2)


# -- (3) the null space -----------------------------------------------------------------------
def test_the_null_space_torque_makes_no_task_force_with_the_exact_projector(panda):
    """``pinv_damping = 0``: ``tau_null = (I - J^T pinv(J^T)) y`` has no task-space force,
    ``pinv(J^T) tau_null = 0`` (NumPy's pseudo-inverse, J from finite differences), and it
    is ``y`` less its part in the range of ``J^T``."""
    ctrl, _ = _build(panda, pinv_damping=0.0, target_filter=0.0, delta_tau_max=0.0,
                     nullspace_stiffness=4.0)
    ctrl.reset(Measurement(0.0, Q0, np.zeros(7)))
    rng = np.random.default_rng(5)
    for k in range(5):
        q, qd = Q0 + 0.2 * rng.standard_normal(7), rng.standard_normal(7)
        ctrl.step(Measurement((k + 1) * Ts, q, qd))
        tau_null = ctrl.signals["tau_null"]
        Jt = _fd_jacobian(panda, q).T
        y = 4.0 * (Q0 - q) - 2.0 * np.sqrt(4.0) * qd
        assert np.linalg.norm(np.linalg.pinv(Jt) @ tau_null) <= 1e-7 * np.linalg.norm(y)
        np.testing.assert_allclose(tau_null, y - Jt @ np.linalg.lstsq(Jt, y, rcond=None)[0],
                                   atol=1e-7 * np.linalg.norm(y))
        assert np.linalg.norm(tau_null) > 1e-2  # not vacuous: y's part off range(J^T)


def test_the_examples_damped_projector_leaks_by_lambda(panda):
    """The example's damped pseudo-inverse (lambda = 0.2): along each left singular
    vector ``u_i`` of ``J^T`` the null-space torque keeps ``lambda^2 / (s_i^2 +
    lambda^2)`` of ``y`` (so it does push on the task, most along the weakest directions),
    and none of it is lost off the range of ``J^T``."""
    lam = 0.2
    ctrl, _ = _build(panda, target_filter=0.0, delta_tau_max=0.0, nullspace_stiffness=2.0)
    assert ctrl.pinv_damping == lam
    ctrl.reset(Measurement(0.0, Q0, np.zeros(7)))
    q, qd = Q0 + 0.1, np.full(7, 0.2)
    ctrl.step(Measurement(Ts, q, qd))
    Jt = _fd_jacobian(panda, q).T
    U, s, _ = np.linalg.svd(Jt, full_matrices=True)
    y = 2.0 * (Q0 - q) - 2.0 * np.sqrt(2.0) * qd
    c, cy = U.T @ ctrl.signals["tau_null"], U.T @ y
    np.testing.assert_allclose(c[:6], lam ** 2 / (s ** 2 + lam ** 2) * cy[:6], atol=1e-7)
    np.testing.assert_allclose(c[6:], cy[6:], atol=1e-7)
    assert np.linalg.norm(np.linalg.pinv(Jt) @ ctrl.signals["tau_null"]) > 1e-3


# -- (4) the torque-rate limit ----------------------------------------------------------------
def test_a_target_step_is_rate_limited_and_counted():
    """No filter: the 15 cm target acts at once. Every period's ``tau_d`` (the command
    without gravity) moves by at most ``delta_tau_max`` from the last; the periods the
    limit acted in are those where the law without it (a twin without the limiter on the
    same measurements) is farther than that from the last command, and the counters count
    exactly them."""
    raw = copy.deepcopy(load_raw("panda_cartesian_impedance")[0])
    raw["controller"]["target_filter"] = 0.0
    raw["duration"] = 0.3
    b = Scenario(raw).build()
    ctrl = b.controller
    twin = copy.deepcopy(ctrl)
    twin.delta_tau_max = None
    seen = []
    step = ctrl.step

    def spy(meas):
        tau = step(meas)
        seen.append((meas, ctrl.signals["tau_d"].copy(), tau))
        return tau

    ctrl.step = spy
    res = simulate(b.plant, ctrl, raw["duration"])
    assert res.meta["success"]
    twin.reset(Measurement(0.0, res.q[0], res.qd[0]))
    prev, hits, joints = np.zeros(7), 0, np.zeros(7, dtype=int)
    g_model = b.belief.gravity
    for meas, tau_d, tau in seen:
        raw_d = twin.step(meas) - g_model(meas.q)
        assert np.all(np.abs(tau_d - prev) <= 1.0 + 1e-12)
        over = np.abs(raw_d - prev) > 1.0
        np.testing.assert_allclose(tau_d[~over], raw_d[~over], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(tau - tau_d, g_model(meas.q), rtol=1e-12, atol=1e-12)
        hits += bool(over.any())
        joints += over
        prev = tau_d
    assert hits >= 5  # the step needs several periods at 1 N m each
    assert ctrl.rate_limited_steps == hits
    np.testing.assert_array_equal(ctrl.rate_limited_joints, joints)
    assert res.signals["rate_limited"].sum() == hits
    # the command itself moves by at most delta_tau_max plus the change of g(q)
    dg = np.abs(np.diff([g_model(q) for q in res.q], axis=0))
    assert np.all(np.abs(np.diff(res.tau_cmd, axis=0)) <= 1.0 + dg + 1e-9)


def test_the_filter_moves_the_target_as_the_example(panda):
    """``p_f <- a p_t + (1 - a) p_f`` once per period, from the start pose, after the
    command (the first step acts about the start pose); the filtered target is what the
    ideal model follows (the target history)."""
    ctrl, imp = _build(panda)
    p0, _ = _placement(panda, Q0)
    ctrl.reset(Measurement(0.0, Q0, np.zeros(7)))
    p_f = p0.copy()
    for k in range(50):
        ctrl.step(Measurement((k + 1) * Ts, Q0, np.zeros(7)))
        np.testing.assert_allclose(ctrl.signals["x_f"], p_f, rtol=0, atol=1e-15)
        p_f = 0.005 * X_D + 0.995 * p_f
    t, D, K, x = ctrl.impedance_history()
    assert len(t) == 50 and t[0] == Ts
    np.testing.assert_allclose(x[0], p0, atol=1e-15)
    np.testing.assert_allclose(K, 200.0)
    np.testing.assert_allclose(D, 2.0 * np.sqrt(200.0))
    np.testing.assert_array_equal(imp.M, np.ones(3))
    np.testing.assert_array_equal(imp.idx, [0, 1, 2])
    np.testing.assert_allclose(imp.forcing(0.0), 200.0 * X_D)
    # a new target (the runtime assigns x_d every period) is taken from the next step
    ctrl.x_d = X_D + 0.01
    ctrl.step(Measurement(52 * Ts, Q0, np.zeros(7)))
    ctrl.step(Measurement(53 * Ts, Q0, np.zeros(7)))
    p_next = 0.005 * (X_D + 0.01) + 0.995 * p_f  # (p_f: what step 52 acted about)
    np.testing.assert_allclose(ctrl.signals["x_f"], p_next, atol=1e-15)


# -- (5) a scenario run -----------------------------------------------------------------------
def _rest_equations(robot, q0, x_d, K_trans, K_rot, k_ns, lam):
    """The law at rest (qd = 0, the filter settled, the limit idle) on an exact model, whose
    gravity cancels the plant's: ``J^T (-K e) + (I - J^T pinv_lam(J^T)) k_ns (q0 - q)``,
    from Pinocchio's placement and Jacobian, SciPy's rotations and NumPy's SVD."""
    m, d = robot.model, robot.model.createData()
    fid = m.getFrameId(robot.ee_frame)
    _, R0 = _placement(robot, q0)
    K = np.concatenate([np.full(3, K_trans), np.full(3, K_rot)])

    def F(q):
        p, R = _placement(robot, q)
        J = pin.computeFrameJacobian(m, d, q, fid, pin.LOCAL_WORLD_ALIGNED)
        e = np.concatenate([p - x_d, _quaternion_error(R, R0)])
        U, s, Vt = np.linalg.svd(J.T, full_matrices=False)
        pinv = Vt.T @ np.diag(s / (s ** 2 + lam ** 2)) @ U.T
        return J.T @ (-K * e) + (np.eye(robot.n) - J.T @ pinv) @ (k_ns * (q0 - q))

    return F


@pytest.mark.parametrize("lam", [0.2, 0.0], ids=["example_projector", "exact_projector"])
def test_panda_smpc_scenario_under_cartesian_impedance_ends_at_the_rest_point(lam):
    """panda_smpc's scenario with ``controller.type = "cartesian_impedance"`` (K = 200 N/m)
    and an exact model (``model.n_scale = 1``: the plant's gravity compensated exactly, no
    friction): verdict ok, and the arm ends where the law's rest equations put it (solved
    apart). That rest point is the target itself with the exact projector; with the
    example's damped one (lambda = 0.2) it is 3.3 mm off: the null-space spring toward the
    start pose leaks into the task (see the test above), the steady-state error of this
    pure PD on an exact model. Tolerance 2e-5 m on the distance to the rest point: at 6 s
    the slowest mode left is the null-space self-motion (k_ns = 0.5 N m/rad on the arm's
    ~1 kg m^2, decaying like exp(-0.5 t)), which moves the flange only through the
    projector's coupling; measured 1.4e-6 m (lambda = 0.2) and 3.2e-6 m (0), with
    |qd| < 1e-3 rad/s."""
    raw = copy.deepcopy(load_raw("panda_smpc")[0])
    raw["model"]["n_scale"] = 1.0
    raw["duration"] = 6.0
    raw["controller"] = {"type": "cartesian_impedance", "x_d": X_D.tolist(), "K_trans": 200.0,
                         "pinv_damping": lam}
    b = Scenario(raw).build()
    assert isinstance(b.controller, CartesianImpedance)
    res = simulate(b.plant, b.controller, raw["duration"], impedance=b.impedance)
    from opspace.sim.metrics import compute_metrics
    from opspace.sim.verdict import assess

    verdict = assess(res, compute_metrics(res))
    assert verdict["verdict"] == "ok", verdict
    F = _rest_equations(b.truth, res.q[0], X_D, 200.0, 10.0, 0.5, lam)
    sol = root(F, res.q[-1], tol=1e-14)
    assert np.abs(F(sol.x)).max() < 1e-10
    x_rest = _placement(b.truth, sol.x)[0]
    x_end = res.pose[-1][:3]
    assert np.abs(res.qd[-1]).max() < 1e-3
    assert np.linalg.norm(x_end - x_rest) < 2e-5
    offset = np.linalg.norm(x_rest - X_D)
    if lam == 0.0:
        assert offset < 1e-9
        assert np.linalg.norm(x_end - X_D) < 2e-5
    else:
        assert 2e-3 < offset < 5e-3  # 3.3 mm
    assert "x_ref" in res.reference  # the ideal unit-mass impedance is attached


def test_a_type_switched_on_the_command_line_names_the_keys_it_does_not_know(capsys,
                                                                             tmp_path):
    """``--set controller.type="cartesian_impedance"`` on panda_smpc keeps its opspace_smpc
    keys: one line naming the first unknown one and the keys that are known; the catalogue
    scenario of the type runs."""
    out = tmp_path / "out"
    code = main(["run", "panda_smpc", "--set", 'controller.type="cartesian_impedance"',
                 "--duration", "0.01", "--out", str(out), "--quiet", "--no-plots"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and not out.exists()
    assert err.startswith("opspace: error: controller.M = 1.0: unknown key; known keys "
                          "here: x_d, K_trans, K_rot"), err
    code = main(["run", "panda_cartesian_impedance", "--duration", "0.05", "--set",
                 "controller.K_trans=[150, 200, 250]", "--out", str(out), "--quiet",
                 "--no-plots"])
    assert code == 0, capsys.readouterr().err


def test_the_catalogue_scenario_is_the_examples_defaults():
    cfg = load_scenario("panda_cartesian_impedance").build().controller.config
    assert cfg == CartesianImpedanceConfig(x_d=X_D.tolist())
    assert (cfg.K_trans, cfg.K_rot, cfg.nullspace_stiffness, cfg.target_filter,
            cfg.delta_tau_max, cfg.coriolis, cfg.pinv_damping) == ((200.0,) * 3, (10.0,) * 3,
                                                                  0.5, 0.005, 1.0, True, 0.2)


# -- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, words", [
    ({"target_filter": 1.5}, "CartesianImpedanceConfig.target_filter = 1.5"),
    ({"K_trans": [1.0, 2.0]}, "CartesianImpedanceConfig.K_trans = [1.0, 2.0]"),
    ({"K_rot": -1.0}, "K_rot = [-1.0, -1.0, -1.0]: every value must be a finite number > 0"),
    ({"orientation_error": "euler"}, "one of quaternion, axis_angle"),
    ({"delta_tau_max": -1.0}, "CartesianImpedanceConfig.delta_tau_max = -1.0"),
    ({"K_tran": 1.0}, "did you mean 'K_trans'?"),
])
def test_bad_keywords_are_one_line_errors(kw, words):
    with pytest.raises(ConfigError) as err:
        CartesianImpedanceConfig(**kw)
    assert words in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_robot_dependent_checks_at_build(panda):
    for kw, words in [({"K_trans": [100.0, 100.0, 2e6]}, "K_trans = [100.0, 100.0, "
                       "2000000.0]: the unit-mass impedance's pole sqrt(K_trans) = 1.41e+03 "
                       "rad/s is above 1/Ts = 1000"),
                      ({"nullspace_stiffness": 1e300}, "nullspace_stiffness = 1e+300"),
                      ({"x_d": [3.0, 0.0, 0.5]}, "unreachable"),
                      ({"x_d": [0.4, 0.1]}, "expected 1 or 3 values")]:
        with pytest.raises(ConfigError) as err:
            CartesianImpedanceConfig(**kw).build(panda, Ts=Ts, q0=Q0)
        assert words in str(err.value) and "\n" not in str(err.value), str(err.value)
    with pytest.raises(ScenarioError, match=r"^controller\.pinv_damping = -0\.1"):
        config_from_section({"type": "cartesian_impedance", "pinv_damping": -0.1})


def test_an_angle_in_the_task_sets_the_orientation_target(panda):
    """robot.task with an Euler angle: its target (relative to R_ref) is the orientation
    target, the other angles held at the start; the ideal model stays on the positions."""
    robot = panda.replace(R_ref=_placement(panda, Q0)[1])
    cfg = CartesianImpedanceConfig(x_d=[0.35, 0.05], target_filter=0.0,
                                   orientation_error="axis_angle")
    ctrl, imp = cfg.build_with_impedance(robot, Ts=Ts, q0=Q0, task=["x", "yaw"])
    np.testing.assert_array_equal(imp.idx, [0])
    ctrl.reset(Measurement(0.0, Q0, np.zeros(7)))
    ctrl.step(Measurement(Ts, Q0, np.zeros(7)))
    p0, R0 = _placement(panda, Q0)
    R_d = R0 @ Rotation.from_euler("z", 0.05).as_matrix()  # R_ref Rz(yaw), R_ref = R0
    e = ctrl.signals["e"]
    np.testing.assert_allclose(e[:3], p0 - np.array([0.35, p0[1], p0[2]]), atol=1e-12)
    np.testing.assert_allclose(e[3:], Rotation.from_matrix(R0 @ R_d.T).as_rotvec(),
                               atol=1e-12)


def test_without_a_target_it_holds_each_runs_start_pose(panda):
    """Built without ``x_d`` (the constructor; the configuration's default does the same):
    at rest at the start pose the error is zero and the command is gravity alone; a second
    run from another pose holds that one."""
    ctrl = CartesianImpedance(panda, Ts, [0, 1, 2])
    m, d = panda.model, panda.model.createData()
    for q in (Q0, Q0 + 0.1):
        ctrl.reset(Measurement(0.0, q, np.zeros(7)))
        tau = ctrl.step(Measurement(Ts, q, np.zeros(7)))
        np.testing.assert_allclose(ctrl.x_d, _placement(panda, q)[0], atol=1e-15)
        np.testing.assert_allclose(ctrl.signals["e"], 0.0, atol=1e-15)
        np.testing.assert_allclose(tau, pin.computeGeneralizedGravity(m, d, q), atol=1e-12)
    assert ctrl.impedance_history() is None  # the target never moved
