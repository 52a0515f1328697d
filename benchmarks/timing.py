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
