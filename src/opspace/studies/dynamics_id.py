"""Identification of a robot's dynamics from its own data: the base inertial parameters, the
drives' armature and the joint friction, by weighted least squares on a regressor.

The joint torque is linear in the parameters (docs/equations.md §18.1-18.4)::

    tau = Y(q, qd, qdd) pi,   Y = [ Y_rb | diag(qdd) | Y_f ]

* ``Y_rb`` (n, 10 n_b): the rigid bodies' regressor, Pinocchio's
  ``computeJointTorqueRegressor``; each body's 10 parameters in Pinocchio's order
  ``(m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)`` (inertia about the joint
  frame's origin);
* ``diag(qdd)`` (n, n): the armature (the drives' reflected inertia) of each joint;
* ``Y_f`` (n, 3 n): the friction levels ``(tc, ts, kv)`` of each joint in the plant's model
  (:mod:`opspace.core.friction`): for ``|qd| >= qd_th`` the columns
  ``(1 - e^(-a |qd|)) sgn(qd)``, ``e^(-a |qd|) sgn(qd)``, ``qd``; inside the band the line
  through their values at ``+-qd_th``. The Stribeck rate ``a`` and the band ``qd_th`` enter
  nonlinearly and are the prior's (the robot's friction model, or ``a = 20 s/rad``,
  ``qd_th = 0.01 rad/s``); the position-dependent term ``eta (q + q0)`` is not identified.

Not every parameter acts on the torque: some only in combinations (a body's mass and its
child's, a proximal body's inertia about a fixed axis and the armature). The **base
parameters** (Gautier & Khalil 1990) are found numerically: the column-pivoted QR
factorisation of ``Y`` stacked at random states gives the independent columns ``P1`` and the
combination ``beta = pi[P1] + K pi[P2]`` (``K = R11^-1 R12``), so that ``Y pi = Y[:, P1] beta``
for every state (:class:`BaseParameters`).

The estimate (:func:`estimate`) is least squares on the stacked data, weighted per joint by
the inverse of the joint's residual variance of a first, ordinary fit; its covariance is
``s^2 (A^T W A)^-1``, from which the confidence intervals follow (normal quantiles).

A base parameter vector is not yet a robot: :func:`consistent_parameters` finds full
parameters ``pi`` that reproduce ``beta`` and are physically consistent (every body's
pseudo-inertia positive definite: a positive mass, a positive-definite inertia obeying the
triangle inequalities; armature and friction levels >= 0), the nearest to the prior in the
directions the data cannot see: first the prior corrected by the minimum-norm step onto
``E pi = beta``; if that is not consistent, a nonlinear least-squares fit over the bodies'
log-Cholesky parameters (Rucker & Wensing 2022; Pinocchio's ``LogCholeskyParameters``),
which are consistent by construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..core.friction import FrictionParams
from ..core.model import RobotModel

#: the friction shape when the prior has no friction model: Stribeck rate [s/rad], band
#: half-width [rad/s] (the shipped robots' values)
DEFAULT_STRIBECK_RATE = 20.0
DEFAULT_BAND = 0.01
#: names of a body's 10 inertial parameters, in Pinocchio's order
BODY_PARAMETERS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
FRICTION_LEVELS = ("tc", "ts", "kv")
#: evaluations of the consistency step's nonlinear fit (each of its Jacobians by finite
#: differences costs as many again as it has unknowns; a few hundred reach the base
#: parameters to rounding on the shipped arms, docs/equations.md §18.4)
PROJECTION_EVALUATIONS = 1000


class DynamicsRegressor:
    """``Y(q, qd, qdd)`` of a robot's kinematics with a friction shape.

    model : the robot (its kinematic tree; the inertial values are not used).
    a, qd_th : (n,) the friction's Stribeck rate [s/rad] and band half-width [rad/s].

    Columns (:attr:`names`): per body (joint order) the 10 inertial parameters, then the
    armature of each joint, then ``tc, ts, kv`` of each joint.
    """

    def __init__(self, model: RobotModel, a=None, qd_th=None):
        self.model = pin.Model(model.model)
        self.data = self.model.createData()
        self.n = model.n
        self.bodies = self.model.njoints - 1
        n = self.n
        fr = model.friction_params
        self.a = np.broadcast_to(np.asarray(
            a if a is not None else (fr.a if fr is not None else DEFAULT_STRIBECK_RATE),
            dtype=float), (n,)).copy()
        self.qd_th = np.broadcast_to(np.asarray(
            qd_th if qd_th is not None else (fr.qd_th if fr is not None else DEFAULT_BAND),
            dtype=float), (n,)).copy()
        self.joint_names = list(self.model.names)[1:]
        self.names = [f"{j}.{p}" for j in self.joint_names for p in BODY_PARAMETERS] \
            + [f"{j}.armature" for j in self.joint_names] \
            + [f"{j}.{p}" for j in self.joint_names for p in FRICTION_LEVELS]
        self.rigid = slice(0, 10 * self.bodies)
        self.armature = slice(10 * self.bodies, 10 * self.bodies + n)
        self.friction = slice(10 * self.bodies + n, 10 * self.bodies + 4 * n)
        self.p = 10 * self.bodies + 4 * n

    def friction_basis(self, qd: np.ndarray) -> np.ndarray:
        """The friction columns ``(tc, ts, kv)`` of each joint at the velocities ``qd``
        (m, n): (m, n, 3)."""
        qd = np.atleast_2d(qd)
        e_out = np.exp(-self.a * np.abs(qd))
        e_th = np.exp(-self.a * self.qd_th)
        inside = np.abs(qd) < self.qd_th
        sgn = np.sign(qd)
        line = qd / self.qd_th
        tc = np.where(inside, line * (1.0 - e_th), (1.0 - e_out) * sgn)
        ts = np.where(inside, line * e_th, e_out * sgn)
        return np.stack([tc, ts, qd], axis=-1)

    def rows(self, q, qd, qdd) -> np.ndarray:
        """The regressor at the states (m, n) each: (m, n, p)."""
        q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        m, n = q.shape
        Y = np.zeros((m, n, self.p))
        for k in range(m):
            Y[k, :, self.rigid] = pin.computeJointTorqueRegressor(self.model, self.data, q[k],
                                                                  qd[k], qdd[k])
        Y[:, np.arange(n), self.armature.start + np.arange(n)] = qdd
        fb = self.friction_basis(qd)  # (m, n, 3)
        for j in range(n):
            c = self.friction.start + 3 * j
            Y[:, j, c:c + 3] = fb[:, j, :]
        return Y

    def stacked(self, q, qd, qdd) -> np.ndarray:
        """The regressor stacked over the states: (m n, p), sample-major (row ``k n + j`` is
        joint ``j`` at sample ``k``)."""
        Y = self.rows(q, qd, qdd)
        return Y.reshape(-1, self.p)

    def parameters(self, model: RobotModel) -> np.ndarray:
        """The full parameter vector ``pi`` (p,) of a model with this kinematics: its bodies'
        inertias, its armature and its friction levels (zeros where it has none). A model
        with ``n_scale != 1`` has no such vector (its ``N`` is not a body's): ValueError."""
        if model.n_scale != 1.0:
            raise ValueError(f"a model with n_scale = {model.n_scale:g} is not a rigid-body "
                             "model: it has no inertial parameters")
        pi = np.zeros(self.p)
        for i in range(1, model.model.njoints):
            pi[10 * (i - 1):10 * i] = model.model.inertias[i].toDynamicParameters()
        pi[self.armature] = model.armature
        fr = model.friction_params
        if fr is not None:
            pi[self.friction] = np.stack([fr.tc, fr.ts, fr.kv], axis=1).ravel()
        return pi

    def model_of(self, base: RobotModel, pi: np.ndarray, name: str | None = None
                 ) -> RobotModel:
        """``base`` with the inertias, armature and friction levels of ``pi`` (the friction's
        shape ``a``, ``qd_th`` this regressor's; ``eta = q0 = 0``)."""
        m = pin.Model(base.model)
        for i in range(1, m.njoints):
            m.inertias[i] = pin.Inertia.FromDynamicParameters(pi[10 * (i - 1):10 * i])
        m.armature = np.maximum(pi[self.armature], 0.0)
        lv = pi[self.friction].reshape(self.n, 3)
        fr = FrictionParams(tc=lv[:, 0], ts=lv[:, 1], a=self.a, kv=lv[:, 2],
                            eta=np.zeros(self.n), q0=np.zeros(self.n), qd_th=self.qd_th,
                            source="identified")
        robot = RobotModel(m, base.ee_frame, friction=fr, n_scale=1.0, R_ref=base.R_ref,
                           name=name or base.name)
        robot.frozen = dict(base.frozen)
        return robot


@dataclass(frozen=True)
class BaseParameters:
    """The identifiable combinations of the parameters: ``beta = pi[independent] + K
    pi[dependent]`` (r,), with ``Y pi = Y[:, independent] beta`` at every state."""

    independent: np.ndarray  # (r,) column indices
    dependent: np.ndarray    # (p - r,)
    K: np.ndarray            # (r, p - r)
    names: list[str]         # (r,) the independent column's name each base parameter leads
    p: int

    @property
    def r(self) -> int:
        return self.independent.shape[0]

    @property
    def E(self) -> np.ndarray:
        """The map ``beta = E pi`` (r, p)."""
        E = np.zeros((self.r, self.p))
        E[np.arange(self.r), self.independent] = 1.0
        E[:, self.dependent] = self.K
        return E

    def of(self, pi: np.ndarray) -> np.ndarray:
        """``beta`` of the full parameters ``pi``."""
        return pi[self.independent] + self.K @ pi[self.dependent]

    def columns(self, Y: np.ndarray) -> np.ndarray:
        """The base regressor: the independent columns of ``Y`` (..., p) -> (..., r)."""
        return Y[..., self.independent]


def base_parameters(reg: DynamicsRegressor, q_min, q_max, qd_max, seed: int = 0,
                    samples: int | None = None, rtol: float = 1e-9) -> BaseParameters:
    """The base parameters of ``reg``'s robot, from its regressor stacked at ``samples``
    random states (positions uniform within the limits, speeds up to ``qd_max``,
    accelerations ~ 5 rad/s^2), its columns normalised: a column of the pivoted QR factor
    whose diagonal entry is below ``rtol`` times the largest is a combination of the
    earlier ones."""
    from scipy.linalg import qr, solve_triangular

    n = reg.n
    rng = np.random.default_rng(seed)
    m = samples or max(40, 4 * reg.p // n)
    lo = np.where(np.isfinite(q_min), q_min, -np.pi)
    hi = np.where(np.isfinite(q_max), q_max, np.pi)
    q = rng.uniform(lo, hi, size=(m, n))
    qd = rng.uniform(-1, 1, size=(m, n)) * np.asarray(qd_max, dtype=float)
    qdd = rng.normal(scale=5.0, size=(m, n))
    Y = reg.stacked(q, qd, qdd)
    scale = np.linalg.norm(Y, axis=0)
    # a column at the rounding level of the regressor's largest acts on no torque (it is
    # the rounding of a cancellation, e.g. a first moment along an axis through the parent's
    # axis): it is left out, as an exactly zero one
    used = scale > 1e-10 * scale.max()
    Ys = np.where(used, Y / np.where(used, scale, 1.0), 0.0)
    _, R, P = qr(Ys, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    r = int(np.sum(d > rtol * d[0]))
    ind, dep = P[:r], P[r:]
    Ks = solve_triangular(R[:r, :r], R[:r, r:])  # in the scaled columns
    K = Ks * scale[dep][None, :] / scale[ind][:, None]
    K[np.abs(K) < 1e-12 * max(1.0, np.abs(K).max(initial=0.0))] = 0.0
    order = np.argsort(ind)
    ind, K = ind[order], K[order]
    return BaseParameters(independent=ind, dependent=dep, K=K,
                          names=[reg.names[i] for i in ind], p=reg.p)


@dataclass(frozen=True)
class Estimate:
    """A weighted least-squares estimate of the base parameters.

    beta : (r,); cov : (r, r) its covariance; sigma : (n,) the residual std of each joint
    [N m] (the weights' source); rms : (n,) the weighted fit's residual RMS per joint [N m];
    rows : how many rows (one joint at one sample each) were fitted.
    """

    beta: np.ndarray
    cov: np.ndarray
    sigma: np.ndarray
    rms: np.ndarray
    rows: int
    condition: float

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    def interval(self, level: float = 0.99) -> tuple[np.ndarray, np.ndarray]:
        """The two-sided confidence interval of each base parameter at ``level``."""
        from scipy.stats import norm

        z = float(norm.ppf(0.5 + level / 2.0))
        return self.beta - z * self.std, self.beta + z * self.std


def estimate(A: np.ndarray, tau: np.ndarray, n: int, weighted: bool = True,
             keep: np.ndarray | None = None) -> Estimate:
    """Least squares ``tau ~ A beta`` on stacked data (``A`` (m n, r), ``tau`` (m n,),
    sample-major), weighted per joint by ``1 / sigma_j`` (``sigma_j``: the joint's residual
    std of the ordinary fit) when ``weighted``. ``keep`` (m, n) bool: the rows fitted (the
    others are left out, e.g. a joint's samples in the friction's stick-slip regime)."""
    m = A.shape[0] // n
    r = A.shape[1]
    if m * n != A.shape[0] or tau.shape != (A.shape[0],):
        raise ValueError(f"A {A.shape}, tau {tau.shape}: need (m n, r) and (m n,) for n = {n}")
    k = np.ones(m * n, dtype=bool) if keep is None else np.asarray(keep, dtype=bool).ravel()
    joint = np.tile(np.arange(n), m)[k]
    A, tau = A[k], tau[k]
    rows = A.shape[0]
    if rows <= r:
        raise ValueError(f"{rows} rows (of {m} samples of {n} joints) cannot fit {r} "
                         "parameters")
    counts = np.bincount(joint, minlength=n)
    if np.any(counts == 0):
        raise ValueError(f"joint(s) {np.flatnonzero(counts == 0).tolist()} have no row kept")
    beta0 = np.linalg.lstsq(A, tau, rcond=None)[0]
    res0 = tau - A @ beta0
    dof = (rows - r) / rows
    sigma = np.sqrt(np.bincount(joint, weights=res0**2, minlength=n) / counts / dof)
    w = 1.0 / np.maximum(sigma, 1e-12 * max(1.0, float(np.abs(tau).max()))) \
        if weighted else np.ones(n)
    W = w[joint]
    Aw, tw = A * W[:, None], tau * W
    Q, R = np.linalg.qr(Aw)
    beta = np.linalg.solve(R, Q.T @ tw)
    res = tw - Aw @ beta
    s2 = float(res @ res) / (rows - r)
    Rinv = np.linalg.inv(R)
    cov = s2 * (Rinv @ Rinv.T)
    e = tau - A @ beta
    rms = np.sqrt(np.bincount(joint, weights=e**2, minlength=n) / counts)
    sv = np.linalg.svd(A, compute_uv=False)
    return Estimate(beta=beta, cov=cov, sigma=sigma, rms=rms, rows=rows,
                    condition=float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf)


# -- physical consistency ------------------------------------------------------------------
def pseudo_inertia(body: np.ndarray) -> np.ndarray:
    """The 4 x 4 pseudo-inertia ``J = [[Sigma, h], [h^T, m]]`` of a body's 10 parameters
    (Pinocchio's ``PseudoInertia``): the body is physically realisable iff ``J`` is positive
    definite (Wensing et al. 2017)."""
    return np.asarray(pin.PseudoInertia.FromDynamicParameters(np.asarray(body, dtype=float))
                      .toMatrix(), dtype=float)


@dataclass(frozen=True)
class Consistency:
    """Whether full parameters are physical: per body the smallest eigenvalue of its
    pseudo-inertia (> 0), the armature and friction levels (>= 0)."""

    body_min_eig: np.ndarray
    armature_min: float
    friction_min: float

    @property
    def ok(self) -> bool:
        return bool(np.all(self.body_min_eig > 0) and self.armature_min >= 0
                    and self.friction_min >= 0)


def consistency(reg: DynamicsRegressor, pi: np.ndarray) -> Consistency:
    eig = np.array([np.linalg.eigvalsh(pseudo_inertia(pi[10 * b:10 * b + 10]))[0]
                    for b in range(reg.bodies)])
    return Consistency(body_min_eig=eig, armature_min=float(pi[reg.armature].min()),
                       friction_min=float(pi[reg.friction].min()))


def _log_cholesky(body: np.ndarray) -> np.ndarray:
    """The log-Cholesky parameters ``(alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3)`` of a
    consistent body: ``J = U U^T`` with ``U = e^alpha [[e^d1, s12, s13, t1], [0, e^d2, s23,
    t2], [0, 0, e^d3, t3], [0, 0, 0, 1]]`` (the inverse of Pinocchio's
    ``LogCholeskyParameters``, which has no such constructor)."""
    J = pseudo_inertia(body)
    rev = np.arange(3, -1, -1)
    L = np.linalg.cholesky(J[np.ix_(rev, rev)])  # J reversed = L L^T, so J = U U^T
    U = L[np.ix_(rev, rev)]  # upper triangular, positive diagonal
    ea = U[3, 3]
    Un = U / ea
    return np.array([np.log(ea), np.log(Un[0, 0]), np.log(Un[1, 1]), np.log(Un[2, 2]),
                     Un[0, 1], Un[1, 2], Un[0, 2], Un[0, 3], Un[1, 3], Un[2, 3]])


def _from_log_cholesky(theta: np.ndarray) -> np.ndarray:
    return np.asarray(pin.LogCholeskyParameters(theta).toDynamicParameters(), dtype=float)


@dataclass(frozen=True)
class Projection:
    """The consistent full parameters and how they were found."""

    pi: np.ndarray
    method: str            # "linear" (the prior's minimum-norm step) or "log-cholesky"
    beta_residual: np.ndarray  # E pi - beta (r,)
    consistency: Consistency = field(repr=False)
    #: False when the nonlinear fit stopped at its evaluation limit (its parameters are
    #: consistent all the same, by construction; how far they are from ``beta`` says
    #: ``beta_residual``)
    converged: bool = True


def consistent_parameters(reg: DynamicsRegressor, bp: BaseParameters, beta: np.ndarray,
                          prior: np.ndarray, std: np.ndarray | None = None,
                          floor: float = 1e-6) -> Projection:
    """Full parameters ``pi`` with ``E pi ~ beta`` that are physically consistent, nearest
    to ``prior`` (p,) where the data leave them free (see the module docstring). ``std``
    (r,): the estimate's standard deviations, the scale of the misfit in the nonlinear fit
    (a floor of ``floor`` times the parameter's size keeps noise-free data finite)."""
    from scipy.optimize import least_squares

    E = bp.E
    D = _scales(reg, prior)

    def onto(start):  # the minimum-norm step (in the metric D) onto E pi = beta
        return start + D * (np.linalg.pinv(E * D[None, :]) @ (beta - E @ start))

    pi = onto(prior)
    c = consistency(reg, pi)
    if c.ok:
        return Projection(pi=pi, method="linear", beta_residual=E @ pi - beta, consistency=c)
    nb = reg.bodies
    arm, fri = reg.armature, reg.friction
    s = np.abs(beta) * floor + 1e-12 if std is None \
        else np.maximum(std, np.abs(beta) * floor + 1e-12)

    def unpack(x):
        full = np.empty(reg.p)
        for b in range(nb):
            full[10 * b:10 * b + 10] = _from_log_cholesky(x[10 * b:10 * b + 10])
        rest = x[10 * nb:]
        full[arm] = rest[:reg.n] ** 2
        full[fri] = rest[reg.n:] ** 2
        return full

    x0 = np.empty(10 * nb + 4 * reg.n)
    for b in range(nb):
        body = prior[10 * b:10 * b + 10]
        if np.linalg.eigvalsh(pseudo_inertia(body))[0] <= 0:  # a massless or flat prior body
            body = body.copy()
            body[0] = max(body[0], 1e-3)
            body[4] += 1e-6
            body[6] += 1e-6
            body[9] += 1e-6
        x0[10 * b:10 * b + 10] = _log_cholesky(body)
    # (a square root of 0 would be a stationary point of the square: start a little off it)
    x0[10 * nb:] = np.sqrt(np.maximum(np.r_[prior[arm], prior[fri]], 1e-2 * np.r_[D[arm],
                                                                                  D[fri]]))
    weight = 1e-6  # the prior only where the data leave the parameters free

    def residual(x):
        full = unpack(x)
        return np.r_[(E @ full - beta) / s, weight * (full - prior) / D]

    sol = least_squares(residual, x0, method="trf", xtol=1e-10, ftol=1e-10, gtol=1e-10,
                        max_nfev=PROJECTION_EVALUATIONS)
    pi = unpack(sol.x)
    polished = onto(pi)  # the consistent point, moved onto E pi = beta if it stays so
    if consistency(reg, polished).ok:
        pi = polished
    return Projection(pi=pi, method="log-cholesky", beta_residual=E @ pi - beta,
                      consistency=consistency(reg, pi), converged=bool(sol.status > 0))


def _scales(reg: DynamicsRegressor, prior: np.ndarray) -> np.ndarray:
    """Each parameter's scale (p,), the metric of the minimum-norm step: its prior value's
    size, at least a tenth of the prior's typical value of its kind (so that a parameter the
    prior puts at 0, e.g. an armature, takes its share of a correction)."""
    D = np.abs(prior).astype(float)
    rig = D[reg.rigid].reshape(-1, 10)
    typical = {"m": rig[:, 0].mean(), "mc": rig[:, 1:4].mean(),
               "I": rig[:, [4, 6, 9]].mean()}
    floor = np.empty(reg.p)
    fl = floor[reg.rigid].reshape(-1, 10)
    fl[:, 0], fl[:, 1:4], fl[:, 4:10] = typical["m"], typical["mc"], typical["I"]
    floor[reg.rigid] = fl.ravel()
    floor[reg.armature] = typical["I"]
    fr = D[reg.friction]
    floor[reg.friction] = fr.mean() if fr.any() else 0.1
    return np.maximum(D, 0.1 * floor) + 1e-9
