"""A plain progress bar on stderr for long runs (no dependency)."""

from __future__ import annotations

import sys
import time


class Progress:
    """Shows ``[#####.....] 50%  t=2.5/5.0 s  eta 3 s`` once a run has taken ``after`` seconds.

    On a terminal the line is redrawn; elsewhere a line is printed every 25%.
    """

    def __init__(self, total: int, label: str = "", after: float = 2.0, stream=None):
        self.total, self.label, self.after = max(total, 1), label, after
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self._last_draw, self._last_quarter, self.shown = 0.0, 0, False

    def update(self, k: int, sim_t: float, sim_T: float) -> None:
        """Step ``k`` of a simulation at simulated time ``sim_t`` of ``sim_T`` [s]."""
        self.show(k, f"t={sim_t:.2f}/{sim_T:.2f} s")

    def show(self, k: int, detail: str) -> None:
        """``k`` of ``total`` done; ``detail`` says what (e.g. ``"3/8 draws"``)."""
        now = time.perf_counter()
        el = now - self.t0
        if el < self.after:
            return
        frac = k / self.total
        if self.tty:
            if now - self._last_draw < 0.1 and k < self.total:
                return
            self._last_draw = now
            eta = el / max(frac, 1e-9) - el
            bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
            self.stream.write(f"\r{self.label} [{bar}] {100 * frac:3.0f}%  "
                              f"{detail}  eta {eta:.0f} s ")
            self.stream.flush()
            self.shown = True
        elif int(4 * frac) > self._last_quarter:
            self._last_quarter = int(4 * frac)
            self.stream.write(f"{self.label} {100 * frac:.0f}% ({detail}, "
                              f"{el:.0f} s elapsed)\n")
            self.shown = True

    def close(self) -> None:
        if self.shown and self.tty:
            self.stream.write("\n")
            self.stream.flush()
