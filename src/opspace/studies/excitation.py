"""Excitation trajectories for identifying a robot's dynamics: finite Fourier series.

Each joint follows a periodic band-limited motion (Swevers et al. 1997)::

    q_i(t)   = c_i + sum_l [ a_il / (w l) sin(w l t) - b_il / (w l) cos(w l t) ]
    qd_i(t)  =       sum_l [ a_il cos(w l t) + b_il sin(w l t) ]
    qdd_i(t) =       sum_l [ -a_il w l sin(w l t) + b_il w l cos(w l t) ]

``l = 1 .. L`` harmonics of the base frequency ``w = 2 pi / period`` [rad/s]. The last
harmonic's coefficients are fixed by the others so that the motion starts at rest at the
start pose: ``qd(0) = sum_l a_il = 0``, ``qdd(0) = w sum_l l b_il = 0``, and the offset ``c_i``
puts ``q(0)`` at the start. The robot is then moved by the excitation from where it stands,
with no transition, and every period ends where it began (its data can be averaged).

:func:`design_excitation` chooses the coefficients: it minimises the condition number of the
identification's regressor stacked over one period (the smaller, the less the parameter
estimate amplifies the noise of the data), subject to the joint position limits (with a
margin), the velocity limits and the effort limits (a fraction of each, the torque predicted
by the prior model), by SciPy's SLSQP from seeded random starts (docs/equations.md §18.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: how far past a limit (a fraction of it) the optimised excitation may go between the
#: instants the optimiser constrains, checked on a grid 4x finer: the limits are already a
#: margin and fractions inside the robot's own
FINE_TOLERANCE = 0.02


@dataclass(frozen=True)
class FourierExcitation:
    """A finite Fourier series per joint that starts at rest at ``q_start``.

    a, b : (n, L) velocity amplitudes [rad/s] of each harmonic (their last column satisfies
        the start-at-rest conditions, see :meth:`from_free`).
    q_start : (n,) the start pose [rad]; period : the base period ``2 pi / w`` [s].
    """

    a: np.ndarray
    b: np.ndarray
    q_start: np.ndarray
    period: float

    @property
    def n(self) -> int:
        return self.a.shape[0]

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    @property
    def omega(self) -> float:
        """The base frequency ``w`` [rad/s]."""
        return 2.0 * np.pi / self.period

    @classmethod
    def from_free(cls, free: np.ndarray, q_start, harmonics: int,
                  period: float) -> FourierExcitation:
        """The excitation from its free coefficients ``free`` (2 n (L - 1),): the a's then the
        b's of harmonics 1 .. L-1 per joint; harmonic L is fixed by ``sum_l a_l = 0`` and
        ``sum_l l b_l = 0`` (rest at t = 0)."""
        q_start = np.asarray(q_start, dtype=float)
        n, L = q_start.shape[0], int(harmonics)
        if L < 2:
            raise ValueError(f"harmonics = {L}: at least 2 (the last one is fixed by the start "
                             "at rest)")
        f = np.asarray(free, dtype=float).reshape(2, n, L - 1)
        a = np.empty((n, L))
        b = np.empty((n, L))
        a[:, :-1], b[:, :-1] = f[0], f[1]
        a[:, -1] = -f[0].sum(axis=1)
        b[:, -1] = -(f[1] * np.arange(1, L)).sum(axis=1) / L
        return cls(a=a, b=b, q_start=q_start.copy(), period=float(period))

    def free(self) -> np.ndarray:
        """The free coefficients (the inverse of :meth:`from_free`)."""
        return np.concatenate([self.a[:, :-1].ravel(), self.b[:, :-1].ravel()])

    @property
    def offset(self) -> np.ndarray:
        """``c`` (n,) [rad]: the series' mean position, ``q(0) = q_start``."""
        l = np.arange(1, self.harmonics + 1)
        return self.q_start + (self.b / (self.omega * l)).sum(axis=1)

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, qd, qdd)`` at the times ``t`` (m,) [s], each (m, n)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = self.omega
        l = np.arange(1, self.harmonics + 1)
        ph = w * np.outer(t, l)  # (m, L)
        s, c = np.sin(ph), np.cos(ph)
        q = self.offset + s @ (self.a / (w * l)).T - c @ (self.b / (w * l)).T
        qd = c @ self.a.T + s @ self.b.T
        qdd = -s @ (self.a * w * l).T + c @ (self.b * w * l).T
        return q, qd, qdd

    # -- the JointReference interface (a reference for the joint-space controllers) -------
    def reset(self, q_start: np.ndarray) -> None:
        """The controllers reset their reference to where the robot stands; the excitation
        starts at its own ``q_start`` (the identification starts the robot there)."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_d, qd_d, qdd_d)`` at time ``t``, each (n,)."""
        q, qd, qdd = self.sample(t)
        return q[0], qd[0], qdd[0]


@dataclass(frozen=True)
class ExcitationLimits:
    """What the excitation must stay within, each (n,): position limits [rad] (already with
    the margin), speed limit [rad/s], effort limit [N m]."""

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    tau_max: np.ndarray


def violation(exc: FourierExcitation, limits: ExcitationLimits, t: np.ndarray,
              torque) -> np.ndarray:
    """How far the excitation goes past each limit at the times ``t``, scaled by the limit:
    ``(position, speed, torque)`` overshoots, every entry >= 0 (0: within). ``torque(q, qd,
    qdd) -> (m, n)`` predicts the torque (the prior model)."""
    q, qd, qdd = exc.sample(t)
    span = np.maximum(limits.q_max - limits.q_min, 1e-9)
    over_q = np.maximum(q - limits.q_max, limits.q_min - q) / span
    over_v = np.abs(qd) / limits.qd_max - 1.0
    over_t = np.abs(torque(q, qd, qdd)) / limits.tau_max - 1.0
    return np.concatenate([over_q.max(axis=0), over_v.max(axis=0), over_t.max(axis=0)])


def random_excitation(q_start, limits: ExcitationLimits, torque, *, harmonics: int,
                      period: float, seed: int, times: np.ndarray) -> FourierExcitation:
    """A seeded random excitation (no optimisation): amplitudes of about a third of the speed
    limit and a swing within the room the start pose leaves, halved until it is within the
    limits at ``times`` (at most 20 times)."""
    q_start = np.asarray(q_start, dtype=float)
    n, L = q_start.shape[0], int(harmonics)
    rng = np.random.default_rng(seed)
    w = 2.0 * np.pi / period
    room = np.minimum(limits.q_max - q_start, q_start - limits.q_min)
    scale = np.minimum(limits.qd_max / 3.0, np.maximum(room, 0.05) * w / 2.0) / L
    x = rng.normal(size=(2, n, L - 1)) * scale[None, :, None]
    exc = FourierExcitation.from_free(x.ravel(), q_start, L, period)
    for _ in range(20):
        if np.all(violation(exc, limits, times, torque) <= 0):
            break
        x = 0.5 * x
        exc = FourierExcitation.from_free(x.ravel(), q_start, L, period)
    return exc


@dataclass(frozen=True)
class ExcitationDesign:
    """The chosen excitation, its regressor's condition number, and the search's record."""

    excitation: FourierExcitation
    condition: float
    starts: int
    iterations: int
    feasible: bool


def design_excitation(q_start, limits: ExcitationLimits, regressor_condition, torque, *,
                      harmonics: int = 5, period: float = 10.0, samples: int = 60,
                      starts: int = 2, seed: int = 0, max_iter: int = 40
                      ) -> ExcitationDesign:
    """Coefficients that minimise ``regressor_condition(q, qd, qdd) -> float`` (the condition
    number of the regressor stacked at ``samples`` instants of one period) within
    ``limits``.

    From ``starts`` seeded random starts (amplitudes scaled to lie within the limits), each
    optimised by SLSQP on ``log(cond)`` with the limits as inequality constraints at the
    sampled instants, then scaled down (by 3 % steps) while it goes past a limit on a grid
    4x finer; the best feasible result is kept (to :data:`FINE_TOLERANCE`). ``feasible``
    is False when no start met the limits (the least violating is returned; the caller
    refuses it).
    """
    from scipy.optimize import minimize

    q_start = np.asarray(q_start, dtype=float)
    L = int(harmonics)
    t = np.linspace(0.0, period, samples, endpoint=False)
    t_fine = np.linspace(0.0, period, 4 * samples, endpoint=False)

    def build(x):
        return FourierExcitation.from_free(x, q_start, L, period)

    def cost(x):
        q, qd, qdd = build(x).sample(t)
        c = regressor_condition(q, qd, qdd)
        return float(np.log(c)) if np.isfinite(c) and c > 0 else 1e3

    def cons(x):
        return -violation(build(x), limits, t, torque)

    best, best_key, iters = None, None, 0
    for i in range(max(1, starts)):
        x0 = random_excitation(q_start, limits, torque, harmonics=L, period=period,
                               seed=seed * 1000 + i, times=t).free()
        r = minimize(cost, x0, method="SLSQP",
                     constraints=[{"type": "ineq", "fun": cons}],
                     options={"maxiter": max_iter, "ftol": 1e-6})
        iters += int(r.nit)
        x = r.x
        for _ in range(30):  # past a limit between the optimiser's instants: scale it down
            if np.max(violation(build(x), limits, t_fine, torque)) <= 0:
                break  # (the motion about q_start is linear in the coefficients)
            x = 0.97 * x
        exc = build(x)
        over = float(np.max(violation(exc, limits, t_fine, torque)))
        key = (over > FINE_TOLERANCE, max(over, 0.0), cost(x))
        if best_key is None or key < best_key:
            best, best_key = exc, key
    q, qd, qdd = best.sample(t)
    return ExcitationDesign(excitation=best, condition=float(regressor_condition(q, qd, qdd)),
                            starts=max(1, starts), iterations=iters, feasible=not best_key[0])
