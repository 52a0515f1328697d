"""The verdict of a run: did the controller keep control? Computed from what happened.

One word per run, the most severe that applies, with every reason found:

======================= ==== ==================================================================
verdict                 exit what happened
======================= ==== ==================================================================
``ok``                  0    none of the below
``error``               1    an exception inside a controller or plant step (a programming
                             error; the partial result is kept)
``diverged``            3    a non-finite torque command or plant state
``tracking_lost``       4    the impedance tracking error over the last 20% of the run is
                             beyond the loss-of-control bounds
``limits_hit``          5    a joint hit its mechanical end stop, or went past a position
                             limit by more than ``LIMIT_TOL``
``constraint_violated`` 6    a locked joint or a held Euler angle left its loss-of-control
                             bound
``interrupted``         130  Ctrl-C (130 = 128 + SIGINT, the shell's convention)
======================= ==== ==================================================================

Exit code 2 is reserved for bad input (a one-line error before anything runs).

A scenario that shows a failure on purpose (a loss of control without prediction, a safe
hold the model predicts) says so in its ``expect`` field, the verdicts its description
promises: ``opspace run`` then exits 0 when the verdict is one of them, and 7
(``UNEXPECTED_OK``) when such a scenario ends ``ok`` after all. The verdict's word stays what
happened, so studies count it alike.

The bounds below mark a *lost* run, not a badly tuned one: they are the size of error at
which a user would say the controller no longer does what it was asked, far above the
errors of the thesis's tuned runs (millimetres, milliradians) and above those of its
deliberately detuned ones (C1's 0.33 rad offset under model error, C4's reaching phase of
0.34 rad, C10's 3 cm lag and 0.23 rad orientation drift at W = 2), so a study can tell a
poor run (look at the metrics) from a lost one (look at the verdict).
"""

from __future__ import annotations

import numpy as np

from ..core.model import TASK_COORDINATES
from .result import Result

#: verdicts from most to least severe, each with its exit code
EXIT_CODES: dict[str, int] = {
    "error": 1,
    "interrupted": 130,
    "diverged": 3,
    "tracking_lost": 4,
    "limits_hit": 5,
    "constraint_violated": 6,
    "ok": 0,
}
VERDICTS = tuple(EXIT_CODES)
#: the verdicts a scenario may expect (its ``expect`` field): the outcomes of a run, not
#: an exception or Ctrl-C
EXPECTABLE_VERDICTS = ("ok", "diverged", "tracking_lost", "limits_hit", "constraint_violated")
#: exit code of a run that ended ok where its scenario expects a failure
UNEXPECTED_OK = 7

#: task-space position error [m] beyond which tracking is lost: a quarter of the YuMi
#: arm's reach (~0.56 m) — the arm is no longer near where the impedance puts it
TRACKING_LOST_POSITION = 0.25
#: joint-space or Euler-angle error [rad] beyond which tracking is lost (57 degrees)
TRACKING_LOST_ANGLE = 1.0
#: the final share of the run over which a tracking error counts as lost
TAIL = 0.2
#: a locked joint that moved this far [rad] (5.7 degrees) is no longer locked
LOCKED_LOST = 0.1
#: a held Euler angle this far from its start [rad] (20 degrees) is no longer held
ORIENTATION_LOST = 0.35
#: how far past a position limit [rad] counts as a limit violation (numerical slack of a
#: joint braking onto its limit in one control period)
LIMIT_TOL = 1e-3


def assess(res: Result, metrics: dict) -> dict:
    """The verdict of ``res`` from its events and ``metrics`` (:func:`compute_metrics`).

    Returns ``{"verdict": str, "reasons": [str, ...], "expected": bool, "exit_code": int}``;
    ``reasons`` lists every finding, most severe first, each with the numbers behind it;
    ``expected``: whether the verdict is one the scenario's ``expect`` names (``["ok"]``
    without a scenario), which makes the exit code 0 (see :func:`exit_code`).
    """
    found: dict[str, list[str]] = {v: [] for v in VERDICTS}
    events = res.meta.get("events", [])
    for ev in events:
        kind, t = ev.get("kind"), ev.get("t")
        at = f" at t = {t:.3f} s" if isinstance(t, int | float) else ""
        if kind == "error":
            found["error"].append(f"{ev.get('detail', 'exception')}{at}")
        elif kind == "interrupted":
            found["interrupted"].append(f"interrupted by the user{at}")
        elif kind == "non_finite_torque":
            found["diverged"].append(f"non-finite torque command{at}")
        elif kind == "non_finite_state":
            found["diverged"].append(f"plant state diverged{at}")
    _tracking(res, metrics, found)
    _limits(res, events, found)
    _constraints(res, metrics, found)
    verdict = next((v for v in VERDICTS if found[v]), "ok")
    reasons = [r for v in VERDICTS for r in found[v]]
    expect = list(res.meta.get("scenario", {}).get("expect", ["ok"]))
    return {"verdict": verdict, "reasons": reasons, "expected": verdict in expect,
            "exit_code": exit_code(verdict, expect)}


def exit_code(verdict: str, expect=("ok",)) -> int:
    """The exit code of a run that ended ``verdict`` in a scenario expecting one of
    ``expect``: 0 when expected; else the verdict's own code, or :data:`UNEXPECTED_OK`
    for an ``ok`` the scenario did not expect."""
    if verdict in expect:
        return 0
    return UNEXPECTED_OK if verdict == "ok" else EXIT_CODES[verdict]


def _tracking(res: Result, metrics: dict, found: dict) -> None:
    """Lost tracking: over the last ``TAIL`` of the run, the error to the ideal response
    beyond the bounds. A transient error that recovers is not a loss of control (an
    acceleration bound may hold a joint back from a step, ``fig5_12``), one that is still
    there at the end is. In joint space the reference is first clipped to the position
    limits: a response that leaves the joint's range cannot be tracked by a controller that
    keeps the limits."""
    tr = metrics.get("tracking")
    if not tr or "x_ref" not in res.reference:
        return
    names = tr.get("names") or [str(i) for i in range(len(tr["max_abs"]))]
    idx = np.asarray(res.meta["reference_idx"], dtype=int)
    ref = res.reference["x_ref"]
    lim = res.meta.get("joint_limits")
    if tr["coordinate"] == "joint":
        x = res.q[:, idx]
        if lim:
            ref = np.clip(ref, np.asarray(lim[0])[idx], np.asarray(lim[1])[idx])
    else:
        x = res.pose[:, idx]
    k0 = int(len(ref) * (1.0 - TAIL))
    err = np.abs(x[k0:] - ref[k0:]).max(axis=0)
    for name, e in zip(names, err, strict=True):
        position = tr["coordinate"] == "task" and name in ("x", "y", "z")
        bound = TRACKING_LOST_POSITION if position else TRACKING_LOST_ANGLE
        if not np.isfinite(e) or e > bound:
            unit = "m" if position else "rad"
            found["tracking_lost"].append(
                f"tracking error on {name} is {e:.3g} {unit} over the last "
                f"{TAIL:.0%} of the run (lost beyond {bound:g})")


def _limits(res: Result, events: list, found: dict) -> None:
    names = res.meta.get("joint_names") or [str(j) for j in range(res.q.shape[1])]
    stops: dict[int, list[float]] = {}
    for ev in events:
        if ev.get("kind") == "end_stop":
            stops.setdefault(int(ev["joint"]), []).append(float(ev["t"]))
    for j, ts in sorted(stops.items()):
        found["limits_hit"].append(f"joint {j + 1} ({names[j]}) hit its end stop {len(ts)} "
                                   f"time(s), first at t = {ts[0]:.3f} s")
    lim = res.meta.get("joint_limits")
    if not lim or len(res.q) == 0:
        return
    lo, hi = np.asarray(lim[0]), np.asarray(lim[1])
    past = np.maximum(lo - res.q, res.q - hi)  # (K, n), > 0 beyond a limit
    worst = np.nanmax(np.where(np.isfinite(past), past, np.inf), axis=0)
    for j in np.flatnonzero(worst > LIMIT_TOL):
        if j in stops:
            continue  # already reported as an end-stop hit
        k = int(np.argmax(past[:, j] > LIMIT_TOL))
        found["limits_hit"].append(
            f"joint {j + 1} ({names[j]}) went {worst[j]:.3g} rad past its position limit, "
            f"first at t = {res.t[k]:.3f} s")


def _constraints(res: Result, metrics: dict, found: dict) -> None:
    cons = metrics.get("constraints") or {}
    info = res.meta.get("constraints") or {}
    locked = [f"joint {j + 1}" for j in info.get("locked_joints", [])]
    held = [TASK_COORDINATES[3 + a] for a in info.get("held_angles", [])]
    for key, bound, what, labels in (
            ("locked_max_dev", LOCKED_LOST, "locked", locked),
            ("orientation_max_dev", ORIENTATION_LOST, "held", held)):
        for i, dev in enumerate(cons.get(key, [])):
            if not np.isfinite(dev) or dev > bound:
                label = labels[i] if i < len(labels) else f"#{i + 1}"
                found["constraint_violated"].append(
                    f"{what} {label} moved {dev:.3g} rad from its start (lost beyond "
                    f"{bound:g})")
