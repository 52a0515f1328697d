"""The impedance identification run: a scenario's end-effector pushed by a force pulse on
each task axis in turn (:class:`~opspace.sim.identify.StepExcitation`), simulated, and the
apparent ``M, D, K`` fitted per axis (:func:`~opspace.sim.identify.identify_run`).
Equations: docs/equations.md §16.3.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..core.errors import ScenarioError
from ..core.impedance import ImpedanceModel
from ..core.model import TASK_COORDINATES
from ..core.schema import MAX_STEPS
from ..plant import Wrench
from ..sim.identify import Identification, StepExcitation, default_hold, identify_run, target_of
from ..sim.scenario import load_scenario
from ..sim.simulate import simulate

#: the static displacement a default step amplitude asks for [m] (``A = K * 0.05``): above
#: the cm-level wander of a friction-limited run (the default's C10-like 1-3 cm), small
#: against the YuMi's reach (~0.56 m)
DEFAULT_DISPLACEMENT = 0.05


class IdentificationFailed(RuntimeError):
    """The identification run itself failed (diverged, lost, an error in a step): not a
    user's mistake. ``result``: the run up to there, to be saved and looked at."""

    def __init__(self, message: str, result):
        super().__init__(message)
        self.result = result


def _parse_axes(axes, task_idx: np.ndarray) -> list[int]:
    names = [TASK_COORDINATES[i] for i in task_idx]
    pos = [n for n, i in zip(names, task_idx, strict=True) if i < 3]
    if axes is None:
        axes = pos
    if not axes:
        raise ScenarioError("--axes", axes, f"no position coordinate in the task {names}: "
                            "identification applies forces (x, y, z)")
    out = []
    for a in axes:
        if a not in pos or a in out:
            raise ScenarioError("--axes", ",".join(axes),
                                f"distinct position coordinates of the task, from {pos}")
        out.append(a)
    return [TASK_COORDINATES.index(a) for a in out]


def identify(scenario: str | None = None, overrides: Sequence[str] = (),
             axes: Sequence[str] | None = None, amplitude: Sequence[float] | None = None,
             hold: float | None = None, t_first: float | None = None,
             progress: bool = False) -> Identification:
    """Run ``scenario`` with force pulses on ``axes`` (names, default every position axis
    of the task) and fit the apparent impedance per axis.

    amplitude: [N], one value for all axes or one per axis (default: ``K * 0.05 m``);
    hold: each pulse's on (and off) time [s] (default
    :func:`~opspace.sim.identify.default_hold`); t_first: the first pulse [s] (default:
    ``hold``, the start's transient settled to 2 %); the fit's window starts there. The
    scenario's own wrench is replaced by the pulses (the controller measures them as its
    ``plant.measurement.wrench`` says). Bad values: a one-line
    :class:`~opspace.core.errors.ScenarioError`.
    """
    sc = load_scenario(scenario, list(overrides))
    if sc.data["experiment"]["enabled"]:
        raise ScenarioError("experiment.enabled", True, "identification drives the "
                            "controller from t = 0; set it false")
    c = sc.data["controller"]
    for key in ("schedule", "target_v_max", "target_a_max"):
        if c.get(key):
            raise ScenarioError(f"controller.{key}", c[key], "identification fits one "
                                "constant impedance: leave the gains and target unscheduled")
    built = sc.build()
    imp = built.impedance
    if imp is None or imp.coordinate != "task":
        raise ScenarioError("controller.type", sc.data["controller"]["type"],
                            "identification needs an operational-space impedance "
                            "(opspace_smpc or opspace_smpc3)")
    idx = np.asarray(imp.idx, dtype=int)
    ax = _parse_axes(list(axes) if axes is not None else None, idx)
    pos = [int(np.flatnonzero(idx == a)[0]) for a in ax]  # where in the task
    K = np.asarray(imp.K, dtype=float)
    if amplitude is None:
        amp = K[pos] * DEFAULT_DISPLACEMENT
    else:
        amp = np.asarray(list(amplitude), dtype=float).ravel()
        if amp.size == 1:
            amp = np.full(len(ax), amp[0])
        if amp.size != len(ax) or not np.all(np.isfinite(amp)) or np.any(amp == 0):
            raise ScenarioError("--amplitude", list(amplitude),
                                f"one non-zero finite force [N] or one per axis "
                                f"({len(ax)})")
    if hold is None:
        hold = default_hold(imp, pos)
    if not (np.isfinite(hold) and hold > 0):
        raise ScenarioError("--hold", hold, "a finite time > 0 [s]")
    if t_first is None:
        t_first = hold
    if not (np.isfinite(t_first) and t_first >= 0):
        raise ScenarioError("--t-first", t_first, "a finite time >= 0 [s]")
    # edges over 20 control periods, at most a tenth of the hold
    exc = StepExcitation(ax, amp, float(t_first), float(hold),
                         rise=min(20 * sc.data["Ts"], 0.1 * float(hold)))
    steps = exc.duration / sc.data["Ts"]
    if steps > MAX_STEPS:
        field, value = (("--t-first", t_first) if t_first > 2 * hold * len(ax)
                        else ("--hold", hold))
        raise ScenarioError(field, value, f"the run ({exc.duration:g} s) exceeds "
                            f"{MAX_STEPS} control steps; shorten it or use fewer axes")
    x_d = target_of(imp, built.plant.wrench)
    built.plant.wrench = Wrench(function=exc)
    if built.plant.wrench.never_acts:  # the plants skip a wrench that never acts
        raise RuntimeError("the excitation would be skipped by the plant")

    def forcing(t: float) -> np.ndarray:
        return K * x_d + np.concatenate([exc(t)[:3], np.zeros(3)])[idx]

    asked_model = ImpedanceModel(M=imp.M, D=imp.D, K=imp.K, forcing=forcing,
                                 coordinate="task", idx=idx, P=imp.P)
    res = simulate(built.plant, built.controller, exc.duration, impedance=asked_model,
                   meta={"name": sc.name, "scenario": sc.data, "identify": exc.to_dict()},
                   progress=progress)
    if not res.success:
        raise IdentificationFailed(f"the identification run of {sc.name} failed: "
                                   f"{res.meta['message']}", res)
    return identify_run(res, exc, imp, x_d, built.plant.model, sc.name,
                        sc.data["plant"]["measurement"]["wrench"])
