"""Timing helpers shared by the benchmarks."""

from __future__ import annotations

import time

import numpy as np


def time_calls(fn, reps: int) -> np.ndarray:
    """Wall time of ``reps`` calls of ``fn()``, each [us], (reps,)."""
    out = np.empty(reps)
    perf = time.perf_counter
    for i in range(reps):
        t0 = perf()
        fn()
        out[i] = perf() - t0
    return out * 1e6


def stats(us) -> dict:
    """Median and 99th percentile of times in us."""
    us = np.asarray(us)
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99))}


def report(out: dict, path: str | None) -> None:
    """Print the results as JSON, and write them to ``path`` if given."""
    import json

    text = json.dumps(out, indent=2)
    print(text)
    if path:
        with open(path, "w") as fh:
            fh.write(text + "\n")


def scenario_main(doc: str, default_scenario: str, measure) -> None:
    """The command line of a benchmark on one scenario's closed-loop run: ``--scenario``,
    ``--duration`` [s], ``--json FILE``; ``measure(built, result)`` gives the figures."""
    import argparse

    from opspace.sim.scenario import load_scenario
    from opspace.sim.simulate import simulate

    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--scenario", default=default_scenario)
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    b = load_scenario(a.scenario, [f"duration={a.duration}"]).build()
    res = simulate(b.plant, b.controller, a.duration, fused=False)  # each step a step() call
    report({"scenario": a.scenario, **measure(b, res)}, a.json)
