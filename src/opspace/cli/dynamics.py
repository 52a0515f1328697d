"""``opspace identify-dynamics ROBOT``: identify a robot's base inertial parameters, armature
and friction from an excitation run on a plant (:mod:`opspace.studies.dynamics_study`), validate
them on a motion not fitted, and write the model file a scenario's ``[model] file`` names."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ..core.errors import OpspaceError, ScenarioError
from ..studies.dynamics_study import (
    CUTOFF,
    EFFORT_FRACTION,
    HARMONICS,
    MARGIN,
    PERIOD,
    PERIODS,
    SPEED_FRACTION,
    identify_dynamics,
    plot,
)

DESCRIPTION = """\
Identify a robot's dynamics from its own data, as on a real arm: a finite Fourier series
per joint (its regressor's condition number minimised within the joint, speed and effort
limits) is tracked on the plant by the prior model's inverse dynamics; the measured joint
positions and the joint torque that acted are filtered without phase, differentiated, and
the base inertial parameters (with the drives' armature and the friction's Coulomb,
Stribeck and viscous levels) fitted by weighted least squares with confidence intervals,
then made physically consistent. A second motion, never fitted, validates the model: the
torque it predicts against the torque measured, beside the prior's (and the truth's, in
simulation).

The plant and the prior are scenario fields (--set): e.g. --set plant.engine=mujoco (the
MuJoCo engine, extra [mujoco]), --set plant.measurement.noise_q=1e-5 (encoder noise),
--set model.n_scale=0.9 (the prior: the thesis's 10 % model error, the default).

writes OUT/model.toml (for a scenario: [model] file = "OUT/model.toml"),
OUT/identification.json (the parameters, their intervals, the condition numbers, the
validation table) and OUT/validation.png
exit codes: 0 done, 1 an unexpected error, 2 bad input (one line, nothing written)"""


def _positive(kind):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            v = math.nan
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
        return v
    return parse


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be an integer >= 0")
    return v


def _fraction(text: str) -> float:
    v = _positive(float)(text)
    if v > 1.0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a fraction in (0, 1]")
    return v


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``identify-dynamics`` subcommand to an argparse subparsers object."""
    p = sub.add_parser("identify-dynamics", help="identify the robot's inertial parameters "
                       "and friction from an excitation run",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description=DESCRIPTION)
    p.add_argument("robot", nargs="?", default="yumi_left", metavar="ROBOT",
                   help="a catalogue robot (default: yumi_left; `opspace list` names them)")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default: runs/identify-dynamics-ROBOT-YYYYmmdd-HHMMSS)")
    p.add_argument("--harmonics", type=_positive(int), default=HARMONICS, metavar="L",
                   help=f"harmonics of the Fourier series (default {HARMONICS}, at least 2)")
    p.add_argument("--period", type=_positive(float), default=PERIOD, metavar="S",
                   help=f"its base period [s] (default {PERIOD:g})")
    p.add_argument("--periods", type=_positive(int), default=PERIODS, metavar="N",
                   help=f"periods recorded for the fit (default {PERIODS})")
    p.add_argument("--margin", type=_positive(float), default=MARGIN, metavar="RAD",
                   help=f"distance kept from each position limit [rad] (default {MARGIN:g})")
    p.add_argument("--speed", type=_fraction, default=SPEED_FRACTION, metavar="F",
                   help=f"fraction of each speed limit (default {SPEED_FRACTION:g})")
    p.add_argument("--effort", type=_fraction, default=EFFORT_FRACTION, metavar="F",
                   help=f"fraction of each effort limit (default {EFFORT_FRACTION:g})")
    p.add_argument("--cutoff", type=_positive(float), default=CUTOFF, metavar="HZ",
                   help=f"the zero-phase low-pass filter's cut-off (default {CUTOFF:g} Hz)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seed of the excitation's starts (the validation motion: N + 1)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="a scenario field by dotted path (TOML value), e.g. --set "
                        "plant.engine=mujoco; repeatable")
    p.add_argument("--no-plots", action="store_true", help="skip validation.png")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.add_argument("--debug", action="store_true",
                   help="let any unexpected exception propagate")
    return p


def _out_folder(a) -> tuple[Path, bool]:
    out = Path(a.out) if a.out else \
        Path("runs") / f"identify-dynamics-{a.robot}-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and not out.is_dir():
        raise ScenarioError("--out", str(out), "exists and is not a folder")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError("--out", str(out), f"cannot be used as the output folder "
                            f"({exc.strerror or exc})") from None
    return out, created


def summary(ident) -> str:
    """The printed summary: the excitation, the fit, the consistency and the validation."""
    e, est, pr = ident.design, ident.estimate, ident.projection
    lines = [f"robot {ident.robot} on the {ident.plant} plant: {ident.base.r} base parameters "
             f"of {ident.base.p} ({ident.samples} samples)",
             f"excitation: {e.excitation.harmonics} harmonics of {e.excitation.period:g} s, "
             f"regressor condition number {e.condition:.4g} (designed), "
             f"{est.condition:.4g} (on the data)",
             "fit residual std per joint [N m]: "
             + " ".join(f"{s:.3g}" for s in est.sigma),
             f"physically consistent: {'yes' if pr.consistency.ok else 'NO'} (by the "
             f"{pr.method} step; base parameters reproduced to "
             f"{np.abs(pr.beta_residual).max():.2g})"]
    if ident.gravity_error is not None:
        lines.append(f"identified gravity torque vs the truth's on the validation motion: "
                     f"{100 * ident.gravity_error:.3g} % (RMS relative)")
    lines.append(ident.table())
    return "\n".join(lines)


def cmd_identify_dynamics(a) -> int:
    """Run ``opspace identify-dynamics`` with parsed arguments ``a``; return the exit code."""
    if a.harmonics < 2:
        raise ScenarioError("--harmonics", a.harmonics, "at least 2 (the last harmonic is "
                            "fixed by the start at rest)")
    out, created = _out_folder(a)
    try:
        ident = identify_dynamics(a.robot, a.overrides, harmonics=a.harmonics,
                                  period=a.period, periods=a.periods, seed=a.seed,
                                  cutoff=a.cutoff, margin=a.margin, speed_fraction=a.speed,
                                  effort_fraction=a.effort, progress=not a.quiet)
    except OpspaceError:  # bad input: nothing written, not even the folder
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    print(summary(ident))
    model = ident.model_file().write(
        out / "model.toml", header=f"identified by opspace identify-dynamics {a.robot} "
        + " ".join(f"--set {o}" for o in a.overrides))
    js = out / "identification.json"
    js.write_text(json.dumps(ident.to_dict(), indent=2) + "\n")
    written = [model, js]
    if not a.no_plots:
        png = out / "validation.png"
        plot(ident, png)
        written.append(png)
    print("wrote " + ", ".join(str(p) for p in written))
    print(f'use it: --set model.file="{model}" --set model.n_scale=1.0', file=sys.stdout)
    return 0
