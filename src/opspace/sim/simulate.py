"""The simulation loop: measure -> controller step -> plant advance -> log (preallocated)."""

from __future__ import annotations

import time
import traceback

import numpy as np

from ..control.base import Controller
from ..core.collector import paused
from ..core.impedance import ImpedanceModel, ideal_response
from ..core.model import TASK_COORDINATES
from ..core.progress import Progress
from ..plant.protocol import PlantProtocol
from .fused import CHUNK, DONE, STATE, TORQUE, FusedPeriods
from .metrics import compute_metrics
from .result import Result
from .scenario import load_scenario


def simulate(plant: PlantProtocol, controller: Controller, duration: float,
             impedance: ImpedanceModel | None = None, meta: dict | None = None,
             progress: bool = False, fused: bool = True) -> Result:
    """Run ``duration`` seconds of closed loop and return the logged :class:`Result`.

    ``fused``: run the periods compiled, a run of them per call, where the plant and the
    controller allow it (:mod:`opspace.sim.fused`; the same numbers, bit for bit); False: every
    period through the Python loop (the reference). ``meta["fused_periods"]`` counts them.

    A non-finite command or state stops the run early; the result then has
    ``meta["success"] = False`` and a message, and holds everything up to that step.
    The plant is used through :class:`~opspace.plant.protocol.PlantProtocol` only, but for
    the own plant's compiled periods (``fused``).
    """
    Ts, n = plant.Ts, plant.n
    K = int(round(duration / Ts))
    if K < 1:
        raise ValueError(f"duration = {duration}: shorter than one control period Ts = {Ts}")
    t = np.zeros(K)
    q, qd, tau_cmd, tau_m = (np.zeros((K, n)) for _ in range(4))
    pose, wrench = np.zeros((K, 6)), np.zeros((K, 6))
    ctrl_time = np.zeros(K)
    shapes = controller.signal_shapes()
    signals = {name: np.zeros((K, *shp)) for name, shp in shapes.items()}
    events: list[dict] = []
    success, message = True, "completed"

    bar = Progress(K, label="simulating") if progress else None
    wall0 = time.perf_counter()
    plant.reset()
    controller.reset(plant.measure())
    k = 0
    done = [0]  # periods the plant has completed (what is logged if a step fails)
    error: BaseException | None = None
    runner = FusedPeriods.for_run(plant, controller, dict(
        t=t, q=q, qd=qd, tau_cmd=tau_cmd, pose=pose, wrench=wrench, tau_m=tau_m,
        ctrl_time=ctrl_time, signals=signals)) if fused else None
    try:
        with paused():  # the loop makes no reference cycles
            k = _loop(plant, controller, K, duration, t, q, qd, tau_cmd, tau_m, pose, wrench,
                      ctrl_time, signals, shapes, events, bar, done, runner)
    except KeyboardInterrupt:
        k = done[0]
        events.append({"t": plant.t, "kind": "interrupted"})
    except Exception as exc:  # noqa: BLE001 - a failing step must not lose the run so far
        k = done[0]
        error = exc
        events.append({"t": plant.t, "kind": "error", "detail": f"{type(exc).__name__}: {exc}",
                       "traceback": "".join(traceback.format_exception(exc))})
    if events and events[-1]["kind"] in ("non_finite_torque", "non_finite_state",
                                         "interrupted", "error"):
        success = False
        last = events[-1]
        message = {"non_finite_torque": "non-finite torque command",
                   "non_finite_state": "plant state diverged",
                   "interrupted": "interrupted by the user",
                   "error": f"error ({last.get('detail', '')})"}[last["kind"]]
        message += f" at t = {last['t']:.4f} s; the result holds the run up to there"
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - wall0
    sl = slice(0, k)
    events.extend(plant.events)
    ctrl_events = getattr(controller, "events", [])
    events.extend(ctrl_events)
    events.sort(key=lambda ev: ev["t"] if isinstance(ev.get("t"), int | float) else np.inf)
    info = dict(meta or {})
    # the controller keeps its newest events in a ring buffer; how many there were in all
    info["controller_events_total"] = int(getattr(ctrl_events, "total", len(ctrl_events)))
    info.update(Ts=Ts, n=n, success=success, message=message, events=events,
                wall_time_s=wall, controller=controller.name, robot=plant.model.name,
                joint_names=plant.model.joint_names, steps=k,
                fused_periods=runner.periods if runner is not None else 0,
                fused_handbacks=runner.handbacks() if runner is not None else {},
                # what kept periods in Python, where a part did for the whole run
                python_part=(FusedPeriods.why_not(plant, controller) if fused
                             and (runner is None or runner.periods < k) else None),
                joint_limits=[plant.model.q_min.tolist(), plant.model.q_max.tolist()])
    if hasattr(controller, "constraint_info"):
        info["constraints"] = controller.constraint_info()
    res = Result(t=t[sl], q=q[sl], qd=qd[sl], tau_cmd=tau_cmd[sl], tau_m=tau_m[sl],
                 pose=pose[sl], wrench=wrench[sl], ctrl_time=ctrl_time[sl],
                 signals={k_: v[sl] for k_, v in signals.items()}, meta=info, error=error)
    if impedance is not None and k > 1:
        try:
            attach_reference(res, plant, impedance,
                             getattr(controller, "t_impedance", 0.0),
                             history=impedance_history(controller))
        except Exception as exc:  # noqa: BLE001 - keep the run without its reference
            res.meta["events"].append({"t": float(res.t[-1]), "kind": "no_reference",
                                       "detail": f"{type(exc).__name__}: {exc}"})
    return res


def _coordinates(plant: PlantProtocol, imp: ImpedanceModel, q, qd):
    """The impedance's coordinates and their rates at the state ``(q, qd)``."""
    idx = np.asarray(imp.idx, dtype=int)
    if imp.coordinate == "joint":
        return q[idx], qd[idx]
    kin = plant.model.kinematics(q, qd)
    return (np.concatenate([kin.p, kin.theta])[idx],
            np.concatenate([kin.J[:3] @ qd, kin.JA @ qd])[idx])


def impedance_history(controller):
    """The gains and target history ``(t, D, K, x_d)`` of the innermost controller of a
    wrapper chain (ObservedWrench, the experiment: ``inner``), or None if they never
    varied (or the controller keeps none)."""
    for _ in range(10):
        hist = getattr(type(controller), "impedance_history", None)
        if hist is not None:
            return controller.impedance_history()
        inner = getattr(controller, "inner", None)
        if inner is None:
            return None
        controller = inner
    return None


def attach_reference(res: Result, plant: PlantProtocol, imp: ImpedanceModel,
                     t_start: float | None = 0.0, history=None) -> None:
    """Store the ideal impedance response in ``res``: from the run's state at ``t_start``
    [s] (the first logged step at or after it; 0: the initial state). Before it, and
    everywhere when ``t_start`` is None (the impedance never started), the reference is the
    run itself: no tracking error is counted where no impedance was imposed. ``history``:
    the controller's varying gains and target, ``(t, D, K, x_d)``
    (:meth:`ImpedanceModel.with_history`), or None."""
    if history is not None:
        imp = imp.with_history(*history)
    idx = np.asarray(imp.idx, dtype=int)
    K = len(res.t)
    k0 = K if t_start is None else int(np.searchsorted(res.t, t_start - 1e-9 * res.Ts))
    x_ref, xd_ref = np.zeros((K, idx.size)), np.zeros((K, idx.size))
    for k in range(min(k0, K)):
        x_ref[k], xd_ref[k] = _coordinates(plant, imp, res.q[k], res.qd[k])
    if k0 < K - 1:
        x0, xd0 = _coordinates(plant, imp, res.q[k0], res.qd[k0])
        x_ref[k0:], xd_ref[k0:] = ideal_response(imp, x0, xd0, res.t[k0:])
    elif k0 == K - 1:
        x_ref[k0], xd_ref[k0] = _coordinates(plant, imp, res.q[k0], res.qd[k0])
    res.reference["x_ref"], res.reference["xd_ref"] = x_ref, xd_ref
    if not (np.all(np.isfinite(x_ref)) and np.all(np.isfinite(xd_ref))):
        raise RuntimeError("the ideal impedance response is not finite")
    names = plant.model.joint_names if imp.coordinate == "joint" else list(TASK_COORDINATES)
    res.meta.update(reference_coordinate=imp.coordinate, reference_idx=idx.tolist(),
                    reference_names=[names[i] for i in idx])


def _loop(plant, controller, K, duration, t, q, qd, tau_cmd, tau_m, pose, wrench, ctrl_time,
          signals, shapes, events, bar, done, runner=None) -> int:
    """The hot loop; returns the number of logged steps. ``runner``: the compiled periods
    (:class:`~opspace.sim.fused.FusedPeriods`) to take where they apply, or None."""
    perf = time.perf_counter
    k = 0
    while k < K:
        if runner is not None and runner.due(k):
            j, stop = runner.run(k, min(K, k - k % CHUNK + CHUNK))
            k += j
            if stop == TORQUE:
                events.append({"t": plant.t, "kind": "non_finite_torque"})
                return k
            done[0] = k
            runner.deliver_interrupt()  # (a Ctrl-C during the run: now its periods count)
            if stop == STATE:
                events.append({"t": plant.t, "kind": "non_finite_state"})
                return k
            if bar is not None and j:
                bar.update(k - 1, plant.t, duration)
            if stop == DONE or k >= K:
                continue
        # one period in Python (where the compiled ones handed back, or without them)
        meas = plant.measure()
        c0 = perf()
        tau = controller.step(meas)
        ctrl_time[k] = perf() - c0
        t[k], q[k], qd[k], tau_cmd[k] = plant.t, plant.q, plant.qd, tau
        pose[k], wrench[k] = plant.model.pose(plant.q), plant.wrench_now()
        for name in shapes:
            signals[name][k] = controller.signals[name]
        if not np.isfinite(tau).all():
            events.append({"t": plant.t, "kind": "non_finite_torque"})
            return k + 1
        plant.advance(tau)
        done[0] = k + 1
        tau_m[k] = plant.tau_m
        if not (np.isfinite(plant.q).all() and np.isfinite(plant.qd).all()):
            events.append({"t": plant.t, "kind": "non_finite_state"})
            return k + 1
        if bar is not None and k % 50 == 0:
            bar.update(k, plant.t, duration)
        k += 1
    return K


def run_scenario(name_or_path: str | None = None, overrides=(), progress: bool = False):
    """Load, build and simulate a scenario (catalogue name or TOML path; ``--set``-style
    overrides); return ``(result, built)`` with the metrics in ``result.meta["metrics"]``."""
    sc = load_scenario(name_or_path, list(overrides))
    built = sc.build()
    res = simulate(built.plant, built.controller, sc.data["duration"],
                   impedance=built.impedance, meta={"name": sc.name, "scenario": sc.data},
                   progress=progress)
    res.meta["metrics"] = compute_metrics(res)
    return res, built
