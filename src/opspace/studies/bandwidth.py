"""How much torque-channel bandwidth each controller needs (beyond the thesis).

The thesis's channel filters (F1 ~ 73 rad/s, F2) are one point each. This sweep replaces the
plant's filter by a first-order low-pass of unit DC gain ``c / (s + c)`` for cutoffs ``c`` on
a log grid and runs each controller on it, its model of the filter being the plant's
(``model.filter = "plant"``: a perfectly identified filter, so what is measured is the
bandwidth itself, not an identification error):

* ``smpc_ignore``: ``fig5_7_smpc_fl`` with ``controller.torque_filter = "ignore"``, the
  chapter-4 controller, unaware of the filter;
* ``smpc_fl``: ``fig5_7_smpc_fl``, its desired acceleration tracked through the filter by
  feedback linearisation (section 5.3.1);
* ``smpc3``: ``fig5_13_smpc3``, the 3rd-order impedance SMPC on the feedback-linearised arm.

All three are the YuMi, torque delay 2 steps, ``N_hat = 0.9 N``, no friction. A run *holds
the impedance* when its verdict is ``ok`` (no divergence, no end stop, the held orientation
kept, see :mod:`opspace.sim.verdict`) and its rms impedance error (the arm's position against
the ideal impedance response, over the run and the three axes) is below
:data:`RMS_LOST` = 5 cm; see there for the bound's reason. :func:`lowest_holding_cutoff` is,
per controller, the lowest cutoff of the grid from which on it holds at every cutoff.

Every run is a catalogue scenario with ``--set`` overrides (:attr:`Row.command` re-runs one
alone); the runs are independent and run in a
:class:`concurrent.futures.ProcessPoolExecutor` (``workers``, default 2). ``tools/
bandwidth_report.py`` prints the table and draws the plot from :func:`bandwidth_sweep`.
Equations: docs/equations.md §16.5.
"""

from __future__ import annotations

import math
import os
import shlex
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..core.progress import Progress
from ..sim.simulate import run_scenario
from .claims import max_err, rms_err, tv

#: rms impedance error [m] at and above which a run has lost the impedance: a quarter of the
#: motion the impedance prescribes (M = I, D = 10 I, K = 8 I moves the YuMi's hand 0.22 m,
#: from its q0 = 0 pose to x_d). A run that far from the impedance's ideal response over the
#: whole run is not making that motion. Below it are the runs the project counts as working:
#: its default (fig4_14_smpc_friction, no filter) at 1.5 cm rms, and the chapter-4
#: controller of this sweep on a 1000 rad/s filter at 1.0 cm rms (its W = 2 lag, C10: not the
#: filter's doing, so a bound of 1 cm would call it lost without any filter); far above it the
#: lost ones (0.2-0.3 m). The verdict's 0.25 m "tracking lost" is a lost *run* (tail error).
RMS_LOST = 0.05

#: the controllers of the sweep: name -> (catalogue scenario, --set overrides, what it is)
CONTROLLERS: dict[str, tuple[str, tuple[str, ...], str]] = {
    "smpc_ignore": ("fig5_7_smpc_fl", ('controller.torque_filter="ignore"',),
                    "2nd-order SMPC, unaware of the filter (chapter 4)"),
    "smpc_fl": ("fig5_7_smpc_fl", (),
                "2nd-order SMPC, acceleration tracked through the filter by FL (5.3.1)"),
    "smpc3": ("fig5_13_smpc3", (), "3rd-order impedance SMPC on the FL arm (5.4)"),
}

#: the default grid: 8 cutoffs from 5 to 1000 rad/s, log-spaced, to 3 significant digits
DEFAULT_CUTOFFS: tuple[float, ...] = tuple(float(f"{c:.3g}") for c in np.geomspace(5, 1000, 8))
DEFAULT_DURATION = 3.0


@dataclass
class Row:
    """One run of the sweep: ``controller`` on the plant filter ``cutoff / (s + cutoff)``."""

    controller: str
    cutoff: float  # [rad/s]
    duration: float  # [s]
    rms_err: float  # rms impedance error over the run and the axes [m]
    max_err: float  # max |impedance error| [m]
    tv: float  # torque total variation per second, summed over the joints [N m/s]
    orientation_max_dev: float  # max held-Euler-angle deviation from its start [rad]
    verdict: str
    reasons: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def holds(self) -> bool:
        """The run holds the impedance: verdict ``ok`` and rms error below
        :data:`RMS_LOST`."""
        return bool(self.verdict == "ok" and math.isfinite(self.rms_err)
                    and self.rms_err < RMS_LOST)

    @property
    def why_lost(self) -> str:
        """Why the run lost the impedance ("" when it holds)."""
        if self.holds:
            return ""
        if self.verdict != "ok":
            return self.verdict + (f" ({self.reasons[0]})" if self.reasons else "")
        return f"rms error {self.rms_err:.3g} m >= {RMS_LOST:g} m"

    @property
    def overrides(self) -> list[str]:
        return run_overrides(self.controller, self.cutoff, self.duration)

    @property
    def command(self) -> str:
        """The ``opspace run`` command line that re-runs this row alone."""
        scen = CONTROLLERS[self.controller][0]
        return "opspace run " + scen + "".join(f" --set {shlex.quote(a)}"
                                              for a in self.overrides)

    def to_dict(self) -> dict:
        """JSON-ready (strict JSON: a non-finite number is None)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        d["holds"] = self.holds
        d["command"] = self.command
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Row:
        names = {f for f in cls.__dataclass_fields__}
        kw = {k: v for k, v in d.items() if k in names}
        for k in ("rms_err", "max_err", "tv", "orientation_max_dev"):
            kw[k] = math.nan if kw.get(k) is None else float(kw[k])
        return cls(**kw)


def filter_table(cutoff: float) -> str:
    """The ``--set`` value of the unit-DC-gain filter ``cutoff / (s + cutoff)``."""
    return f"{{num = [{cutoff!r}], den = [1.0, {cutoff!r}]}}"


def run_overrides(controller: str, cutoff: float, duration: float) -> list[str]:
    """The ``--set`` overrides of one run (on top of the controller's scenario)."""
    _, extra, _ = CONTROLLERS[controller]
    return [f"duration={float(duration)!r}", f"plant.filter={filter_table(cutoff)}",
            'model.filter="plant"', *extra]


def run_one(controller: str, cutoff: float, duration: float) -> Row:
    """One run of the sweep (in a worker process). Never raises for a failing run: an
    exception inside the simulation is an ``error`` row."""
    import warnings

    t0 = time.perf_counter()
    scen = CONTROLLERS[controller][0]
    try:
        with warnings.catch_warnings():  # a diverging run overflows; its verdict says so
            warnings.simplefilter("ignore", RuntimeWarning)
            res, _ = run_scenario(scen, run_overrides(controller, cutoff, duration))
            m = res.meta["metrics"]
            dev = (m.get("constraints") or {}).get("orientation_max_dev") or [math.nan]
            v = m["verdict"]
            row = Row(controller, float(cutoff), float(duration), rms_err(res), max_err(res),
                      tv(res), float(max(dev)), v["verdict"],
                      [" ".join(str(r).split()) for r in v["reasons"]])
    except Exception as exc:  # noqa: BLE001 - a run that raises is an error row
        row = Row(controller, float(cutoff), float(duration), math.nan, math.nan, math.nan,
                  math.nan, "error", [f"{type(exc).__name__}: {' '.join(str(exc).split())}"])
    row.wall_s = time.perf_counter() - t0
    return row


def _check_inputs(cutoffs, controllers, duration, workers) -> tuple[list[float], list[str]]:
    try:
        cs = [float(c) for c in cutoffs]
    except (TypeError, ValueError):
        raise ValueError(f"cutoffs {cutoffs!r}: must be numbers [rad/s]") from None
    if not cs:
        raise ValueError("cutoffs: at least one cutoff [rad/s] is needed")
    for c in cs:
        if not (math.isfinite(c) and c > 0):
            raise ValueError(f"cutoffs: {c!r} must be a finite number > 0 [rad/s]")
    if isinstance(controllers, str):
        controllers = [controllers]
    ctrls = list(controllers)
    if not ctrls:
        raise ValueError("controllers: at least one is needed, of " + ", ".join(CONTROLLERS))
    for name in ctrls:
        if name not in CONTROLLERS:
            raise ValueError(f"controllers: {name!r} is not one of {', '.join(CONTROLLERS)}")
    if len(set(ctrls)) != len(ctrls) or len(set(cs)) != len(cs):
        raise ValueError("cutoffs and controllers: each must be given once")
    try:
        d = float(duration)
    except (TypeError, ValueError):
        raise ValueError(f"duration {duration!r}: must be a number > 0 [s]") from None
    if not (math.isfinite(d) and d > 0):
        raise ValueError(f"duration {duration!r}: must be a finite number > 0 [s]")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers {workers!r}: must be an integer >= 1")
    return sorted(cs), ctrls


def bandwidth_sweep(cutoffs: Iterable[float] = DEFAULT_CUTOFFS,
                    controllers: Iterable[str] = tuple(CONTROLLERS),
                    duration: float = DEFAULT_DURATION, workers: int = 2,
                    progress: bool = True) -> list[Row]:
    """Run every controller on every cutoff; rows sorted by controller (in the given
    order), then cutoff. ``workers = 1`` runs in this process; more, in a process pool.
    Bad input raises :class:`ValueError` naming the argument, before anything runs."""
    cs, ctrls = _check_inputs(cutoffs, controllers, duration, workers)
    jobs = [(k, c) for k in ctrls for c in cs]
    bar = Progress(len(jobs), label="bandwidth", after=0.5) if progress else None
    rows: list[Row] = []

    def done(row: Row) -> None:
        rows.append(row)
        if bar is not None:
            bar.show(len(rows), f"{len(rows)}/{len(jobs)} runs ({row.controller} "
                                f"c = {row.cutoff:g})")

    try:
        if workers == 1 or len(jobs) == 1:
            for k, c in jobs:
                done(run_one(k, c, duration))
        else:
            from concurrent.futures import ProcessPoolExecutor, as_completed

            n = min(workers, len(jobs), os.cpu_count() or 1) or 1
            with ProcessPoolExecutor(max_workers=n) as pool:
                futs = [pool.submit(run_one, k, c, duration) for k, c in jobs]
                for f in as_completed(futs):
                    done(f.result())
    finally:
        if bar is not None:
            bar.close()
    order = {k: i for i, k in enumerate(ctrls)}
    rows.sort(key=lambda r: (order[r.controller], r.cutoff))
    return rows


def lowest_holding_cutoff(rows: Sequence[Row]) -> dict[str, float | None]:
    """Per controller, the lowest cutoff of its rows from which on it holds the impedance at
    every higher cutoff of the grid too (None: it does not hold at its highest cutoff).
    Judged from above, so a run that holds by chance below a lost one does not count:
    ``holds at 5, lost at 10, holds from 22 on`` gives 22."""
    by: dict[str, list[Row]] = {}
    for r in rows:
        by.setdefault(r.controller, []).append(r)
    out: dict[str, float | None] = {}
    for k, rs in by.items():
        best = None
        for r in sorted(rs, key=lambda r: r.cutoff, reverse=True):
            if not r.holds:
                break
            best = r.cutoff
        out[k] = best
    return out


def _num(x: float, unit: str = "") -> str:
    if not math.isfinite(x):
        return "non-finite"
    return f"{x:.2g}{unit}" if abs(x) < 1e4 else f"{x:.1e}{unit}"


def table(rows: Sequence[Row]) -> str:
    """The markdown table: one row per cutoff, per controller its rms error (max error)
    and whether it holds, then the lowest holding cutoff per controller."""
    ctrls = list(dict.fromkeys(r.controller for r in rows))
    cs = sorted({r.cutoff for r in rows})
    cell = {(r.controller, r.cutoff): r for r in rows}
    head = "| cutoff c [rad/s] | " + " | ".join(
        f"{k}: rms / max error [m], TV [N m/s]" for k in ctrls) + " |"
    lines = [head, "|" + "---|" * (len(ctrls) + 1)]
    for c in cs:
        cells = []
        for k in ctrls:
            r = cell.get((k, c))
            if r is None:
                cells.append("")
                continue
            mark = "holds" if r.holds else f"**lost** ({r.verdict if r.verdict != 'ok' else 'rms'})"
            cells.append(f"{_num(r.rms_err)} / {_num(r.max_err)}, {_num(r.tv)}: {mark}")
        lines.append(f"| {c:g} | " + " | ".join(cells) + " |")
    low = lowest_holding_cutoff(rows)
    lines.append("| **holds from** | " + " | ".join(
        "not at any cutoff" if low[k] is None else f"**{low[k]:g} rad/s**" for k in ctrls)
        + " |")
    return "\n".join(lines)


def plot(rows: Sequence[Row], path) -> str:
    """rms impedance error against cutoff, log-log, a line per controller, the threshold
    dashed; a lost run is a cross, a non-finite one a cross at the plot's top edge."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ctrls = list(dict.fromkeys(r.controller for r in rows))
    finite = [r.rms_err for r in rows if math.isfinite(r.rms_err) and r.rms_err > 0]
    top = max([RMS_LOST * 10, *finite]) * 2
    fig, ax = plt.subplots(figsize=(7, 5.4))
    for i, k in enumerate(ctrls):
        rs = sorted((r for r in rows if r.controller == k), key=lambda r: r.cutoff)
        c = np.array([r.cutoff for r in rs])
        e = np.array([r.rms_err if math.isfinite(r.rms_err) else top for r in rs])
        color = f"C{i}"
        ax.plot(c, e, "-", color=color, label=f"{k}: {CONTROLLERS[k][2]}")
        h = np.array([r.holds for r in rs])
        ax.plot(c[h], e[h], "o", color=color)
        ax.plot(c[~h], e[~h], "x", color=color, ms=9, mew=2)
    ax.axhline(RMS_LOST, color="k", ls="--", lw=1,
               label=f"impedance lost: rms error {RMS_LOST * 100:g} cm")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(top=top * 1.5)
    ax.set_xlabel("plant filter cutoff c [rad/s]   (filter c / (s + c); F1: 72.9)")
    ax.set_ylabel("rms impedance error [m]")
    d = rows[0].duration if rows else DEFAULT_DURATION
    ax.set_title(f"torque-filter bandwidth sweep (YuMi, delay 2, N_hat = 0.9 N, {d:g} s)\n"
                 "o holds, x lost (non-finite: at the top edge)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return str(path)
