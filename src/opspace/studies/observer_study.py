"""The stiffness a force step reveals when the wrench is estimated by the momentum observer
(:func:`step_run`, :func:`observer_study`, :func:`phantom_stiffness`.

The experiment: the reference scenario's controller (``yumi_f2_smpc_fl``, the reference of the
claims: op-space SMPC, STA,
``M = 1``, ``D = 10``, ``K = 8 N/m`` on x, y, z, its acceleration tracked through F1 by
feedback linearisation; the plant's torque through F2) holds the hand at the pose of
:data:`STUDY_Q0` (``x_d`` = that pose, away from the straight arm at ``q = 0``, which is
singular); a force step :data:`STEP` acts on the flange from :data:`T_STEP`. The stiffness it
reveals per axis is ``h_i / dx_i``, ``dx`` the steady displacement change (the mean over the
last :data:`TAIL` s against the mean over the :data:`TAIL` s before the step); the ideal
impedance model's response (``res.reference["x_ref"]``, the same step) gives the same ratio
for the asked impedance at the same time, so ``k_ratio = dx_ideal / dx`` is the revealed
stiffness over the ideal one (1: the stiffness asked; the few 1e-3 the response has not
settled by the end cancel out). The wrench the controller is given (:data:`WRENCHES`):
``"observer"`` (:class:`~opspace.control.observed_wrench.ObservedWrench` with
``filter_dc = "unit"``), ``"observer_f1"`` (the same on the F1 model's DC gain of 1.028, as
``plant.measurement.wrench = "observer"`` builds it today), ``"exact"`` (the sensor) or
``"none"`` (the controller rejects the force as a disturbance: a near-infinite stiffness).

The conditions (:data:`CONDITIONS`) add the reference scenario's effects one at a time:
``exact`` (no model error, no delay, no friction), ``model_error`` (``N_hat = 0.9 N``: the
reference controller without delay and friction), ``friction`` (joint friction, its
model 5 % off), ``delay`` (2 steps), and ``default`` (all three, as
``opspace run yumi_f2_smpc_fl``).

Why the observer cannot hold the stiffness under model error (the closed form,
:func:`phantom_stiffness`): the observer on the controller's model ``rho N`` sees, at rest,
``r = tau_ext - (1 - rho) g(q)``; the bias taken at the start removes its value there, and
what is left as the arm moves is a *phantom force* ``h_ph(q) = J^+T (1 - rho) (g(q_b) - g(q))``
that the impedance obeys like a real one: ``K dx = h + h_ph``. Linearised,
``h_ph = -K_ph dx``, and the stiffness the step reveals is ``K + K_ph``. No observer setting
(``K_O``, the bias time, a filter, a dead-band) changes a static, configuration-dependent
force: the observer cannot tell it from an external one.
Equations: docs/equations.md §13.4.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field

import numpy as np

from ..control.observed_wrench import ObservedWrench
from ..core.model import RobotModel
from ..robots import load_robot
from ..sim.metrics import compute_metrics
from ..sim.scenario import REFERENCE_SCENARIO, load_scenario
from ..sim.simulate import simulate
from ..sim.verdict import assess

STUDY_Q0 = (0.0, -0.8, 0.0, 0.9, 0.0, 0.0, 0.0)  # [rad]: hand at ~(0.41, 0.10, 0.50) m
STEP = (0.4, -0.2, 0.3)  # [N] the force step: (h / K) = (5, -2.5, 3.75) cm at K = 8 N/m
T_STEP = 0.5  # [s] after the observer's 0.1 s bias window
DURATION = 6.5  # [s]: 6 s after the step, the slowest ideal pole (0.88 1/s) at e^-5.3
TAIL = 0.25  # [s] averaging window of the steady values (the STA's chattering)

#: the reference scenario's effects, one at a time: name -> --set overrides on
#: :data:`~opspace.sim.scenario.REFERENCE_SCENARIO`
_NO_FRICTION = ("plant.friction=false", "model.friction='none'",
                "controller.friction_compensation=false")
_NO_EFFECTS = ("plant.delay=0", *_NO_FRICTION)
CONDITIONS: dict[str, tuple[str, ...]] = {
    "exact": (*_NO_EFFECTS, "model.n_scale=1.0"),
    "model_error": _NO_EFFECTS,  # N_hat = 0.9 N, the default's
    "friction": ("plant.delay=0", "model.n_scale=1.0"),  # friction, its model 5 % off
    "delay": (*_NO_FRICTION, "model.n_scale=1.0"),
    "default": (),
}
#: the wrench the controller is given: the observer with its filter model rescaled to a unit
#: DC gain, the observer on the filter model as it is (F1: DC gain 1.028), the sensor, none
WRENCHES = ("observer", "observer_f1", "exact", "none")
_SCENARIO_WRENCH = {"observer": "observer", "observer_f1": "observer", "exact": "exact",
                    "none": "none"}
_OBSERVER_OPTIONS = {"observer": {"filter_dc": "unit"}, "observer_f1": {}}


def study_position(q0=STUDY_Q0) -> np.ndarray:
    """The hand's position [m] (3,) at ``q0`` on the YuMi (the held target ``x_d``)."""
    return load_robot("yumi_left").position(np.asarray(q0, dtype=float))


def overrides(condition: str, wrench: str, duration: float = DURATION,
              extra=()) -> list[str]:
    """The ``--set`` overrides on ``default`` of one run."""
    if condition not in CONDITIONS:
        raise ValueError(f"condition = {condition!r}: one of {', '.join(CONDITIONS)}")
    if wrench not in WRENCHES:
        raise ValueError(f"wrench = {wrench!r}: one of {', '.join(WRENCHES)}")
    x_d = ", ".join(f"{v:.17g}" for v in study_position())
    q0 = ", ".join(f"{v:g}" for v in STUDY_Q0)
    step = ", ".join(f"{v:g}" for v in STEP)
    return [f"duration={duration:g}", f"robot.q0=[{q0}]", f"controller.x_d=[{x_d}]",
            f"plant.wrench.value=[{step}, 0, 0, 0]", f"plant.wrench.t_on={T_STEP:g}",
            f"plant.measurement.wrench='{_SCENARIO_WRENCH[wrench]}'", *CONDITIONS[condition],
            *extra]


@dataclass
class StepRun:
    """One run: the stiffness revealed per axis (x, y, z) and the response."""

    condition: str
    wrench: str
    verdict: str
    k_asked: list[float]  # [N/m]
    k_revealed: list[float]  # h / dx [N/m]
    k_ratio: list[float]  # dx_ideal / dx: revealed over the ideal impedance's (1: as asked)
    t: list[float] = field(repr=False)  # [s] from the step, decimated
    dx: list[list[float]] = field(repr=False)  # [m] (k, 3) displacement from before the step
    dx_ideal: list[list[float]] = field(repr=False)  # [m] the ideal impedance's
    q_end: list[float] = field(default_factory=list, repr=False)  # [rad]
    #: the closed form's steady displacement [m] (3,) for the observer runs, from the
    #: configurations the run went through: ``K dx = h + h_ph(q_end) - h_ph(q_step)``
    dx_phantom: list[float] | None = None
    overrides: list[str] = field(default_factory=list, repr=False)

    @property
    def command(self) -> str:
        return "opspace run default " + " ".join(f'--set "{o}"' for o in self.overrides)


def _steady(t: np.ndarray, x: np.ndarray, t_end: float) -> np.ndarray:
    sel = (t > t_end - TAIL) & (t <= t_end)
    return x[sel].mean(axis=0)


def step_run(condition: str, wrench: str, duration: float = DURATION, extra=(),
             decimate: int = 20, observer: dict | None = None) -> StepRun:
    """Run one condition with one wrench source; :class:`StepRun` (module docstring).
    ``observer``: keyword options of :class:`~opspace.control.observed_wrench.ObservedWrench`
    (``rows``, ``filter_dc``) for the observer runs, over the wrench source's own."""
    ov = overrides(condition, wrench, duration, extra)
    sc = load_scenario(REFERENCE_SCENARIO, ov)
    built = sc.build()
    ctrl = built.controller
    observer = {**_OBSERVER_OPTIONS.get(wrench, {}), **(observer or {})}
    if observer and isinstance(ctrl, ObservedWrench):
        ctrl = ObservedWrench(ctrl.inner, K_O=float(ctrl.observer.K_O[0]), delay=ctrl.delay,
                              filter_model=ctrl.filter_model,
                              bias_time=ctrl.bias_time, **observer)
    res = simulate(built.plant, ctrl, duration, impedance=built.impedance,
                   meta={"name": sc.name, "scenario": sc.data})
    verdict = assess(res, compute_metrics(res))["verdict"]
    t, x = res.t, res.pose[:, :3]
    x_ref = res.reference.get("x_ref")
    if x_ref is None or x_ref.shape[0] != t.shape[0]:
        x_ref = np.full_like(x, np.nan)
    before, end = T_STEP - 1e-9, float(t[-1])
    dx = _steady(t, x, end) - _steady(t, x, before)
    dx_ideal = _steady(t, x_ref, end) - _steady(t, x_ref, before)
    h = np.asarray(STEP)
    K = np.asarray(built.impedance.K, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        k_rev, ratio = h / dx, dx_ideal / dx
    x0, r0 = _steady(t, x, before), _steady(t, x_ref, before)
    dx_ph = None
    if isinstance(ctrl, ObservedWrench):
        dc = 1.0 if ctrl.filter_model is None or ctrl.filter_dc == "unit" else (
            float(np.polyval(ctrl.filter_model[0], 0.0) / np.polyval(ctrl.filter_model[1], 0.0)))
        q_step = res.q[np.searchsorted(t, T_STEP) - 1]
        dh = (observer_static_wrench(built.truth, built.belief, res.q[-1], dc_gain=dc)
              - observer_static_wrench(built.truth, built.belief, q_step, dc_gain=dc))[:3]
        dx_ph = ((h + dh) / K).tolist()
    sel = slice(0, None, decimate)
    return StepRun(condition, wrench, verdict, K.tolist(), k_rev.tolist(), ratio.tolist(),
                   (t[sel] - T_STEP).tolist(), (x[sel] - x0).tolist(),
                   (x_ref[sel] - r0).tolist(), q_end=res.q[-1].tolist(), overrides=ov,
                   dx_phantom=dx_ph)


def _run(args) -> StepRun:
    return step_run(*args)


def observer_study(conditions=tuple(CONDITIONS), wrenches=WRENCHES, duration=DURATION,
                   workers: int | None = 2) -> list[StepRun]:
    """Every condition x wrench source (independent runs, ``workers`` processes; 1: in
    this process)."""
    jobs = [(c, w, duration) for c in conditions for w in wrenches]
    if workers == 1 or len(jobs) == 1:
        return [_run(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers or os.cpu_count()) as ex:
        return list(ex.map(_run, jobs))


# -- the closed form ---------------------------------------------------------------------------
def observer_static_wrench(truth: RobotModel, belief: RobotModel, q, damping: float = 1e-3,
                           dc_gain: float = 1.0) -> np.ndarray:
    """The wrench [N, N m] (6,) the momentum observer on ``belief`` reports at rest at ``q``
    without any contact: the damped least squares (as
    :meth:`~opspace.control.momentum_observer.MomentumObserver.wrench`) of its steady
    residual ``belief.gravity - dc_gain truth.gravity`` (its gravity minus the torque it
    believes holds the truth at rest: ``r = rho g - g`` for ``N_hat = rho N``; ``dc_gain``
    its filter model's, which the torque that reaches the joints does not have)."""
    q = np.asarray(q, dtype=float)
    r = belief.gravity(q) - dc_gain * truth.gravity(q)
    J = belief.kinematics(q).J
    return np.linalg.solve(J @ J.T + damping**2 * np.eye(6), J @ r)


def phantom_stiffness(truth: RobotModel, belief: RobotModel, q, damping: float = 1e-3,
                      eps: float = 1e-6) -> np.ndarray:
    """``K_ph`` [N/m] (3, 3): ``-d h_ph / dx`` of the observer's phantom force along hand
    motions ``dq = J^+ dx`` at ``q`` (orientation kept; central differences of
    :func:`observer_static_wrench`). The step reveals ``K + K_ph``."""
    q = np.asarray(q, dtype=float)
    Jp = np.linalg.pinv(belief.kinematics(q).J)  # (7, 6)
    out = np.zeros((3, 3))
    for i in range(3):
        dq = Jp[:, i] * eps
        out[:, i] = -(observer_static_wrench(truth, belief, q + dq, damping)[:3]
                      - observer_static_wrench(truth, belief, q - dq, damping)[:3]) / (2 * eps)
    return out


def as_json(rows: list[StepRun]) -> list[dict]:
    """The rows as plain dicts (every array a list)."""
    return [{**asdict(r), "command": r.command} for r in rows]
