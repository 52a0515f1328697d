"""A scenario run over the UDP link: the robot server in its own process, the runtime in
this one (:func:`run_over_link`), and the files it leaves (:func:`save_run`).

The scenario is loaded twice, once per side: the server builds its plant (the truth, with
``plant.delay`` replaced by the robot's internal delay: the link brings one period more)
and the runtime builds the controller (on its belief model) with the delay it measured.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..control.config import uses_delay_estimate
from ..core.errors import ScenarioError
from ..sim.metrics import compute_metrics
from ..sim.plots import plot_result
from ..sim.result import Result
from ..sim.scenario import load_scenario
from ..sim.simulate import attach_reference, impedance_history, run_scenario
from .driver import UdpRobotDriver
from .franka_driver import (
    FRANKA_DEADLINE,
    FRANKA_ROBOTS,
    FRANKA_TS,
    FrankaDriver,
    FrankaOptions,
    FrankyBackend,
)
from .limits import RuntimeLimits
from .realtime import RealtimeRunner
from .robot_server import DEFAULT_HOST, LinkFaults, RobotServer

#: the rates the runtime is measured at [Hz]
RATES = (1000.0, 250.0)


#: the plants the robot server simulates (MuJoCo: with its contacts)
SERVER_ENGINES = ("own", "mujoco")


def load_for_link(scenario: str | None, overrides=(), rate: float | None = None,
                  robot: str = "server"):
    """The scenario with the runtime's changes: ``Ts = 1 / rate`` if ``rate`` is given; a
    scenario with the chapter-6 experiment is refused (the runtime is its own supervisor).
    ``robot``: "server" (opspace's robot server simulates the scenario's plant, own or
    MuJoCo: :data:`SERVER_ENGINES`) or
    "franka" (a Franka: 7 joints at its 1 kHz; the scenario's plant is not used)."""
    ov = list(overrides)
    if rate is not None:
        if not (np.isfinite(rate) and 1.0 <= rate <= 10000.0):
            raise ScenarioError("--rate", rate, "a rate in [1, 10000] Hz")
        ov.append(f"Ts={1.0 / rate!r}")
    sc = load_scenario(scenario, ov)
    if sc.data.get("experiment", {}).get("enabled"):
        raise ScenarioError("experiment.enabled", True, "the runtime runs the controller "
                            "itself (its own safe hold); set experiment.enabled=false")
    if robot == "franka":
        check_franka_scenario(sc)
    elif sc.data["plant"]["engine"] not in SERVER_ENGINES:
        raise ScenarioError("plant.engine", sc.data["plant"]["engine"],
                            f"the robot server simulates {' or '.join(SERVER_ENGINES)}")
    return sc, ov


def check_franka_scenario(sc) -> None:
    """Refuse, in one line, a scenario a Franka cannot run: its robot must be a Franka's
    model (its gravity is what the runtime subtracts, its limits what it keeps) and its
    period the robot's 1 ms."""
    r = sc.data["robot"]
    if r["urdf"] is not None or r["name"] not in FRANKA_ROBOTS:
        raise ScenarioError("robot.name", r["urdf"] or r["name"],
                            f"a Franka runs a Franka's model: {', '.join(FRANKA_ROBOTS)}")
    if abs(sc.data["Ts"] - FRANKA_TS) > 1e-12:
        raise ScenarioError("Ts", sc.data["Ts"], f"a Franka runs at its own {FRANKA_TS:g} s "
                            "period: Ts = 0.001 (no --rate)")


def robot_delay_for(sc) -> int:
    """The robot's internal delay: the scenario's plant delay less the link's period."""
    return max(int(sc.data["plant"]["delay"]) - 1, 0)


def make_server(scenario: str | None, overrides=(), rate: float | None = None,
                host: str = DEFAULT_HOST, port: int = 0, robot_delay: int | None = None,
                faults: LinkFaults | None = None, command_timeout: int | None = None
                ) -> RobotServer:
    """The :class:`RobotServer` of a scenario's plant (bound, not serving yet)."""
    sc, ov = load_for_link(scenario, overrides, rate)
    d = robot_delay_for(sc) if robot_delay is None else int(robot_delay)
    if sc.data["plant"]["delay"] != d:
        sc = load_scenario(scenario, [*ov, f"plant.delay={d}"])
    built = sc.build()
    Ts = sc.data["Ts"]
    ct = max(2, int(round(0.02 / Ts))) if command_timeout is None else int(command_timeout)
    return RobotServer(built.plant, host=host, port=port, command_timeout=ct, faults=faults)


class ServerProcess:
    """The robot server (``opspace serve``) in its own process and process group (a Ctrl-C
    in the terminal reaches the runtime only, which then holds the arm over the link):
    ``with ServerProcess(...) as sp:`` gives :attr:`address`; :meth:`report` waits for the
    server's report (its JSON file)."""

    def __init__(self, max_wall: float, scenario: str | None = None, overrides=(),
                 rate: float | None = None, robot_delay: int | None = None,
                 faults: LinkFaults | None = None):
        import tempfile

        self._dir = tempfile.TemporaryDirectory(prefix="opspace-server-")
        self.report_path = Path(self._dir.name) / "server.json"
        cmd = [sys.executable, "-m", "opspace", "serve"]
        if scenario is not None:
            cmd.append(str(scenario))
        for o in overrides:
            cmd += ["--set", o]
        if rate is not None:
            cmd += ["--rate", repr(float(rate))]
        if robot_delay is not None:
            cmd += ["--robot-delay", str(int(robot_delay))]
        if faults is not None:
            cmd += ["--faults", json.dumps(faults.as_dict())]
        cmd += ["--max-time", repr(float(max_wall)), "--report", str(self.report_path),
                "--quiet"]
        self.cmd = cmd

    def __enter__(self) -> ServerProcess:
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
        line = self.proc.stdout.readline()  # "listening on HOST:PORT ..." or nothing
        if not line.startswith("listening on "):
            self.proc.wait(10)
            err = self.proc.stderr.read().strip().splitlines()
            raise ScenarioError("robot server", (err[-1] if err else line.strip()),
                                "the server could not start")
        host, port = line.split()[2].rsplit(":", 1)
        self.address = (host, int(port))
        return self

    def report(self, timeout: float = 30.0) -> dict | None:
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None
        try:
            return json.loads(self.report_path.read_text())
        except (OSError, ValueError):
            return None

    def __exit__(self, *exc) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                self.proc.wait(5.0)
        for f in (self.proc.stdout, self.proc.stderr):
            f.close()
        self._dir.cleanup()


def compare_simulated(scenario: str | None, overrides, duration: float, engine: str,
                      robot_metrics: dict | None) -> dict:
    """The same scenario simulated for ``duration`` on ``engine`` ("own" or "mujoco"): its
    impedance tracking error beside the robot's (``robot_metrics``, from :func:`save_run`),
    and the ratio of their rms errors, each on its worst axis."""
    ov = [*overrides, f"duration={float(duration)!r}", f"plant.engine={engine!r}"]
    try:
        res, _ = run_scenario(scenario, ov)
    except Exception as exc:  # noqa: BLE001 - the comparison must not lose the robot's run
        return {"engine": engine, "error": f"{type(exc).__name__}: {exc}"}
    m = res.meta["metrics"]
    tr = m.get("tracking")
    out = {"engine": engine, "tracking": tr, "verdict": m.get("verdict"),
           "torque_steps": m.get("torque_steps")}
    rt = (robot_metrics or {}).get("tracking")
    if tr and rt:  # the worst axis of each run
        out["ratio_rms"] = float(np.max(rt["rms"]) / max(float(np.max(tr["rms"])), 1e-12))
    return out


def controller_factory(sc, overrides):
    """``delay -> Controller``: the scenario's controller built with ``delay_estimate =
    delay`` (None: the scenario's own) on its belief model. Only where the estimate is used
    (:func:`~opspace.control.config.uses_delay_estimate`: a prediction, a filtered channel
    or the wrench observer); elsewhere the controller ignores any delay and the builder
    refuses an estimate >= 1, so the scenario's own is kept."""
    name = sc.source if sc.source not in ("", "<dict>") else sc.name
    used = uses_delay_estimate(sc.data["controller"], wrench_observer=(
        sc.data["plant"]["measurement"]["wrench"] == "observer"))

    def make(delay: int | None):
        ov = list(overrides)
        if delay is not None and used:
            ov.append(f"controller.delay_estimate={int(delay)}")
        return load_scenario(name, ov).build().controller

    return make


def franka_driver(host: str, sc, start_tolerance: float = 0.1, warn=None,
                  move_to_start: bool = False, **options):
    """The :class:`~opspace.runtime.franka_driver.FrankaDriver` for a scenario: the robot's
    own wrench estimate when the scenario measures ``robot``, the start pose checked against
    its ``robot.q0``; ``options``: more :class:`FrankaOptions` fields."""
    me = sc.data["plant"]["measurement"]
    opts = FrankaOptions(wrench=me["wrench"] == "robot", start_q=tuple(sc.data["robot"]["q0"]),
                         start_tolerance=start_tolerance, move_to_start=move_to_start,
                         **options)
    drv = FrankaDriver(host, opts, warn=warn)
    if me["wrench"] in ("exact", "noisy"):
        drv.warn(f"plant.measurement.wrench = {me['wrench']!r} is a simulated sensor, which a "
                 "Franka does not have: the controller gets no wrench ('robot': the robot's own "
                 "estimate; 'observer': the momentum observer's)")
    drv.backend = drv.backend or _franky_backend()
    return drv


def _franky_backend():
    return FrankyBackend()  # raises FrankaUnavailable without franky-control


def run_on_franka(host: str, scenario: str | None = None, overrides=(),
                  duration: float | None = None, limits: RuntimeLimits | None = None,
                  delay: str = "measured", gc_mode: str = "frozen", warmup: int = 100,
                  make=None, warn=None, **options):
    """Run a scenario's controller against the Franka at ``host`` (a real robot or
    franky-sim). ``make``: ``delay -> Controller`` (default: the scenario's). Returns
    ``(runner, scenario)``; the runner's :attr:`~RealtimeRunner.log` and report are kept
    whatever the session's end (a fault, the safe hold, Ctrl-C); a failure to connect raises
    ConnectionError. ``limits`` default: the runtime's, with the Franka's deadline
    (:data:`~opspace.runtime.franka_driver.FRANKA_DEADLINE`)."""
    sc, ov = load_for_link(scenario, overrides, None, robot="franka")
    T = sc.data["duration"] if duration is None else float(duration)
    limits = limits or RuntimeLimits(deadline=FRANKA_DEADLINE)
    drv = franka_driver(host, sc, warn=warn or (lambda m: None), **options)
    runner = RealtimeRunner(drv, make or controller_factory(sc, ov), T, limits=limits,
                            delay=delay, warmup=warmup, gc_mode=gc_mode)
    runner.run()
    return runner, sc


def run_over_link(scenario: str | None = None, overrides=(), rate: float | None = None,
                  duration: float | None = None, limits: RuntimeLimits | None = None,
                  delay: str = "measured", gc_mode: str = "frozen",
                  robot_delay: int | None = None, faults: LinkFaults | None = None,
                  warmup: int = 100):
    """Run a scenario's controller against its plant over the UDP link on loopback: the
    server in a spawned process, the runtime here. Returns ``(runner, server_report)``."""
    sc, ov = load_for_link(scenario, overrides, rate)
    T = sc.data["duration"] if duration is None else float(duration)
    make = controller_factory(sc, ov)
    with ServerProcess(T + 30.0, scenario, overrides, rate, robot_delay, faults) as sp:
        drv = UdpRobotDriver(sp.address)
        runner = RealtimeRunner(drv, make, T, limits=limits, delay=delay, warmup=warmup,
                                gc_mode=gc_mode)
        try:
            runner.run()
        finally:
            server = sp.report()
    return runner, server


def result_from_log(runner: RealtimeRunner, sc) -> Result | None:
    """The runtime's log from the controller's start on, as a :class:`~opspace.sim.result.
    Result` (fresh periods only: their stamps increase strictly) with the ideal impedance
    response from the state at the start, so that the run has the metrics and plots of a
    simulation (``pose`` from the controller's model: the measured joints' end-effector).
    None if the controller never ran."""
    log = runner.log
    if log is None or runner.sup is None or runner.sup.phase == "warmup":
        return None
    a = log.arrays()
    sel = np.flatnonzero(a["fresh"] & (a["phase"] > 0))
    if sel.size < 2:
        return None
    c = runner.sup.c
    model = c.model
    q = a["q"][sel]
    if not np.all(np.isfinite(q)):
        sel = sel[: int(np.argmin(np.all(np.isfinite(q), axis=1)))]
        q = a["q"][sel]
        if sel.size < 2:
            return None
    pose = np.array([model.pose(qk) for qk in q])
    t = a["t"][sel]
    events = [e for e in runner.report.get("events", []) if e["kind"] == "safe_hold"]
    meta = {"name": f"rt-{sc.name}", "scenario": sc.data, "Ts": float(runner.driver.Ts),
            "n": int(c.n), "success": True, "message": "runtime", "events": events,
            "wall_time_s": runner.report.get("wall_time_s"), "controller": c.name,
            "robot": model.name, "joint_names": model.joint_names, "steps": int(sel.size),
            "joint_limits": [model.q_min.tolist(), model.q_max.tolist()]}
    if hasattr(c, "constraint_info"):
        meta["constraints"] = {**c.constraint_info(), "t_start": float(t[0])}
    res = Result(t=t, q=q, qd=a["qd"][sel], tau_cmd=a["tau_cmd"][sel],
                 tau_m=a["tau_meas"][sel], pose=pose, wrench=np.zeros((sel.size, 6)),
                 ctrl_time=a["compute"][sel], meta=meta)
    imp = sc.build().impedance
    if imp is not None:
        attach_reference(res, _ModelOnly(model), imp, float(t[0]),
                         history=impedance_history(c))  # gains and target that varied
    return res


class _ModelOnly:
    """What :func:`~opspace.sim.simulate.attach_reference` needs of a plant: its model."""

    def __init__(self, model):
        self.model = model


def write_report(out: Path, runner: RealtimeRunner, server: dict | None) -> Path:
    """``runtime.json`` in ``out``: the runtime's report and the server's."""
    js = out / "runtime.json"
    js.write_text(json.dumps({"runtime": runner.report, "server": server}, indent=2,
                             default=_json_default) + "\n")
    return js


def robot_metrics(runner: RealtimeRunner, sc) -> dict | None:
    """The metrics of the controller's part of a run (:func:`result_from_log`), or None if
    the controller never ran."""
    res = result_from_log(runner, sc)
    return None if res is None else compute_metrics(res)


def save_run(out: Path, runner: RealtimeRunner, server: dict | None, sc=None,
             plots: bool = False) -> list[Path]:
    """``runtime.npz`` (the log's arrays) and ``runtime.json`` (the report and the
    server's) into ``out``; with the scenario ``sc`` also the controller's part as a
    simulation's result (``result.npz``, ``result.json``, ``metrics.json``; the PNG plots
    with ``plots``). The log is written first: a failure after it loses nothing."""
    out.mkdir(parents=True, exist_ok=True)
    npz = out / "runtime.npz"
    np.savez_compressed(npz, **(runner.log.arrays() if runner.log is not None else {}))
    files = [npz, write_report(out, runner, server)]
    if sc is not None:
        res = result_from_log(runner, sc)
        if res is not None:
            res.meta["metrics"] = metrics = compute_metrics(res)
            runner.metrics = metrics
            files += list(res.save(out))
            m = out / "metrics.json"
            m.write_text(json.dumps(metrics, indent=2, default=_json_default) + "\n")
            files.append(m)
            if plots:
                files += plot_result(res, out)
    return files


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
