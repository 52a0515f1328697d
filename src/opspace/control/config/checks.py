"""The checks the controller types' builders share, on a section validated for the robot
(errors name ``ctx.path.key``): the joint-space target (:func:`joint_target`), the impedance's
stability and poles against the control rate (:func:`check_impedance`,
:func:`check_impedance3`), a task-space vector (:func:`task_vector`), the op-space target
(:func:`task_target`) and the ideal task model's forcing (:func:`task_forcing`).
"""

from __future__ import annotations

import numpy as np

from ...core.errors import ScenarioError
from ...core.model import TASK_COORDINATES, RobotModel
from .fields import BuildContext


def joint_target(p: dict, model: RobotModel, ctx: BuildContext) -> np.ndarray:
    """Resolve ``q_final`` or ``x_final`` (position, by IK from q0) to joint angles,
    checking joint limits and reachability."""
    if (p.get("q_final") is None) == (p.get("x_final") is None):
        raise ScenarioError(f"{ctx.path}.q_final", p.get("q_final"),
                            "give exactly one of q_final (joint angles) or x_final (position)")
    if p.get("q_final") is not None:
        q = np.asarray(p["q_final"])
        if np.any(q < model.q_min) or np.any(q > model.q_max):
            raise ScenarioError(f"{ctx.path}.q_final", p["q_final"],
                                f"outside the joint limits [{model.q_min.round(3).tolist()}, "
                                f"{model.q_max.round(3).tolist()}]")
        return q
    x = np.asarray(p["x_final"])
    q, resid = model.inverse_kinematics(x, ctx.q0)
    if resid > 1e-3:
        raise ScenarioError(f"{ctx.path}.x_final", p["x_final"],
                            f"unreachable by {model.name} within its joint limits "
                            f"(closest point found is {resid:.3f} m away)")
    return q


def check_impedance(ctx: BuildContext, names: tuple[str, str, str], M, D, K,
                    values: dict) -> None:
    """Refuse an impedance ``M e'' + D e' + K e`` faster than the control rate: its fastest
    pole (per coordinate) must be at most ``1 / Ts`` [rad/s]. A discrete controller cannot
    realise a faster one, and the ideal response (an explicit ODE solve) would take a time
    proportional to it. ``names``: the fields of M, D, K (M None: unit inertia)."""
    with np.errstate(all="ignore"):
        M, D, K = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (M, D, K)))
        disc = D * D - 4.0 * M * K
        over = disc > 0
        fast = np.where(over, (D + np.sqrt(np.abs(disc))) / (2.0 * M), np.sqrt(K / M))
    limit = 1.0 / ctx.Ts
    bad = ~(np.isfinite(fast) & (fast <= limit))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        name = names[1] if over[i] else names[2]
        ratio = f"{names[1]}/{names[0]}" if over[i] else f"{names[2]}/{names[0]}"
        if names[0] == "1":
            ratio = names[1] if over[i] else names[2]
        raise ScenarioError(f"{ctx.path}.{name}", values[name],
                            f"the impedance's fastest pole is {fast[i]:.3g} rad/s, above "
                            f"1/Ts = {limit:g} rad/s, which a controller at Ts cannot realise; "
                            f"lower {ratio} (or Ts)")


def check_impedance3(ctx: BuildContext, names: tuple[str, str, str, str], P, Q, R, T,
                     values: dict) -> None:
    """Refuse a 3rd-order impedance ``P e^(3) + Q e'' + R e' + T e`` that is unstable (its
    diagonal coefficients positive, Hurwitz needs ``Q R > P T``) or has a pole faster than
    ``1 / Ts`` [rad/s] (see :func:`check_impedance`)."""
    P, Q, R, T = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (P, Q, R, T)))
    for i in range(P.shape[0]):
        roots = np.roots([P[i], Q[i], R[i], T[i]])
        # Routh-Hurwitz on the exact coefficients (positive here), not the sign of the
        # computed roots' real parts: Q R = P T (poles on the imaginary axis) would go either
        # way by a rounding error; a relative 1e-9 margin refuses it
        if not Q[i] * R[i] > P[i] * T[i] * (1.0 + 1e-9):
            raise ScenarioError(f"{ctx.path}.{names[1]}", values[names[1]],
                                f"the impedance {names[0]} s^3 + {names[1]} s^2 + {names[2]} "
                                f"s + {names[3]} must be stable (Hurwitz: {names[1]} "
                                f"{names[2]} > {names[0]} {names[3]}); coordinate {i} has "
                                f"poles {np.round(roots, 3).tolist()}")
        fast = float(np.max(np.abs(roots)))
        if fast > 1.0 / ctx.Ts:
            raise ScenarioError(f"{ctx.path}.{names[1]}", values[names[1]],
                                f"the impedance's fastest pole is {fast:.3g} rad/s, above "
                                f"1/Ts = {1.0 / ctx.Ts:g} rad/s; lower {names[1]}/{names[0]}")


def task_vector(p, key, m, ctx, positive=True):
    """The task-space vector ``p[key]`` as ``m`` floats (one per task coordinate; one value
    for all), None if unset; ``positive``: each must be > 0 (an impedance's diagonal)."""
    v = p[key]
    if v is None:
        return None
    v = np.asarray(v, dtype=float)
    if v.shape == (1,):
        v = np.full(m, v[0])
    if v.shape != (m,):
        raise ScenarioError(f"{ctx.path}.{key}", p[key],
                            f"expected {'1 value' if m == 1 else f'1 or {m} values'} (one per "
                            "task coordinate of robot.task)")
    if positive and not np.all(v > 0):
        raise ScenarioError(f"{ctx.path}.{key}", p[key],
                            "must be > 0 (a positive-definite diagonal impedance)")
    return v


def task_target(p: dict, model: RobotModel, ctx: BuildContext):
    """``(idx, x_d, locked)`` of an op-space section ``p``: the task coordinates of
    ``ctx.task_idx``, the target ``x_d`` (default: the initial pose; reachability checked) and
    the 0-based locked joints."""
    idx = np.asarray(ctx.task_idx, dtype=int)
    m, n = len(idx), model.n
    x0 = model.pose(ctx.q0)[idx]
    kin0 = model.kinematics(ctx.q0)
    still = np.linalg.norm(kin0.J_task(idx), axis=1) < 1e-9
    if still.any():
        names = [TASK_COORDINATES[i] for i in idx[still]]
        raise ScenarioError("robot.task", [TASK_COORDINATES[i] for i in idx],
                            f"{', '.join(names)} cannot move on {model.name} (a zero "
                            "Jacobian row); drop it from the task")
    x_d = task_vector(p, "x_d", m, ctx, positive=False)
    if x_d is None:
        x_d = x0
    pos = [i for i in range(m) if idx[i] < 3]
    if pos:  # reachability of the position part of the target
        p_target = model.position(ctx.q0)
        p_target[idx[pos]] = x_d[pos]
        _, resid = model.inverse_kinematics(p_target, ctx.q0)
        if resid > 1e-3:
            raise ScenarioError(f"{ctx.path}.x_d", p["x_d"],
                                f"unreachable by {model.name} within its joint limits "
                                f"(closest point found is {resid:.3f} m away)")
    locked = [int(j) for j in p["locked_joints"]]  # integers in 1..n (the schema)
    if len(set(locked)) != len(locked):
        raise ScenarioError(f"{ctx.path}.locked_joints", p["locked_joints"],
                            f"distinct joint numbers between 1 and {n}")
    return idx, x_d, [j - 1 for j in locked]


def task_forcing(stiffness, x_d, idx, wrench):
    """``t -> T x_d + h(t)``: the ideal model's forcing (forces on the position axes)."""

    def forcing(t):
        f = stiffness * x_d
        if wrench is not None:
            w = np.asarray(wrench(t))
            f = f + np.concatenate([w[:3], np.zeros(3)])[idx]
        return f

    return forcing
