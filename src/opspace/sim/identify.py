"""Impedance identification: the apparent ``M, D, K`` of a run, per task axis.

The controller is asked for ``M x'' + D x' + K (x - x_d) = h`` (thesis 4.1; 3rd order:
``P x''' + ...``). Identification applies a known force ``h`` and fits the coefficients to
the response by linear least squares, one axis at a time (the asked model is diagonal: a
response of axis i to the force on axis j is coupling, and it stays in the fit's residual).

The fit uses the equation **integrated once** from the window's start ``t0``::

    int_t0^t h = K int_t0^t (x - x_d) + D (x(t) - x(t0)) + M (x'(t) - x'(t0)) [+ P (x'' ...)]

which is the same equation (the sliding variable ``S`` of thesis 4.3 is this integral) but
needs one derivative less: ``x'`` by second-order central differences of the logged
position (``numpy.gradient``), ``x''`` (3rd order only) by differencing twice, the
integrals by the trapezoidal rule. No acceleration of a chattering signal is ever formed.
The rest position is fitted as well (``x_e``, one more unknown) unless given: a controller
that holds the arm a little off its target (friction, model error) still shapes the
impedance about where it holds it; how far that is from ``x_d`` is reported beside, and is
the tracking metric's business.

The excitation (:class:`StepExcitation`) is a force pulse on each axis in turn: a step on
(response from rest: ``h / M`` initial acceleration, ``D`` the decay, ``K^-1 h`` the final
displacement), held, then a step off (the same again from the displaced state). A step
needs no band to be chosen, is what one can repeat on the robot with a weight, and its
response is easy to read against the ideal one. One axis at a time, in one run
(:mod:`opspace.studies.impedance_study` runs it; :func:`identify_run` analyses it).
Equations: docs/equations.md §16.3.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.impedance import ImpedanceModel, ideal_response
from ..core.model import TASK_COORDINATES

#: the coefficient names by model order, lowest derivative first (x, x', x'', x''')
COEFFICIENTS = {2: ("K", "D", "M"), 3: ("K", "D", "M", "P")}


@dataclass
class AxisFit:
    """The fit of one task axis.

    name: the coordinate ("x", "y", "z"); asked / identified: coefficient by name
    ("M", "D", "K", and "P" for a 3rd-order model) [kg, N s/m, N/m, kg s];
    equilibrium: the fitted rest position ``x_e`` [m] (None when the target was given);
    target: the asked ``x_d`` [m] or None; r2: coefficient of determination of the
    integrated equation (1: exact); residual_rms: RMS of its residual [N s]; samples: how
    many samples were fitted.
    """

    name: str
    asked: dict[str, float]
    identified: dict[str, float]
    equilibrium: float | None
    target: float | None
    r2: float
    residual_rms: float
    samples: int

    @property
    def relative_error(self) -> dict[str, float]:
        """``identified / asked - 1`` per coefficient."""
        return {k: self.identified[k] / self.asked[k] - 1.0 for k in self.asked}

    def to_dict(self) -> dict:
        return {"axis": self.name, "asked": self.asked, "identified": self.identified,
                "relative_error": self.relative_error, "equilibrium_m": self.equilibrium,
                "target_m": self.target, "r2": self.r2,
                "residual_rms_Ns": self.residual_rms, "samples": self.samples}


def _derivatives(t: np.ndarray, x: np.ndarray, count: int) -> list[np.ndarray]:
    """``[x, x', x'', ...]`` up to ``count`` derivatives by central differences."""
    out = [x]
    for _ in range(count):
        out.append(np.gradient(out[-1], t, edge_order=2))
    return out


def _cumtrapz(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``int_t0^t y`` on the grid by the trapezoidal rule, starting at 0 (K,)."""
    out = np.zeros_like(y)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))
    return out


def fit_axis(t: np.ndarray, x: np.ndarray, h: np.ndarray, x_d: float | None = None,
             order: int = 2) -> tuple[np.ndarray, float | None, float, float]:
    """Least-squares coefficients of one axis from its response.

    t: (K,) [s]; x: (K,) position [m]; h: (K,) the force applied on this axis [N];
    x_d: the rest position in ``K (x - x_d)`` [m], or None: fitted too (one more unknown,
    ``K x_e``, with the regressor ``t - t0``); order: 2 (M, D, K) or 3 (P too).
    Returns ``(c, x_e, r2, residual_rms)``: c = (K, D, M[, P]), x_e the fitted rest
    position (None when x_d was given); see the module docstring.
    """
    t, x, h = (np.asarray(a, dtype=float) for a in (t, x, h))
    if order not in COEFFICIENTS:
        raise ValueError(f"order = {order}: 2 or 3")
    if len(t) < 3 * (order + 2):
        raise ValueError(f"{len(t)} samples: too few to fit {order + 2} coefficients")
    derivs = _derivatives(t, x, order - 1)
    ref = 0.0 if x_d is None else x_d
    cols = [_cumtrapz(t, x - ref)] + [d - d[0] for d in derivs]
    if x_d is None:
        cols.append(-(t - t[0]))  # int -K x_e dt
    A = np.column_stack(cols)
    y = _cumtrapz(t, h)
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    c, *_ = np.linalg.lstsq(A / scale, y, rcond=None)
    c = c / scale
    r = y - A @ c
    ss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(r**2)) / ss if ss > 0 else float("nan")
    x_e = None
    if x_d is None:
        x_e = float(c[-1] / c[0]) if c[0] != 0 else float("nan")
        c = c[:-1]
    return c, x_e, r2, float(np.sqrt(np.mean(r**2)))


def fit_response(t: np.ndarray, x: np.ndarray, h: np.ndarray, asked: dict[str, np.ndarray],
                 names: Sequence[str], x_d: np.ndarray | None = None,
                 targets: np.ndarray | None = None) -> list[AxisFit]:
    """Fit every column of a response; ``x, h`` (K, m), ``asked`` the coefficient
    diagonals by name ((m,) each; "P" present for a 3rd-order model), ``names`` the
    coordinates, ``x_d`` (m,) the rest positions or None (fitted), ``targets`` (m,) the
    asked targets to report beside a fitted rest position (default: x_d). A column without force
    (``h`` zero throughout) is skipped: with no force the equation is homogeneous and the
    coefficients' scale is not identifiable."""
    order = 3 if asked.get("P") is not None else 2
    fits = []
    for i, name in enumerate(names):
        if not np.any(h[:, i] != 0):
            continue
        xd_i = None if x_d is None else float(x_d[i])
        c, x_e, r2, res = fit_axis(t, x[:, i], h[:, i], xd_i, order)
        keys = COEFFICIENTS[order]
        target = xd_i if targets is None else float(targets[i])
        fits.append(AxisFit(name, {k: float(asked[k][i]) for k in keys},
                            {k: float(v) for k, v in zip(keys, c, strict=True)}, x_e, target,
                            r2, res, len(t)))
    return fits


# -- the excitation --------------------------------------------------------------------------
@dataclass
class StepExcitation:
    """A force pulse on each axis in turn, world-aligned at the end-effector.

    axes: task coordinate numbers 0..2 (x, y, z); amplitude: (len(axes),) [N];
    t_first: the first step [s]; hold: each pulse is on for ``hold`` s, then off for
    ``hold`` s before the next axis [s]; rise: each edge is a raised-cosine ramp of ``rise``
    s (a step smoothed over many samples: the trapezoidal integral of the logged force is
    then exact to ``O((Ts / rise)^2)``, where a sampled jump leaves ``h Ts / 2`` behind).
    """

    axes: list[int]
    amplitude: np.ndarray
    t_first: float
    hold: float
    rise: float = 0.02

    @property
    def duration(self) -> float:
        """The run's length: every pulse and its release [s]."""
        return self.t_first + 2 * self.hold * len(self.axes)

    def _edge(self, s: float) -> float:
        """0 before, 1 after a ramp starting at ``s = 0`` (raised cosine)."""
        if s <= 0:
            return 0.0
        if s >= self.rise:
            return 1.0
        return 0.5 - 0.5 * np.cos(np.pi * s / self.rise)

    def __call__(self, t: float) -> np.ndarray:
        w = np.zeros(6)
        if t < self.t_first:
            return w
        j, r = divmod(t - self.t_first, 2 * self.hold)
        j = int(j)
        if j < len(self.axes):
            w[self.axes[j]] = self.amplitude[j] * (self._edge(r) - self._edge(r - self.hold))
        return w

    def to_dict(self) -> dict:
        return {"kind": "force pulses (raised-cosine edges), one axis at a time",
                "axes": [TASK_COORDINATES[a] for a in self.axes],
                "amplitude_N": [float(a) for a in self.amplitude],
                "t_first_s": self.t_first, "hold_s": self.hold, "rise_s": self.rise,
                "duration_s": self.duration}


def default_hold(imp: ImpedanceModel, axes_pos: Sequence[int]) -> float:
    """Hold time of each pulse [s]: 4 time constants of the slowest pole of the asked
    model on those axes (the step has settled to e^-4 = 2 %), between 0.2 and 5 s."""
    slow = np.inf
    for i in axes_pos:
        coeffs = [imp.M[i], imp.D[i], imp.K[i]]
        if imp.P is not None:
            coeffs = [imp.P[i], *coeffs]
        poles = np.roots(coeffs)
        slow = min(slow, float(np.min(np.abs(poles.real))))
    return float(np.clip(4.0 / slow, 0.2, 5.0)) if np.isfinite(slow) and slow > 0 else 5.0


# -- a whole identification ----------------------------------------------------------------
@dataclass
class Identification:
    """An identification run and its fits.

    scenario: its name; excitation: what was applied; fits: one :class:`AxisFit` per
    excited axis; t (K,) [s]; x, x_ideal, x_fit, h: (K, a) on the excited axes: measured
    position, the asked model's response and the identified model's response from the
    state at the first pulse (the fit's window), about the asked target and the fitted
    equilibrium [m], the applied force [N]; fit_ideal / fit_identified: per axis,
    ``1 - ||x - x_model|| / ||x - mean(x)||`` (1: the model reproduces the response);
    secant / secant_ideal: per axis, the pulse's force over the displacement it caused by
    the end of its hold [N/m], measured and of the asked model (model-free: what a weight
    hung on the arm would show; the ideal's is ``K / (1 - e^-4)``-ish, not yet settled);
    result: the run (:class:`~opspace.sim.result.Result`).
    """

    scenario: str
    excitation: StepExcitation
    fits: list[AxisFit]
    t: np.ndarray
    x: np.ndarray
    x_ideal: np.ndarray
    x_fit: np.ndarray
    h: np.ndarray
    fit_ideal: list[float]
    fit_identified: list[float]
    secant: list[float] = field(default_factory=list)
    secant_ideal: list[float] = field(default_factory=list)
    result: object = field(repr=False, default=None)
    wrench_measurement: str = "exact"

    def to_dict(self) -> dict:
        return {"scenario": self.scenario, "excitation": self.excitation.to_dict(),
                "wrench_measurement": self.wrench_measurement,
                "fit": "least squares of the once-integrated impedance equation from the "
                       "first pulse on, x' by central differences, the rest position "
                       "fitted (equilibrium_m; the asked target is target_m)",
                "axes": [dict(f.to_dict(), response_fit_ideal=a, response_fit_identified=b,
                              secant_stiffness=c, secant_stiffness_ideal=d)
                         for f, a, b, c, d in zip(self.fits, self.fit_ideal,
                                                  self.fit_identified, self.secant,
                                                  self.secant_ideal, strict=True)],
                "success": bool(getattr(self.result, "success", True))}


def response_fit(x: np.ndarray, x_model: np.ndarray) -> float:
    """``1 - ||x - x_model|| / ||x - mean(x)||`` of one column (1: identical)."""
    den = float(np.linalg.norm(x - x.mean()))
    return 1.0 - float(np.linalg.norm(x - x_model)) / den if den > 0 else float("nan")


def target_of(imp: ImpedanceModel, scenario_wrench) -> np.ndarray:
    """The target ``x_d`` of a built impedance model (m,): its forcing is
    ``K x_d + h(t)`` on the position axes, so ``x_d = (f(0) - h(0)) / K``."""
    idx = np.asarray(imp.idx, dtype=int)
    h0 = np.concatenate([np.asarray(scenario_wrench(0.0))[:3], np.zeros(3)])[idx]
    return (np.asarray(imp.forcing(0.0), dtype=float) - h0) / np.asarray(imp.K, dtype=float)


def identify_run(res, excitation: StepExcitation, imp: ImpedanceModel, x_d: np.ndarray,
                 model, scenario: str, wrench_measurement: str) -> Identification:
    """The identification of a finished force-pulse run ``res``
    (:class:`~opspace.sim.result.Result`): the fits from the first pulse on, the asked and the
    identified models' responses, the secant stiffnesses.

    excitation: the pulses applied; imp: the scenario's built op-space impedance; x_d: its
    target (m,) [m] (:func:`target_of`); model: the plant's
    :class:`~opspace.core.model.RobotModel` (the task velocity at the first pulse); scenario: its
    name; wrench_measurement: how the controller measured the force.
    """
    exc = excitation
    ax = exc.axes
    amp = exc.amplitude
    idx = np.asarray(imp.idx, dtype=int)
    pos = [int(np.flatnonzero(idx == a)[0]) for a in ax]  # where in the task
    K = np.asarray(imp.K, dtype=float)
    # the fit's window: from the first pulse (the start's own transient, the arm finding
    # its target, is no experiment of ours) to the end
    k0 = int(np.searchsorted(res.t, exc.t_first - 1e-9 * res.Ts))
    t = res.t[k0:]
    x = res.pose[k0:, ax]
    h = res.wrench[k0:, ax]
    asked = {"M": np.asarray(imp.M, float)[pos], "D": np.asarray(imp.D, float)[pos],
             "K": K[pos]}
    if imp.P is not None:
        asked["P"] = np.asarray(imp.P, float)[pos]
    names = [TASK_COORDINATES[a] for a in ax]
    fits = fit_response(t, x, h, asked, names, targets=x_d[pos])
    # the asked and the identified models' responses to the pulses, from the arm's state at
    # the first pulse, each about its own rest position: the asked one about the asked
    # target (where the asked model takes the arm), the identified one about its fitted
    # equilibrium
    kin = model.kinematics(res.q[k0], res.qd[k0])
    v0 = (kin.J[:3] @ res.qd[k0])[ax]
    ident = {k: np.array([f.identified[k] for f in fits]) for k in asked}
    x_e = np.array([f.equilibrium for f in fits])

    def model_response(coef: dict, rest: np.ndarray) -> np.ndarray:
        if not all(np.all(np.isfinite(v)) and np.all(v > 0) for v in coef.values()):
            return np.full_like(x, np.nan)  # a non-positive coefficient: no stable model

        def f(tt: float) -> np.ndarray:
            return coef["K"] * rest + np.asarray(exc(tt))[ax]

        mdl = ImpedanceModel(M=coef["M"], D=coef["D"], K=coef["K"], forcing=f,
                             coordinate="task", idx=np.arange(len(ax)), P=coef.get("P"))
        return ideal_response(mdl, x[0], v0, t)[0]

    x_ideal = model_response(asked, x_d[pos])
    x_fit = model_response(ident, x_e)
    f_ideal = [response_fit(x[:, i], x_ideal[:, i]) for i in range(len(ax))]
    f_id = [response_fit(x[:, i], x_fit[:, i]) for i in range(len(ax))]
    sec, sec_ideal = [], []
    for j in range(len(ax)):
        t_on = exc.t_first + 2 * j * exc.hold
        ks, ke = np.searchsorted(t, [t_on, t_on + exc.hold])  # the step's start, its end
        ke = min(int(ke), len(t) - 1)
        for out, xx in ((sec, x), (sec_ideal, x_ideal)):
            dx = xx[ke, j] - xx[ks, j]
            out.append(float(amp[j] / dx) if dx != 0 else float("inf"))
    return Identification(scenario, exc, fits, t, x, x_ideal, x_fit, h, f_ideal, f_id,
                          sec, sec_ideal, res, wrench_measurement)


def plot(ident: Identification, path) -> None:
    """``path`` (PNG): per axis the measured displacement from the first pulse's start,
    the asked model's and the identified model's, and the force."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(ident.fits)
    fig, axs = plt.subplots(n, 1, figsize=(8, 2.6 * n), sharex=True, squeeze=False)
    for i, (ax, f) in enumerate(zip(axs[:, 0], ident.fits, strict=True)):
        x0 = ident.x[0, i]
        ax.plot(ident.t, (ident.x[:, i] - x0) * 1e3, label="measured", lw=1.8)
        ax.plot(ident.t, (ident.x_ideal[:, i] - x0) * 1e3, "--", label="ideal (asked)", lw=1.2)
        ax.plot(ident.t, (ident.x_fit[:, i] - x0) * 1e3, ":", label="identified model",
                lw=1.2)
        a, d = f.asked, f.identified
        ax.set_title(f"{f.name}: asked M {a['M']:.3g}, D {a['D']:.3g}, K {a['K']:.3g}; "
                     f"identified M {d['M']:.3g}, D {d['D']:.3g}, K {d['K']:.3g}",
                     fontsize=9)
        ax.set_ylabel(f"{f.name} - {f.name}(0) [mm]")
        tw = ax.twinx()
        tw.plot(ident.t, ident.h[:, i], color="0.6", lw=0.8)
        tw.set_ylabel("force [N]", color="0.5")
        ax.legend(loc="best", fontsize=8)
    axs[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"impedance identification: {ident.scenario} "
                 f"(wrench measurement: {ident.wrench_measurement})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
