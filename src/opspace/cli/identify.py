"""``opspace identify SCENARIO``: force pulses on each task axis, the apparent ``M, D, K``
fitted per axis (:mod:`opspace.sim.identify`), printed and saved beside the asked values."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from ..core.errors import OpspaceError, ScenarioError, UsageError
from ..sim.identify import plot
from ..sim.scenario import DEFAULT_SCENARIO
from ..studies.impedance_study import IdentificationFailed, identify
from .common import positive_seconds

DESCRIPTION = f"""\
Identify the impedance a controller really imposes. The scenario (a catalogue name,
`default` or a TOML file; none: {DEFAULT_SCENARIO}) is run with a force pulse on each
chosen task axis in turn (a step on, held, a step off, held; edges smoothed over 20
control periods), replacing its own wrench. Per axis, M, D, K are fitted by least squares
to h = M x'' + D x' + K (x - x_e) integrated once over the response from the first pulse
on (x' by central differences, the rest position x_e fitted too and shown against the
asked target x_d), and printed next to the asked values with R^2, how
well the asked and the identified models reproduce the measured response (fit: 1 =
exactly) and h/dx, the pulse's force over the displacement at the end of its hold
(model-free; on the `asked` line: the asked model's own, not quite settled).
The controller sees the pulses as plant.measurement.wrench says (exact by default; with
--set plant.measurement.wrench=none it must reject them as a disturbance and the apparent
stiffness is far above the one asked).

writes OUT/identify.json and OUT/identify.png (measured vs ideal response per axis)
exit codes: 0 done, 1 the run failed (its result kept in OUT) or an unexpected error,
2 bad input (one line, nothing written)"""


def _nonnegative_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number of seconds >= 0")
    return v


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``identify`` subcommand to an argparse subparsers object; return it."""
    p = sub.add_parser("identify", help="identify the apparent M, D, K per task axis with "
                                        "force pulses",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description=DESCRIPTION)
    p.add_argument("scenario", nargs="?", default=None, metavar="NAME|FILE")
    p.add_argument("--axes", metavar="A,B", default=None,
                   help="comma-separated position axes of the task to excite, e.g. x,z "
                        "(default: every position axis of the task)")
    p.add_argument("--amplitude", metavar="N[,N...]", default=None,
                   help="pulse force [N]: one value, or one per axis (default: K x 0.05 m, "
                        "a 5 cm static displacement)")
    p.add_argument("--hold", type=positive_seconds, metavar="S", default=None,
                   help="each pulse is on for S seconds, then off for S (default: 4 time "
                        "constants of the asked model's slowest pole, 0.2 to 5 s)")
    p.add_argument("--t-first", type=_nonnegative_seconds, metavar="S", default=None,
                   help="time of the first pulse, where the fit starts [s] (default: the "
                        "hold time, the start's transient settled)")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default: runs/identify-NAME-YYYYmmdd-HHMMSS)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override any scenario field by dotted path (TOML value), e.g. "
                        "--set plant.measurement.wrench=none; repeatable")
    p.add_argument("--no-plots", action="store_true", help="skip identify.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--debug", action="store_true",
                   help="let any unexpected exception propagate")
    return p


def _amplitudes(text: str | None) -> list[float] | None:
    if text is None:
        return None
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if not vals or not all(math.isfinite(v) and v != 0 for v in vals):
        raise UsageError(f"--amplitude {text!r}: one non-zero force [N] or a comma-separated "
                         "list, one per axis")
    return vals


def _axes(text: str | None) -> list[str] | None:
    if text is None:
        return None
    axes = [a.strip() for a in text.split(",")]
    if not all(axes):
        raise UsageError(f"--axes {text!r}: comma-separated axis names, e.g. x,y,z")
    return axes


def table(ident) -> str:
    """The printed table: per axis asked vs identified M, D, K and the fit's quality."""
    keys = list(ident.fits[0].asked) if ident.fits else []
    keys = [k for k in ("P", "M", "D", "K") if k in keys]
    head = f"{'axis':>4} {'':>10}" + "".join(f"{k:>11}" for k in keys) + \
        f"{'R^2':>12}{'fit ideal':>11}{'fit ident.':>11}{'h/dx':>10}{'x_e-x_d mm':>12}"
    lines = [head]
    for f, a, b, c, d in zip(ident.fits, ident.fit_ideal, ident.fit_identified,
                             ident.secant, ident.secant_ideal, strict=True):
        lines.append(f"{f.name:>4} {'asked':>10}" + "".join(f"{f.asked[k]:11.4g}"
                                                             for k in keys)
                     + " " * 34 + f"{d:10.4g}")
        lines.append(f"{'':>4} {'identified':>10}" + "".join(f"{f.identified[k]:11.4g}"
                                                              for k in keys)
                     + f"{f.r2:12.6f}{a:11.4f}{b:11.4f}{c:10.4g}"
                     + f"{1e3 * (f.equilibrium - f.target):12.2f}")
        err = f.relative_error
        lines.append(f"{'':>4} {'error':>10}" + "".join(f"{100 * err[k]:10.2f}%"
                                                         for k in keys))
    return "\n".join(lines)


def cmd_identify(a) -> int:
    """Run ``opspace identify`` with parsed arguments ``a``; return the exit code."""
    axes, amp = _axes(a.axes), _amplitudes(a.amplitude)
    name = a.scenario or DEFAULT_SCENARIO
    stem = Path(name).stem if name.endswith(".toml") else name
    out = Path(a.out) if a.out else \
        Path("runs") / f"identify-{stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and not out.is_dir():
        raise ScenarioError("--out", str(out), "exists and is not a folder")
    created = not out.exists()
    try:  # before the run, so a bad folder costs nothing
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError("--out", str(out), f"cannot be used as the output folder "
                            f"({exc.strerror or exc})") from None
    try:
        ident = identify(a.scenario, a.overrides, axes=axes, amplitude=amp, hold=a.hold,
                         t_first=a.t_first, progress=not a.quiet)
    except OpspaceError:  # bad input: nothing written, not even the folder
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    except IdentificationFailed as exc:  # the run failed: keep it, exit 1
        exc.result.save(out)
        print(f"opspace: {exc}; the run is in {out} (result.npz, result.json)",
              file=sys.stderr)
        return 1
    e = ident.excitation
    print(f"scenario {ident.scenario}: force pulses of "
          + ", ".join(f"{amp_:.3g} N on {ax_}" for amp_, ax_ in
                      zip(e.to_dict()["amplitude_N"], e.to_dict()["axes"], strict=True))
          + f", each held {e.hold:.3g} s (run {e.duration:.3g} s; wrench measurement: "
            f"{ident.wrench_measurement})")
    print(table(ident))
    js = out / "identify.json"
    js.write_text(json.dumps(ident.to_dict(), indent=2) + "\n")
    written = [js]
    if not a.no_plots:
        png = out / "identify.png"
        plot(ident, png)
        written.append(png)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
