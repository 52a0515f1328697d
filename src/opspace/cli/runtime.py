"""``opspace serve`` (the simulated robot behind its UDP link) and ``opspace rt`` (a
scenario's controller run in real time against it)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from ..core.errors import ScenarioError, UsageError
from ..core.schema import MAX_STEPS
from ..runtime.driver import UdpRobotDriver
from ..runtime.franka_driver import FRANKA_DEADLINE, FrankaUnavailable
from ..runtime.limits import RuntimeLimits
from ..runtime.realtime import RealtimeRunner
from ..runtime.robot_server import LinkFaults
from ..runtime.session import (
    ServerProcess,
    compare_simulated,
    controller_factory,
    franka_driver,
    load_for_link,
    make_server,
    save_run,
    write_report,
)

SERVE_HELP = """\
The robot server prints `listening on HOST:PORT` when it is ready, runs the plant in real
time, and ends when its session ends (BYE or command timeout, plus 50 periods), at
--max-time, or on Ctrl-C. It binds to 127.0.0.1 unless --host says otherwise: a simulated
robot is for this machine; another address is refused unless --allow-remote.

exit codes: 0 served, 2 bad input
"""

RT_HELP = """\
Runs the scenario's controller at the robot's rate against the robot server (its own, on
127.0.0.1, unless --server HOST:PORT), with deadline monitoring, a watchdog, torque and
torque-rate limits and a task-error clip; the delay is measured over the warm-up and handed
to the predictor (--delay configured keeps the scenario's and reports a mismatch). Writes
OUT/runtime.npz (the log) and OUT/runtime.json (the report: round trip, jitter, compute
time, missed deadlines, delay, drops, limits, safe hold), and the controller's part as a
simulation's: result.npz/.json, metrics.json (the tracking error against the ideal
impedance from the state where the controller took over) and the PNG plots.

With --franka HOST the robot is a Franka (FR3 / Panda) through its vendor protocol: the
robot's own 1 kHz loop applies the newest torque (it adds gravity itself) while the
controller answers as fast as it can; the report gives its update rate, the longest gap
between torque updates, the command's age, how often each limiter acted and the torque steps
before any limiter, and (--compare) the same scenario simulated, beside it. The robot must
stand at the scenario's robot.q0 (within --start-tolerance); the run ends with a stop motion
and the robot holds by itself; a robot error (reflex, watchdog) ends it at once and is never
recovered automatically.

exit codes: 0 the run completed, 7 it ended in the safe hold (the reason in the report),
2 bad input, 130 Ctrl-C (the arm was held; the log is saved)
"""


def _typed(cast, ok, allowed: str):
    """An argparse type: ``cast(text)`` if ``ok`` of it, else a one-line error."""
    def parse(text: str):
        try:
            v = cast(text)
        except ValueError:
            v = None
        if v is None or not ok(v):
            raise argparse.ArgumentTypeError(f"{text!r}: {allowed}")
        return v
    return parse


_rate = _typed(float, lambda v: math.isfinite(v) and 1.0 <= v <= 10000.0,
               "a rate in [1, 10000] Hz")
_positive = _typed(float, lambda v: math.isfinite(v) and v > 0, "a finite number > 0")
_count = _typed(int, lambda v: v >= 0, "an integer >= 0")
_max_time = _typed(float, lambda v: math.isfinite(v) and 0 < v <= 86400.0,
                   "a number of seconds in (0, 86400]")
_port = _typed(int, lambda v: 0 <= v <= 65535, "a UDP port, 0..65535 (0: any free one)")


def add_parsers(sub) -> None:
    s = sub.add_parser("serve", help="the simulated robot of a scenario behind a UDP link",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Serve a scenario's plant (the truth) over UDP in real "
                                   "time (protocol: opspace.runtime.link).",
                       epilog=SERVE_HELP)
    s.add_argument("scenario", nargs="?", default=None, metavar="NAME|FILE")
    s.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE")
    s.add_argument("--rate", type=_rate, metavar="HZ",
                   help="control rate [Hz] (default: the scenario's 1 / Ts)")
    s.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    s.add_argument("--port", type=_port, default=0, help="UDP port (default 0: any free)")
    s.add_argument("--allow-remote", action="store_true",
                   help="allow a --host other than a loopback address")
    s.add_argument("--robot-delay", type=_count, metavar="N",
                   help="the robot's internal torque delay [periods] (default: the "
                        "scenario's plant.delay - 1: the link brings one)")
    s.add_argument("--max-time", type=_max_time, default=600.0, metavar="S",
                   help="end after S seconds of wall time (default 600)")
    s.add_argument("--faults", metavar="JSON",
                   help='faults to inject into the STATE stream, e.g. '
                        '\'{"drop": [300, 301], "nan": [500]}\' (opspace.runtime.'
                        'robot_server.LinkFaults)')
    s.add_argument("--report", metavar="FILE", help="write the server's report (JSON)")
    s.add_argument("--quiet", action="store_true", help="no summary at the end")

    r = sub.add_parser("rt", help="run a scenario's controller in real time over the UDP "
                                  "link (deadlines, watchdog, limits, safe hold)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Run a scenario's controller against the robot server in "
                                   "real time.", epilog=RT_HELP)
    r.add_argument("scenario", nargs="?", default=None, metavar="NAME|FILE")
    r.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE")
    r.add_argument("--rate", type=_rate, metavar="HZ",
                   help="control rate [Hz] (default: the scenario's 1 / Ts)")
    r.add_argument("--duration", type=_positive, metavar="S",
                   help="the controller's time [s] (default: the scenario's duration)")
    r.add_argument("--server", metavar="HOST:PORT",
                   help="an `opspace serve` already running (default: start one)")
    r.add_argument("--franka", metavar="HOST",
                   help="run against the Franka (FR3 / Panda) at HOST through its vendor "
                        "protocol (franky-control: pip install 'opspace[franka]'), a real "
                        "robot or franky-sim; the robot's 1 kHz, the robot adds gravity")
    r.add_argument("--start-tolerance", type=_positive, default=0.1, metavar="RAD",
                   help="--franka: the robot must be within RAD of the scenario's robot.q0 "
                        "on every joint to start (default 0.1)")
    r.add_argument("--move-to-start", action="store_true",
                   help="--franka: a robot away from robot.q0 is first moved there by its own "
                        "joint motion (slowly: 0.1 of its limits) instead of being refused")
    r.add_argument("--compare", choices=("mujoco", "own", "none"), default="mujoco",
                   help="--franka: simulate the same scenario afterwards on this engine and "
                        "report its tracking beside the robot's (default mujoco)")
    r.add_argument("--delay", choices=("measured", "configured"), default="measured",
                   help="the predictor's delay: measured over the warm-up (default) or the "
                        "scenario's")
    r.add_argument("--gc", choices=("frozen", "default"), default="frozen",
                   help="Python's garbage collector during the loop (default frozen)")
    r.add_argument("--torque-rate", type=_positive, default=1000.0, metavar="NM_PER_S",
                   help="torque-rate limit per joint [N m/s] (default 1000)")
    r.add_argument("--deadline", type=_positive, metavar="S",
                   help="the compute budget of a period [s] (default: the period; with "
                        "--franka two periods: the robot applies the newest torque every "
                        "period); persistent misses end in the safe hold (missed_deadline)")
    r.add_argument("--out", metavar="DIR",
                   help="output folder (default: runs/rt-NAME-YYYYmmdd-HHMMSS)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def cmd_serve(a) -> int:
    if not a.allow_remote and not a.host.startswith("127.") and a.host != "localhost":
        raise UsageError(f"--host = {a.host!r}: the simulated robot binds to a loopback "
                         "address (127.x.x.x); pass --allow-remote to bind elsewhere")
    faults = None
    if a.faults:
        try:
            faults = LinkFaults.from_dict(json.loads(a.faults))
        except (ValueError, TypeError, AttributeError) as exc:
            raise ScenarioError("--faults", a.faults, f"{exc}") from None
    try:
        srv = make_server(a.scenario, a.overrides, a.rate, host=a.host, port=a.port,
                          robot_delay=a.robot_delay, faults=faults)
    except OSError as exc:
        raise ScenarioError("--port", a.port, f"cannot bind ({exc.strerror or exc})") \
            from None
    host, port = srv.address
    scope = "loopback only" if host.startswith("127.") else "REACHABLE FROM THE NETWORK"
    print(f"listening on {host}:{port} (UDP, {scope}; {1.0 / srv.Ts:g} Hz, {srv.n} joints, "
          f"robot delay {srv.robot_delay})", flush=True)
    rep = None
    try:
        rep = srv.serve(max_periods=int(a.max_time / srv.Ts) + 1, max_wall=a.max_time)
    except KeyboardInterrupt:
        rep = srv.report
        rep.ended = "interrupted"
    finally:
        srv.close()
        if a.report and rep is not None:
            Path(a.report).write_text(json.dumps(rep.as_dict(), indent=2) + "\n")
    if not a.quiet:
        d = rep.as_dict()
        print(f"served {d['periods']} periods, {d['sessions']} session(s), "
              f"{d['accepted']} commands applied, dropped: "
              + (", ".join(f"{k} {v}" for k, v in d["dropped"].items() if v) or "none")
              + f"; ended: {d['ended']}")
    return 0


def cmd_rt(a) -> int:
    franka = a.franka is not None
    if franka and (a.server or a.rate is not None):
        raise UsageError(f"--franka = {a.franka!r}: runs at the robot's own rate against the "
                         "robot at HOST; --server and --rate do not apply")
    sc, ov = load_for_link(a.scenario, a.overrides, a.rate,
                           robot="franka" if franka else "server")
    T = a.duration or sc.data["duration"]
    if T / sc.data["Ts"] > MAX_STEPS:  # the log is preallocated, as a simulation's
        raise ScenarioError("--duration", T, f"at most {MAX_STEPS} control periods: <= "
                            f"{MAX_STEPS * sc.data['Ts']:g} s at {1.0 / sc.data['Ts']:g} Hz")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = Path(a.out) if a.out else Path("runs") / f"rt-{sc.name}-{stamp}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError("--out", str(out), f"cannot be used ({exc.strerror or exc})") \
            from None
    address = None
    if a.server:
        host, _, port = a.server.rpartition(":")
        if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
            raise UsageError(f"--server = {a.server!r}: expected HOST:PORT with a port "
                             "1..65535, e.g. 127.0.0.1:5005")
        address = (host, int(port))
    deadline = a.deadline
    if deadline is None and franka:
        deadline = FRANKA_DEADLINE
    limits = RuntimeLimits(torque_rate=a.torque_rate, deadline=deadline)
    make = controller_factory(sc, ov)
    where = f"the Franka at {a.franka}" if franka else "UDP"
    print(f"scenario {sc.name}: {sc.data['controller']['type']} at "
          f"{1.0 / sc.data['Ts']:g} Hz for {T:g} s over {where}", flush=True)
    server = None
    sp = None
    if franka:
        try:
            driver = franka_driver(a.franka, sc, a.start_tolerance, warn=lambda m: print(
                f"warning: {m}", file=sys.stderr, flush=True), move_to_start=a.move_to_start)
        except FrankaUnavailable as exc:
            raise UsageError(f"--franka = {a.franka!r}: {exc}") from None
        target = ("--franka", a.franka)
    else:
        if address is None:
            sp = ServerProcess(T + 30.0, a.scenario, a.overrides, a.rate).__enter__()
            address = sp.address
            print(f"robot server started on {address[0]}:{address[1]}", flush=True)
        driver, target = UdpRobotDriver(address), ("--server", f"{address[0]}:{address[1]}")
    runner = RealtimeRunner(driver, make, T, limits=limits, delay=a.delay, gc_mode=a.gc)
    try:
        try:
            runner.run()
        except ConnectionError as exc:
            raise ScenarioError(*target, str(exc)) from None
    finally:
        if sp is not None:
            server = sp.report()
            sp.__exit__(None, None, None)
        if runner.log is not None:
            files = save_run(out, runner, server, sc, plots=not a.no_plots)
            print(f"wrote {len(files)} files into {out}: "
                  f"{', '.join(f.name for f in files)}", flush=True)
    r = runner.report
    if franka and a.compare != "none" and not r.get("interrupted"):
        print(f"simulating the same scenario for {T:g} s on plant.engine = {a.compare} ...",
              flush=True)
        r["simulated"] = compare_simulated(a.scenario, a.overrides, T, a.compare,
                                           getattr(runner, "metrics", None))
        write_report(out, runner, server)  # the report again, with the comparison
    print(summary(r), flush=True)
    tr = (getattr(runner, "metrics", None) or {}).get("tracking")
    if tr:
        print("impedance tracking error from the controller's start [m|rad]: rms "
              + " ".join(f"{v:.2e}" for v in tr["rms"]) + ", max "
              + " ".join(f"{v:.2e}" for v in tr["max_abs"]), flush=True)
    sim = r.get("simulated")
    if sim and sim.get("tracking"):
        print(f"simulated on {sim['engine']}: rms " + " ".join(
            f"{v:.2e}" for v in sim["tracking"]["rms"]) + (
            f"; robot / simulated rms (worst axis) {sim['ratio_rms']:.2f}"
            if sim.get("ratio_rms") is not None else ""), flush=True)
    if r.get("interrupted"):
        return 130
    return 7 if r.get("safe_hold") else 0


def summary(r: dict) -> str:
    """A few lines of the runtime's report."""
    def us(x):
        return "n/a" if x is None else f"{x * 1e6:.0f} us"

    c, g, lat = r.get("compute_s"), r.get("state_interval_s"), r.get("one_way_latency_s")
    lines = [f"{r['periods']} periods ({r['control_periods']} under control) at "
             f"{1.0 / r['Ts']:g} Hz; gc {r['gc']}"]
    if c:
        lines.append(f"compute: median {us(c['median'])}, p99 {us(c['p99'])}, max "
                     f"{us(c['max'])}; missed deadlines {r['missed_deadlines']} "
                     f"(> {us(r['deadline_s'])})")
    st, ov = r.get("step_s"), r.get("overhead_s")
    if st and ov:
        lines.append(f"of which the controller's step: median {us(st['median'])}, p99 "
                     f"{us(st['p99'])}; the runtime around it: median {us(ov['median'])}, "
                     f"p99 {us(ov['p99'])}")
    if g:
        lines.append(f"state interval: median {us(g['median'])}, p99 {us(g['p99'])}, "
                     f"jitter (std) {us(r['state_jitter_s'])}; one-way latency median "
                     f"{us(lat and lat['median'])}")
    u = r.get("update")
    if u:
        lines.append(f"controller updates: median {u['rate_hz_median']:.0f} Hz (mean "
                     f"{u['rate_hz_mean']:.0f} Hz), longest gap between torque updates "
                     f"{us(u['longest_gap_s'])}")
    ts = r.get("torque_steps")
    if ts:
        lines.append(f"torque steps before any limiter: {ts['share']:.3%} of updates over "
                     f"{ts['step_max']:g} N m (largest {ts['max']:.2f} N m)")
    lim = r.get("limits")
    if lim:
        drv = r.get("driver") or {}
        lines.append(f"limiters acted: runtime rate {lim['torque_rate_acted']}, runtime clip "
                     f"{lim['torque_clip_acted']} periods"
                     + (f"; the robot changed the torque in {drv['unmatched_states']} states"
                        if "unmatched_states" in drv else ""))
    d = r["delay"]
    if r.get("command_age_s") is not None:
        lines.append(f"command age (state to the torque applied): {d['measured']} period(s), "
                     f"{r['command_age_s'] * 1e3:.1f} ms (most frequent)")
    lines.append(f"delay [periods]: measured {d['measured']} (warm-up {d['warmup_estimate']},"
                 f" robot {d['robot_delay']}), controller {d['configured']}"
                 + (f": MISMATCH {d['mismatch']:+d}" if d["mismatch"] else ""))
    lines.append("dropped: " + (", ".join(f"{k} {v}" for k, v in r["dropped"].items())
                                or "none"))
    sh = r.get("safe_hold")
    lines.append("ended: " + (f"safe hold ({sh['reason']}: {sh['detail']})" if sh
                              else r["ended"]))
    return "\n".join(lines)

