"""The metrics of docs/equations.md §16.2, computed from a :class:`~opspace.sim.result.Result`."""

from __future__ import annotations

import numpy as np

from ..core.model import TASK_COORDINATES
from ..robots import FRANKA_TORQUE_RATE, FRANKA_TORQUE_STEP
from .identify import fit_response
from .result import Result
from .verdict import assess


def tracked_coordinates(res: Result) -> np.ndarray:
    """The logged coordinates the ideal reference applies to, (K, m)."""
    idx = np.asarray(res.meta["reference_idx"], dtype=int)
    src = res.q if res.meta["reference_coordinate"] == "joint" else res.pose
    return src[:, idx]


def tracking_error(res: Result) -> np.ndarray:
    """``x(t) - x_ref(t)`` (K, m): the impedance tracking error."""
    return tracked_coordinates(res) - res.reference["x_ref"]


def tail(a: np.ndarray, frac: float) -> np.ndarray:
    """The last ``frac`` of a time series (at least 2 samples)."""
    k = max(2, int(round(len(a) * frac)))
    return a[-k:]


def total_variation_rate(tau: np.ndarray, duration: float) -> np.ndarray:
    """Total variation of each column per second, ``sum |tau[k+1]-tau[k]| / T`` (n,)."""
    return np.abs(np.diff(tau, axis=0)).sum(axis=0) / duration


def high_frequency_share(tau: np.ndarray, Ts: float, f_cut: float) -> np.ndarray:
    """Share of each column's (mean-removed) signal power above ``f_cut`` [Hz] (n,)."""
    x = tau - tau.mean(axis=0)
    P = np.abs(np.fft.rfft(x, axis=0)) ** 2
    f = np.fft.rfftfreq(len(x), Ts)
    tot = P.sum(axis=0)
    return np.where(tot > 0, P[f > f_cut].sum(axis=0) / np.where(tot > 0, tot, 1), 0.0)


#: the largest change of a commanded joint torque in one 1 ms control period [N m] that a
#: real Franka accepts: libfranka aborts the motion (``controller_torque_discontinuity``) past
#: the datasheet's dtau_max = 1000 N m/s (:data:`opspace.robots.FRANKA_TORQUE_STEP`)
TORQUE_STEP_MAX = FRANKA_TORQUE_STEP
#: the same as a rate [N m/s]: compute_metrics bounds each step by it times Ts (1 N m at 1 ms)
TORQUE_RATE_MAX = FRANKA_TORQUE_RATE


def torque_steps(tau: np.ndarray, step_max: float = TORQUE_STEP_MAX) -> dict:
    """The steps ``k -> k+1`` of a (K, n) torque log against a bound ``step_max`` [N m] on
    ``|tau[k+1] - tau[k]|``: ``steps`` (K - 1), ``count`` and ``share`` of the steps in which
    any joint changes by more than ``step_max`` (a non-finite change counts as more),
    ``max_per_joint`` (n,) and ``max``, the largest change [N m] (NaN when non-finite)."""
    tau = np.asarray(tau, dtype=float)
    if tau.ndim != 2:
        raise ValueError(f"tau: expected a (K, n) torque log, got shape {tau.shape}")
    d = np.abs(np.diff(tau, axis=0))
    over = ~np.all(d <= step_max, axis=1)  # NaN compares False: counted as over
    steps, count = int(d.shape[0]), int(over.sum())
    per_joint = d.max(axis=0) if steps else np.zeros(tau.shape[1])
    return {"step_max": float(step_max), "steps": steps, "count": count,
            "share": count / steps if steps else 0.0, "max_per_joint": per_joint.tolist(),
            "max": float(per_joint.max()) if per_joint.size else 0.0}


def peak_to_peak(a: np.ndarray) -> np.ndarray:
    return a.max(axis=0) - a.min(axis=0)


def constraint_metrics(res: Result, cons: dict) -> dict:
    """Max deviation of held Euler angles from their start [rad] and of locked joints [rad];
    joint-limit violations (samples beyond a position limit, count)."""
    out: dict = {}
    # held from the controller's start: t = 0, or "t_start" (an experiment's hand-over)
    k0 = int(np.searchsorted(res.t, cons.get("t_start", res.t[0]) - 1e-9 * res.Ts))
    k0 = min(k0, len(res.t) - 1)
    a = cons.get("held_angles") or []
    if a:
        th = res.pose[k0:, 3:][:, a]
        out["orientation_max_dev"] = np.abs(th - th[0]).max(axis=0).tolist()
    lj = cons.get("locked_joints") or []
    if lj:
        out["locked_max_dev"] = np.abs(res.q[k0:, lj] - res.q[k0, lj]).max(axis=0).tolist()
    lim = res.meta.get("joint_limits")
    if lim:
        lo, hi = np.asarray(lim[0]), np.asarray(lim[1])
        out["limit_violations"] = int(np.sum((res.q < lo) | (res.q > hi)))
    return out


def asked_impedance(res: Result) -> dict | None:
    """The asked task impedance of a run: ``{"M", "D", "K", "P" (or None), "x_d"}``, (m,)
    each on the reference's coordinates, or None (not an op-space impedance run).

    From ``meta["impedance"]`` when the run stored it, else from the scenario's controller
    section (``opspace_smpc``: M, D, K; ``opspace_smpc3``: P, Q, R, T as P, M, D, K; x_d
    none: the initial pose); None too when the section schedules its gains or rate-limits
    its target (``schedule``, ``target_v_max``, ``target_a_max``)."""
    if res.meta.get("reference_coordinate") != "task":
        return None
    idx = np.asarray(res.meta["reference_idx"], dtype=int)
    m = idx.size
    stored = res.meta.get("impedance")
    if stored is None:
        c = (res.meta.get("scenario") or {}).get("controller") or {}
        keys = {"opspace_smpc": ("M", "D", "K", None),
                "opspace_smpc3": ("Q", "R", "T", "P")}.get(c.get("type"))
        if keys is None or any(k is not None and k not in c for k in keys):
            return None
        if c.get("schedule") or c.get("target_v_max") is not None or \
                c.get("target_a_max") is not None:
            return None  # gains or target that vary: no one constant impedance was asked
        stored = {"M": c[keys[0]], "D": c[keys[1]], "K": c[keys[2]],
                  "P": c[keys[3]] if keys[3] else None, "x_d": c.get("x_d")}
    out = {k: None if stored.get(k) is None else
           np.broadcast_to(np.asarray(stored[k], dtype=float), (m,)).copy()
           for k in ("M", "D", "K", "P", "x_d")}
    if out["x_d"] is None:
        out["x_d"] = res.pose[0, idx]
    return out


def identified_impedance(res: Result) -> dict | None:
    """The apparent impedance of a run under its own wrench (:mod:`opspace.sim.identify`):
    per position axis with a non-zero force, the least-squares ``M, D, K`` against the
    asked, fitted on the logged pose and wrench from the impedance's start
    (``meta["reference_t_start"]``, else the constraints' ``t_start``, else 0). None when
    the run applied no force or has no op-space impedance."""
    asked = asked_impedance(res)
    if asked is None:
        return None
    idx = np.asarray(res.meta["reference_idx"], dtype=int)
    cols = [i for i in range(idx.size) if idx[i] < 3]
    t_start = res.meta.get("reference_t_start")
    if t_start is None:
        t_start = (res.meta.get("constraints") or {}).get("t_start", res.t[0])
    if t_start is None:  # the impedance never started
        return None
    k0 = int(np.searchsorted(res.t, t_start - 1e-9 * res.Ts))
    h = res.wrench[k0:, idx[cols]] if cols else np.zeros((0, 0))
    order = 3 if asked.get("P") is not None else 2
    if not cols or len(res.t) - k0 < 3 * (order + 2) or not np.any(h != 0):
        return None  # too short for the fit's coefficients (3 samples each), or no force
    sub = {k: None if v is None else v[cols] for k, v in asked.items()}
    fits = fit_response(res.t[k0:], res.pose[k0:, idx[cols]], h, sub,
                        [TASK_COORDINATES[i] for i in idx[cols]], targets=sub["x_d"])
    return {"fit": "least squares of the once-integrated impedance equation over the run's "
                   "own wrench and pose (x' by central differences, the rest position "
                   "fitted: equilibrium_m; the asked target: target_m)",
            "t_start": float(res.t[k0]), "axes": [f.to_dict() for f in fits]}


def compute_metrics(res: Result, tail_fraction: float = 0.2, f_cut: float = 10.0) -> dict:
    """All metrics as a JSON-ready dict (lists per axis/joint)."""
    T = float(res.t[-1] - res.t[0]) + res.Ts
    out: dict = {"duration_s": T, "success": res.success}
    if "x_ref" in res.reference:
        e = tracking_error(res)
        out["tracking"] = {
            "coordinate": res.meta["reference_coordinate"],
            "names": res.meta.get("reference_names"),
            "rms": np.sqrt(np.mean(e**2, axis=0)).tolist(),
            "max_abs": np.abs(e).max(axis=0).tolist(),
            "final_abs": np.abs(e[-1]).tolist(),
            "tail_rms": np.sqrt(np.mean(tail(e, tail_fraction) ** 2, axis=0)).tolist(),
            "tail_peak_to_peak": peak_to_peak(tail(e, tail_fraction)).tolist(),
        }
    out["chattering"] = {
        "f_cut_hz": f_cut,
        "tv_per_s": total_variation_rate(res.tau_cmd, T).tolist(),
        "hf_share": high_frequency_share(res.tau_cmd, res.Ts, f_cut).tolist(),
    }
    # the commanded torque's steps against a Franka's limit: 1000 N m/s, 1 N m per 1 ms step
    out["torque_steps"] = torque_steps(res.tau_cmd, TORQUE_RATE_MAX * res.Ts)
    cons = res.meta.get("constraints")
    if cons:
        out["constraints"] = constraint_metrics(res, cons)
    if "sigma" in res.signals:
        s = tail(res.signals["sigma"], tail_fraction)
        out["limit_cycle"] = {"sigma_tail_peak_to_peak": peak_to_peak(s).tolist()}
    ct = res.ctrl_time * 1e6
    wall = float(res.meta.get("wall_time_s", np.nan))
    out["cost"] = {
        "ctrl_step_median_us": float(np.median(ct)),
        "ctrl_step_p99_us": float(np.percentile(ct, 99)),
        "sim_s_per_wall_s": T / wall if wall > 0 else None,
        # the share of periods run compiled (opspace.sim.fused: their ctrl_time is the compiled
        # step's own, without the Python call around it)
        "fused_share": float(res.meta.get("fused_periods", 0)) / max(1, len(res.t)),
        # the part that kept the run's periods in Python (None: none did for the whole run)
        "python_part": res.meta.get("python_part"),
    }
    try:  # an optional fit: its failure must not cost the run its metrics
        ident = identified_impedance(res)
    except (ValueError, np.linalg.LinAlgError) as exc:
        ident = {"error": f"{type(exc).__name__}: {exc}"}
    if ident is not None:
        out["identified_impedance"] = ident
    out["events"] = len(res.meta.get("events", []))
    out["verdict"] = assess(res, out)
    return out
