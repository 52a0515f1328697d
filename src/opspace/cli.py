"""Command line: ``opspace run | list | show``.

Exit codes: 0 success; 2 invalid scenario or arguments (one-line message); 3 the run
stopped early (diverged or interrupted; the partial result is still saved).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .errors import OpspaceError, ScenarioError
from .metrics import compute_metrics
from .plots import plot_result
from .scenario import DEFAULT_SCENARIO, catalogue, load_raw, load_scenario
from .simulate import simulate

EPILOG = """\
examples:
  opspace run                               the default scenario ({default})
  opspace run fig2_4a_id_exact --duration 2
  opspace run my.toml --set plant.delay=2 --set model.n_scale=0.9
  opspace list                              the scenario catalogue
  opspace show fig2_4a_id_exact             the full TOML, defaults filled in
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="opspace", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Robust operational-space impedance control of robot arms, in "
                    "simulation: run a scenario, get metrics, plots and data. Without a "
                    "command, `run` is meant.",
        epilog=EPILOG.format(default=DEFAULT_SCENARIO))
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser("run", help="simulate a scenario, print and save its metrics",
                       description="Simulate a scenario (a catalogue name or a TOML file; "
                                   f"none: {DEFAULT_SCENARIO}). Writes result.npz/.json, "
                                   "metrics.json and PNG plots into the output folder.")
    r.add_argument("scenario", nargs="?", default=None, metavar="NAME|FILE")
    r.add_argument("--duration", type=float, metavar="S", help="override duration [s]")
    r.add_argument("--out", metavar="DIR",
                   help="output folder (default: runs/NAME-YYYYmmdd-HHMMSS)")
    r.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override any scenario field by dotted path (TOML value), "
                        "e.g. --set controller.kp=50; repeatable")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    sub.add_parser("list", help="list the scenario catalogue")
    s = sub.add_parser("show", help="print a scenario's full TOML with defaults filled in")
    s.add_argument("scenario", metavar="NAME|FILE")
    s.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE")
    return p


def _summary(metrics: dict) -> str:
    lines = []
    tr = metrics.get("tracking")
    if tr:
        names = tr.get("names") or [str(i) for i in range(len(tr["rms"]))]
        unit = "rad" if tr["coordinate"] == "joint" else "m|rad"
        lines.append(f"impedance tracking error ({tr['coordinate']} space, {unit}):")
        lines.append("  " + " ".join(f"{n:>10}" for n in ["", *names]))
        for key in ("rms", "max_abs", "final_abs"):
            lines.append("  " + f"{key:>10}" + " ".join(f"{v:10.2e}" for v in tr[key]))
    ch = metrics["chattering"]
    lines.append("torque total variation [N m/s] per joint: "
                 + " ".join(f"{v:.3g}" for v in ch["tv_per_s"]))
    lines.append(f"torque power above {ch['f_cut_hz']:g} Hz [share]: "
                 + " ".join(f"{v:.2f}" for v in ch["hf_share"]))
    if "limit_cycle" in metrics:
        lines.append("sigma peak-to-peak (last 20%): " + " ".join(
            f"{v:.2e}" for v in metrics["limit_cycle"]["sigma_tail_peak_to_peak"]))
    cons = metrics.get("constraints")
    if cons:
        for key, label in (("orientation_max_dev", "held Euler angles, max |Theta - Theta_0|"),
                           ("locked_max_dev", "locked joints, max |q - q_0|")):
            if key in cons:
                lines.append(f"{label} [rad]: " + " ".join(f"{v:.2e}" for v in cons[key]))
        if "limit_violations" in cons:
            lines.append(f"joint-limit violations: {cons['limit_violations']} samples")
    c = metrics["cost"]
    sps = c["sim_s_per_wall_s"]
    lines.append(f"controller step: median {c['ctrl_step_median_us']:.0f} us, "
                 f"p99 {c['ctrl_step_p99_us']:.0f} us"
                 + (f"; {sps:.2f} simulated s per wall s" if sps else ""))
    return "\n".join(lines)


def cmd_run(a) -> int:
    overrides = list(a.overrides)
    if a.duration is not None:  # before the --set ones, which win
        overrides.insert(0, f"duration={a.duration!r}")
    sc = load_scenario(a.scenario, overrides)
    built = sc.build()
    out = Path(a.out) if a.out else Path("runs") / f"{sc.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    try:  # before the run, so a bad folder costs nothing
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError("--out", str(out), f"cannot be used as the output folder "
                            f"({exc.strerror or exc})") from None
    print(f"scenario {sc.name} ({sc.source}): {sc.data['description']}")
    print(f"robot {built.truth.name}, controller {sc.data['controller']['type']}, "
          f"{sc.data['duration']:g} s at Ts = {sc.data['Ts'] * 1e3:g} ms")
    res = simulate(built.plant, built.controller, sc.data["duration"],
                   impedance=built.impedance, meta={"name": sc.name, "scenario": sc.data},
                   progress=not a.quiet)
    metrics = compute_metrics(res)
    res.meta["metrics"] = metrics
    npz, js = res.save(out)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (out / "scenario.toml").write_text(sc.to_toml())
    plots = [] if a.no_plots else plot_result(res, out)
    print(_summary(metrics))
    print(f"wrote {npz}, {js}, {out / 'metrics.json'}, {out / 'scenario.toml'}"
          + (f" and {len(plots)} plots ({', '.join(p.name for p in plots)})" if plots else ""))
    if not res.success:
        print(f"run stopped early: {res.meta['message']}", file=sys.stderr)
        return 3
    return 0


def cmd_list(a) -> int:
    for name, path in catalogue().items():
        raw, _ = load_raw(str(path))
        mark = "  (default)" if name == DEFAULT_SCENARIO else ""
        print(f"{name:34s} {raw.get('description', '')}{mark}")
    return 0


def cmd_show(a) -> int:
    print(load_scenario(a.scenario, a.overrides).to_toml(), end="")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = list(argv if argv is not None else sys.argv[1:])
    if not args or (args[0] not in ("run", "list", "show") and args[0] not in ("-h", "--help")):
        args = ["run", *args]  # `opspace`, `opspace NAME ...`, `opspace --duration 2`
    a = p.parse_args(args)
    cmd = a.command
    try:
        return {"run": cmd_run, "list": cmd_list, "show": cmd_show}[cmd](a)
    except ScenarioError as exc:
        print(f"opspace: error: {exc}", file=sys.stderr)
        return 2
    except OpspaceError as exc:
        print(f"opspace: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: the files are already written
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
