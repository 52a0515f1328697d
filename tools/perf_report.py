"""The performance table of docs/performance.md, made from the speed benchmark's JSON.

    .venv/bin/python tools/perf_report.py               # print the table
    .venv/bin/python tools/perf_report.py --write-docs  # also replace it in docs/performance.md

Reads ``benchmarks/results/speed.json`` (``--json FILE``), written by
``benchmarks/bench_speed.py --json benchmarks/results/speed.json``, and prints the command
that made it and a markdown table: each figure, its floor or peer, the ratio (all measured
in that one run), the target and whether it is met. Every number comes from the JSON;
only the targets are set here (:data:`STEP_TO_FLOOR_MAX` and the others).
``--write-docs`` puts the same text between the
``<!-- perf-table:begin -->`` and ``<!-- perf-table:end -->`` markers of the guide
(``--doc FILE``) and exits 1, with a one-line error, if they are not there.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the tools' shared helpers
import doc_blocks  # noqa: E402
from doc_blocks import replace_between  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
JSON = ROOT / "benchmarks" / "results" / "speed.json"
BLOCK = "perf-table"
DOC = doc_blocks.path(BLOCK)
BEGIN, END = doc_blocks.markers(BLOCK)

#: the speed targets: the control step within 3x its floor, its p99 within 2x its median, the
#: own plant within 3x MuJoCo
STEP_TO_FLOOR_MAX = 3.0
P99_TO_MEDIAN_MAX = 2.0
PLANT_TO_MUJOCO_MAX = 3.0
LOOP_MIN_SIM_S_PER_WALL_S = 5.0
#: the default's loop with a third task (a posture task) added: the compiled kernels' goal
#: is that one more task keeps the loop at this (the stack's task count is not a cliff)
THIRD_TASK_MIN_SIM_S_PER_WALL_S = 9.0
TWO_DOF_TO_PEER_MIN = 1.0

CONTROLLERS = {"default": "default", "joint_smc": "joint-space SMC",
               "smpc3": "3rd-order op-space SMPC"}
NONE = "—"


@dataclass
class Row:
    """One line of the table; ``met`` None where there is no target or no peer."""

    figure: str
    measured: str
    reference: str
    ratio: str
    target: str
    met: bool | None

    def markdown(self) -> str:
        met = {True: "yes", False: "**no**", None: "n/a"}[self.met]
        return (f"| {self.figure} | {self.measured} | {self.reference} | {self.ratio} | "
                f"{self.target} | {met} |")


def us(x: float) -> str:
    return f"{x:.0f} us" if x >= 100 else f"{x:.1f} us"


def speed(x: float) -> str:
    return f"{x:.2f} sim s / wall s"


def control_rows(data: dict) -> list[Row]:
    rows = []
    for key, label in CONTROLLERS.items():
        c = data.get("control_step", {}).get(key)
        if c is None:
            continue
        name = f"control step, {label} (`{c['scenario']}`)"
        r = c["ratio_median_to_floor"]
        rows.append(Row(f"{name}, median", us(c["step_median_us"]),
                        f"floor {us(c['floor_median_us'])}: {c['floor']}", f"{r:.1f}x",
                        f"<= {STEP_TO_FLOOR_MAX:g}x floor", r <= STEP_TO_FLOOR_MAX))
        r = c["ratio_p99_to_median"]
        rows.append(Row(f"{name}, p99", us(c["step_p99_us"]),
                        f"its median {us(c['step_median_us'])}", f"{r:.2f}x",
                        f"<= {P99_TO_MEDIAN_MAX:g}x median", r <= P99_TO_MEDIAN_MAX))
    return rows


def plant_rows(data: dict) -> list[Row]:
    p = data.get("plant_step")
    if p is None:
        return []
    mj = p.get("mujoco")
    rows = []
    labels = (("own_default", "with friction", True), ("own_no_friction", "no friction", True),
              ("own_default_python", "with friction, its Python period (the reference)",
               False))
    for key, label, targeted in labels:
        own = p.get(key)
        if own is None:  # a JSON from before the compiled period
            continue
        name = (f"plant step, the default's own plant {label} (one {p['Ts_s'] * 1e3:g} ms "
                f"period, {p['substeps']} sub-steps)")
        target = f"<= {PLANT_TO_MUJOCO_MAX:g}x MuJoCo" if targeted else NONE
        if mj is None:
            rows.append(Row(name, us(own["median_us"]),
                            f"MuJoCo absent ({p.get('mujoco_absent', 'not installed')})",
                            NONE, target, None))
            continue
        r = own["ratio_median_to_mujoco"]
        rows.append(Row(name, us(own["median_us"]),
                        f"MuJoCo {mj['integrator']} at {mj['timestep_s']:g} s (equal "
                        f"accuracy): {us(mj['median_us'])}", f"{r:.1f}x", target,
                        r <= PLANT_TO_MUJOCO_MAX if targeted else None))
    return rows


def loop_rows(data: dict) -> list[Row]:
    rows = []
    for key, rate, least in (("default_1000hz", "1 kHz", LOOP_MIN_SIM_S_PER_WALL_S),
                             ("default_250hz", "250 Hz", None),
                             ("default_1000hz_python_loop", "1 kHz, per-period Python loop",
                              None),
                             ("default_1000hz_third_task", "1 kHz, a posture task added "
                              "(three tasks)", THIRD_TASK_MIN_SIM_S_PER_WALL_S)):
        lp = data.get("loop", {}).get(key)
        if lp is None:
            continue
        x = lp["sim_s_per_wall_s"]
        target = f">= {least:g} sim s / wall s" if least is not None else NONE
        share = lp.get("fused_share")
        floor = f"{share:.1%} of periods compiled" if share is not None else NONE
        rows.append(Row(f"whole loop, default (`{lp['scenario']}`) at {rate}", speed(x),
                        floor, NONE, target, x >= least if least is not None else None))
    return rows


def two_dof_rows(data: dict) -> list[Row]:
    d = data.get("two_dof")
    if d is None:
        return []
    peer = d.get("opensmc")
    rows = []
    for key, label, required in (("opspace", "", True),
                                 ("opspace_substeps_1", ", 1 sub-step", False)):
        ours = d[key]["sim_s_per_wall_s"]
        name = (f"2-DOF loop, joint SMC + STA on planar2{label} ({d['duration_s']:g} s at "
                f"{d['Ts_s'] * 1e3:g} ms)")
        target = f">= {TWO_DOF_TO_PEER_MIN:g}x OpenSMC" if required else NONE
        if peer is None:
            rows.append(Row(name, speed(ours), f"OpenSMC absent ({d.get('opensmc_absent')})",
                            NONE, target, None))
            continue
        r = d[key]["ratio_to_opensmc"]
        rows.append(Row(name, speed(ours), f"OpenSMC 2-link arm, SMC + STA: "
                        f"{speed(peer['sim_s_per_wall_s'])}", f"{r:.2f}x", target,
                        r >= TWO_DOF_TO_PEER_MIN if required else None))
    return rows


def rows(data: dict) -> list[Row]:
    return control_rows(data) + plant_rows(data) + loop_rows(data) + two_dof_rows(data)


def header(data: dict) -> str:
    v, m = data.get("versions", {}), data.get("machine", {})
    libs = ", ".join(f"{k} {v.get(k) or 'absent'}" for k in
                     ("python", "pinocchio", "mujoco", "opensmc"))
    load = ""
    if "load_average_1min_start" in m:
        load = (f"; 1-min load average {m['load_average_1min_start']:.2f} at the start, "
                f"{m.get('load_average_1min_end', float('nan')):.2f} at the end")
    quick = " (`--quick`: short runs, not the guide's figures)" if data.get("quick") else ""
    return (f"Measured in one run of `{data['command']}`{quick} on {data['date']} "
            f"({libs}; {m.get('cpus', '?')} cores{load}).")


def notes(data: dict) -> str:
    """How the plant and 2-DOF figures were taken (the JSON's own words)."""
    out = []
    p = data.get("plant_step")
    if p is not None:
        mj = p.get("mujoco")
        why = f"; MuJoCo's step: {mj['why']}" if mj else ""
        out.append(f"Plant steps: {p['motion']}{why}.")
    d = data.get("two_dof")
    if d is not None and d.get("opensmc") is not None:
        o = d["opensmc"]
        out.append(f"2-DOF: median of {d['repeats']} alternated runs each; OpenSMC: "
                   f"{o['plant']}, {o['controller']}, {o['integrator']}.")
    return " ".join(out)


def table(data: dict) -> str:
    lines = ["| figure | measured | floor / peer (same run) | ratio | target "
             "| met |", "|---|---|---|---|---|---|"]
    lines += [r.markdown() for r in rows(data)]
    text = header(data) + "\n\n" + "\n".join(lines)
    extra = notes(data)
    return text + ("\n\n" + extra if extra else "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=JSON, help="the benchmark's JSON")
    ap.add_argument("--doc", type=Path, default=DOC, help="the guide to write")
    ap.add_argument("--write-docs", action="store_true",
                    help="replace the table between the guide's perf-table markers")
    a = ap.parse_args(argv)
    try:
        data = json.loads(a.json.read_text())
    except (OSError, ValueError) as exc:
        print(f"perf_report: cannot read {a.json}: {exc}", file=sys.stderr)
        return 1
    block = table(data)
    print(block)
    if a.write_docs:
        try:
            a.doc.write_text(replace_between(a.doc.read_text(), BEGIN, END, block))
        except (OSError, ValueError) as exc:
            print(f"perf_report: {a.doc}: {exc}", file=sys.stderr)
            return 1
        print(f"wrote the performance table into {a.doc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
