"""The real-time runtime against the UDP robot server on loopback, in one run: the reference
scenario yumi_f2_smpc_fl (the reference of the claims; or --scenario) at 1 kHz
and 250 Hz, Python's garbage collector frozen or left alone, the deadline the period (and
at 1 kHz a relaxed one, --relaxed-deadline); and a cheaper scenario (--light) at 1 kHz.

Prints a markdown table (docs/runtime.md's) and writes the reports as JSON (--json).

    .venv/bin/python benchmarks/bench_runtime.py --json benchmarks/results/runtime.json \
        --markdown benchmarks/results/runtime.md
"""

from __future__ import annotations

import argparse
import json

from opspace.runtime.limits import RuntimeLimits
from opspace.runtime.session import load_for_link, result_from_log, run_over_link
from opspace.sim.metrics import compute_metrics
from opspace.sim.scenario import REFERENCE_SCENARIO
from opspace.sim.simulate import run_scenario


def tracking_rms_mm(metrics) -> float | None:
    """The largest per-axis rms impedance tracking error [mm] (None: no reference)."""
    tr = (metrics or {}).get("tracking")
    return None if not tr else 1e3 * max(tr["rms"])


_SIM: dict = {}


def simulated(scenario, rate, duration) -> float | None:
    """The same scenario at the same rate in the simulator (lock-step, no link)."""
    key = (scenario, rate, duration)
    if key not in _SIM:
        res, _ = run_scenario(scenario, [f"Ts={1.0 / rate!r}", f"duration={duration!r}"])
        _SIM[key] = tracking_rms_mm(res.meta["metrics"])
    return _SIM[key]


def measure(scenario, rate, gc_mode, deadline, duration):
    name = scenario
    runner, server = run_over_link(scenario, rate=rate, duration=duration, gc_mode=gc_mode,
                                   limits=RuntimeLimits(deadline=deadline))
    r = runner.report
    sc, _ = load_for_link(scenario, (), rate)
    res = result_from_log(runner, sc)
    rt_mm = None if res is None else tracking_rms_mm(compute_metrics(res))
    return {"scenario": name, "tracking_rms_mm": rt_mm,
            "sim_tracking_rms_mm": simulated(scenario, rate, duration), "rate_hz": rate,
            "gc": gc_mode, "deadline_s": r["deadline_s"],
            "report": {k: v for k, v in r.items() if k != "events"},
            "server": {k: server[k] for k in ("rtt_median_s", "rtt_p99_s", "overruns",
                                              "periods", "accepted", "realtime_factor")}
            if server else None}


def row(m) -> str:
    r, s = m["report"], m["server"] or {}

    def us(x):
        return "n/a" if x is None else f"{x * 1e6:.0f}"

    def mm(x):
        return "n/a" if x is None else f"{x:.1f}"

    c, g, lat = r["compute_s"] or {}, r["state_interval_s"] or {}, r["one_way_latency_s"] or {}
    sh = r["safe_hold"]
    ended = "completed" if sh is None else f"safe hold: {sh['reason']}"
    return (f"| {m['scenario']} | {m['rate_hz']:g} Hz | {m['gc']} | {us(m['deadline_s'])} | "
            f"{r['control_periods']} | {us(c.get('median'))} / {us(c.get('p99'))} / "
            f"{us(c.get('max'))} | {r['missed_deadlines']} | {us(s.get('rtt_median_s'))} / "
            f"{us(s.get('rtt_p99_s'))} | {us(lat.get('median'))} | {us(g.get('p99'))} / "
            f"{us(r['state_jitter_s'])} | {r['delay']['measured']} | "
            f"{s.get('overruns')} / {s.get('periods')} ({s.get('realtime_factor', 0):.2f}) | "
            f"{mm(m['tracking_rms_mm'])} / {mm(m['sim_tracking_rms_mm'])} | {ended} |")


HEADER = ("| scenario | rate | GC | deadline [us] | periods under control | compute median "
          "/ p99 / max [us] | missed deadlines | round trip median / p99 [us] | state age "
          "when read, median [us] | state interval p99 / jitter (std) [us] | delay measured "
          "[periods] | robot server overruns / periods (real-time factor) | tracking rms, "
          "worst axis, runtime / simulation [mm] | ended |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=REFERENCE_SCENARIO,
                    help=f"the scenario run at 1 kHz and 250 Hz (default {REFERENCE_SCENARIO})")
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--relaxed-deadline", type=float, default=0.005,
                    help="the 1 kHz run's relaxed deadline [s] (default 0.005)")
    ap.add_argument("--light", default="fig2_9_smc_sta",
                    help="a cheaper scenario also run at 1 kHz (default fig2_9_smc_sta: "
                         "joint-space SMC, a plant without friction and filter)")
    ap.add_argument("--json", default=None, help="write the measurements to this file")
    ap.add_argument("--markdown", default=None, help="write the table to this file")
    a = ap.parse_args()
    runs = [(a.scenario, 1000.0, "frozen", None), (a.scenario, 1000.0, "frozen",
                                                     a.relaxed_deadline),
            (a.scenario, 250.0, "frozen", None), (a.scenario, 250.0, "default", None),
            (a.light, 1000.0, "frozen", None), (a.light, 1000.0, "default", None)]
    out = [measure(sc, rate, gc_mode, dl, a.duration) for sc, rate, gc_mode, dl in runs]
    table = "\n".join([HEADER, *(row(m) for m in out)]) + "\n"
    print(table, end="")
    if a.markdown:
        with open(a.markdown, "w") as fh:
            fh.write(table)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=2)
            fh.write("\n")


if __name__ == "__main__":
    main()
