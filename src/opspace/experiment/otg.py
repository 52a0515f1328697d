"""Online trajectory generation (OTG) in joint space with the Ruckig library.

The robot's own controller moves the arm to ``q_start`` along a jerk-limited, time-optimal
trajectory before the external controller takes over (thesis chapter 6, figure 6.3, "OTG").
Ruckig (Berscheid & Kroeger 2021) computes it online: each control period it returns the
setpoint one period ahead, and the goal may change at any period (:meth:`retarget`).

The duration is discretised to a multiple of ``Ts`` (Ruckig's ``DurationDiscretization
.Discrete``), so the goal is reached exactly at a sample: the trajectory ends on step
``round(duration / Ts)``.
Equations: docs/equations.md §15.3.
"""

from __future__ import annotations

import numbers

import numpy as np
import ruckig


def _vector(name: str, value, n: int | None, positive: bool = False) -> np.ndarray:
    """``value`` as a finite float array (n,) (n None: any 1-D length); ValueError naming
    ``name`` otherwise."""
    a = np.array(value, dtype=float)
    if a.ndim != 1 or (n is not None and a.shape != (n,)) or a.size == 0:
        want = f"({n},)" if n is not None else "a non-empty 1-D array"
        raise ValueError(f"{name} = {value!r}: shape {a.shape}, expected {want}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} = {value!r}: every entry must be finite")
    if positive and not np.all(a > 0):
        raise ValueError(f"{name} = {value!r}: every entry must be > 0")
    return a


class JointTrajectory:
    """Jerk-limited time-optimal joint trajectory from ``(q0, qd0, qdd0)`` to rest at
    ``q_goal``, generated online one control period at a time.

    Parameters
    ----------
    q0, qd0 : start position [rad] and velocity [rad/s] (n,).
    q_goal : goal position [rad] (n,), reached at rest (zero velocity and acceleration).
    v_max, a_max, j_max : per-joint limits [rad/s], [rad/s^2], [rad/s^3] (n,), all > 0
        (symmetric: ``|qd| <= v_max`` etc.).
    Ts : control period [s] (> 0): each :meth:`step` advances the time by ``Ts``.
    qdd0 : start acceleration [rad/s^2] (n,), zero if None.

    All joints are synchronised in time (they start and finish together). A start velocity
    or acceleration beyond the limits is braked into them first (Ruckig's brake profile).
    """

    def __init__(self, q0, qd0, q_goal, v_max, a_max, j_max, Ts: float, qdd0=None):
        q0 = _vector("q0", q0, None)
        n = q0.size
        qd0 = _vector("qd0", qd0, n)
        qdd0 = np.zeros(n) if qdd0 is None else _vector("qdd0", qdd0, n)
        q_goal = _vector("q_goal", q_goal, n)
        self.v_max = _vector("v_max", v_max, n, positive=True)
        self.a_max = _vector("a_max", a_max, n, positive=True)
        self.j_max = _vector("j_max", j_max, n, positive=True)
        if isinstance(Ts, bool) or not isinstance(Ts, numbers.Real) or not (
                np.isfinite(Ts) and Ts > 0):
            raise ValueError(f"Ts = {Ts!r}: the control period must be a finite number > 0 [s]")
        self.n, self.Ts = n, float(Ts)
        self._otg = ruckig.Ruckig(n, self.Ts)
        self._inp = inp = ruckig.InputParameter(n)
        self._out = ruckig.OutputParameter(n)
        inp.current_position = q0.tolist()
        inp.current_velocity = qd0.tolist()
        inp.current_acceleration = qdd0.tolist()
        inp.target_velocity = [0.0] * n
        inp.target_acceleration = [0.0] * n
        inp.max_velocity = self.v_max.tolist()
        inp.max_acceleration = self.a_max.tolist()
        inp.max_jerk = self.j_max.tolist()
        inp.duration_discretization = ruckig.DurationDiscretization.Discrete
        self._q, self._qd, self._qdd = q0.copy(), qd0.copy(), qdd0.copy()
        self.k = 0  # steps taken
        self._set_goal(q_goal)

    # -- properties ------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time since the start [s] (steps taken times ``Ts``)."""
        return self.k * self.Ts

    @property
    def q_goal(self) -> np.ndarray:
        """The current goal [rad] (n,)."""
        return self._goal.copy()

    @property
    def done(self) -> bool:
        """True once the setpoint is at the goal, at rest (Ruckig ``Finished``, or the
        plan's last sample)."""
        return self._done

    @property
    def duration(self) -> float:
        """Planned total duration [s] from the start (t = 0) to the goal: the first plan's
        duration; after :meth:`retarget` at time ``t_r``, ``t_r`` plus the new plan's."""
        return self._duration

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The present setpoint ``(q, qd, qdd)`` (n,) each (copies)."""
        return self._q.copy(), self._qd.copy(), self._qdd.copy()

    # -- online interface ------------------------------------------------------------------
    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance one period ``Ts``; the setpoint ``(q [rad], qd [rad/s], qdd [rad/s^2])``
        (n,) each at the new time. After the goal is reached it stays there at rest."""
        try:
            res = self._otg.update(self._inp, self._out)
        except ruckig.RuckigError as e:
            raise RuntimeError(f"Ruckig rejected the input: {e}") from e
        self._check(res)
        out = self._out
        self.k += 1
        self._q = np.array(out.new_position)
        self._qd = np.array(out.new_velocity)
        self._qdd = np.array(out.new_acceleration)
        if res == ruckig.Result.Finished or self.k >= self._k_end:
            # the discretised plan ends on this sample (Ruckig's own clock, a sum of Ts, may
            # flag it one step late): snap the round-off (~1e-16) away
            self._q, self._qd, self._qdd = self._goal.copy(), np.zeros(self.n), np.zeros(self.n)
            self._done = True
        out.pass_to_input(self._inp)
        if self._done:
            self._inp.current_position = self._q.tolist()
            self._inp.current_velocity = self._qd.tolist()
            self._inp.current_acceleration = self._qdd.tolist()
        return self._q.copy(), self._qd.copy(), self._qdd.copy()

    def retarget(self, q_goal) -> None:
        """New goal [rad] (n,) from the present setpoint state (online: the motion stays
        continuous in position, velocity and acceleration)."""
        self._set_goal(_vector("q_goal", q_goal, self.n))

    # -- internals -------------------------------------------------------------------------
    def _set_goal(self, q_goal: np.ndarray) -> None:
        self._goal = q_goal.copy()
        self._inp.target_position = q_goal.tolist()
        traj = ruckig.Trajectory(self.n)
        try:
            res = self._otg.calculate(self._inp, traj)
        except ruckig.RuckigError as e:
            raise RuntimeError(f"Ruckig rejected the input: {e}") from e
        self._check(res)
        self._duration = self.t + traj.duration
        self._k_end = self.k + int(round(traj.duration / self.Ts))  # the plan's last step
        self._done = False

    @staticmethod
    def _check(res) -> None:
        if res not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise RuntimeError(f"Ruckig failed with result {res.name} ({int(res)})")
