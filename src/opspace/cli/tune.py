"""``opspace tune``: the command line of :mod:`opspace.studies.tune` (``add_parser`` for
:mod:`opspace.cli.commands`, ``cmd_tune`` its entry; ``main(argv)`` runs it alone)."""

from __future__ import annotations

import argparse
import sys
import textwrap
import traceback
from pathlib import Path

from ..core.errors import OpspaceError, UsageError
from ..studies.sweep import MAX_DRAWS, MAX_STUDY_SEED, MAX_TARGET_BOX, MAX_WORKERS, EngineError
from ..studies.tune import (
    COST_HELP,
    MAX_TRIALS,
    MAX_TUNE_DRAWS,
    STATISTICS,
    STUDY_NAME,
    VALIDATION_SEED_OFFSET,
    format_summary,
    format_validation,
    make_tuning,
    parse_weights,
    run_tuning,
)
from .common import OneLineErrorParser, duration_option, float_option, integer_option


def add_parser(sub) -> argparse.ArgumentParser:
    """The ``tune`` subcommand on the argparse subparsers ``sub``."""
    t = sub.add_parser(
        "tune", help="tune the controller's gains with Optuna over a Monte-Carlo set",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
                    "Search the controller's gains (Optuna TPE, seeded) to minimise the cost "
                    "below over M draws of the plant's truth (the `opspace sweep` "
                    "distributions, seeds SEED..SEED+M-1: the same draws for every trial). "
                    "Default search space per controller type: the switching gains (smc_K, "
                    "delta; or W, u_g, v_g for the STA) and, for an op-space controller "
                    "holding a constraint, the constraint poles l1, l2; trial 0 is the "
                    "scenario's own gains. The study is stored (default "
                    "sqlite:///OUT/tune.db): the same command again continues it up to "
                    "--trials complete trials.", 88),
        epilog=COST_HELP + "\n\n--space FILE.toml:\n  [space]\n  W = {low = 0.1, high = 200.0, "
               "log = true}   # controller.W, one value for all joints\n  \"W[5,6,7]\" = "
               "{low = 10.0, high = 3000.0, log = true}   # or only joints 5-7 (1-based)\n"
               "  \"k_fl[3]\" = {low = 40.0, high = 300.0, log = true}   # one element of a "
               "fixed-length gain vector\n"
               "  u_g = {low = 0.5, "
               "high = 5.0}\n  [weights]\n  tracking = 100.0\n  [targets]   # optional: "
               "thresholds, only the excess costs\n  constraint = 0.02\n\nwrites "
               "OUT/best.toml (the full scenario with the best gains: opspace run OUT/best.toml), "
               "OUT/tune.json, OUT/plots/tune_cost.png\nexit codes: 0 done, 1 the engine "
               "failed, 2 bad input, 130 interrupted (run again to continue)")
    t.add_argument("scenario", nargs="?", default=None, metavar="NAME|FILE",
                   help="a catalogue name, `default` or a TOML file (default: default)")
    # the values are checked by cmd_tune (integers, bounds; one line, exit 2)
    t.add_argument("--trials", required=True, metavar="N",
                   help=f"complete trials the study should have, 1..{MAX_TRIALS}")
    t.add_argument("--draws", default="4", metavar="M",
                   help=f"draws of the truth per trial, 1..{MAX_TUNE_DRAWS} (default 4)")
    t.add_argument("--seed", default="0", metavar="S",
                   help=f"seed 0..{MAX_STUDY_SEED}: draws S..S+M-1 and the sampler "
                        "(default 0)")
    t.add_argument("--storage", metavar="URL", default=None,
                   help="Optuna RDB storage URL shared by several machines, e.g. "
                        "postgresql://host/db (default: sqlite:///OUT/tune.db)")
    t.add_argument("--study", metavar="NAME", default=STUDY_NAME,
                   help=f"study name in the storage (default {STUDY_NAME})")
    t.add_argument("--out", metavar="DIR",
                   help="output folder (default: runs/tune-NAME-sSEED); reused to continue")
    t.add_argument("--duration", metavar="S", help="override duration [s] (> 0) of every "
                                                   "draw (and of best.toml)")
    t.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override a scenario field for every draw (not a tuned gain)")
    t.add_argument("--space", metavar="FILE.toml", default=None,
                   help="search space ([space]), cost weights ([weights]) and thresholds "
                        "([targets])")
    t.add_argument("--chattering-joints", metavar="I,J,..", default=None,
                   help="the chattering part over these joints only (1-based, e.g. 5,6,7 "
                        "for a wrist; default: every joint)")
    t.add_argument("--weight", dest="weights", action="append", default=[],
                   metavar="NAME=VALUE",
                   help="a cost weight (tracking, constraint, chattering, verdict); "
                        "repeatable, wins over --space")
    t.add_argument("--statistic", default="mean", choices=STATISTICS,
                   help="how each part of the cost sums up the draws: mean (default), p90 "
                        "(the 90th percentile) or max (the worst draw)")
    t.add_argument("--nominal", action="store_true",
                   help="the scenario's own run (nothing drawn) is one more draw of every "
                        "trial")
    t.add_argument("--target-box", default="0", metavar="B",
                   help="the draws also move the target: its x, y, z each uniform in -B..B "
                        f"[m] (0..{MAX_TARGET_BOX:g}; default 0)")
    t.add_argument("--validate", default="0", metavar="N",
                   help="then run the best gains on N held-out draws (seeds from S + "
                        f"{VALIDATION_SEED_OFFSET}, other plants and, with --target-box, "
                        "other targets) into OUT/validation; their percentiles go in "
                        "tune.json (default 0: none)")
    t.add_argument("--workers", default="1", metavar="W",
                   help=f"1: the draws run serially in this process (default); 2..{MAX_WORKERS}"
                        ": on the sweep's Dask engine, W local worker processes")
    t.add_argument("--no-plots", action="store_true", help="skip the PNG plot")
    t.add_argument("--quiet", action="store_true", help="no progress and trial lines")
    t.add_argument("--debug", action="store_true",
                   help="let any unexpected exception propagate")
    return t


def _weights(items: list[str]) -> dict[str, float]:
    table = {}
    for a in items:
        if "=" not in a:
            raise UsageError(f"--weight {a!r}: expected NAME=VALUE, e.g. tracking=100")
        k, v = (x.strip() for x in a.split("=", 1))
        try:
            table[k] = float(v)
        except ValueError:
            raise UsageError(f"--weight {a!r}: {v!r} is not a number") from None
    w = parse_weights(table, "--weight")
    return {k: w[k] for k in table}


def cmd_tune(a) -> int:
    """``opspace tune``: validate the options, run the study, print the best gains."""
    try:
        import optuna  # noqa: F401 - the tuner's search: an extra
    except ImportError:
        raise UsageError("opspace tune needs Optuna: pip install 'opspace[tune]'") from None
    trials = integer_option(a.trials, "--trials", 1, MAX_TRIALS)
    draws = integer_option(a.draws, "--draws", 1, MAX_TUNE_DRAWS)
    seed = integer_option(a.seed, "--seed", 0, MAX_STUDY_SEED)
    workers = integer_option(a.workers, "--workers", 1, MAX_WORKERS)
    overrides = list(a.overrides)
    if a.duration is not None:
        overrides.insert(0, f"duration={duration_option(a.duration)!r}")
    if not a.study or not a.study.strip():
        raise UsageError(f"--study {a.study!r}: must be a non-empty name")
    cj = None
    if a.chattering_joints is not None:
        try:
            cj = tuple(int(j) for j in a.chattering_joints.split(","))
        except ValueError:
            raise UsageError(f"--chattering-joints {a.chattering_joints!r}: joints as "
                             "I,J,.. (1-based integers), e.g. 5,6,7") from None
    box = float_option(a.target_box, "--target-box", 0.0, MAX_TARGET_BOX)
    validation = integer_option(a.validate, "--validate", 0, MAX_DRAWS)
    tn = make_tuning(a.scenario or "default", seed, draws, overrides, a.space,
                     _weights(a.weights), chattering_joints=cj, statistic=a.statistic,
                     nominal=a.nominal, target_box=box)
    st = tn.study
    out = Path(a.out) if a.out else Path("runs") / f"tune-{st.data['name']}-s{seed}"
    print(f"tune {st.data['name']} ({st.source}): {trials} trials x {draws} draws, seed "
          f"{seed}, gains " + ", ".join(f"{p.name} in [{p.low:g}, {p.high:g}]"
                                        + (" log" if p.log else "") for p in tn.space)
          + f", into {out}")
    log = (lambda *x, **k: None) if a.quiet else print
    try:
        summary = run_tuning(tn, trials, out, storage=a.storage, study_name=a.study,
                             workers=workers, plots=not a.no_plots, progress=not a.quiet,
                             log=log, validation=validation)
    except EngineError as exc:
        print(f"opspace: error: {' '.join(str(exc).split())}; the complete trials so far are "
              f"in {out / 'tune.json'} (the same command continues the study)",
              file=sys.stderr)
        return 1
    print(format_summary(summary))
    if summary.get("validation"):
        print(format_validation(summary["validation"]))
    t = summary["timing"]
    print(f"{t['ran']} trials run in {t['wall_s']:.1f} s ({t['engine']['kind']}, "
          f"{t['engine']['workers']} workers)"
          + (f", {summary['trial_wall_mean_s']:.2f} s per trial on average"
             if summary["trial_wall_mean_s"] else ""))
    print(f"wrote {out / 'best.toml'}, {out / 'tune.json'}"
          + (f" and {', '.join(summary['plots'])}" if summary["plots"] else ""))
    if summary["interrupted"]:
        print(f"opspace: tune interrupted; {summary['complete']} complete trials stored in "
              f"{summary['storage']}: run the same command again to continue",
              file=sys.stderr)
        return 130
    return 0


def main(argv: list[str] | None = None) -> int:
    """``opspace tune ...`` alone (``argv`` without the word ``tune``), with the errors of
    :func:`opspace.cli.commands.main`: a user mistake is one line on stderr and exit code 2."""
    p = OneLineErrorParser(prog="opspace")
    sub = p.add_subparsers(dest="command")
    add_parser(sub)
    a = None
    try:
        a = p.parse_args(["tune", *(sys.argv[1:] if argv is None else argv)])
        return cmd_tune(a)
    except OpspaceError as exc:
        print(f"opspace: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("opspace: interrupted", file=sys.stderr)
        return 130
    except Exception:
        if getattr(a, "debug", False):
            raise
        traceback.print_exc()
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
