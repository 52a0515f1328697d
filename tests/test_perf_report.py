"""The performance table generator (tools/perf_report.py) on a small synthetic JSON, and,
with OPSPACE_BENCH=1, one quick run of benchmarks/bench_speed.py (its JSON's keys only).

    .venv/bin/python -m pytest tests/test_perf_report.py
    OPSPACE_BENCH=1 .venv/bin/python -m pytest tests/test_perf_report.py  # + the benchmark

No speed is asserted anywhere: only that targets are evaluated right on given numbers.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("perf_report", ROOT / "tools" / "perf_report.py")
perf_report = importlib.util.module_from_spec(_spec)
sys.modules["perf_report"] = perf_report  # its dataclass looks itself up
_spec.loader.exec_module(perf_report)


def _step(scenario, median, p99, floor):
    return {"scenario": scenario, "floor": "one RNEA", "step_median_us": median,
            "step_p99_us": p99, "floor_median_us": floor, "floor_p99_us": 2 * floor,
            "ratio_median_to_floor": median / floor, "ratio_p99_to_median": p99 / median}


def _speed(x):
    return {"sim_s_per_wall_s": x}


#: the default meets both step targets, the joint SMC misses both, smpc3 meets only p99;
#: the plant with friction misses, without meets; the 1 kHz loop meets; 2-DOF misses
DATA = {
    "command": ".venv/bin/python benchmarks/bench_speed.py --json x.json",
    "date": "2026-12-17T00:00:00+00:00", "quick": False,
    "versions": {"python": "3.11.7", "pinocchio": "4.1.0", "mujoco": "3.3.0",
                 "opensmc": "2.0.0"},
    "machine": {"cpus": 2, "load_average_1min_start": 1.0, "load_average_1min_end": 1.5},
    "control_step": {"default": _step("yumi_f2_smpc_fl", 150.0, 299.0, 50.0),
                     "joint_smc": _step("fig2_9_smc_sta", 400.0, 900.0, 10.0),
                     "smpc3": _step("fig5_13_smpc3", 400.0, 700.0, 100.0)},
    "plant_step": {"Ts_s": 0.001, "substeps": 2, "motion": "free fall",
                   "mujoco": {"integrator": "RK4", "timestep_s": 5e-4, "median_us": 20.0,
                              "why": "equal accuracy"},
                   "own_default": {"median_us": 80.0, "ratio_median_to_mujoco": 4.0},
                   "own_no_friction": {"median_us": 50.0, "ratio_median_to_mujoco": 2.5},
                   "own_default_python": {"median_us": 900.0,
                                          "ratio_median_to_mujoco": 45.0}},
    "loop": {"default_1000hz": {"scenario": "yumi_f2_smpc_fl", **_speed(6.0)},
             "default_250hz": {"scenario": "yumi_f2_smpc_fl", **_speed(20.0)},
             "default_1000hz_third_task": {"scenario": "yumi_f2_smpc_fl", **_speed(8.0)}},
    "two_dof": {"duration_s": 3.0, "Ts_s": 0.001, "repeats": 3,
                "opspace": {**_speed(8.0), "ratio_to_opensmc": 0.5},
                "opspace_substeps_1": {**_speed(12.0), "ratio_to_opensmc": 0.75},
                "opensmc": {**_speed(16.0), "plant": "TwoLinkArm", "controller": "SMC",
                            "integrator": "RK4"}},
}


def _met(data) -> dict[str, bool | None]:
    return {r.figure: r.met for r in perf_report.rows(data)}


def _find(met: dict, *words) -> bool | None:
    (key,) = [k for k in met if all(w in k for w in words)]
    return met[key]


def test_targets_are_evaluated_on_the_json_numbers():
    met = _met(DATA)
    assert _find(met, "default", "median") is True      # 3.0x floor: at the bound
    assert _find(met, "default", "p99") is True         # 1.99x median
    assert _find(met, "joint-space", "median") is False  # 40x
    assert _find(met, "joint-space", "p99") is False     # 2.25x
    assert _find(met, "3rd-order", "median") is False    # 4x
    assert _find(met, "3rd-order", "p99") is True        # 1.75x
    assert _find(met, "plant", "with friction (") is False  # 4x MuJoCo
    assert _find(met, "plant", "Python period") is None     # the reference: no target
    assert _find(met, "plant", "no friction") is True     # 2.5x
    assert [v for k, v in met.items() if k.endswith("at 1 kHz")] == [True]  # 6 >= 5
    assert _find(met, "posture task") is False            # 8 < 9
    assert _find(met, "250 Hz") is None                   # no target
    assert _find(met, "2-DOF", "planar2 (") is False      # 0.5x OpenSMC
    assert _find(met, "2-DOF", "1 sub-step") is None      # for information


def test_table_numbers_come_from_the_json():
    text = perf_report.table(DATA)
    assert DATA["command"] in text
    for s in ("150 us", "50.0 us", "3.0x", "1.99x", "6.00 sim s / wall s", "0.50x",
              "16.00 sim s / wall s", "RK4 at 0.0005 s"):
        assert s in text, s
    lines = [ln for ln in text.splitlines() if ln.startswith("| ")]
    assert len(lines) == 1 + len(perf_report.rows(DATA))
    assert all(ln.count("|") == 7 for ln in lines)
    data = copy.deepcopy(DATA)
    data["control_step"]["default"]["step_median_us"] = 123456.0
    assert "123456 us" in perf_report.table(data)


def test_a_missing_peer_is_shown_as_absent():
    data = copy.deepcopy(DATA)
    data["two_dof"].update(opensmc=None, opensmc_absent="opensmc is not installed",
                           ratio_opspace_to_opensmc=None)
    data["plant_step"].update(mujoco=None, mujoco_absent="mujoco is not installed")
    data["versions"]["opensmc"] = None
    rows = {r.figure: r for r in perf_report.rows(data)}
    peer = [r for f, r in rows.items() if f.startswith("2-DOF")]
    plant = [r for f, r in rows.items() if f.startswith("plant step")]
    for r in peer + plant:
        assert "absent" in r.reference and r.met is None and r.ratio == perf_report.NONE
    text = perf_report.table(data)
    assert "opensmc absent" in text and "n/a" in text


def _write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "speed.json"
    path.write_text(json.dumps(data))
    return path


def test_the_table_lives_in_the_performance_guide():
    assert perf_report.DOC == ROOT / "docs" / "performance.md"
    text = perf_report.DOC.read_text()
    assert text.index(perf_report.BEGIN) < text.index(perf_report.END)


def test_write_docs_replaces_between_the_markers(tmp_path, capsys):
    text = perf_report.DOC.read_text()
    before = text[:text.index(perf_report.BEGIN)]
    after = text[text.index(perf_report.END) + len(perf_report.END):]
    doc = tmp_path / "performance.md"
    doc.write_text(f"{before}{perf_report.BEGIN}\nold table\n{perf_report.END}{after}")
    rc = perf_report.main(["--json", str(_write(tmp_path, DATA)), "--doc", str(doc),
                           "--write-docs"])
    assert rc == 0
    new = doc.read_text()
    assert "old table" not in new
    inside = new.split(perf_report.BEGIN, 1)[1].split(perf_report.END, 1)[0]
    assert inside.strip() == perf_report.table(DATA)
    assert new.startswith(before + perf_report.BEGIN) and new.endswith(perf_report.END + after)
    # idempotent
    perf_report.main(["--json", str(_write(tmp_path, DATA)), "--doc", str(doc), "--write-docs"])
    assert doc.read_text() == new
    assert perf_report.table(DATA) in capsys.readouterr().out


def test_write_docs_without_markers_fails_with_one_line(tmp_path, capsys):
    doc = tmp_path / "performance.md"
    doc.write_text("# Performance\n\nno markers here\n")
    rc = perf_report.main(["--json", str(_write(tmp_path, DATA)), "--doc", str(doc),
                           "--write-docs"])
    assert rc == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "markers" in err
    assert doc.read_text() == "# Performance\n\nno markers here\n"


@pytest.mark.skipif(os.environ.get("OPSPACE_BENCH") != "1",
                    reason="runs benchmarks/bench_speed.py --quick (~30 s): set OPSPACE_BENCH=1")
def test_bench_speed_quick_writes_every_figure(tmp_path):
    out = tmp_path / "speed.json"
    proc = subprocess.run([sys.executable, "benchmarks/bench_speed.py", "--quick", "--json",
                           str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "bench_speed:" in proc.stderr  # progress on stderr
    data = json.loads(out.read_text())
    assert data["quick"] is True and "--quick" in data["command"]
    assert {"python", "pinocchio", "mujoco", "opensmc"} <= set(data["versions"])
    for c in ("default", "joint_smc", "smpc3"):
        assert {"step_median_us", "step_p99_us", "floor_median_us", "ratio_median_to_floor",
                "ratio_p99_to_median"} <= set(data["control_step"][c])
    p = data["plant_step"]
    assert {"median_us", "ratio_median_to_mujoco"} <= set(p["own_default"])
    assert {"median_us", "ratio_median_to_mujoco"} <= set(p["own_no_friction"])
    assert {"median_us", "ratio_median_to_mujoco"} <= set(p["own_default_python"])
    assert {"timestep_s", "median_us", "why"} <= set(p["mujoco"])
    assert set(data["loop"]) == {"default_1000hz", "default_250hz", "default_1000hz_python_loop",
                                 "default_1000hz_third_task"}
    assert data["loop"]["default_1000hz"]["fused_share"] > 0.5  # the compiled periods ran
    assert all("sim_s_per_wall_s" in v for v in data["loop"].values())
    d = data["two_dof"]
    assert "sim_s_per_wall_s" in d["opspace"] and "ratio_opspace_to_opensmc" in d
    if data["versions"]["opensmc"] is None:
        assert d["opensmc"] is None and d["ratio_opspace_to_opensmc"] is None
    else:
        assert "sim_s_per_wall_s" in d["opensmc"]
    assert perf_report.rows(data)  # the report reads it
