"""Command line: ``opspace run | list | show | sweep | tune | identify | serve | rt``.

Exit codes of ``opspace run`` (the verdict of the run, see :mod:`opspace.sim.verdict`; every
file is written first, also for a run that did not end well):

  0    ok                   the run completed and kept control
  1    error                an exception inside a controller or plant step (a programming
                            error: the partial result is saved, then the traceback shown),
                            or any other unexpected exception (its traceback)
  2    bad input            an invalid scenario, option or file: one line on stderr, nothing
                            written, nothing run
  3    diverged             a non-finite torque command or plant state
  4    tracking_lost        the impedance tracking error left the loss-of-control bounds
  5    limits_hit           a joint hit its end stop or went past a position limit
  6    constraint_violated  a locked joint or a held Euler angle left its bound
  7    unexpected ok        the run kept control where its scenario expects a failure
  130  interrupted          Ctrl-C (the partial result is saved)

A scenario that shows a failure on purpose names it in ``expect`` (e.g. ``expect =
["limits_hit", "tracking_lost"]``): a run ending with one of those exits with 0.

``opspace list`` and ``opspace show`` exit with 0, 1 or 2 alike. ``--debug`` re-raises an
exception from inside the run (after saving) and lets any unexpected one propagate.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from pathlib import Path

from ..core.errors import OpspaceError, ScenarioError, UsageError
from ..sim.metrics import compute_metrics
from ..sim.plots import plot_result
from ..sim.scenario import DEFAULT_SCENARIO, catalogue, load_raw, load_scenario
from ..sim.simulate import simulate
from ..studies.replay import require_meshcat, write_replay
from ..studies.sweep import (
    MAX_DRAWS,
    MAX_STUDY_SEED,
    MAX_TARGET_BOX,
    MAX_WORKERS,
    EngineError,
    distributions_help,
    format_table,
    make_study,
    run_study,
)
from .common import (
    OneLineErrorParser,
    duration_option,
    float_option,
    integer_option,
    positive_seconds,
)
from .dynamics import add_parser as add_identify_dynamics
from .dynamics import cmd_identify_dynamics
from .identify import add_parser as add_identify
from .identify import cmd_identify
from .runtime import add_parsers as add_runtime_parsers
from .runtime import cmd_rt, cmd_serve
from .tune import add_parser as add_tune
from .tune import cmd_tune

EXIT_CODES_HELP = """\
exit codes (opspace run: the verdict of the run; files are written first):
  0    ok                   the run completed and kept control
  1    error                an exception inside a step (partial result saved, traceback
                            shown) or any other unexpected exception
  2    bad input            invalid scenario, option or file (one line, nothing written)
  3    diverged             non-finite torque command or plant state
  4    tracking_lost        the tracking error left the loss-of-control bounds
  5    limits_hit           a joint hit its end stop or went past a position limit
  6    constraint_violated  a locked joint or a held Euler angle left its bound
  7    unexpected ok        the run kept control where its scenario expects a failure
  130  interrupted          Ctrl-C (partial result saved)
  a scenario showing a failure on purpose names it in `expect`: that verdict exits 0
"""

EPILOG = """\
examples:
  opspace run                               the default scenario ({default})
  opspace run fig2_4a_id_exact --duration 2
  opspace run my.toml --set plant.delay=2 --set model.n_scale=0.9
  opspace list                              the scenario catalogue
  opspace show default                      the full TOML, defaults filled in
  opspace sweep fig2_4b_id_uncertain --draws 20 --duration 1
                                            a Monte-Carlo study of the truth (Dask)
  opspace tune fig4_1_smpc_posture --trials 20 --draws 4 --duration 1
                                            gains searched by Optuna over such draws
  opspace identify impedance_wrench         the apparent M, D, K per axis from force pulses

""" + EXIT_CODES_HELP


def _parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(
        prog="opspace", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Robust operational-space impedance control of robot arms, in "
                    "simulation: run a scenario, get metrics, plots and data. Without a "
                    "command, `run` is meant.",
        epilog=EPILOG.format(default=DEFAULT_SCENARIO))
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser("run", help="simulate a scenario, print and save its metrics",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Simulate a scenario (a catalogue name, `default` or a "
                                   f"TOML file; none: {DEFAULT_SCENARIO}). Writes "
                                   "result.npz/.json, metrics.json and PNG plots into the "
                                   "output folder and prints the metrics and the verdict.",
                       epilog=EXIT_CODES_HELP)
    r.add_argument("scenario", nargs="?", default=None, metavar="NAME|FILE")
    r.add_argument("--duration", type=positive_seconds, metavar="S",
                   help="override duration [s] (> 0)")
    r.add_argument("--out", metavar="DIR",
                   help="output folder (default: runs/NAME-YYYYmmdd-HHMMSS)")
    r.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override any scenario field by dotted path (TOML value), "
                        "e.g. --set controller.kp=50; repeatable")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--replay", action="store_true",
                   help="also write replay.html: a 3-D replay of the run in one "
                        "self-contained HTML file that opens offline in a browser (needs "
                        "meshcat: pip install 'opspace[replay]')")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--debug", action="store_true",
                   help="re-raise an exception from inside the run (after saving the "
                        "result) and let any unexpected exception propagate")
    sub.add_parser("list", help="list the scenario catalogue")
    s = sub.add_parser("show", help="print a scenario's full TOML with defaults filled in "
                                    "(validated like `run`)")
    s.add_argument("scenario", metavar="NAME|FILE", help="a catalogue name, `default` or a "
                                                         "TOML file")
    s.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE")
    s.add_argument("--debug", action="store_true",
                   help="let any unexpected exception propagate")
    _add_sweep(sub)
    add_tune(sub)
    add_identify(sub)
    add_identify_dynamics(sub)
    add_runtime_parsers(sub)
    return p


def _add_sweep(sub) -> None:
    w = sub.add_parser(
        "sweep", help="a Monte-Carlo robustness study: run many draws of the plant's truth",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run a scenario N times, each draw with the plant's truth drawn from the "
                    "distributions below (seeded: reproducible), on Dask (a local cluster "
                    "of all cores, or --scheduler); print and save the percentiles "
                    "(5/50/95/max) of every scalar metric, the verdict counts and the worst "
                    "draw with its `opspace run` command. Each draw is stored as it "
                    "finishes (OUT/draws/), so the same command again resumes a study.",
        epilog=distributions_help() + "\n\nwrites OUT/sweep.json, OUT/draws.csv, "
               "OUT/draws/draw_NNNNNN.json, OUT/plots/METRIC.png\n"
               "exit codes: 0 the study completed (whatever its verdicts), 1 the engine "
               "failed, 2 bad input, 130 interrupted (run again to resume)")
    w.add_argument("scenario", metavar="NAME|FILE")
    # the values are checked by cmd_sweep (integers, bounds; one line, exit 2)
    w.add_argument("--draws", required=True, metavar="N",
                   help=f"number of draws, 1..{MAX_DRAWS}")
    w.add_argument("--seed", default="0", metavar="S",
                   help=f"study seed 0..{MAX_STUDY_SEED}: draw i uses default_rng(S + i) "
                        "(default 0)")
    w.add_argument("--target-box", default="0", metavar="B",
                   help="also draw the target: its x, y, z each moved uniform in -B..B [m] "
                        f"(0..{MAX_TARGET_BOX:g}; default 0: the scenario's target)")
    w.add_argument("--workers", default=None, metavar="W",
                   help=f"local worker processes, 1..{MAX_WORKERS} (default: all cores)")
    w.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 (its workers "
                        "need opspace installed)")
    w.add_argument("--out", metavar="DIR",
                   help="study folder (default: runs/sweep-NAME-sSEED); reused to resume")
    w.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override a scenario field for every draw (a drawn key: pinned)")
    w.add_argument("--duration", metavar="S", help="override duration [s] (> 0)")
    w.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.add_argument("--debug", action="store_true",
                   help="let any unexpected exception propagate")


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
    share = c.get("fused_share", 0.0)
    lines.append(f"controller step: median {c['ctrl_step_median_us']:.0f} us, "
                 f"p99 {c['ctrl_step_p99_us']:.0f} us"
                 + (f" ({share:.0%} of periods compiled)" if share else "")
                 + (f"; {sps:.2f} simulated s per wall s" if sps else ""))
    if c.get("python_part"):
        lines.append(f"run in Python: {c['python_part']}")
    lines.append(_verdict_line(metrics["verdict"]))
    return "\n".join(lines)


def _verdict_line(v: dict, shown: int = 3) -> str:
    """``verdict: NAME (first reasons; and N more in metrics.json)``."""
    rs = [" ".join(str(r).split()) for r in v.get("reasons", [])]
    text = "; ".join(rs[:shown])
    if len(rs) > shown:
        text += f"; and {len(rs) - shown} more in metrics.json"
    line = f"verdict: {v['verdict']}" + (f" ({text})" if text else "")
    if v.get("expected") and v["verdict"] != "ok":
        line += " - as this scenario expects (its expect field): exit 0"
    elif v.get("expected") is False and v["verdict"] == "ok":
        line += " - this scenario expects a failure (its expect field)"
    return line


def cmd_run(a) -> int:
    overrides = list(a.overrides)
    if a.duration is not None:  # before the --set ones, which win
        overrides.insert(0, f"duration={a.duration!r}")
    sc = load_scenario(a.scenario, overrides)
    built = sc.build()
    if a.replay:  # before the run: a missing package costs nothing
        require_meshcat()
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
    (out / "scenario.toml").write_text(sc.to_toml())
    try:
        metrics = compute_metrics(res)
    except Exception:  # a bug in the metrics must not lose the run: save it, then fail
        res.save(out)
        print(f"opspace: the metrics failed; the result (without them) is in {out}",
              file=sys.stderr)
        raise
    res.meta["metrics"] = metrics
    npz, js = res.save(out)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    print(_summary(metrics))
    if a.no_plots:
        plots = []
    else:
        plots = plot_result(res, out)
    replay = None
    if a.replay:
        replay = write_replay(res, out / "replay.html", built=built)
    print(f"wrote {npz}, {js}, {out / 'metrics.json'}, {out / 'scenario.toml'}"
          + (f" and {len(plots)} plots ({', '.join(p.name for p in plots)})" if plots else ""))
    if replay is not None:
        print(f"wrote {replay}: the 3-D replay (open it in a browser)")
    if not res.success:
        print(f"run stopped early: {res.meta['message']}", file=sys.stderr)
    if res.error is not None:
        if a.debug:
            a.reraise = res.error  # raised by main, outside its handlers
        else:
            traceback.print_exception(res.error, file=sys.stderr)
    return int(metrics["verdict"]["exit_code"])


def cmd_list(a) -> int:
    for name, path in catalogue().items():
        raw, _ = load_raw(str(path))
        mark = "  [`opspace run`, `opspace run default`]" if name == DEFAULT_SCENARIO else ""
        print(f"{name:34s} {raw.get('description', '')}{mark}")
    return 0


def cmd_show(a) -> int:
    sc = load_scenario(a.scenario, a.overrides)
    sc.build()  # validates exactly like `run` (the builders check targets, lengths, ...)
    print(sc.to_toml(), end="")
    return 0


def cmd_sweep(a) -> int:
    """``opspace sweep``: validate the options, run (or resume) the study, print its
    percentiles (see :mod:`opspace.studies.sweep`)."""
    a.draws = integer_option(a.draws, "--draws", 1, MAX_DRAWS)
    a.seed = integer_option(a.seed, "--seed", 0, MAX_STUDY_SEED)
    a.workers = integer_option(a.workers, "--workers", 1, MAX_WORKERS)
    if a.duration is not None:
        a.duration = duration_option(a.duration)
    overrides = list(a.overrides)
    if a.duration is not None:  # before the --set ones, which win
        overrides.insert(0, f"duration={a.duration!r}")
    st = make_study(a.scenario, a.seed, a.draws, overrides,
                    target_box=float_option(a.target_box, "--target-box", 0.0,
                                            MAX_TARGET_BOX))
    if a.workers is not None and not 1 <= a.workers <= MAX_WORKERS:
        raise UsageError(f"--workers {a.workers}: must be an integer in [1, {MAX_WORKERS}]")
    out = Path(a.out) if a.out else Path("runs") / f"sweep-{st.data['name']}-s{a.seed}"
    print(f"sweep of {st.data['name']} ({st.source}): {a.draws} draws, seed {a.seed}, "
          f"into {out}")
    try:
        summary = run_study(st, out, workers=a.workers, scheduler=a.scheduler,
                            plots=not a.no_plots, progress=not a.quiet)
    except KeyboardInterrupt:
        n = len(list((out / "draws").glob("draw_*.json")))
        print(f"opspace: sweep interrupted; {n} draws stored in {out / 'draws'}: run the same "
              "command again to resume", file=sys.stderr)
        return 130
    except EngineError as exc:
        print(f"opspace: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    print(format_table(summary))
    t = summary["timing"]
    if t["ran"]:
        print(f"engine {summary['engine']['kind']} ({summary['engine']['workers']} workers): "
              f"{t['ran']} draws run in {t['run_s']:.2f} s (+{t['engine_start_s']:.2f} s "
              f"start), {t['draw_wall_mean_s']:.3f} s per draw inside a worker, "
              f"overhead {t['overhead_per_draw_s']:.3f} s per draw"
              + (f"; {t['resumed']} stored draws reused" if t["resumed"] else ""))
    else:
        print(f"all {t['resumed']} draws were already stored; nothing run")
    print(f"wrote {out / 'sweep.json'}, {out / 'draws.csv'}, {out / 'draws'}/"
          + (f" and {len(summary['plots'])} plots in {out / 'plots'}" if summary["plots"]
             else ""))
    return 0


COMMANDS = {"run": cmd_run, "list": cmd_list, "show": cmd_show, "sweep": cmd_sweep,
            "tune": cmd_tune, "identify": cmd_identify,
            "identify-dynamics": cmd_identify_dynamics, "serve": cmd_serve, "rt": cmd_rt}


def main(argv: list[str] | None = None) -> int:
    args = list(argv if argv is not None else sys.argv[1:])
    if not args or (args[0] not in COMMANDS and args[0] not in ("-h", "--help")):
        args = ["run", *args]  # `opspace`, `opspace NAME ...`, `opspace --duration 2`
    a = None
    try:
        a = _parser().parse_args(args)
        if a.command is None:
            raise UsageError("a command is required: run, list or show (see `opspace "
                             "--help`)")
        a.reraise = None
        code = COMMANDS[a.command](a)
    except OpspaceError as exc:  # a user mistake (ScenarioError, UsageError, ...): one line
        print(f"opspace: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # outside the run (the run keeps its result and says so)
        print("opspace: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`: the files are already written
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception:  # a programming error: its traceback, never a silent exit
        if getattr(a, "debug", False):
            raise
        traceback.print_exc()
        return 1
    if a.reraise is not None:
        raise a.reraise
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
