"""``opspace identify-dynamics``: run an excitation on a plant, fit the robot's dynamics to
what it recorded, and validate the fit on a second motion (:func:`identify_dynamics`).

The procedure, as one runs it on a real arm (docs/dynamics-identification.md; the
equations: docs/equations.md §18):

1. **The prior**: the scenario's belief (by default the thesis's model error, ``N_hat =
   0.9 N`` and the friction 5 % off): it tracks the excitation and is the starting point
   of the physical-consistency step.
2. **The excitation** (:mod:`opspace.studies.excitation`): a finite Fourier series per
   joint from the robot's start pose, its regressor's condition number minimised within the position
   limits (less a margin), a fraction of the speed limits and of the effort limits.
3. **The recording**: the prior's inverse dynamics with a joint PD tracks the excitation on
   the scenario's plant (the own plant, MuJoCo) for a whole number of periods; each period
   logs the measured ``q`` (the plant's sensor, with its noise) and the joint torque that
   acted over the period (``tau_m``: after the delay, the filter and the saturation, what a
   joint torque sensor reads).
4. **The signals** (:func:`prepare`): ``q`` low-pass filtered without phase (a Butterworth
   filter run forward and backward, SciPy's ``filtfilt``), ``qd`` and ``qdd`` by central
   differences of the filtered ``q``; the torque, a mean over each period, moved to the
   samples' instants (the mean of the two periods around each) and not filtered (its noise,
   white, costs the fit variance only; filtering it would smear the friction's jumps at
   the velocity reversals against a regressor evaluated on the filtered motion); the
   filter's edges trimmed; every ``decimate``-th sample kept.
5. **The fit** (:mod:`opspace.studies.dynamics_id`): the base parameters by weighted least squares
   on the rows of joints moving faster than :data:`MIN_SPEED`, their covariance and
   intervals, then full physically consistent parameters.
6. **The validation**: a second excitation (another seed, never fitted) recorded the same
   way; the torque each model predicts from the measured motion against the torque measured,
   per joint: the identified model, the prior, and (in simulation, where it is known) the
   truth. The identified gravity torque against the truth's along that motion.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from ..control.inverse_dynamics import InverseDynamicsController
from ..core.errors import ScenarioError
from ..core.identified_model import IdentifiedModel
from ..core.model import RobotModel
from ..core.progress import Progress
from ..robots import ROBOTS
from ..sim.scenario import Scenario, apply_override
from .dynamics_id import (
    BaseParameters,
    DynamicsRegressor,
    Estimate,
    Projection,
    base_parameters,
    consistent_parameters,
    estimate,
)
from .excitation import (
    ExcitationDesign,
    ExcitationLimits,
    FourierExcitation,
    design_excitation,
    random_excitation,
    violation,
)

#: the excitation's defaults: harmonics, base period [s], periods recorded, the position
#: margin inside each limit [rad], the fractions of the speed and effort limits
HARMONICS = 5
PERIOD = 10.0
PERIODS = 2
MARGIN = 0.15
SPEED_FRACTION = 0.5
EFFORT_FRACTION = 0.5
#: the zero-phase filter's cut-off [Hz] and order, the samples kept (every ``DECIMATE``-th),
#: the filter's edge trimmed [s]. 20 Hz: 40x the excitation's highest harmonic (0.5 Hz),
#: low enough that a 1e-5 rad encoder noise differentiated twice stays below the torque's
#: own scatter (docs/dynamics-identification.md)
CUTOFF = 20.0
FILTER_ORDER = 4
TRIM = 0.5
#: the samples kept per second, in cut-offs: at 4 fc (every 12th at 1 kHz and 20 Hz) the
#: filtered noise of neighbouring samples is nearly independent, as the least squares'
#: covariance assumes (kept denser, the intervals come out too narrow: with 1e-5 rad encoder
#: noise, 89-97 % of the gravity torques inside their 99 % intervals at every 4th sample,
#: all of them at every 12th)
SAMPLES_PER_CUTOFF = 4.0
#: a joint's samples slower than this [rad/s] are left out of the fit: there the friction
#: is in its stick-slip regime (the band of half-width qd_th = 0.01 rad/s and the breakaway
#: around it), where its torque depends on the velocity estimate's last digits
MIN_SPEED = 0.05
#: the tracking loop: PD bandwidth [rad/s] and damping ratio on the prior's inverse dynamics
TRACKING_BANDWIDTH = 25.0
TRACKING_DAMPING = 1.0
#: the interval reported and checked (two-sided)
LEVEL = 0.99
#: the prior when the scenario names none: the thesis's model error
DEFAULT_PRIOR = {"n_scale": 0.9}
DEFAULT_FRICTION_PRIOR = {"friction": "scaled", "friction_scale": 1.05}


@dataclass
class Recording:
    """What an excitation run logged, per control period ``k`` (K samples): ``t`` (K,) [s];
    ``q`` (K, n) the measured positions at ``t_k`` [rad]; ``tau`` (K, n) the mean joint
    torque over ``[t_k, t_k + Ts]`` [N m]; ``q_true`` the true positions (simulation only).
    """

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    q_true: np.ndarray
    Ts: float
    end_stop_hits: int = 0


def record(plant, controller, duration: float, progress: bool = False) -> Recording:
    """Run ``controller`` on ``plant`` for ``duration`` [s] from the plant's reset state."""
    K = int(round(duration / plant.Ts))
    n = plant.n
    t, q, tau, q_true = np.zeros(K), np.zeros((K, n)), np.zeros((K, n)), np.zeros((K, n))
    plant.reset()
    controller.reset(plant.measure())
    bar = Progress(K, label="exciting") if progress else None
    for k in range(K):
        meas = plant.measure()
        t[k], q[k], q_true[k] = meas.t, meas.q, plant.q
        plant.advance(controller.step(meas))
        tau[k] = plant.tau_m
        if not (np.isfinite(plant.q).all() and np.isfinite(tau[k]).all()):
            raise ScenarioError("plant", "the excitation run", f"a finite state; it diverged "
                                f"at t = {plant.t:.3f} s")
        if bar is not None and k % 200 == 0:
            bar.update(k, plant.t, duration)
    if bar is not None:
        bar.close()
    return Recording(t=t, q=q, tau=tau, q_true=q_true, Ts=plant.Ts,
                     end_stop_hits=int(plant.end_stop_hits))


@dataclass
class Samples:
    """Regression samples: ``q, qd, qdd, tau`` (m, n) each, at the times ``t`` (m,)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray


def decimation(Ts: float, cutoff: float) -> int:
    """Every how many control periods a sample is kept (see :data:`SAMPLES_PER_CUTOFF`)."""
    return max(1, int(1.0 / (Ts * SAMPLES_PER_CUTOFF * cutoff)))


def prepare(rec: Recording, cutoff: float = CUTOFF, order: int = FILTER_ORDER,
            decimate: int | None = None, trim: float = TRIM) -> Samples:
    """The regression's samples from a recording (the module docstring, step 4);
    ``decimate`` None: :func:`decimation`."""
    from scipy.signal import butter, filtfilt

    fs = 1.0 / rec.Ts
    if not 0 < cutoff < fs / 2:
        raise ScenarioError("--cutoff", cutoff, f"between 0 and the Nyquist frequency "
                            f"{fs / 2:g} Hz")
    b, a = butter(order, cutoff / (fs / 2))
    qf = filtfilt(b, a, rec.q, axis=0)
    qd = np.gradient(qf, rec.Ts, axis=0)
    qdd = np.gradient(qd, rec.Ts, axis=0)
    tau = rec.tau.copy()
    tau[1:] = 0.5 * (rec.tau[:-1] + rec.tau[1:])  # the held periods' torque at t_k
    k0 = max(1, int(round(trim / rec.Ts)))
    step = decimation(rec.Ts, cutoff) if decimate is None else max(1, int(decimate))
    sel = slice(k0, rec.t.shape[0] - k0, step)
    return Samples(t=rec.t[sel], q=qf[sel], qd=qd[sel], qdd=qdd[sel], tau=tau[sel])


def _z(level: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(0.5 + level / 2.0))


def gravity_interval(reg: DynamicsRegressor, bp: BaseParameters, est: Estimate, q
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The gravity torque of the estimate at the poses ``q`` (m, n) and its standard
    deviation (m, n) each: ``g(q) = Y_b(q, 0, 0) beta``, ``var = Y_b cov Y_b^T``."""
    q = np.atleast_2d(q)
    G = bp.columns(reg.rows(q, np.zeros_like(q), np.zeros_like(q)))  # (m, n, r)
    g = G @ est.beta
    var = np.einsum("kjr,rs,kjs->kj", G, est.cov, G)
    return g, np.sqrt(np.maximum(var, 0.0))


def predicted_torque(model: RobotModel, s: Samples) -> np.ndarray:
    """The torque ``model`` predicts for the samples' motion (m, n): its inverse dynamics
    (``B qdd + n_scale N``, the armature in ``B``) plus its friction."""
    return np.array([model.inverse_dynamics(q, qd, qdd) + model.friction_torque(q, qd)
                     for q, qd, qdd in zip(s.q, s.qd, s.qdd, strict=True)])


@dataclass
class DynamicsIdentification:
    """The identification's result (see :func:`identify_dynamics`)."""

    robot: str
    joint_names: list[str]
    design: ExcitationDesign
    base: BaseParameters
    estimate: Estimate
    projection: Projection
    regressor: DynamicsRegressor = field(repr=False)
    identified: RobotModel = field(repr=False)
    prior: RobotModel = field(repr=False)
    truth: RobotModel | None = field(repr=False)
    validation: Samples = field(repr=False)
    #: torque prediction error on the validation motion: model -> RMS per joint [N m], over
    #: the samples where the joint moves faster than ``min_speed`` (as in the fit)
    rms: dict[str, np.ndarray] = field(default_factory=dict)
    min_speed: float = MIN_SPEED
    #: the identified gravity torque against the truth's along the validation motion:
    #: ``sqrt(sum |g_id - g|^2 / sum |g|^2)`` (None without a known truth)
    gravity_error: float | None = None
    #: the estimate of each base parameter against the truth's value, in units of its std
    #: (None without a truth)
    truth_z: np.ndarray | None = None
    #: the share of the validation motion's (sample, joint) pairs where the truth's gravity
    #: torque lies within the estimate's interval at :data:`LEVEL` (None without a truth)
    gravity_in_interval: float | None = None
    samples: int = 0
    plant: str = "own"
    overrides: list[str] = field(default_factory=list)
    end_stop_hits: int = 0

    def model_file(self) -> IdentifiedModel:
        reg, pi = self.regressor, self.projection.pi
        return IdentifiedModel(robot=self.robot, joints=list(self.joint_names),
                               bodies=pi[reg.rigid].reshape(-1, 10),
                               armature=np.maximum(pi[reg.armature], 0.0),
                               friction=self.identified.friction_params)

    def table(self) -> str:
        """Per joint: the validation's torque RMS error of each model [N m]."""
        names = list(self.rms)
        head = f"{'joint':<22}" + "".join(f"{k:>12}" for k in names)
        lines = [f"torque prediction error on the validation motion, RMS [N m] "
                 f"({self.validation.t.shape[0]} samples; a joint's where it moves faster "
                 f"than {self.min_speed:g} rad/s):", head]
        for j, name in enumerate(self.joint_names):
            lines.append(f"{name:<22}" + "".join(f"{self.rms[k][j]:12.4g}" for k in names))
        return "\n".join(lines)

    def to_dict(self) -> dict:
        lo, hi = self.estimate.interval(LEVEL)
        e = self.design.excitation
        return {
            "robot": self.robot, "plant": self.plant, "overrides": list(self.overrides),
            "joints": list(self.joint_names),
            "excitation": {"harmonics": e.harmonics, "period_s": e.period,
                           "q_start": e.q_start.tolist(), "a": e.a.tolist(),
                           "b": e.b.tolist(), "condition_number": self.design.condition,
                           "feasible": self.design.feasible,
                           "optimiser_iterations": self.design.iterations},
            "samples": self.samples, "end_stop_hits": self.end_stop_hits,
            "base_parameters": {
                "count": self.base.r, "of": self.base.p, "names": self.base.names,
                "estimate": self.estimate.beta.tolist(), "std": self.estimate.std.tolist(),
                f"ci{round(100 * LEVEL)}_low": lo.tolist(),
                f"ci{round(100 * LEVEL)}_high": hi.tolist(),
                "truth_z": None if self.truth_z is None else self.truth_z.tolist(),
                "condition_number": self.estimate.condition},
            "residual_std_Nm": self.estimate.sigma.tolist(),
            "consistency": {"method": self.projection.method,
                            "ok": self.projection.consistency.ok,
                            "body_min_eigenvalue": self.projection.consistency.body_min_eig
                            .tolist(),
                            "base_residual_max": float(np.abs(
                                self.projection.beta_residual).max())},
            "validation_rms_Nm": {k: v.tolist() for k, v in self.rms.items()},
            "min_speed_rad_s": self.min_speed,
            "gravity_error": self.gravity_error,
            "gravity_in_interval": self.gravity_in_interval, "interval_level": LEVEL,
        }


def _scenario(robot: str, overrides) -> dict:
    """The identification's scenario table: the robot, its plant as the overrides set it,
    the prior's defaults where the overrides name none."""
    raw: dict = {"name": f"identify-{robot}", "robot": {"name": robot},
                 "controller": {"type": "inverse_dynamics", "q_final": 0.0}, "plant": {},
                 "model": {}}
    for o in overrides:
        apply_override(raw, o)
    spec = ROBOTS.get(raw["robot"].get("name", robot))
    has_friction = spec is not None and spec.friction is not None
    plant = raw.setdefault("plant", {})
    plant.setdefault("friction", has_friction)
    model = raw.setdefault("model", {})
    for k, v in DEFAULT_PRIOR.items():
        model.setdefault(k, v)
    if plant["friction"] is True:
        for k, v in DEFAULT_FRICTION_PRIOR.items():
            model.setdefault(k, v)
    return raw


def _limits(model: RobotModel, margin: float, speed: float, effort: float) -> ExcitationLimits:
    return ExcitationLimits(q_min=model.q_min + margin, q_max=model.q_max - margin,
                            qd_max=speed * model.qd_max, tau_max=effort * model.effort_max)


def identify_dynamics(robot: str, overrides=(), *, harmonics: int = HARMONICS,
                      period: float = PERIOD, periods: int = PERIODS, seed: int = 0,
                      cutoff: float = CUTOFF, decimate: int | None = None,
                      margin: float = MARGIN, speed_fraction: float = SPEED_FRACTION,
                      effort_fraction: float = EFFORT_FRACTION, starts: int = 2,
                      min_speed: float = MIN_SPEED, progress: bool = False
                      ) -> DynamicsIdentification:
    """Identify ``robot``'s dynamics on the plant the scenario overrides describe (the
    module docstring). ``seed`` draws the excitation's starts (and the validation
    motion's, ``seed + 1``)."""
    raw = _scenario(robot, overrides)
    sc = Scenario(copy.deepcopy(raw), source="identify-dynamics")
    # the scenario's own controller is not used (the excitation has its own); it is built
    # holding the start pose
    raw["controller"] = {"type": "inverse_dynamics", "q_final": sc.data["robot"]["q0"]}
    sc = Scenario(raw, source="identify-dynamics")
    built = sc.build()
    plant, prior, truth = built.plant, built.belief, built.truth
    n, Ts = prior.n, sc.data["Ts"]
    q_start = np.asarray(sc.data["robot"]["q0"], dtype=float)
    limits = _limits(prior, margin, speed_fraction, effort_fraction)
    if np.any(limits.q_min >= limits.q_max):
        raise ScenarioError("--margin", margin, "smaller than half of every joint's range")
    if np.any(q_start < limits.q_min) or np.any(q_start > limits.q_max):
        raise ScenarioError("robot.q0", q_start.round(3).tolist(), f"at least {margin:g} rad "
                            "inside every joint limit (the excitation starts there)")
    reg = DynamicsRegressor(prior)
    bp = base_parameters(reg, prior.q_min, prior.q_max, prior.qd_max, seed=seed)

    def cond(q, qd, qdd):
        sv = np.linalg.svd(bp.columns(reg.stacked(q, qd, qdd)), compute_uv=False)
        return sv[0] / sv[-1] if sv[-1] > 1e-300 else np.inf

    def torque(q, qd, qdd):
        return np.array([prior.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd,
                                                                             strict=True)])

    if progress:
        print(f"designing the excitation ({harmonics} harmonics, {period:g} s, {starts} "
              "starts) ...", flush=True)
    design = design_excitation(q_start, limits, cond, torque, harmonics=harmonics,
                               period=period, starts=starts, seed=seed)
    if not design.feasible:
        raise ScenarioError("excitation", f"{harmonics} harmonics of {period:g} s", "an "
                            "excitation within the limits; none was found (fewer harmonics, "
                            "a longer period or a smaller --margin)")
    kp = TRACKING_BANDWIDTH ** 2
    kv = 2.0 * TRACKING_DAMPING * TRACKING_BANDWIDTH

    def run(exc: FourierExcitation) -> Recording:
        ctrl = InverseDynamicsController(prior, Ts, kp, kv, exc,
                                         friction_compensation=prior.friction is not None)
        return record(plant, ctrl, periods * exc.period, progress=progress)

    rec = run(design.excitation)
    data = prepare(rec, cutoff=cutoff, decimate=decimate)
    A = bp.columns(reg.rows(data.q, data.qd, data.qdd)).reshape(-1, bp.r)
    keep = np.abs(data.qd) >= min_speed
    est = estimate(A, data.tau.ravel(), n, keep=keep)
    pi_prior = reg.parameters(prior.replace(n_scale=1.0))
    proj = consistent_parameters(reg, bp, est.beta, pi_prior, std=est.std)
    identified = reg.model_of(prior, proj.pi, name=f"{prior.name} (identified)")

    t_val = np.linspace(0.0, period, 400, endpoint=False)
    val_exc = random_excitation(q_start, limits, torque, harmonics=harmonics, period=period,
                                seed=seed + 1, times=t_val)
    if np.max(violation(val_exc, limits, t_val, torque)) > 0:
        raise ScenarioError("excitation", "the validation motion", "a motion within the "
                            "limits; none was found (a smaller --margin)")
    val = prepare(run(val_exc), cutoff=cutoff, decimate=decimate)
    rms = {}
    models = {"identified": identified, "prior": prior}
    if sc.data["plant"]["engine"] == "own":
        models["truth"] = truth  # the own plant's truth is exactly a RobotModel
    moving = np.abs(val.qd) >= min_speed  # the rows a fit would use
    for name, mdl in models.items():
        err2 = (predicted_torque(mdl, val) - val.tau) ** 2
        rms[name] = np.sqrt((err2 * moving).sum(axis=0) / np.maximum(moving.sum(axis=0), 1))
    g_err = z = g_in = None
    if "truth" in models:
        g_id = np.array([identified.gravity(q) for q in val.q])
        g_tr = np.array([truth.gravity(q) for q in val.q])
        g_err = float(np.sqrt(np.sum((g_id - g_tr) ** 2) / np.sum(g_tr ** 2)))
        beta_true = bp.of(reg.parameters(truth))
        z = (est.beta - beta_true) / np.where(est.std > 0, est.std, np.inf)
        g_est, g_std = gravity_interval(reg, bp, est, val.q)
        g_in = float(np.mean(np.abs(g_est - g_tr) <= _z(LEVEL) * g_std))
    return DynamicsIdentification(
        robot=robot, joint_names=prior.joint_names, design=design, base=bp, estimate=est,
        projection=proj, regressor=reg, identified=identified, prior=prior,
        truth=truth, validation=val, rms=rms, gravity_error=g_err, truth_z=z,
        gravity_in_interval=g_in, min_speed=min_speed,
        samples=int(data.t.shape[0]), plant=sc.data["plant"]["engine"],
        overrides=list(overrides), end_stop_hits=rec.end_stop_hits)


def plot(ident: DynamicsIdentification, path) -> None:
    """The validation: per joint the measured torque and each model's prediction over the
    validation motion, and the RMS errors per joint and model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    val = ident.validation
    n = len(ident.joint_names)
    preds = {"identified": ident.identified, "prior": ident.prior}
    if "truth" in ident.rms:
        preds["truth"] = ident.truth
    tau_p = {k: predicted_torque(m, val) for k, m in preds.items()}
    fig, axes = plt.subplots(n + 1, 1, figsize=(9, 1.7 * (n + 1)), constrained_layout=True)
    style = {"identified": "-", "prior": "--", "truth": ":"}
    for j in range(n):
        ax = axes[j]
        ax.plot(val.t, val.tau[:, j], color="k", lw=1.2, label="measured")
        for k, tp in tau_p.items():
            ax.plot(val.t, tp[:, j], style[k], lw=1.0, label=k)
        ax.set_ylabel(f"{ident.joint_names[j]}\n[N m]", fontsize=7)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, ncol=4, loc="upper right")
    axes[n - 1].set_xlabel("t [s] (validation motion)", fontsize=8)
    ax = axes[n]
    width = 0.8 / len(ident.rms)
    x = np.arange(n)
    for i, (k, v) in enumerate(ident.rms.items()):
        ax.bar(x + i * width, v, width, label=k)
    ax.set_xticks(x + 0.4 - width / 2, ident.joint_names, fontsize=6)
    ax.set_yscale("log")
    ax.set_ylabel("RMS error\n[N m]", fontsize=7)
    ax.legend(fontsize=7, ncol=3)
    fig.suptitle(f"{ident.robot}: torque prediction on a motion not fitted "
                 f"(excitation condition number {ident.design.condition:.3g})", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
