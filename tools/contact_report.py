"""The contact study's numbers and plots for docs/forces-and-contact.md.

Runs :func:`opspace.studies.contact_study.wall_press`,
:func:`~opspace.studies.contact_study.wiping` and
:func:`~opspace.studies.contact_study.collision_detection` on the catalogue's contact scenarios (the
functions ``tests/test_contact.py`` asserts on), plus variants: the thesis's hard plant
conditions (2-step delay with prediction, joint friction with a 5% model error), the
thesis-plant scenarios (the same plant; no prediction, the friction compensated at the
planned velocity) and each with the prediction and/or the thesis's compensation back, the
thesis's impedance mass M = 1 kg, and the contact parameters this project did not choose
(MuJoCo's stiffer time constants, friction as stiff as the normal). Writes
``benchmarks/results/contact.json`` and ``docs/figures/contact_{wall_press,wiping,
collision}.png`` (force, penetration, tracking).

    .venv/bin/python tools/contact_report.py [--quick]

``--quick``: the three catalogue runs only (no variants). About 3 minutes in full on an
idle 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from opspace.plant import contact as contact_params  # noqa: E402
from opspace.studies import contact_study as cs  # noqa: E402

HARD = ["plant.delay=2", 'controller.prediction="euler"', "plant.friction=true",
        'model.friction="scaled"', "model.friction_scale=0.95",
        "controller.friction_compensation=true"]


def _public(r: dict) -> dict:
    return {k: v for k, v in r.items() if not k.startswith("_")}


def _with_params(fn, contact: float | None = None, friction: float | None = None, **kw):
    """``fn(**kw)`` with the module's contact time constants replaced for the run."""
    old = contact_params.CONTACT_TIMECONST, contact_params.FRICTION_TIMECONST
    try:
        if contact is not None:
            contact_params.CONTACT_TIMECONST = contact
        if friction is not None:
            contact_params.FRICTION_TIMECONST = friction
        return fn(**kw)
    finally:
        contact_params.CONTACT_TIMECONST, contact_params.FRICTION_TIMECONST = old


def _plot(name: str, r: dict, title: str, out: Path) -> None:
    """Force, penetration and the position along the obstacle's normal against the target
    and the touching position (the target moved out by its depth along the normal)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res, ch = r["_result"], r["_channels"]
    t = res.t
    n = np.asarray(r["normal"])
    axis = int(np.argmax(np.abs(n)))
    target = r["target"][axis]
    surface = target + r["depth"] * n[axis]
    fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    ax[0].plot(t, ch["normal_force"], label="normal force (MuJoCo)")
    if "force_expected" in r:
        ax[0].axhline(r["force_expected"], color="k", ls="--", lw=0.8, label="K depth")
    if "_force_est" in r:
        ax[0].plot(t, np.linalg.norm(r["_force_est"], axis=1), label="|observer force|")
        ax[0].axhline(r["threshold"], color="r", ls=":", lw=0.8, label="threshold")
        if r["detected"] is not None:
            for a in ax:
                a.axvline(r["detected"], color="r", lw=0.6)
    ax[0].plot(t, ch["tangential_force"], lw=0.8, label="tangential force")
    ax[0].set_ylabel("force [N]")
    ax[0].legend(fontsize=7)
    ax[1].plot(t, 1e3 * ch["penetration"])
    ax[1].axhline(0.0, color="k", lw=0.5)
    ax[1].set_ylabel("penetration [mm]\n(< 0: clearance)")
    ax[2].plot(t, res.pose[:, axis], label=f"{'xyz'[axis]} (sphere centre)")
    ax[2].axhline(target, color="k", ls="--", lw=0.8, label="target x_d")
    ax[2].axhline(surface, color="g", ls=":", lw=0.8, label="touching")
    if name == "wiping":
        ax2 = ax[2].twinx()
        ax2.plot(t, res.pose[:, 1], color="C1", lw=0.8)
        ax2.set_ylabel("y [m] (slide)", color="C1")
    ax[2].set_ylabel(f"{'xyz'[axis]} [m]")
    ax[2].set_xlabel("t [s]")
    ax[2].legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out / f"contact_{name}.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the catalogue runs only")
    args = ap.parse_args(argv)
    figs = ROOT / "docs" / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    out: dict = {"contact_timeconst": contact_params.CONTACT_TIMECONST,
                 "friction_timeconst": contact_params.FRICTION_TIMECONST,
                 "solimp": list(contact_params.CONTACT_SOLIMP)}

    wall = cs.wall_press()
    out["wall_press"] = _public(wall)
    _plot("wall_press", wall, f"wall press: K depth = {wall['force_expected']:.2f} N, "
          f"steady {wall['force_steady']:.3f} N ({100 * wall['force_error']:.2f}% off)",
          figs)
    wipe = cs.wiping()
    out["wiping"] = _public(wipe)
    _plot("wiping", wipe, f"wiping (mu = {wipe['mu']}): normal force "
          f"{wipe['force_min']:.2f}-{wipe['force_max']:.2f} N while sliding "
          f"(K depth = {wipe['force_expected']:.2f} N)", figs)
    col = cs.collision_detection()
    out["collision"] = _public(col)
    delay = "not detected" if col["reaction_delay"] is None else (
        f"reacted ({col['reaction']}) {1e3 * col['reaction_delay']:.0f} ms")
    _plot("collision", col, f"unexpected wall: {delay} after the first contact", figs)

    if not args.quick:
        v = out["variants"] = {}
        v["wall_press_hard_plant"] = _public(cs.wall_press(overrides=HARD))
        v["wall_press_delay2"] = _public(cs.wall_press(
            overrides=["plant.delay=2", 'controller.prediction="euler"']))
        v["wall_press_M1"] = _public(cs.wall_press(overrides=["controller.M=1.0",
                                                              "controller.D=35.0"]))
        for tc in (0.005, 0.01):
            v[f"wall_press_timeconst_{tc:g}"] = _public(_with_params(cs.wall_press,
                                                                     contact=tc))
        v["wiping_friction_as_normal"] = _public(_with_params(
            cs.wiping, friction=contact_params.CONTACT_TIMECONST, overrides=["duration=1.0"]))
        v["wiping_hard_plant"] = _public(cs.wiping(overrides=HARD))
        # the thesis-plant scenarios, then the parts their controller leaves out put back
        # (both back: the hard-plant variants above, the same runs)
        pred, comp = ['controller.prediction="euler"'], ['controller.friction_velocity="model"']
        for tag, sets in (("", []), ("_prediction", pred + ["controller.friction_compensation"
                                                              "=false"]),
                          ("_thesis_compensation", comp)):
            v[f"wall_press_thesis_plant{tag}"] = _public(cs.wall_press(
                "contact_wall_press_thesis_plant", overrides=sets))
            v[f"wiping_thesis_plant{tag}"] = _public(cs.wiping(
                "contact_wiping_thesis_plant", overrides=sets))
        v["collision_uncertain_model"] = _public(cs.collision_detection(
            overrides=["model.n_scale=0.9"]))
        v["collision_free_motion"] = _public(cs.collision_detection(
            overrides=["plant.obstacles=[]"]))
        v["collision_free_motion_uncertain_model"] = _public(cs.collision_detection(
            overrides=["plant.obstacles=[]", "model.n_scale=0.9"]))
        v["collision_hold"] = _public(cs.collision_detection(
            overrides=['collision.reaction="hold"']))
        v["collision_no_reflex"] = _public(cs.collision_detection(
            overrides=['collision.reaction="none"']))
    path = ROOT / "benchmarks" / "results" / "contact.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2, default=_json) + "\n")
    print(json.dumps(out, indent=2, default=_json))
    return 0


def _json(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


if __name__ == "__main__":
    raise SystemExit(main())
