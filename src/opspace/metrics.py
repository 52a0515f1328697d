"""The metrics of SPEC section 6, computed from a :class:`~opspace.result.Result`."""

from __future__ import annotations

import numpy as np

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
    }
    out["events"] = len(res.meta.get("events", []))
    out["verdict"] = assess(res, out)
    return out
