"""The thesis's claims, measured: one function per claim computes its figures and checks.

Each claim function runs its catalogue scenarios (full duration, cached per process) and
returns a :class:`Claim`: the figures (named numbers), the checks (each a figure against the
claim's own bound, with the reason for the bound) and the guide's text made from the figures.
The tests (``tests/test_claims.py``) assert the required checks; ``tools/claims_report.py``
prints the same claims as docs/claims.md's table, and a test compares that table with the
guide. A check marked ``required=False`` is the thesis's statement where it does not
reproduce here: the claim is then "partly reproduced", and its numbers say by how much.

Bounds are never moved after a measurement moved: a bound that no longer holds turns its
check into a reported shortfall, not a looser number.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core import native
from ..sim.metrics import tail, total_variation_rate, tracking_error
from ..sim.simulate import run_scenario

STATUSES = ("reproduced", "partly reproduced", "not reproduced")


@dataclass(frozen=True)
class Check:
    """``value op bound``; ``why`` gives the bound's reason."""

    name: str
    value: float
    op: str  # "<" or ">"
    bound: float
    why: str
    required: bool = True
    #: which side of the bound it falls on moves with round-off (measured: the compiled and
    #: the Python step of the same law end on either side), so the status tests do not pin it
    sensitive: bool = False

    @property
    def marginal(self) -> bool:
        """Within 2% of the bound, or :attr:`sensitive`: which side it falls on may depend on
        the last bits of a chattering simulation (another CPU's BLAS kernels), so the status
        tests do not pin it."""
        v = float(self.value)
        return self.sensitive or bool(np.isfinite(v)
                                      and abs(v - self.bound) <= 0.02 * abs(self.bound))

    @property
    def holds(self) -> bool:
        v = float(self.value)
        return bool(np.isfinite(v) and (v < self.bound if self.op == "<" else v > self.bound))

    def __str__(self) -> str:
        mark = "holds" if self.holds else "FAILS"
        return f"{self.name}: {self.value:.4g} {self.op} {self.bound:.4g} {mark} ({self.why})"


@dataclass
class Claim:
    """One claim of the thesis and what opspace measures for it."""

    id: str
    claim: str
    figures: dict[str, float]
    checks: list[Check]
    text: str  # docs/claims.md's "what opspace measures", made from the figures
    test: str
    extra: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        if not all(c.holds for c in self.checks if c.required):
            return "not reproduced"
        return "reproduced" if all(c.holds for c in self.checks) else "partly reproduced"

    def failing(self, required: bool = True) -> list[Check]:
        return [c for c in self.checks if c.required == required and not c.holds]

    def row(self) -> str:
        return f"| {self.id} | {self.claim} | {self.status} | {self.text} | `{self.test}` |"


# -- runs -------------------------------------------------------------------------------
_RUNS: dict = {}


def run(name: str, *overrides: str):
    """``(result, metrics, built)`` of a catalogue scenario, cached for the process."""
    key = (name, tuple(overrides))
    if key not in _RUNS:
        res, built = run_scenario(name, overrides)
        _RUNS[key] = (res, res.meta["metrics"], built)
    return _RUNS[key]


def steady_tv(res, frac: float = 0.5) -> float:
    """Torque total variation per second over the last ``frac`` of the run, summed over
    joints [N m/s]: chattering once the transient is over."""
    k = int(len(res.t) * (1 - frac))
    return float(total_variation_rate(res.tau_cmd[k:], frac * len(res.t) * res.Ts).sum())


def tv(res, joints=slice(None)) -> float:
    """Whole-run torque total variation per second, summed over ``joints`` [N m/s]."""
    return float(total_variation_rate(res.tau_cmd[:, joints], len(res.t) * res.Ts).sum())


def max_err(res) -> float:
    return float(np.abs(tracking_error(res)).max())


def rms_err(res) -> float:
    return float(np.sqrt(np.mean(tracking_error(res) ** 2)))


def _g(x: float, d: int = 2) -> str:
    """``x`` to ``d`` significant digits as docs/claims.md prints it: ``2.8e4``, ``7.3e-4``,
    ``0.031``, ``400``."""
    x = float(x)
    if not np.isfinite(x) or x == 0.0:
        return f"{x:g}"
    if abs(x) < 1e-2 or abs(x) >= 1e4:
        mant, exp = f"{x:.{d - 1}e}".split("e")
        return f"{mant}e{int(exp)}"
    return f"{float(f'{x:.{d}g}'):g}"


# -- chapter 2-3 ---------------------------------------------------------------------------
def c1() -> Claim:
    _, mex, _ = run("fig2_4a_id_exact")
    un, mun, _ = run("fig2_4b_id_uncertain")
    final = np.asarray(mun["tracking"]["final_abs"])
    order = np.argsort(final)[::-1]
    e = np.abs(tracking_error(un))
    one_s = int(round(1.0 / un.Ts))
    f = {"exact_final": max(mex["tracking"]["final_abs"]),
         "exact_transient": max(mex["tracking"]["max_abs"]),
         "unc_final": float(final[order[0]]), "unc_joint": int(order[0]) + 1,
         "unc_final_2": float(final[order[1]]), "unc_joint_2": int(order[1]) + 1,
         "unc_decay": float(e[-1].max() / e[-one_s].max())}
    checks = [
        Check("exact final error", f["exact_final"], "<", 1e-6,
              "goes to zero: a micro-radian, far below any encoder's resolution"),
        Check("exact transient", f["exact_transient"], "<", 1e-2,
              "only the zero-order hold's O(Ts) lag, no model error"),
        Check("0.9 N final error", f["unc_final"], ">", 1e-2,
              "never goes to zero: an offset of at least 10 mrad on some joint"),
        Check("0.9 N / exact final", f["unc_final"] / max(f["exact_final"], 1e-300), ">", 1e3,
              "the offset is the model error's, three orders above the exact model's"),
        Check("error over the last second", f["unc_decay"], ">", 0.9,
              "it does not decay: within 10% of its value one second earlier"),
    ]
    text = (f"exact model: final joint error ≤ {_g(f['exact_final'])} rad on every joint "
            f"(transient max {_g(f['exact_transient'])} rad, the zero-order hold at Ts = 1 ms); "
            f"`0.9 N`: the error settles at an offset of up to {_g(f['unc_final'])} rad "
            f"(joint {f['unc_joint']}) and {_g(f['unc_final_2'])} rad (joint "
            f"{f['unc_joint_2']}), {_g(f['unc_decay'], 3)}x its value one second earlier")
    return Claim("C1", "fig. 2.4: ID + impedance tracks with the exact model; with "
                 "`N_hat = 0.9 N` the error never goes to zero", f, checks, text,
                 "test_claims.py::test_c1")


def c2() -> Claim:
    sign, sat, sig = (run(n)[0] for n in ("fig2_8a_smc_sign", "fig2_8b_smc_saturation",
                                          "fig2_8c_smc_sigmoid"))
    near = {}
    for sw in ("sign", "saturation", "sigmoid"):
        _, m, _ = run("fig3_2_delay_smc", f'controller.switching="{sw}"', "plant.delay=2",
                      "controller.delta=0.05")
        near[sw] = float(sum(m["chattering"]["tv_per_s"]))
    f = {"tv_sign": steady_tv(sign), "tv_sat": steady_tv(sat), "tv_sig": steady_tv(sig),
         "err_sign": max_err(sign), "err_sat": max_err(sat), "err_sig": max_err(sig),
         "near_sign": near["sign"], "near_sat": near["saturation"],
         "near_sig": near["sigmoid"]}
    checks = [
        Check("sign / saturation steady TV", f["tv_sign"] / f["tv_sat"], ">", 1e3,
              "less chattering: three orders of magnitude, as fig. 2.8 shows"),
        Check("max error, worst of the three", max(f["err_sign"], f["err_sat"], f["err_sig"]),
              "<", 0.02, "tracking kept: 20 mrad, 17x below C4's reaching-phase error"),
        Check("sigmoid / saturation steady TV", f["tv_sig"] / f["tv_sat"], "<", 1.0,
              "the thesis: sigmoid smoother than saturation", required=False),
        Check("near the limit: sigmoid / saturation TV", f["near_sig"] / f["near_sat"], "<",
              1.0, "where the loop is near its stability limit the sigmoid is smoother"),
        Check("near the limit: sigmoid / saturation TV (40% less)",
              f["near_sig"] / f["near_sat"], "<", 0.6,
              "a clear reduction, at least 40% (the bound this claim was first stated with)",
              required=False),
        Check("near the limit: sign / saturation TV", f["near_sign"] / f["near_sat"], ">", 100,
              "sign chatters two orders more"),
    ]
    text = (f"steady-state torque variation (last 1.5 s, summed over joints): sign "
            f"{_g(f['tv_sign'])}, saturation {_g(f['tv_sat'])}, sigmoid {_g(f['tv_sig'])} N m/s; "
            f"max impedance error {_g(f['err_sign'])} / {_g(f['err_sat'])} / "
            f"{_g(f['err_sig'])} rad. sign -> saturation cuts chattering "
            f"{_g(f['tv_sign'] / f['tv_sat'])}x with tracking kept; saturation -> sigmoid: "
            f"{_g(f['tv_sig'] / f['tv_sat'], 3)}x (both are chatter-free inside their "
            f"boundary layer). Near the stability limit (delta = 0.05, 2-step delay) the "
            f"whole-run variation is sign {_g(f['near_sign'])}, saturation "
            f"{_g(f['near_sat'])}, sigmoid {_g(f['near_sig'])} N m/s "
            f"({_g(f['near_sig'] / f['near_sat'])}x)")
    return Claim("C2", "fig. 2.8: sign -> saturation -> sigmoid: less chattering, tracking "
                 "kept", f, checks, text, "test_claims.py::test_c2")


def c3() -> Claim:
    sign, sat, sta = (run(n)[0] for n in ("fig2_8a_smc_sign", "fig2_8b_smc_saturation",
                                          "fig2_9_smc_sta"))
    reach = run("fig2_9_smc_sta", "controller.ismc=false")[0]
    s = np.abs(reach.signals["sigma"])
    bad = np.flatnonzero(~(s < 1e-4).all(axis=1))
    t_conv = float((bad[-1] + 1) * reach.Ts) if len(bad) else 0.0
    f = {"tv_sta": steady_tv(sta), "tv_sign": steady_tv(sign), "tv_sat": steady_tv(sat),
         "sigma0_min": float(s[0].min()), "sigma0_max": float(s[0].max()), "t_conv": t_conv}
    checks = [
        Check("sign / STA steady TV", f["tv_sign"] / f["tv_sta"], ">", 50,
              "smoother than first-order (sign) SMC by well over an order of magnitude"),
        Check("|sigma(0)| smallest joint", f["sigma0_min"], ">", 1.0,
              "the run starts far from the surface"),
        Check("time to |sigma| < 1e-4", f["t_conv"], "<", 1.5,
              "finite-time convergence within half of the 3 s run"),
    ]
    text = (f"STA steady torque variation {_g(f['tv_sta'])} N m/s vs {_g(f['tv_sign'])} for "
            f"sign ({_g(f['tv_sign'] / f['tv_sta'])}x lower; saturation's is "
            f"{_g(f['tv_sat'])}); started off the surface (`|sigma(0)|` up to "
            f"{_g(f['sigma0_max'])}), `|sigma| < 1e-4` on all joints from t = "
            f"{f['t_conv']:.2f} s on")
    return Claim("C3", "fig. 2.9: STA smoother than first-order SMC, finite-time convergence",
                 f, checks, text, "test_claims.py::test_c3")


def c4() -> Claim:
    ismc, std = run("fig2_10b_ismc")[0], run("fig2_10a_smc_reaching")[0]
    f = {"ismc_sigma0": float(np.abs(ismc.signals["sigma"][0]).max()),
         "std_sigma0_min": float(np.abs(std.signals["sigma"][0]).min()),
         "std_sigma0_max": float(np.abs(std.signals["sigma"][0]).max()),
         "ismc_err": max_err(ismc), "std_err": max_err(std)}
    checks = [
        Check("ISMC |sigma(0)|", f["ismc_sigma0"], "<", 1e-12, "zero from t = 0, to rounding"),
        Check("standard |sigma(0)| smallest joint", f["std_sigma0_min"], ">", 1.0,
              "the standard SMC starts off the surface"),
        Check("ISMC max error", f["ismc_err"], "<", 0.01, "no reaching phase: 10 mrad"),
        Check("standard max error", f["std_err"], ">", 0.1,
              "a reaching phase: 0.1 rad, visible in fig. 2.10"),
        Check("standard / ISMC max error", f["std_err"] / f["ismc_err"], ">", 10,
              "an order of magnitude apart"),
    ]
    text = (f"ISMC: `|sigma(0)|` = {_g(f['ismc_sigma0'])}, max impedance error "
            f"{_g(f['ismc_err'])} rad; standard SMC: `|sigma(0)|` up to "
            f"{_g(f['std_sigma0_max'])}, max error {_g(f['std_err'])} rad during the reaching "
            f"phase ({_g(f['std_err'] / f['ismc_err'])}x)")
    return Claim("C4", "fig. 2.10: ISMC has `sigma = 0` from t = 0; standard SMC a reaching "
                 "phase", f, checks, text, "test_claims.py::test_c4")


def c5() -> Claim:
    res, m, _ = run("fig3_2_delay_smc")
    p2p_tail = np.asarray(m["limit_cycle"]["sigma_tail_peak_to_peak"])
    k0, k1 = int(0.4 * len(res.t)), int(0.6 * len(res.t))
    mid = res.signals["sigma"][k0:k1]
    p2p_mid = mid.max(axis=0) - mid.min(axis=0)
    _, m0, _ = run("fig3_2_delay_smc", "plant.delay=0")
    f = {"p2p_min": float(p2p_tail.min()), "p2p_max": float(p2p_tail.max()),
         "sustained": float(np.max(np.abs(p2p_tail / p2p_mid - 1.0))),
         "no_delay": float(max(m0["limit_cycle"]["sigma_tail_peak_to_peak"]))}
    checks = [
        Check("sigma peak-to-peak, last 20%, smallest joint", f["p2p_min"], ">", 0.01,
              "a limit cycle on every joint, 1% of the boundary layer's scale"),
        Check("tail vs middle peak-to-peak, largest relative change", f["sustained"], "<", 0.3,
              "sustained, not decaying: within 30% of its size over 40-60% of the run"),
        Check("without the delay", f["no_delay"], "<", 1e-5,
              "the delay causes it: the same controller without it is still"),
    ]
    text = (f"saturation SMC with `K Ts / delta = 1`: sigma peak-to-peak over the last 20% "
            f"{_g(f['p2p_min'])} to {_g(f['p2p_max'])}, within {_g(100 * f['sustained'])}% of "
            f"its size over 40-60% of the run (sustained); {_g(f['no_delay'])} without the "
            f"delay")
    return Claim("C5", "figs. 3.1, 3.2: 2-step delay + standard SMC: limit cycle", f, checks,
                 text, "test_claims.py::test_c5")


def c6() -> Claim:
    _, ms, _ = run("fig3_2_delay_smc")
    _, mp, _ = run("fig3_4_predictive_smc")
    s_std = np.asarray(ms["limit_cycle"]["sigma_tail_peak_to_peak"])
    s_pred = np.asarray(mp["limit_cycle"]["sigma_tail_peak_to_peak"])
    e_std = np.asarray(ms["tracking"]["tail_peak_to_peak"])
    e_pred = np.asarray(mp["tracking"]["tail_peak_to_peak"])
    f = {"s_pred_min": float(s_pred.min()), "s_pred_max": float(s_pred.max()),
         "s_ratio": float(np.min(s_std / s_pred)),
         "e_pred_min": float(e_pred.min()), "e_pred_max": float(e_pred.max()),
         "e_std_max": float(e_std.max()), "e_ratio": float(np.min(e_std / e_pred)),
         "tv_pred": float(sum(mp["chattering"]["tv_per_s"])),
         "tv_std": float(sum(ms["chattering"]["tv_per_s"]))}
    checks = [
        Check("sigma peak-to-peak, without / with prediction, every joint", f["s_ratio"], ">",
              10, "the limit cycle is removed: an order of magnitude on every joint"),
        Check("tracking-error peak-to-peak, without / with, every joint", f["e_ratio"], ">", 10,
              "and with it the tracking error's oscillation"),
    ]
    text = (f"same delay, Euler predictor: sigma peak-to-peak {_g(f['s_pred_min'])} to "
            f"{_g(f['s_pred_max'])} (>= {_g(f['s_ratio'])}x smaller), tracking-error "
            f"peak-to-peak {_g(f['e_pred_min'])} to {_g(f['e_pred_max'])} rad vs up to "
            f"{_g(f['e_std_max'])} (>= {_g(f['e_ratio'])}x), torque variation "
            f"{_g(f['tv_pred'])} vs {_g(f['tv_std'])} N m/s")
    return Claim("C6", "figs. 3.4, 3.5: predictive SMC removes the limit cycle", f, checks,
                 text, "test_claims.py::test_c6")


def joint_limits() -> Claim:
    res, _, b = run("fig5_12_joint_limits")
    free, _, _ = run("fig5_12_joint_limits", "controller.joint_limits=false")
    sc_margin = float(res.meta["scenario"]["controller"]["limit_margin"])
    amax = float(np.max(res.meta["scenario"]["controller"]["qdd_max"]))
    qmax, qdmax = b.truth.q_max, b.truth.qd_max
    qdd = np.diff(res.qd, axis=0) / res.Ts
    f = {"q2_max": float(res.q[:, 1].max()), "q2_limit": float(qmax[1]), "margin": sc_margin,
         "past_margin": float(np.max(res.q - (qmax - sc_margin))),
         "qd_ratio": float(np.max(np.abs(res.qd) / qdmax)),
         "qd2_max": float(np.abs(res.qd[:, 1]).max()), "qd2_limit": float(qdmax[1]),
         "qdd_max": float(np.abs(qdd[5:]).max()), "qdd_bound": amax,
         "free_q2_max": float(free.q[:, 1].max())}
    checks = [
        Check("q - (q_max - margin), worst", f["past_margin"], "<", 1e-3,
              "stops inside the limit's margin (1 mrad: a period's braking at the ZOH)"),
        Check("|qd| / qd_max, worst", f["qd_ratio"], "<", 1.01,
              "speed limit kept (1%: the model error on the last step)"),
        Check("|qdd| / qdd_max", f["qdd_max"] / f["qdd_bound"], "<", 1.1,
              "acceleration bound kept up to the model error and the hold (10%)"),
        Check("q2 reaches the limit's margin", f["q2_max"], ">",
              f["q2_limit"] - f["margin"] - 5e-3, "the joint did go to its limit"),
        Check("without the bounds, q2 past the limit", f["free_q2_max"] - f["q2_limit"], ">", 0,
              "without the bounds the same move overshoots (so the test can fail)"),
    ]
    text = (f"joint 2 aimed at its limit {f['q2_limit']:.4f} rad stops at {f['q2_max']:.4f} "
            f"(limit - {f['margin']:g} margin); max `|qd2|` {f['qd2_max']:.4f} (limit "
            f"{f['qd2_limit']:.4f}); max realised `|qdd|` {_g(f['qdd_max'], 3)} (bound "
            f"{f['qdd_bound']:g}, the excess is the model error); without the bounds it "
            f"overshoots the limit into its mechanical end stop ({_g(f['free_q2_max'])} rad)")
    return Claim("limits", "fig. 5.12: joint limits as QP bounds", f, checks, text,
                 "test_claims.py::test_joint_limits")


# -- chapter 4 -----------------------------------------------------------------------------
def exact_tracking() -> Claim:
    res, m, _ = run("fig4_1_smpc_uncertain", "model.n_scale=1.0")
    f = {"rms": rms_err(res), "max": max_err(res),
         "orient": float(max(m["constraints"]["orientation_max_dev"]))}
    checks = [
        Check("RMS of x - x_ref", f["rms"], "<", 1e-4, "sub-millimetre: 0.1 mm"),
        Check("held Euler angles", f["orient"], "<", 1e-3, "held to a milliradian"),
    ]
    text = (f"exact model, no delay/friction: RMS of `x - x_ref` {_g(f['rms'])} m (max "
            f"{_g(f['max'])} m); held Euler angles within {_g(f['orient'])} rad")
    return Claim("exact", "section 4.3: op-space SMPC tracks the ideal impedance", f, checks,
                 text, "test_claims.py::test_exact")


def shaping() -> Claim:
    res, _, _ = run("impedance_wrench")
    sc = res.meta["scenario"]
    K = np.asarray(sc["controller"]["K"], dtype=float)
    h = np.asarray(sc["plant"]["wrench"]["value"][:3])
    ratio = (res.pose[-1, :3] - res.pose[0, :3]) / (h / K)
    f = {"dev": float(np.max(np.abs(ratio - 1.0))), "hx": h[0], "hy": h[1], "hz": h[2],
         "K": float(K[0])}
    checks = [Check("displacement / (K^-1 h) - 1, worst axis", f["dev"], "<", 0.02,
                    "the stiffness asked for, within 2% on every axis")]
    text = (f"constant force ({f['hx']:g}, {f['hy']:g}, {f['hz']:g}) N with `K = {f['K']:g} "
            f"N/m`: steady displacement = `K^-1 h` to {_g(f['dev'])} relative (under "
            f"`0.9 N`, SMC)")
    return Claim("shaping", "the impedance is imposed, not just a trajectory", f, checks, text,
                 "test_claims.py::test_shaping")


def c7() -> Claim:
    w, mw, _ = run("fig4_1_smpc_uncertain")
    wo, mwo, _ = run("fig4_1_smpc_uncertain", 'controller.switching="none"')
    f = {"with": max_err(w), "without": max_err(wo),
         "orient_with": float(max(mw["constraints"]["orientation_max_dev"])),
         "orient_without": float(max(mwo["constraints"]["orientation_max_dev"]))}
    checks = [
        Check("max error with SMC", f["with"], "<", 0.01, "grows only slightly: under 1 cm"),
        Check("without / with SMC", f["without"] / f["with"], ">", 10,
              "far worse without: an order of magnitude"),
    ]
    text = (f"max impedance error {_g(f['with'] * 1e3)} mm with SMC, "
            f"{_g(f['without'] * 1e3, 3)} mm without ({_g(f['without'] / f['with'])}x); held "
            f"angles {_g(f['orient_with'])} vs {_g(f['orient_without'])} rad")
    return Claim("C7", "figs. 4.1-4.3: op-space SMC with `0.9 N`: error grows only slightly; "
                 "without SMC far worse", f, checks, text, "test_claims.py::test_c7")


def c8() -> Claim:
    p40, mp40, _ = run("fig4_5_smpc_delay_40ms")
    n40, _, _ = run("fig4_5_smpc_delay_40ms_no_prediction")
    p1, mp1, _ = run("fig4_5_smpc_delay_locked")
    n1, _, _ = run("fig4_5_smpc_delay_no_prediction")
    lost40 = float(np.abs(n40.pose[:, :3] - n40.reference["x_ref"]).max())
    f = {"pred40": max_err(p40), "lost40": lost40, "diverged40": float(not n40.success),
         "locked40": float(max(mp40["constraints"]["locked_max_dev"])),
         "pred1": max_err(p1), "locked1": float(max(mp1["constraints"]["locked_max_dev"])),
         "nopred1": max_err(n1), "tv_nopred1": tv(n1), "tv_pred1": tv(p1)}
    checks = [
        Check("40 ms, no prediction: max error", f["lost40"], ">", 0.3,
              "loss of control: 0.3 m, half the arm's reach"),
        Check("40 ms, predictive: max error", f["pred40"], "<", 0.06,
              "tracks: 6 cm on a 20 cm move at a 20 ms control period"),
        Check("40 ms: lost / predictive", f["lost40"] / f["pred40"], ">", 10,
              "prediction makes the difference: an order of magnitude"),
        Check("40 ms: locked joints", f["locked40"], "<", 0.15,
              "locked joints stay (0.15 rad at a 20 ms period)"),
        Check("1 ms, predictive: max error", f["pred1"], "<", 0.01, "tracks: 1 cm"),
        Check("1 ms: locked joints", f["locked1"], "<", 5e-3, "locked joints stay: 5 mrad"),
        Check("1 ms, no prediction: max error", f["nopred1"], ">", 0.3,
              "the thesis: loss of control at its (unstated) period", required=False),
    ]
    text = (f"At a 40 ms delay (Ts = 20 ms, d = 2): without prediction the arm is lost "
            f"({_g(f['lost40'])} m off" + (", then the state diverges" if f["diverged40"]
                                           else "") +
            f"); predictive SMPC tracks (max error {_g(f['pred40'] * 100)} cm) with the locked "
            f"joints within {_g(f['locked40'])} rad. At Ts = 1 ms (a 2 ms delay) the loss of "
            f"control does not reproduce: predictive max error {_g(f['pred1'] * 1e3)} mm, "
            f"locked joints within {_g(f['locked1'])} rad; without prediction the delay puts "
            f"a limit cycle on the torque (variation {_g(f['tv_nopred1'], 3)} vs "
            f"{_g(f['tv_pred1'])} N m/s, {_g(f['tv_nopred1'] / f['tv_pred1'])}x) but tracking "
            f"is kept ({_g(f['nopred1'] * 1e3)} mm)")
    return Claim("C8", "fig. 4.5: delay without prediction: loss of control; predictive SMPC "
                 "tracks; locked joints stay", f, checks, text, "test_claims.py::test_c8")


NULL_SPACE = ("fig4_8_null_space_velocity", "fig4_8_null_space_one_step",
              "fig4_11_simplified_surface")


def c9() -> Claim:
    runs = [run(n) for n in NULL_SPACE]
    errs = [max_err(r) for r, _, _ in runs]
    tails = [float(np.abs(r.signals["sigma"][-len(r.t) // 5:]).max()) for r, _, _ in runs]
    orients = [float(max(m["constraints"]["orientation_max_dev"])) for _, m, _ in runs]
    f = {"err_418": errs[0], "err_419": errs[1], "err_simpl": errs[2],
         "sigma_tail": max(tails), "orient": max(orients), "spread": max(errs) / min(errs)}
    checks = [
        Check("max error, worst surface", max(errs), "<", 0.01, "each tracks: under 1 cm"),
        Check("|sigma| over the last 20%, worst", f["sigma_tail"], "<", 1e-3,
              "each converges"),
        Check("held angles, worst", f["orient"], "<", 0.02, "orientation held: 20 mrad"),
        Check("max / min max error", f["spread"], "<", 6,
              "alike: within a factor 6 (the bound this claim was first stated with)",
              required=False),
    ]
    text = (f"all three track and converge: max error {_g(errs[0] * 1e3)} (4.18) / "
            f"{_g(errs[1] * 1e3)} (4.19, one-step) / {_g(errs[2] * 1e3)} (simplified) mm, "
            f"`|sigma|` over the last 20% below {_g(f['sigma_tail'])}; \"alike\": a "
            f"{_g(f['spread'])}x spread in max error")
    return Claim("C9", "figs. 4.8-4.12: the null-space surfaces perform alike; the simplified "
                 "surface converges", f, checks, text, "test_claims.py::test_c9")


def c10() -> Claim:
    fr = run("fig4_14_smpc_friction")[0]
    nofr = run("fig4_14_smpc_friction", "plant.friction=false", 'model.friction="none"',
               "controller.friction_compensation=false")[0]
    hi = run("fig4_14_smpc_friction", "controller.W=20")[0]
    smooth = run("fig4_16_smooth_sta_friction")[0]
    j4 = slice(0, 4)
    f = {"tv_fr": tv(fr), "tv_nofr": tv(nofr), "err_w2": max_err(fr), "err_w20": max_err(hi),
         "tv4_w2": tv(fr, j4), "tv4_w20": tv(hi, j4), "tv4_smooth": tv(smooth, j4),
         "wrist_share": tv(fr, [4, 6]) / tv(fr)}
    checks = [
        Check("torque TV with / without friction", f["tv_fr"] / f["tv_nofr"], ">", 20,
              "friction adds chattering: more than an order of magnitude"),
        Check("max error W = 20 / W = 2", f["err_w20"] / f["err_w2"], "<", 0.75,
              "the trade-off: a higher gain tracks better (by a quarter at least)"),
        Check("joints 1-4 TV W = 20 / W = 2", f["tv4_w20"] / f["tv4_w2"], ">", 1.0,
              "... and chatters more"),
        Check("joints 1-4 TV smoothed / plain STA", f["tv4_smooth"] / f["tv4_w2"], "<", 1.0,
              "the thesis: the smoothed STA is smoother (here within a few per cent either "
              "way)", required=False),
        Check("joints 1-4 TV smoothed / plain STA (20% less)", f["tv4_smooth"] / f["tv4_w2"],
              "<", 0.8, "the thesis's fig. 4.16 shows a considerable improvement: at least "
              "20%", required=False),
    ]
    text = (f"friction (5% model error, compensated) raises the torque variation from "
            f"{_g(f['tv_nofr'])} to {_g(f['tv_fr'], 4)} N m/s ({_g(100 * f['wrist_share'])}% of "
            f"it on wrist joints 5 and 7); "
            f"W = 2 -> 20: max error {_g(f['err_w2'] * 1e3)} -> {_g(f['err_w20'] * 1e3)} mm, "
            f"joints 1-4 variation {_g(f['tv4_w2'], 3)} -> {_g(f['tv4_w20'], 3)} N m/s (the "
            f"trade-off); smoothed STA: joints 1-4 variation {_g(f['tv4_w2'], 3)} -> "
            f"{_g(f['tv4_smooth'], 3)} N m/s "
            f"({_g(100 * (1 - f['tv4_smooth'] / f['tv4_w2']))}% smoother)")
    return Claim("C10", "figs. 4.14-4.16: friction adds chattering; smoothed STA smoother; "
                 "gain trade-off", f, checks, text, "test_claims.py::test_c10")


# -- chapter 5 -----------------------------------------------------------------------------
def _axis_rms(res) -> np.ndarray:
    """rms impedance error of each tracked coordinate (m,)."""
    return np.sqrt(np.mean(tracking_error(res) ** 2, axis=0))


def _sigma_tail(res, frac: float = 0.5) -> float:
    """max ``|sigma|`` over the last ``frac`` of the run: how close it stays to the
    sliding manifold once the transient is over."""
    return float(np.abs(tail(res.signals["sigma"], frac)).max())


def _held(m) -> float:
    """Worst deviation of the held orientation angles [rad]."""
    return float(max(m["constraints"]["orientation_max_dev"]))


def c11() -> Claim:
    no, _, _ = run("fig5_4_smc_no_fl")
    fl, _, _ = run("fig5_4_fl_smc")
    rn, rf = _axis_rms(no), _axis_rms(fl)
    f = {"rms_no_1": rn[0], "rms_no_2": rn[1], "rms_fl_1": rf[0], "rms_fl_2": rf[1],
         "max_no": max_err(no), "max_fl": max_err(fl), "tv_no": tv(no), "tv_fl": tv(fl),
         "ratio": float(np.sqrt(np.mean(rf ** 2)) / np.sqrt(np.mean(rn ** 2)))}
    checks = [
        Check("max joint error with FL", f["max_fl"], "<", 1e-2,
              "the FL + SMC loop tracks the impedance: 10 mrad"),
        Check("rms error FL / no FL", f["ratio"], "<", 1.0,
              "FL + SMC better than the same SMC without FL"),
        Check("torque TV FL / no FL", f["tv_fl"] / f["tv_no"], "<", 2.0,
              "no price in chattering: within a factor 2"),
        Check("rms error FL / no FL (evidently)", f["ratio"], "<", 0.5,
              "the thesis: \"evidently better\" - at least a factor 2", required=False),
    ]
    text = (f"2-DOF, F1 on the torque, `0.9 N`, the same STA SMC: rms joint error "
            f"{_g(rn[0])} / {_g(rn[1])} rad without FL, {_g(rf[0])} / {_g(rf[1])} rad with "
            f"FL ({_g(100 * (1 - f['ratio']))}% less; max {_g(f['max_no'])} -> "
            f"{_g(f['max_fl'])} rad); torque variation {_g(f['tv_no'], 3)} -> "
            f"{_g(f['tv_fl'], 3)} N m/s. Better, not \"evidently\": without FL the SMC "
            f"already rejects the first-order filter's lag as a disturbance")
    return Claim("C11", "fig. 5.4: with the torque filter, FL + SMC beats SMC without FL "
                 "(2-DOF)", f, checks, text, "test_claims.py::test_c11")


def c12() -> Claim:
    r2, m2, _ = run("fig5_10_prediction_2step")
    r4, m4, _ = run("fig5_10_prediction_4step")
    f = {"rms2": rms_err(r2), "rms4": rms_err(r4), "max2": max_err(r2), "max4": max_err(r4),
         "sig2": _sigma_tail(r2), "sig4": _sigma_tail(r4), "held2": _held(m2),
         "held4": _held(m4), "tv2": tv(r2), "tv4": tv(r4)}
    checks = [
        Check("4-step max error", f["max4"], "<", 5e-3, "tracks through delay and filter: 5 mm"),
        Check("|sigma| tail 4-step / 2-step", f["sig4"] / f["sig2"], "<", 0.5,
              "closer to the sliding manifold: at least a factor 2"),
        Check("held angles 4-step / 2-step", f["held4"] / f["held2"], "<", 1.0,
              "the constraints better kept"),
        Check("rms error 4-step / 2-step", f["rms4"] / f["rms2"], "<", 1.0,
              "the thesis: tracking improves", required=False),
        Check("torque TV 4-step / 2-step", f["tv4"] / f["tv2"], "<", 1.0,
              "the thesis: a better control signal", required=False),
    ]
    text = (f"YuMi, delay 4 (Ts = 1 ms), F1 + FL: predicting 4 steps instead of 2 brings "
            f"`|sigma|` over the last half from {_g(f['sig2'])} to {_g(f['sig4'])}, the held "
            f"angles from {_g(f['held2'])} to {_g(f['held4'])} rad; rms error "
            f"{_g(f['rms2'] * 1e3)} -> {_g(f['rms4'] * 1e3)} mm (max {_g(f['max2'] * 1e3)} -> "
            f"{_g(f['max4'] * 1e3)}); but the torque variation rises {_g(f['tv2'], 3)} -> "
            f"{_g(f['tv4'], 3)} N m/s")
    return Claim("C12", "figs. 5.10-5.11: 4-step prediction beats 2-step (error, control "
                 "signal, sliding manifold, constraints)", f, checks, text,
                 "test_claims.py::test_c12")


def c13() -> Claim:
    o3, m3, _ = run("fig5_13_smpc3")
    o2, m2, _ = run("fig5_7_smpc_fl")
    ig, mi, _ = run("fig5_7_smpc_fl", 'controller.torque_filter="ignore"')
    fr, _, _ = run("fig5_15_smpc3_friction")
    frr, _, _ = run("fig5_15_smpc3_friction", "controller.fl_friction_rate=true")
    w2, _, _ = run("fig5_13_smpc3", "controller.W=2.0")
    ex, _, _ = run("fig5_13_smpc3", "model.n_scale=1.0", 'controller.switching="none"')
    f = {"rms_fr_rate": rms_err(frr), "tv_fr_rate": tv(frr), "rms_w2": rms_err(w2),
         "rms_exact": rms_err(ex), "rms3": rms_err(o3),
         "rms2": rms_err(o2), "rms_ignore": rms_err(ig),
         "max3": max_err(o3), "held3": _held(m3), "held2": _held(m2), "held_ignore": _held(mi),
         "tv3": tv(o3), "tv2": tv(o2), "sig3": _sigma_tail(o3), "rms_fr": rms_err(fr),
         "tv_fr": tv(fr)}
    checks = [
        Check("3rd-order max error", f["max3"], "<", 0.01, "tracks its impedance: 1 cm"),
        Check("3rd-order rms / filter-unaware 2nd-order", f["rms3"] / f["rms_ignore"], "<",
              1.0, "better than the chapter-4 controller that ignores the filter"),
        Check("3rd-order rms / 2nd-order through FL", f["rms3"] / f["rms2"], "<", 1.0,
              "the thesis: 3rd-order tracking better than 2nd-order through FL",
              required=False),
        Check("3rd-order TV / 2nd-order through FL", f["tv3"] / f["tv2"], "<", 1.0,
              "the thesis: a better control signal", required=False),
        Check("friction: rms error with / without", f["rms_fr"] / f["rms3"], ">", 1.0,
              "the thesis (figs. 5.15-5.16): friction degrades it"),
    ]
    text = (f"YuMi, F1, delay 2, `0.9 N`: 3rd-order SMPC rms error {_g(f['rms3'] * 1e3)} mm "
            f"(held angles {_g(f['held3'])} rad), the 2nd-order SMPC through FL "
            f"{_g(f['rms2'] * 1e3)} mm ({_g(f['held2'])} rad), the filter-unaware 2nd-order "
            f"{_g(f['rms_ignore'] * 1e3)} mm ({_g(f['held_ignore'])} rad); torque variation "
            f"{_g(f['tv3'], 3)} vs {_g(f['tv2'], 3)} N m/s. Not better than 2nd order through "
            f"FL here, where W = 2000 is needed at jerk level (the chapter-4 W = 2: "
            f"{_g(f['rms_w2'] * 1e3)} mm); with an exact model and no switching: "
            f"{_g(f['rms_exact'] * 1e3)} mm. With friction (4 joints): "
            f"{_g(f['rms_fr'] * 1e3)} mm, variation "
            f"{_g(f['tv_fr'], 3)} N m/s (with the friction's rate in the linearisation: "
            f"{_g(f['rms_fr_rate'] * 1e3)} mm, {_g(f['tv_fr_rate'])} N m/s; a loop the "
            f"friction's steep band destabilises, so its figures move with the machine's "
            f"round-off: 7.05e3 and 7.14e3 N m/s on two machines of one kind)")
    return Claim("C13", "figs. 5.13-5.16: 3rd-order impedance beats 2nd-order when the "
                 "filter is present; friction degrades it", f, checks, text,
                 "test_claims.py::test_c13")


def c14() -> Claim:
    d2, m2, _ = run("fig5_9_f1_design_f2_plant")
    n2, _, _ = run("fig5_7_smpc_fl")
    d3, m3, _ = run("fig5_13_smpc3", 'plant.filter="F2"', 'model.filter="F1"')
    f = {"max2": max_err(d2), "rms2": rms_err(d2), "nominal2": max_err(n2),
         "max3": max_err(d3), "rms3": rms_err(d3), "ok2": float(d2.success),
         "ok3": float(d3.success), "held2": _held(m2), "held3": _held(m3)}
    checks = [
        Check("2nd order through FL on F2: max error", f["max2"], "<", 0.01,
              "stays stable and tracks: 1 cm"),
        Check("3rd order on F2: max error", f["max3"], "<", 0.02,
              "stays stable and tracks: 2 cm", required=False, sensitive=True),
        Check("runs completed", f["ok2"] * f["ok3"], ">", 0.5, "no divergence"),
    ]
    text = (f"FL designed on F1, plant filter F2: the 2nd-order SMPC tracks with max error "
            f"{_g(f['max2'] * 1e3)} mm (on F1: {_g(f['nominal2'] * 1e3)} mm), held angles "
            f"{_g(f['held2'])} rad; the 3rd-order stays stable but tracks to "
            f"{_g(f['max3'] * 1e3)} mm (target 20), held angles {_g(f['held3'])} rad: in "
            "this mismatch its impedance gives way under the acceleration bounds in many "
            "periods, and step 2 holds the orientation exactly there (the weighted optimum, "
            "certified; daqp reports many of these problems infeasible, and its last resort "
            "drops the hold); in this mismatch the figure moves with round-off, even across "
            "the 2 cm (docs/performance.md)")
    return Claim("C14", "fig. 5.9: a design on F1 stays stable on a plant with F2", f,
                 checks, text, "test_claims.py::test_c14")


def default_f2() -> Claim:
    fl, mfl, _ = run("yumi_f2_smpc_fl")
    ig, mig, _ = run("yumi_f2_smpc_ignore")
    nf, _, _ = run("fig4_14_smpc_friction")
    frr, _, _ = run("yumi_f2_smpc_fl", "controller.fl_friction_rate=true")
    f = {"max_fl": max_err(fl), "rms_fl": rms_err(fl), "max_ig": max_err(ig),
         "rms_ig": rms_err(ig), "held_fl": _held(mfl), "held_ig": _held(mig),
         "tv_fl": tv(fl), "tv_ig": tv(ig), "max_nofilter": max_err(nf),
         "ok_fl": float(mfl["verdict"]["verdict"] == "ok"),
         "ok_ig": float(mig["verdict"]["verdict"] == "ok"),
         "rate_ok": float(frr.success), "rate_max": max_err(frr)}
    checks = [
        Check("verdict ok, both", f["ok_fl"] * f["ok_ig"], ">", 0.5, "neither run is lost"),
        Check("max error FL / unaware", f["max_fl"] / f["max_ig"], "<", 1.0,
              "the filter-aware controller gives the better run (why the reference is it)"),
        Check("rms error FL / unaware", f["rms_fl"] / f["rms_ig"], "<", 1.0,
              "... over the whole run too"),
    ]
    text = (f"F2 plant, F1 design, delay 2, friction (5% error), `0.9 N`: through FL max / "
            f"rms error {_g(f['max_fl'] * 1e3)} / {_g(f['rms_fl'] * 1e3)} mm, held angles "
            f"{_g(f['held_fl'])} rad; filter-unaware {_g(f['max_ig'] * 1e3)} / "
            f"{_g(f['rms_ig'] * 1e3)} mm, {_g(f['held_ig'])} rad (the chapter-4 default on "
            f"its unfiltered plant: {_g(f['max_nofilter'] * 1e3)} mm); torque variation "
            f"{_g(f['tv_fl'], 3)} vs {_g(f['tv_ig'], 3)} N m/s. With the friction's rate in "
            f"the linearisation (`fl_friction_rate = true`) the run "
            + ("diverges" if not f["rate_ok"] else f"tracks to {_g(f['rate_max'] * 1e3)} mm"))
    return Claim("F2", "beyond the thesis: the F1 design on an F2 plant with the default's "
                 "delay, friction and model error (the reference scenario)", f, checks, text,
                 "test_claims.py::test_default_f2")


#: the showcase's targets for its default run, each with its reason
SHOWCASE_TARGETS = {
    "tracking": (5e-3, "the showcase: max impedance tracking error <= 5 mm on each axis (of a "
                       "22 cm move)"),
    "held": (0.02, "the showcase: held Euler angles within 0.02 rad (1.1 degrees)"),
    "wrist_hf": (0.10, "the showcase: wrist torque power above 10 Hz <= 10 % (no bang-bang "
                       "chatter)"),
}
#: the wrist joints whose chatter the showcase's target counts (1-based)
WRIST = (5, 6, 7)


def reference_path_run(name: str):
    """``(result, metrics)`` of a catalogue scenario with every compiled path of the control
    step that has a Python reference off (:func:`opspace.core.native.reference_path`: the
    op-space SMPC's Python step, the task stack's QP chain), cached."""
    key = ("python-reference", name)
    if key not in _RUNS:
        with native.reference_path():
            res, _ = run_scenario(name)
        _RUNS[key] = (res, res.meta["metrics"])
    return _RUNS[key]


def parting_time(a, b, tol: float = 1e-6) -> float:
    """The first time [s] two runs' torque commands differ by more than ``tol`` [N m]
    (inf: never)."""
    k = min(len(a.t), len(b.t))
    d = np.abs(a.tau_cmd[:k] - b.tau_cmd[:k]).max(axis=1) > tol
    return float(a.t[int(np.argmax(d))]) if d.any() else float("inf")


def showcase() -> Claim:
    """The showcase's default run against its targets (the Monte-Carlo study of it
    is ``tools/showcase_report.py``'s, too long for a test). The wrist's chatter targets
    are not required: their measured value moves with round-off (the default run, with the
    compiled control step, and the Python reference path part after a fraction of a second
    and their wrist shares have differed up to twofold; both runs are in the text, with
    their held angles, which sit near their target too)."""
    sc, m, _ = run("showcase")
    py, m_py = reference_path_run("showcase")
    err = np.abs(tracking_error(sc)).max(axis=0)
    held = m["constraints"]["orientation_max_dev"]
    hf = m["chattering"]["hf_share"]
    f = {**{f"track_{a}": float(e) for a, e in zip("xyz", err, strict=True)},
         **{f"held_{k}": float(v) for k, v in enumerate(held)},
         **{f"hf_{j}": float(hf[j - 1]) for j in WRIST},
         **{f"hf_{j}_python": float(m_py["chattering"]["hf_share"][j - 1]) for j in WRIST},
         **{f"held_{k}_python": float(v)
            for k, v in enumerate(m_py["constraints"]["orientation_max_dev"])},
         "parting_s": parting_time(sc, py),
         "ok": float(m["verdict"]["verdict"] == "ok")}
    t_max, t_why = SHOWCASE_TARGETS["tracking"]
    h_max, h_why = SHOWCASE_TARGETS["held"]
    w_max, w_why = SHOWCASE_TARGETS["wrist_hf"]
    checks = [Check("verdict ok", f["ok"], ">", 0.5, "the run is not lost"),
              *(Check(f"tracking max {a} [m]", f[f"track_{a}"], "<", t_max, t_why)
                for a in "xyz"),
              *(Check(f"held angle {k} max [rad]", f[f"held_{k}"], "<", h_max, h_why)
                for k in range(len(held))),
              *(Check(f"torque power above 10 Hz, joint {j}", f[f"hf_{j}"], "<", w_max,
                      w_why, required=False) for j in WRIST)]
    mm = " / ".join(_g(f[f"track_{a}"] * 1e3) for a in "xyz")
    text = (f"the reference's plant (F2, delay 2, friction with its 5% error, `0.9 N`) under "
            f"tuned gains: tracking max {mm} mm (target 5), held angles "
            + " / ".join(_g(v) for v in held) + " rad (target 0.02), wrist torque power "
            "above 10 Hz " + " / ".join(_g(f[f"hf_{j}"]) for j in WRIST) + " (target 0.10), "
            + ("verdict ok" if f["ok"] else "verdict " + m["verdict"]["verdict"])
            + "; the wrist's share moves with round-off: the Python reference path (the "
            "op-space SMPC's Python step, the task stack answered by daqp's QP chain, equal to the "
            "compiled closed forms to 1e-8 on the same state) parts from this run at t = "
            f"{_g(f['parting_s'])} s and gives held angles "
            + " / ".join(_g(f[f"held_{k}_python"]) for k in range(len(held)))
            + " rad, wrist shares " + " / ".join(_g(f[f"hf_{j}_python"]) for j in WRIST))
    return Claim("S", "beyond the thesis: the showcase, gains found by the tuner meet its "
                 "targets on the hard conditions of the reference (F2)", f, checks, text,
                 "test_claims.py::test_showcase")


# -- chapter 6 -----------------------------------------------------------------------------
def _state_times(res) -> dict[str, float]:
    """When the experiment entered each state [s] (first entry)."""
    out: dict[str, float] = {}
    for ev in res.meta["events"]:
        if ev.get("kind") == "state":
            out.setdefault(ev["to"], float(ev["t"]))
    return out


def _impedance_window(res) -> slice:
    """The steps under the external controller alone ... up to the return: from the
    hand-over (the controller's reset) to the RETURN state."""
    st = _state_times(res)
    k0 = int(np.searchsorted(res.t, st.get("HANDOVER", np.inf) - 1e-9))
    k1 = int(np.searchsorted(res.t, st.get("RETURN", np.inf) - 1e-9))
    return slice(k0, k1)


def _window_rms(res) -> np.ndarray:
    e = tracking_error(res)[_impedance_window(res)]
    return np.sqrt(np.mean(e ** 2, axis=0)) if len(e) else np.full(e.shape[1], np.nan)


def _torque_jump(res, a: str, b: str, before: float = 0.01, after: float = 0.05) -> float:
    """Largest step-to-step change of the motor torque [N m] (any joint) from ``before`` s
    ahead of entering state ``a`` to ``after`` s past entering state ``b``."""
    st = _state_times(res)
    k0 = int(np.searchsorted(res.t, st[a] - before))
    k1 = int(np.searchsorted(res.t, st[b] + after))
    return float(np.abs(np.diff(res.tau_m[k0:k1], axis=0)).max())


NO_FRICTION = ("plant.friction=false", 'model.friction="none"',
               "controller.friction_compensation=false")
SLOW_POLES = ("controller.D=4.0", "controller.K=4.0")  # a double pole at -2 instead of -5


NO_COMPENSATION = ("controller.friction_compensation=false",)


def _slip(res, joints, speed: float = 0.1) -> tuple[float, int]:
    """When a locked joint first slips (``|qd| > speed`` [rad/s]) in IMPEDANCE, and which
    (0-based); ``(nan, -1)`` if none does."""
    k0 = int(np.searchsorted(res.t, _state_times(res)["IMPEDANCE"]))
    fast = np.abs(res.qd[k0:, joints]) > speed
    if not fast.any():
        return float("nan"), -1
    k, j = np.argwhere(fast)[0]
    return float(res.t[k0 + k]), int(joints[j])


def c15() -> Claim:
    # the thesis's conditions (joint 6 mechanically fixed, friction compensated at the
    # predicted velocity), then the experiment without the compensation, the arm's friction
    # left to the SMC: the figures of tracking, hand-over and degradation come from the latter
    th, mth, bth = run("fig6_4_experiment")
    ex, mex, built = run("fig6_4_experiment", *NO_COMPENSATION)
    nf, mnf, _ = run("fig6_4_experiment", *NO_FRICTION)
    sl, _, _ = run("fig6_4_experiment", *SLOW_POLES, *NO_COMPENSATION)
    slnf, _, _ = run("fig6_4_experiment", *SLOW_POLES, *NO_FRICTION)
    ab, _, _ = run("fig6_4_experiment", "experiment.handover_time=0.0", *NO_COMPENSATION)
    # the thesis's compensation without the delay prediction: at the measured velocity
    npr, mnp, _ = run("fig6_4_experiment", 'controller.prediction="none"')
    seq = [ev["to"] for ev in ex.meta["events"] if ev.get("kind") == "state"]
    th_events = [ev for ev in th.meta["events"] if ev.get("kind") == "state"]
    r, rnf = _window_rms(ex), _window_rms(nf)
    e = tracking_error(ex)[_impedance_window(ex)]
    locked = [int(j) for j in built.controller.inner.locked]
    t_slip, j_slip = _slip(th, locked)
    k_imp = int(np.searchsorted(th.t, _state_times(th)["IMPEDANCE"]))
    k_slip = int(np.searchsorted(th.t, t_slip)) if j_slip >= 0 else k_imp
    js = max(j_slip, 0)
    wind = th.tau_cmd[k_imp:k_slip + 1, js]
    f = {"rms_x": r[0], "rms_y": r[1], "rms_z": r[2], "max": float(np.abs(e).max()),
         "rms_nofr": float(np.sqrt(np.mean(rnf ** 2))), "rms": float(np.sqrt(np.mean(r ** 2))),
         "locked": float(max(mex["constraints"]["locked_max_dev"])),
         "locked_nofr": float(max(mnf["constraints"]["locked_max_dev"])),
         "fixed_dev": float(np.abs(ex.q[:, 5] - ex.q[0, 5]).max()),
         "move": float(np.linalg.norm(built.controller.inner.x_d - ex.pose[
             _impedance_window(ex).start, :3])),
         "all_states": float(seq == ["MOVE_TO_START", "SETTLE", "HANDOVER", "IMPEDANCE",
                                     "RETURN", "DONE"]),
         "jump_handover": _torque_jump(ex, "HANDOVER", "IMPEDANCE"),
         "jump_return": _torque_jump(ex, "RETURN", "DONE"),
         "jump_abrupt": _torque_jump(ab, "HANDOVER", "IMPEDANCE"),
         "rms_slow": float(np.sqrt(np.mean(_window_rms(sl) ** 2))),
         "rms_slow_nofr": float(np.sqrt(np.mean(_window_rms(slnf) ** 2))),
         "th_done": float(th_events[-1]["to"] == "DONE"),
         "th_locked": float(max(mth["constraints"]["locked_max_dev"])),
         "th_slip_t": t_slip - _state_times(th)["IMPEDANCE"], "th_slip_joint": j_slip + 1,
         "th_wind_from": float(wind[0]), "th_wind_to": float(wind[np.argmax(np.abs(wind))]),
         "th_creep": float(np.median(np.abs(th.qd[k_imp:k_slip, js]))),
         "qd_th": float(bth.belief.friction_params.qd_th[js]),
         "th_end_t": float(th_events[-1]["t"]) - _state_times(th)["IMPEDANCE"],
         "np_done": float([ev["to"] for ev in npr.meta["events"]
                           if ev.get("kind") == "state"][-1] == "DONE"),
         "np_locked": float(max(mnp["constraints"]["locked_max_dev"])),
         "np_rms": float(np.sqrt(np.mean(_window_rms(npr) ** 2)))}
    th_end = th_events[-1]
    f["degrade_fast"] = f["rms"] / f["rms_nofr"]
    f["degrade_slow"] = f["rms_slow"] / f["rms_slow_nofr"]
    checks = [
        Check("every state in order, to DONE", f["all_states"], ">", 0.5,
              "the state machine runs the whole experiment"),
        Check("hand-over: largest motor-torque step", f["jump_handover"], "<", 1.0,
              "bumpless: under 1 N m per 1 ms step, the 1000 N m/s torque-rate limit of "
              "torque-controlled arms"),
        Check("return: largest motor-torque step", f["jump_return"], "<", 1.0,
              "bumpless back: the same limit"),
        Check("impedance rms error / the move", f["rms"] / f["move"], "<", 0.25,
              "x, y, z impedance tracked: within a quarter of the motion"),
        Check("locked joints 5-7, max deviation", f["locked"], "<", 0.1,
              "held: the verdict's 0.1 rad for a locked joint"),
        Check("friction's degradation, slow / fast poles", f["degrade_slow"] /
              f["degrade_fast"], ">", 1.0, "the thesis: slower poles + friction degrade "
              "tracking more"),
        Check("with the friction compensated: every state to DONE", f["th_done"], ">", 0.5,
              "the thesis ran the experiment with its friction model in the control design",
              required=False),
        Check("with the friction compensated: locked joints, max deviation", f["th_locked"],
              "<", 0.1, "held: the same 0.1 rad", required=False),
    ]
    text = (f"left YuMi, F2 plant / F1 model, delay 2, friction, `0.9 N`, joints 5-7 locked and "
            f"joint 6 mechanically fixed (the plant holds it: {_g(f['fixed_dev'])} rad). With "
            f"the thesis's friction compensation (at the predicted velocity) locked joint "
            f"{j_slip + 1} creeps (median {_g(f['th_creep'])} rad/s) inside the friction "
            f"law's steep band (|qd| < {_g(f['qd_th'])} rad/s), where the compensation is a "
            f"positive velocity feedback: its commanded torque winds from "
            f"{_g(f['th_wind_from'])} to {_g(f['th_wind_to'])} N m until the joint breaks away "
            f"{_g(f['th_slip_t'])} s into the impedance, slips to {_g(f['th_locked'])} rad and "
            f"the fault monitor stops the experiment ({th_end['to']}, "
            f"{th_end.get('fault', th_end['reason'])}, {_g(f['th_end_t'])} s in): that part "
            f"does not reproduce. The predicted velocity is the cause: it carries the "
            f"in-flight commands a held joint does not follow; the same compensation without "
            f"the delay prediction (at the measured velocity) runs to "
            f"{'DONE' if f['np_done'] else 'a stop'} with the locked joints within "
            f"{_g(f['np_locked'])} rad, rms error {_g(f['np_rms'] * 1e3)} mm. Without the "
            f"compensation (the friction left to the SMC): "
            f"MOVE_TO_START -> ... -> DONE; impedance rms error {_g(r[0] * 1e3)} / "
            f"{_g(r[1] * 1e3)} / {_g(r[2] * 1e3)} mm on x / y / z (max {_g(f['max'] * 1e3)} mm, "
            f"a {_g(f['move'] * 1e3)} mm move; without friction {_g(f['rms_nofr'] * 1e3)} mm "
            f"rms); locked joints within {_g(f['locked'])} rad ({_g(f['locked_nofr'])} "
            f"without friction); motor-torque step at the hand-over {_g(f['jump_handover'])} "
            f"N m (an abrupt switch: {_g(f['jump_abrupt'])}), at the return "
            f"{_g(f['jump_return'])}; friction multiplies the rms error by "
            f"{_g(f['degrade_fast'])} with poles at -5 and by {_g(f['degrade_slow'])} at -2")
    return Claim("C15", "figs. 6.4-6.6: the experiment (table 6.1): x, y, z impedance "
                 "tracked, locked joints held; slow poles + friction degrade tracking", f,
                 checks, text, "test_claims.py::test_c15")


#: every claim, in docs/claims.md's order
CLAIMS: dict[str, Callable[[], Claim]] = {
    "C1": c1, "C2": c2, "C3": c3, "C4": c4, "C5": c5, "C6": c6, "limits": joint_limits,
    "exact": exact_tracking, "shaping": shaping, "C7": c7, "C8": c8, "C9": c9, "C10": c10,
    "C11": c11, "C12": c12, "C13": c13, "C14": c14, "F2": default_f2, "S": showcase,
    "C15": c15,
}

TABLE_HEADER = ("| id | claim | status | what opspace measures | test |\n"
                "|----|-------|--------|-----------------------|------|")
#: rows for what is not built yet (no figures)
PENDING_ROWS: tuple[str, ...] = ()


def table(claims: list[Claim] | None = None) -> str:
    """docs/claims.md's claims table (markdown)."""
    claims = claims if claims is not None else [fn() for fn in CLAIMS.values()]
    return "\n".join([TABLE_HEADER, *(c.row() for c in claims), *PENDING_ROWS])
