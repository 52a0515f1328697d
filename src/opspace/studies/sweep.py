"""Monte-Carlo robustness studies: ``opspace sweep SCENARIO --draws N``.

Each draw is the scenario run with ``--set`` overrides drawn from :data:`DISTRIBUTIONS` by
``numpy.random.default_rng(seed + i)`` (draw ``i``), so a study is exactly reproducible and
any draw can be re-run alone with ``opspace run SCENARIO --set ...`` (the overrides of the
worst draw are printed as that command line). The controller keeps its belief; what is drawn
is the *truth* it is wrong about: the model error of the belief relative to the plant
(``model.n_scale``, ``model.mass_scale``, ``model.friction_scale``), the plant's torque delay
(``d`` or ``d + 1`` while the controller keeps assuming ``d``) and the sensor noise (seeded
per draw).

The draws run on Dask ``distributed``: a :class:`~distributed.LocalCluster` on this machine
(worker processes, one thread each, bound to 127.0.0.1, no dashboard) or an existing cluster
(``--scheduler ADDRESS``; its workers need opspace installed). Only when Dask is not
importable, a local :class:`concurrent.futures.ProcessPoolExecutor` runs them instead.

Every finished draw is stored at once as ``OUT/draws/draw_NNNNNN.json``; running the same
command again (or with more draws) into the same folder loads the stored draws and runs only
the missing ones, so an interrupted study resumes. The study writes ``OUT/sweep.json`` (the
percentiles of every scalar metric, the verdict counts, the worst draw; engine and timing
fields apart, under ``engine`` and ``timing``), ``OUT/draws.csv`` (one row per draw) and one
PNG per metric under ``OUT/plots/`` (histogram and box plot).
"""

from __future__ import annotations

import copy
import csv
import json
import math
import os
import shlex
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..control.config import uses_delay_estimate
from ..core.errors import ScenarioError, UsageError
from ..core.progress import Progress
from ..core.schema import MAX_DELAY_STEPS
from ..sim.metrics import compute_metrics
from ..sim.scenario import Scenario, apply_override, load_raw, load_scenario
from ..sim.simulate import simulate
from ..sim.verdict import VERDICTS

MAX_DRAWS = 100_000
MAX_WORKERS = 1024
#: the largest study seed: seed + draws stays a valid ``plant.measurement.seed``
MAX_STUDY_SEED = 2**63 - 1 - MAX_DRAWS
PERCENTILES = (5, 50, 95)
STUDY_VERSION = 1


@dataclass(frozen=True)
class Distribution:
    """One drawn scenario field: ``key`` (a ``--set`` path) from ``kind`` over ``args``."""

    name: str
    key: str
    kind: str  # "uniform" (low, high) | "delay" (offsets added to the scenario's delay)
    args: tuple
    when: str  # when it is drawn (else the scenario's value is kept)
    meaning: str


#: what a draw changes; every value is drawn in this order from ``default_rng(seed + i)``
#: (also the ones not applied, so a pinned or inapplicable field never shifts the others)
DISTRIBUTIONS: tuple[Distribution, ...] = (
    Distribution("n_scale", "model.n_scale", "uniform", (0.85, 0.95), "always",
                 "belief N_hat / true N (the thesis's 0.9 +- 0.05)"),
    Distribution("mass_scale", "model.mass_scale", "uniform", (0.9, 1.1), "always",
                 "belief link masses and inertias / true ones"),
    Distribution("friction_scale", "model.friction_scale", "uniform", (0.9, 1.1),
                 "plant.friction and model.friction = scaled",
                 "belief friction / true friction"),
    Distribution("delay", "plant.delay", "delay", (0, 1), "always",
                 "true torque delay d or d+1 [steps], equally likely (d: the scenario's; "
                 "a controller assuming the plant's delay keeps assuming d)"),
    Distribution("noise_q", "plant.measurement.noise_q", "uniform", (0.0, 1e-4), "always",
                 "joint-position sensor noise std [rad] (seeded: seed + i)"),
    Distribution("noise_qd", "plant.measurement.noise_qd", "uniform", (0.0, 1e-3), "always",
                 "joint-velocity sensor noise std [rad/s] (seeded: seed + i)"),
)

#: the scalar metrics of a draw: (name, what it is)
SCALARS: tuple[tuple[str, str], ...] = (
    ("tracking_max_abs", "max over axes of the max |impedance tracking error| [m|rad]"),
    ("tracking_rms", "max over axes of the rms impedance tracking error [m|rad]"),
    ("tracking_final_abs", "max over axes of the final |tracking error| [m|rad]"),
    ("torque_tv_per_s", "max over joints of the torque total variation [N m/s]"),
    ("hf_share_max", "max over joints of the torque power share above 10 Hz"),
    ("orientation_max_dev", "max over held Euler angles of |Theta - Theta_0| [rad]"),
    ("locked_max_dev", "max over locked joints of |q - q_0| [rad]"),
    ("limit_violations", "samples beyond a joint position limit"),
    ("sigma_tail_p2p", "max over joints of the sliding variable's peak-to-peak, last 20%"),
)


def distributions_help() -> str:
    """The table of :data:`DISTRIBUTIONS`, for ``--help`` and docs/monte-carlo-and-tuning.md."""
    lines = ["drawn per draw i from numpy default_rng(SEED + i) (the truth; the controller "
             "keeps its belief):"]
    for d in DISTRIBUTIONS:
        dist = (f"uniform {d.args[0]:g}..{d.args[1]:g}" if d.kind == "uniform"
                else "d or d+1 (1/2 each)")
        when = "" if d.when == "always" else f" [when {d.when}]"
        lines.append(f"  {d.key:28s} {dist:22s} {d.meaning}{when}")
    lines.append("  plant.measurement.seed       SEED + i")
    lines.append(f"  controller.x_d               with --target-box B (0 < B <= "
                 f"{MAX_TARGET_BOX:g} m): the target's x, y, z each moved uniform -B..B [m]")
    lines.append("a --set of a drawn key pins it (it is not drawn)")
    return "\n".join(lines)


# -- the draws -----------------------------------------------------------------------------
def override_key(assignment: str) -> str:
    """The dotted key of a ``KEY=VALUE`` override."""
    return assignment.split("=", 1)[0].strip()


#: the largest ``--target-box`` half-width [m]: beyond it a target leaves the arm's reach
MAX_TARGET_BOX = 0.2
#: the task coordinates a drawn target moves (the held angles keep their value)
TARGET_AXES = ("x", "y", "z")


def target_rows(data: dict) -> list[int]:
    """The rows of ``controller.x_d`` that are positions (x, y, z) in the validated scenario
    ``data`` (empty: nothing a target box could move)."""
    x_d = data["controller"].get("x_d")
    task = data["robot"].get("task") or []
    if not isinstance(x_d, list) or len(x_d) != len(task):
        return []
    return [i for i, name in enumerate(task) if name in TARGET_AXES]


def draw_overrides(data: dict, seed: int, pinned: set[str], target_box: float = 0.0
                   ) -> list[str]:
    """The ``--set`` overrides of the draw with ``seed`` for the validated scenario ``data``
    (the base, with the user's overrides); ``pinned``: keys the user set (not drawn);
    ``target_box`` [m]: with > 0, the target ``controller.x_d`` moves by an offset uniform in
    ``[-target_box, target_box]`` on each of its x, y, z rows (drawn after every other value,
    so a study without it draws the same plants)."""
    rng = np.random.default_rng(seed)
    p, b, c = data["plant"], data["model"], data["controller"]
    out: list[str] = []
    for d in DISTRIBUTIONS:
        if d.kind == "uniform":
            value = float(f"{float(rng.uniform(*d.args)):.6g}")
        else:
            value = int(p["delay"]) + int(d.args[int(rng.integers(0, len(d.args)))])
        if d.key in pinned:
            continue
        if d.key == "model.friction_scale" and not (p["friction"]
                                                    and b["friction"] == "scaled"):
            continue
        if d.kind == "delay":
            value = min(value, MAX_DELAY_STEPS)
            if c.get("delay_estimate") == -1 and "controller.delay_estimate" not in pinned \
                    and uses_delay_estimate(c, p["measurement"]["wrench"] == "observer"):
                # (a controller that does not use its estimate ignores any delay)
                out.append(f"controller.delay_estimate={int(p['delay'])}")
        out.append(f"{d.key}={value!r}")
    if "plant.measurement.seed" not in pinned:
        out.append(f"plant.measurement.seed={seed}")
    offset = rng.uniform(-1.0, 1.0, len(TARGET_AXES))
    if target_box > 0 and "controller.x_d" not in pinned:
        x_d = [float(v) for v in data["controller"]["x_d"]]
        for k, i in enumerate(target_rows(data)):
            x_d[i] = float(f"{x_d[i] + target_box * float(offset[k]):.6g}")
        out.append(f"controller.x_d={x_d!r}")
    return out


def run_draw(raw: dict, source: str, overrides: list[str]) -> dict:
    """Run one draw (in a worker): the scenario table ``raw`` with ``overrides``; returns
    its metrics, verdict and wall time. Never raises: a failure is an ``error`` draw."""
    t0 = time.perf_counter()
    try:
        r = copy.deepcopy(raw)
        for a in overrides:
            apply_override(r, a)
        sc = Scenario(r, source=source)
        built = sc.build()
        res = simulate(built.plant, built.controller, sc.data["duration"],
                       impedance=built.impedance, meta={"name": sc.name, "scenario": sc.data})
        metrics = compute_metrics(res)
        out = {"metrics": metrics, "verdict": metrics["verdict"]["verdict"],
               "reasons": [str(x) for x in metrics["verdict"].get("reasons", [])],
               "message": res.meta.get("message")}
    except Exception as exc:  # noqa: BLE001 - a draw that fails is an error draw
        out = {"metrics": None, "verdict": "error", "reasons": [f"{type(exc).__name__}: "
                                                                f"{' '.join(str(exc).split())}"],
               "message": "the draw raised"}
    out["wall_s"] = time.perf_counter() - t0
    out["pid"] = os.getpid()
    return out


def scalars(metrics: dict | None) -> dict[str, float | None]:
    """The scalar metrics of a draw (None where the run has no such metric)."""
    out: dict[str, float | None] = {name: None for name, _ in SCALARS}
    if not metrics:
        return out

    def mx(v):
        v = [float(x) for x in (v or []) if x is not None]
        return max(v) if v else None

    tr = metrics.get("tracking") or {}
    out["tracking_max_abs"] = mx(tr.get("max_abs"))
    out["tracking_rms"] = mx(tr.get("rms"))
    out["tracking_final_abs"] = mx(tr.get("final_abs"))
    ch = metrics.get("chattering") or {}
    out["torque_tv_per_s"] = mx(ch.get("tv_per_s"))
    out["hf_share_max"] = mx(ch.get("hf_share"))
    cons = metrics.get("constraints") or {}
    out["orientation_max_dev"] = mx(cons.get("orientation_max_dev"))
    out["locked_max_dev"] = mx(cons.get("locked_max_dev"))
    if "limit_violations" in cons:
        out["limit_violations"] = float(cons["limit_violations"])
    out["sigma_tail_p2p"] = mx((metrics.get("limit_cycle") or {}).get(
        "sigma_tail_peak_to_peak"))
    return out


# -- the study -----------------------------------------------------------------------------
@dataclass
class Study:
    """What a study runs; ``params`` identify it (a stored study must match to resume)."""

    scenario: str            # as given (a name or a path)
    raw: dict                # the scenario's raw table
    source: str
    base_overrides: list[str]  # --duration and the user's --set, in order
    data: dict               # the validated base scenario
    seed: int
    draws: int
    target_box: float = 0.0  # [m] half-width of the drawn target's box (0: the target kept)

    def draw(self, i: int) -> dict:
        seed = self.seed + i
        pinned = {override_key(a) for a in self.base_overrides}
        return {"index": i, "seed": seed,
                "drawn": draw_overrides(self.data, seed, pinned, self.target_box)}

    def params(self) -> dict:
        return {"version": STUDY_VERSION, "scenario": self.scenario,
                "scenario_name": self.data["name"], "seed": self.seed,
                "base_overrides": self.base_overrides,
                "distributions": [asdict(d) | {"args": list(d.args)} for d in DISTRIBUTIONS],
                **({"target_box": self.target_box} if self.target_box else {})}

    def command(self, drawn: list[str]) -> str:
        """The ``opspace run`` command line of one draw."""
        parts = ["opspace", "run", self.scenario]
        for a in self.base_overrides + drawn:
            parts += ["--set", a]
        return shlex.join(parts)


def make_study(scenario: str, seed: int, draws: int, overrides: list[str],
               target_box: float = 0.0) -> Study:
    """Validate everything a study needs (bad input: a one-line error, before any run)."""
    if not 1 <= draws <= MAX_DRAWS:
        raise UsageError(f"--draws {draws}: must be an integer in [1, {MAX_DRAWS}]")
    if not 0 <= seed <= MAX_STUDY_SEED:
        raise UsageError(f"--seed {seed}: must be an integer in [0, {MAX_STUDY_SEED}]")
    if not (isinstance(target_box, int | float) and 0 <= target_box <= MAX_TARGET_BOX):
        raise UsageError(f"--target-box {target_box}: must be a number of metres in "
                         f"[0, {MAX_TARGET_BOX}]")
    raw, source = load_raw(scenario)
    sc = load_scenario(scenario, overrides)
    sc.build()  # validates exactly like `run`
    if target_box and not target_rows(sc.data):
        raise UsageError(f"--target-box {target_box}: scenario {sc.data['name']!r} has no "
                         "task-space target with x, y, z rows (controller.x_d and robot.task)")
    if target_box and "controller.x_d" in {override_key(a) for a in overrides}:
        raise UsageError(f"--target-box {target_box}: the target is pinned by --set "
                         "controller.x_d; drop one of the two")
    st = Study(scenario=scenario, raw=raw, source=source, base_overrides=list(overrides),
               data=sc.data, seed=seed, draws=draws, target_box=float(target_box))
    load_scenario(scenario, overrides + st.draw(0)["drawn"])  # a draw validates too
    return st


def draw_path(out: Path, i: int) -> Path:
    return out / "draws" / f"draw_{i:06d}.json"


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1) + "\n")
    os.replace(tmp, path)  # atomic: a crash never leaves half a draw


def _prepare_out(out: Path, st: Study) -> None:
    try:
        (out / "draws").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError("--out", str(out), f"cannot be used as the output folder "
                            f"({exc.strerror or exc})") from None
    f = out / "study.json"
    params = st.params()
    if f.is_file():
        try:
            old = json.loads(f.read_text())
        except (OSError, ValueError):
            old = None
        if old != json.loads(json.dumps(params)):
            raise UsageError(f"--out {out}: holds a study with other settings (scenario, "
                             "seed, --set/--duration or distributions; see its study.json); "
                             "use another folder")
    else:
        _write_json(f, params)


def _load_draw(out: Path, spec: dict) -> dict | None:
    """A stored draw if it is this draw (same seed and overrides), else None."""
    p = draw_path(out, spec["index"])
    try:
        d = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if d.get("seed") != spec["seed"] or d.get("drawn") != spec["drawn"] or "verdict" not in d:
        return None
    return d


class EngineError(RuntimeError):
    """The engine (cluster, scheduler, worker processes) failed."""


class DrawEngine:
    """Submit draws, iterate over (spec, result) as they finish; a context manager."""

    def __init__(self, workers: int | None, scheduler: str | None, log=print):
        self.workers, self.scheduler, self.log = workers, scheduler, log
        self.kind, self.start_s = None, 0.0
        self._client = self._cluster = self._pool = None

    def __enter__(self):
        t0 = time.perf_counter()
        try:
            import distributed  # noqa: F401
        except ImportError:
            if self.scheduler:
                raise UsageError("--scheduler needs Dask: pip install 'opspace[sweep]'") \
                    from None
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self.kind = "process-pool"
            self.workers = self.workers or os.cpu_count() or 1
            self.log(f"engine: Dask is not installed (pip install 'opspace[sweep]'); falling "
                     f"back to a local process pool of {self.workers} processes")
            self._pool = ProcessPoolExecutor(max_workers=self.workers,
                                             mp_context=multiprocessing.get_context("spawn"))
            self.start_s = time.perf_counter() - t0
            return self
        import logging

        from distributed import Client, LocalCluster

        try:
            if self.scheduler:
                self.kind = "dask-scheduler"
                self._client = Client(self.scheduler, timeout=10)
                self.workers = len(self._client.scheduler_info().get("workers", {}))
                self.log(f"engine: Dask cluster at {self.scheduler} ({self.workers} workers)")
            else:
                self.kind = "dask-local"
                self.workers = self.workers or os.cpu_count() or 1
                self._cluster = LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True,
                    host="127.0.0.1", dashboard_address=None, worker_dashboard_address=None,
                    silence_logs=logging.ERROR)
                self._client = Client(self._cluster)
                self.log(f"engine: Dask LocalCluster, {self.workers} worker processes x 1 "
                         "thread (127.0.0.1, no dashboard)")
        except (OSError, TimeoutError, ValueError) as exc:
            self.__exit__(None, None, None)
            where = self.scheduler or "a local cluster"
            raise EngineError(f"cannot start the Dask engine ({where}): "
                              f"{type(exc).__name__}: {exc}") from None
        self.start_s = time.perf_counter() - t0
        return self

    def run(self, st: Study, specs: list[dict]):
        if self._pool is not None:
            from concurrent.futures import as_completed

            futs = {self._pool.submit(run_draw, st.raw, st.source,
                                      st.base_overrides + s["drawn"]): s for s in specs}
            for f in as_completed(futs):
                yield futs[f], f.result()
            return
        from distributed import as_completed

        futs = {}
        for s in specs:
            f = self._client.submit(run_draw, st.raw, st.source,
                                    st.base_overrides + s["drawn"], pure=False)
            futs[f.key] = (f, s)
        for f in as_completed([f for f, _ in futs.values()]):
            yield futs[f.key][1], f.result()
            del futs[f.key]

    def __exit__(self, *exc):
        for thing in (self._client, self._cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # noqa: BLE001 - closing must not hide the real error
                    pass
        if self._pool is not None:
            self._pool.shutdown(wait=exc[0] is None, cancel_futures=True)
        return False


def run_study(st: Study, out: Path, workers: int | None = None, scheduler: str | None = None,
              plots: bool = True, progress: bool = True, log=print) -> dict:
    """Run (or resume) a study into ``out``; return the summary written as sweep.json."""
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise UsageError(f"--workers {workers}: must be an integer in [1, {MAX_WORKERS}]")
    _prepare_out(out, st)
    t_start = time.perf_counter()
    specs = [st.draw(i) for i in range(st.draws)]
    results: dict[int, dict] = {}
    for s in specs:
        d = _load_draw(out, s)
        if d is not None:
            results[s["index"]] = d
    todo = [s for s in specs if s["index"] not in results]
    resumed = len(results)
    if resumed:
        log(f"resuming: {resumed} of {st.draws} draws already stored in {out / 'draws'}")
    engine_info: dict = {"kind": None, "workers": workers, "start_s": 0.0}
    run_s = 0.0
    if todo:
        bar = Progress(st.draws, label="draws", after=0.5) if progress else None
        with DrawEngine(workers, scheduler, log=log) as eng:
            engine_info = {"kind": eng.kind, "workers": eng.workers, "start_s": eng.start_s}
            if scheduler:
                engine_info["scheduler"] = scheduler
            t0 = time.perf_counter()
            try:
                for s, r in eng.run(st, todo):
                    d = {**s, **r, "scalars": scalars(r.get("metrics"))}
                    _write_json(draw_path(out, s["index"]), d)
                    results[s["index"]] = d
                    if bar is not None:
                        bar.show(len(results), f"{len(results)}/{st.draws} draws")
            except KeyboardInterrupt:
                raise
            except (UsageError, ScenarioError):
                raise
            except Exception as exc:  # noqa: BLE001 - a worker or scheduler failure
                raise EngineError(f"the engine failed after {len(results)} of {st.draws} "
                                  f"draws (stored in {out / 'draws'}; run again to resume): "
                                  f"{type(exc).__name__}: {exc}") from None
            finally:
                if bar is not None:
                    bar.close()
            run_s = time.perf_counter() - t0
    draws = [results[i] for i in range(st.draws)]
    summary = summarize(st, draws)
    ran = [d for d in draws[:] if d["index"] in {s["index"] for s in todo}]
    walls = [float(d.get("wall_s", 0.0)) for d in ran]
    w = engine_info.get("workers") or 1
    summary["engine"] = engine_info
    summary["timing"] = {
        "wall_s": time.perf_counter() - t_start, "engine_start_s": engine_info["start_s"],
        "run_s": run_s, "ran": len(ran), "resumed": resumed,
        "draw_wall_mean_s": float(np.mean(walls)) if walls else None,
        "draw_wall_sum_s": float(np.sum(walls)) if walls else None,
        # worker time per draw not spent inside a draw (submit, transfer, scheduling, idle)
        "overhead_per_draw_s": (w * run_s - float(np.sum(walls))) / len(ran) if ran else None,
    }
    _write_json(out / "sweep.json", summary)
    write_csv(out / "draws.csv", draws)
    summary_plots = plot_study(draws, out / "plots") if plots else []
    summary["plots"] = [str(p) for p in summary_plots]
    return summary


def _finite(v) -> bool:
    return v is not None and math.isfinite(v)


def metric_row(meaning: str, vals: list) -> dict:
    """A metric's row of a study's summary: percentiles and max over the draws' finite
    values (``None``: a draw without it; non-finite ones counted apart)."""
    have = np.array([v for v in vals if _finite(v)], dtype=float)
    row = {"meaning": meaning, "n": int(have.size),
           "non_finite": sum(1 for v in vals if v is not None and not _finite(v))}
    for p in PERCENTILES:
        row[f"p{p}"] = float(np.percentile(have, p)) if have.size else None
    row["max"] = float(have.max()) if have.size else None
    return row


def summarize(st: Study, draws: list[dict]) -> dict:
    """Percentiles of every scalar metric, verdict counts, the worst draw."""
    metrics = {}
    for name, meaning in SCALARS:
        vals = [d["scalars"].get(name) for d in draws]
        if any(v is not None for v in vals):
            metrics[name] = metric_row(meaning, vals)
    counts = {v: 0 for v in VERDICTS}
    for d in draws:
        counts[d["verdict"]] = counts.get(d["verdict"], 0) + 1
    counts = {k: v for k, v in counts.items() if v}

    def badness(d):
        sev = len(VERDICTS) - VERDICTS.index(d["verdict"]) if d["verdict"] in VERDICTS else 99
        e = d["scalars"].get("tracking_max_abs")
        e = math.inf if (e is not None and not _finite(e)) else (e or 0.0)
        return (sev if d["verdict"] != "ok" else 0, e, -d["index"])

    worst = max(draws, key=badness)
    return {
        "scenario": st.scenario, "scenario_name": st.data["name"], "seed": st.seed,
        "draws": st.draws, "base_overrides": st.base_overrides,
        **({"target_box": st.target_box} if st.target_box else {}),
        "distributions": [asdict(d) | {"args": list(d.args)} for d in DISTRIBUTIONS],
        "metrics": metrics, "verdicts": counts,
        "ok_share": counts.get("ok", 0) / len(draws),
        "worst": {"index": worst["index"], "seed": worst["seed"], "verdict": worst["verdict"],
                  "reasons": worst.get("reasons", []),
                  "tracking_max_abs": worst["scalars"].get("tracking_max_abs"),
                  "overrides": st.base_overrides + worst["drawn"],
                  "command": st.command(worst["drawn"])},
    }


def write_csv(path: Path, draws: list[dict]) -> None:
    keys = [d.key for d in DISTRIBUTIONS] + ["controller.delay_estimate"]
    if any(a.startswith("controller.x_d=") for d in draws for a in d["drawn"]):
        keys.append("controller.x_d")  # a drawn target (--target-box)
    names = [n for n, _ in SCALARS]
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["index", "seed", *keys, "verdict", *names, "wall_s"])
        for d in draws:
            drawn = dict(a.split("=", 1) for a in d["drawn"])
            w.writerow([d["index"], d["seed"], *(drawn.get(k, "") for k in keys), d["verdict"],
                        *("" if d["scalars"].get(n) is None else repr(d["scalars"][n])
                          for n in names), f"{d.get('wall_s', 0.0):.4f}"])
    os.replace(tmp, path)


def plot_study(draws: list[dict], folder: Path) -> list[Path]:
    """One PNG per scalar metric: histogram and box plot over the draws."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, meaning in SCALARS:
        v = np.array([d["scalars"][name] for d in draws if _finite(d["scalars"].get(name))])
        if v.size == 0:
            continue
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.2),
                                     gridspec_kw={"width_ratios": [3, 1]})
        a1.hist(v, bins=min(30, max(5, v.size // 3)), color="tab:blue", alpha=0.8)
        for p, ls in zip(PERCENTILES, (":", "--", ":"), strict=True):
            a1.axvline(np.percentile(v, p), color="k", ls=ls, lw=1, label=f"p{p}")
        a1.set_xlabel(meaning, fontsize=8)
        a1.set_ylabel("draws")
        a1.legend(fontsize=7)
        a2.boxplot(v, whis=(5, 95))
        a2.set_xticks([])
        fig.suptitle(f"{name} over {len(draws)} draws", fontsize=10)
        fig.tight_layout()
        p = folder / f"{name}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def format_table(summary: dict) -> str:
    lines = [f"{'metric':22s} " + " ".join(f"{h:>10}" for h in ("p5", "p50", "p95", "max"))
             + "   n"]
    for name, row in summary["metrics"].items():
        cells = ["-" if row[k] is None else f"{row[k]:.3g}" for k in ("p5", "p50", "p95", "max")]
        extra = f" ({row['non_finite']} non-finite)" if row["non_finite"] else ""
        lines.append(f"{name:22s} " + " ".join(f"{c:>10}" for c in cells)
                     + f" {row['n']:3d}{extra}")
    n = summary["draws"]
    lines.append("verdicts: " + ", ".join(f"{k} {v} ({100 * v / n:.0f}%)"
                                          for k, v in summary["verdicts"].items()))
    w = summary["worst"]
    e = w["tracking_max_abs"]
    lines.append(f"worst draw: #{w['index']} (seed {w['seed']}), verdict {w['verdict']}"
                 + (f", tracking_max_abs {e:.3g}" if e is not None else "")
                 + (f" ({'; '.join(w['reasons'][:2])})" if w["reasons"] else ""))
    lines.append(f"  re-run it alone: {w['command']}")
    return "\n".join(lines)


def markdown_table(summary: dict, names: tuple[str, ...] | None = None) -> str:
    """A study's percentiles as a markdown table (one row per metric of ``names``, default
    every one in the summary) and its verdict counts: what the guides show of a study."""
    rows = ["| metric | p5 | p50 | p95 | max | draws |", "|---|---|---|---|---|---|"]
    for name in names or tuple(summary["metrics"]):
        row = summary["metrics"][name]
        cells = ["-" if row[k] is None else f"{row[k]:.3g}" for k in ("p5", "p50", "p95", "max")]
        meaning = row["meaning"].replace("|", "\\|")  # a pipe inside a cell is escaped
        rows.append(f"| `{name}` ({meaning}) | " + " | ".join(cells) + f" | {row['n']} |")
    n = summary["draws"]
    verdicts = ", ".join(f"`{k}` {v} ({100 * v / n:.1f} %)" for k, v in summary["verdicts"].items())
    return "\n".join(rows) + f"\n\nverdicts of the {n} draws: {verdicts}"
