"""Scenarios: TOML files (or the built-in catalogue) -> validated, complete settings -> objects.

A scenario is a table with the keys below. ``opspace show NAME`` prints one with every
default filled in. Every error is a one-line :class:`ScenarioError` naming the field.
"""

from __future__ import annotations

import copy
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w

from ..control.base import Controller
from ..control.collision_reflex import CollisionReflex
from ..control.observed_wrench import ObservedWrench
from ..control.registry import CONTROLLERS, BuildContext, controller_type
from ..core.errors import ModelError, ScenarioError, UnknownNameError
from ..core.identified_model import belief_from_file
from ..core.impedance import ImpedanceModel
from ..core.joint_gains import default_gains
from ..core.model import TASK_COORDINATES, RobotModel, task_indices
from ..core.schema import (
    MAX_DELAY_STEPS,
    MAX_FILTER_ORDER,
    MAX_SEED,
    MAX_STEPS,
    MAX_SUBSTEPS,
    Field,
    N,
    require,
    validate_section,
)
from ..experiment.controller import ExperimentController
from ..experiment.faults import FaultLimits
from ..experiment.state_machine import MachineConfig
from ..plant import NAMED_FILTERS, MeasurementOptions, Plant, TorqueFilter, Wrench
from ..plant.contact import MAX_OBSTACLES
from ..plant.protocol import ENGINES, make_plant
from ..plant.robot_controller import RobotSideController
from ..robots import ROBOTS, home_position, load_robot, start_configuration
from .verdict import EXPECTABLE_VERDICTS

CATALOGUE = Path(__file__).resolve().parents[1] / "scenarios"
#: what ``opspace run`` (no name) and ``default`` run: the showcase, tuned gains on
#: the thesis's hard conditions
DEFAULT_SCENARIO = "showcase"
#: the thesis's hard conditions with the thesis's gains (the default until the showcase):
#: the scenario the benchmarks, the observer study and the runtime tables measure
REFERENCE_SCENARIO = "yumi_f2_smpc_fl"

TOP = (
    Field("name", "str", "unnamed", "scenario name"),
    Field("description", "str", "", "what it shows"),
    Field("expect", "strlist", ["ok"], "the verdicts the description says the run ends "
          "with (opspace run exits 0 on one of them): ok, or the failures a scenario shows "
          "on purpose", choices=EXPECTABLE_VERDICTS),
    Field("duration", "float", 5.0, "simulated time [s]", check="positive"),
    Field("Ts", "float", 0.001, "control period [s]", minimum=1e-5, maximum=1.0),
    Field("substeps", "int", 2, "integrator steps per control period", minimum=1,
          maximum=MAX_SUBSTEPS),
    Field("robot", "table", None), Field("plant", "table", None),
    Field("model", "table", None), Field("controller", "table", None),
    Field("experiment", "table", None), Field("collision", "table", None),
)
ROBOT = (
    Field("name", "str", "yumi_left", "shipped robot", choices=tuple(sorted(ROBOTS))),
    Field("urdf", "str", None, "path of any URDF (overrides name)", optional=True),
    Field("ee_frame", "str", None, "end-effector frame (default: the robot's)", optional=True),
    Field("freeze", "strlist", None, "joints locked at freeze_q (default: the robot's, "
          "panda: its fingers; [] none)", optional=True),
    Field("freeze_q", "vector", None, "positions of the frozen joints [rad or m] (default: "
          "their start pose)", length=None, broadcast=False, optional=True),
    Field("q0", "vector", None, "initial joint angles [rad] (default: the robot's start "
          "pose)", length=N, optional=True),
    Field("qd0", "vector", 0.0, "initial joint velocities [rad/s]", length=N),
    Field("task", "strlist", ["x", "y", "z"], "task coordinates", choices=TASK_COORDINATES),
    Field("euler_reference", "str", "initial", "Euler angles relative to",
          choices=("world", "initial")),
)
BOX = (  # an entry of plant.obstacles, type "box" (opspace.plant.contact.Box)
    Field("center", "vector", None, "centre [m], world", length=3, broadcast=False),
    Field("half_size", "vector", None, "half the side lengths along the box's axes [m]",
          length=3, check="positive", maximum=10.0),
    Field("euler", "vector", 0.0, "orientation, URDF roll-pitch-yaw [rad]: R = Rz(y) Ry(p) "
          "Rx(r)", length=3),
    Field("friction", "float", 0.5, "Coulomb sliding friction coefficient mu",
          check="nonnegative", maximum=10.0),
)
PLANT = (
    Field("delay", "int", 0, "torque delay [control steps]", minimum=0,
          maximum=MAX_DELAY_STEPS),
    Field("filter", "any", "none", "torque filter: none, F1, F2 or {num, den}"),
    Field("friction", "bool", False, "joint friction (4.20) on"),
    Field("saturate", "bool", True, "clip torques at the effort limits"),
    Field("armature", "bool", False, "the drives' reflected inertia (the robot's own, e.g. "
          "the FR3's as franky-sim simulates it) in the truth; the controller's model has "
          "none"),
    Field("fixed_joints", "vector", [], "joint numbers (1-based) the truth holds rigidly at "
          "robot.q0, a brake or a joint mechanically fixed (their robot.qd0 must be 0; the "
          "brake absorbs their torque): the controller is not told, it keeps its own model; "
          "engine own only, run in Python", length=None, broadcast=False, integer=True,
          minimum=1, maximum=N),
    Field("engine", "str", "own", "simulation engine: own (Pinocchio) or mujoco (the same "
          "URDF)", choices=ENGINES),
    Field("wrench", "table", None), Field("measurement", "table", None),
    Field("obstacles", "tables", [], "rigid obstacles fixed in the world (engine mujoco), "
          "each a table naming its type: box", max_length=MAX_OBSTACLES,
          items=(("box", BOX),)),
    Field("ee_radius", "float", 0.0, "radius of the end-effector's collision sphere at its "
          "frame's origin [m] (0: none; engine mujoco, with obstacles)", check="nonnegative",
          maximum=0.5),
)
FILTER = (  # plant.filter given as a table
    Field("num", "vector", None, "numerator coefficients, powers of s, highest first",
          length=None, broadcast=False, min_length=1, max_length=MAX_FILTER_ORDER + 1),
    Field("den", "vector", None, "denominator coefficients, powers of s, highest first "
          "(order >= 1: a static gain is no filter)", length=None, broadcast=False,
          min_length=2, max_length=MAX_FILTER_ORDER + 1),
)
WRENCH = (
    Field("value", "vector", 0.0, "wrench [N, N m], world-aligned at the end-effector",
          length=6),
    Field("t_on", "float", 0.0, "start [s]", check="nonnegative"),
    Field("t_off", "float", None, "end [s] (none: never)", check="nonnegative", optional=True),
)
MEASUREMENT = (
    Field("noise_q", "float", 0.0, "std [rad]", check="nonnegative"),
    Field("noise_qd", "float", 0.0, "std [rad/s]", check="nonnegative"),
    Field("quantization", "float", 0.0, "encoder resolution [rad]", check="nonnegative"),
    Field("velocity", "str", "exact", "qd source", choices=("exact", "difference")),
    Field("wrench", "str", "exact", "wrench measurement; observer: estimated by the "
          "controller's momentum observer; robot: the robot's own estimate (a Franka's "
          "O_F_ext_hat_K; in simulation the exact wrench)",
          choices=("none", "exact", "noisy", "robot", "observer")),
    Field("noise_h", "float", 0.0, "std [N]", check="nonnegative"),
    Field("observer_gain", "float", 50.0, "momentum observer gain K_O [1/s] (wrench = "
          "observer)", check="positive"),
    Field("observer_bias_time", "float", 0.1, "contact-free start over which the observer's "
          "bias is taken [s] (wrench = observer)", check="nonnegative"),
    Field("observer_rows", "str", "all", "which rows of the observer's wrench the controller "
          "gets: all, or force (its moments zero; wrench = observer)", choices=("all", "force")),
    Field("observer_filter_dc", "str", "model", "the observer's torque-filter model as the "
          "controller's (model) or rescaled to unit DC gain (unit; wrench = observer)",
          choices=("model", "unit")),
    Field("seed", "int", 0, "random seed", minimum=0, maximum=MAX_SEED),
)
BELIEF = (
    Field("n_scale", "float", 1.0, "N_hat = n_scale N (thesis: 0.9)", check="positive"),
    Field("mass_scale", "float", 1.0, "scale of link masses/inertias", check="positive"),
    Field("file", "str", None, "an identified model (the model.toml of opspace "
          "identify-dynamics): its inertias and armature are the controller's, n_scale and "
          "mass_scale on top", optional=True),
    Field("friction", "str", "none", "the controller's friction model: none, scaled (the "
          "truth's times friction_scale) or identified (model.file's times friction_scale)",
          choices=("none", "scaled", "identified")),
    Field("friction_scale", "float", 1.0, "friction model / true friction",
          check="positive"),
    Field("filter", "any", "plant", "the controller's torque-filter model (what a "
          "filter-aware controller linearises): plant (the plant's), none, F1, F2 or "
          "{num, den}"),
)
EXPERIMENT = (  # thesis chapter 6: the state machine around the controller
    Field("enabled", "bool", False, "run the experiment of fig. 6.3: the robot's own joint "
          "controller moves the arm to q_start (Ruckig OTG), hands over to the controller, "
          "takes it back; a fault ends in the safe hold"),
    Field("q_start", "vector", None, "start pose of the impedance phase [rad] (default: "
          "robot.q0)", length=N, optional=True),
    Field("impedance_time", "float", 2.0, "time under the controller [s]", check="positive"),
    Field("v_max", "float", 0.3, "the move's speed limit, a fraction of each joint's",
          check="positive", maximum=1.0),
    Field("a_max", "float", 1.0, "the move's acceleration limit [rad/s^2]", check="positive"),
    Field("j_max", "float", 10.0, "the move's jerk limit [rad/s^3]", check="positive"),
    Field("settle_tol", "float", 5e-3, "at q_start: every joint within [rad]",
          check="positive"),
    Field("settle_speed", "float", 1e-2, "... and slower than [rad/s]", check="positive"),
    Field("settle_dwell", "float", 0.2, "at q_start and still for [s] (the arm's weight is "
          "handed to the torque channel meanwhile)", check="nonnegative"),
    Field("handover_time", "float", 0.1, "the robot PID's gains ramp to zero over [s]",
          check="nonnegative"),
    Field("return_time", "float", 0.1, "... and back up at the end over [s]",
          check="nonnegative"),
    Field("pid_bandwidth", "vector", 25.0, "the robot's joint loops [rad/s] (capped for "
          "the sampled loop's stability)", check="positive", length=N),
    Field("move_timeout", "float", 30.0, "longest move to q_start [s]", check="positive"),
    Field("settle_timeout", "float", 5.0, "longest settling [s] (> settle_dwell)",
          check="positive"),
    Field("ramp_timeout", "float", 2.0, "longest hand-over or return [s] (> their times)",
          check="positive"),
    Field("saturation_time", "float", 0.05, "fault: a torque at its limit for [s]",
          check="positive"),
    Field("sigma_max", "float", 100.0, "fault: |sigma| above", check="positive"),
    Field("link_timeout", "float", 0.02, "fault: no fresh measurement for [s]",
          check="positive"),
    Field("deadline", "float", 0.0, "fault: the controller's step longer than [s] (0: not "
          "monitored; a simulation is not real time)", check="nonnegative"),
)

COLLISION = (  # the collision reflex around the controller (control/collision_reflex.py)
    Field("reaction", "str", "none", "what a detected collision does: none (no detector), "
          "hold (the arm stopped where it is), compliant (its weight carried, only damping: "
          "it yields)", choices=("none", "hold", "compliant")),
    Field("threshold", "vector", 2.0, "the bias-free external joint torque, seen by the "
          "momentum observer, that declares a collision [N m] (scalar or per joint)",
          check="positive", length=N),
    Field("observer_gain", "float", 50.0, "the momentum observer's gain K_O [1/s]",
          check="positive"),
    Field("bias_time", "float", 0.1, "contact-free start over which the residual's bias is "
          "taken [s]", check="nonnegative"),
    Field("dwell", "int", 2, "consecutive samples over the threshold", minimum=1,
          maximum=1000),
    Field("hold_omega", "float", 10.0, "the reaction's joint bandwidth [rad/s] (hold: its "
          "PD; compliant: its damping)", check="positive"),
)

#: every fixed section by dotted path (the controller's fields depend on its type, see
#: :data:`opspace.control.registry.CONTROLLERS`); "plant.filter" when it is a table
SECTIONS: dict[str, tuple[Field, ...]] = {
    "": TOP, "robot": ROBOT, "plant": PLANT, "plant.filter": FILTER, "model.filter": FILTER,
    "plant.wrench": WRENCH,
    "plant.measurement": MEASUREMENT, "model": BELIEF, "experiment": EXPERIMENT,
    "collision": COLLISION,
}


@dataclass
class Built:
    """The objects a scenario describes."""

    plant: Plant
    controller: Controller
    impedance: ImpedanceModel | None
    truth: RobotModel
    belief: RobotModel


class Scenario:
    """A validated scenario; ``data`` is the complete table (defaults filled in)."""

    def __init__(self, raw: dict, source: str = "<dict>"):
        self.source = source
        self.data = validate(raw)

    @property
    def name(self) -> str:
        return self.data["name"]

    def to_toml(self) -> str:
        return dumps_toml(_drop_none(self.data))

    def build(self) -> Built:
        return build(self.data)


def dumps_toml(table: dict) -> str:
    """TOML of a table like ``tomli_w.dumps``, but an array of scalars on one line
    (``q0 = [0.0, 0.5, ...]``) instead of one element per line."""
    lines: list[str] = []
    _emit(table, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _emit(table: dict, path: list[str], lines: list[str]) -> None:
    plain = {k: v for k, v in table.items() if not isinstance(v, dict)}
    subs = {k: v for k, v in table.items() if isinstance(v, dict)}
    if path and (plain or not subs):
        lines += ["", "[" + ".".join(_toml_key(k) for k in path) + "]"]
    for k, v in plain.items():
        lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in subs.items():
        _emit(v, [*path, k], lines)


def _toml_key(k: str) -> str:
    return tomli_w.dumps({k: 0}).split(" = ", 1)[0] if not re.fullmatch(r"[A-Za-z0-9_-]+", k) \
        else k


def _toml_value(v) -> str:
    if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):  # inline tables
        return "[" + ", ".join("{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}"
                                               for k, x in d.items()) + "}" for d in v) + "]"
    if isinstance(v, list) and not any(isinstance(x, dict | list) for x in v):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    text = tomli_w.dumps({"v": v})  # scalars (and anything nested) exactly as tomli_w
    return " ".join(text.split(" = ", 1)[1].split()) if isinstance(v, list) \
        else text.split(" = ", 1)[1].rstrip("\n")


def _drop_none(d):
    if isinstance(d, dict):
        return {k: _drop_none(v) for k, v in d.items() if v is not None}
    return d


def _check_freeze(v):
    """robot.freeze: None (the robot's default) or a list of joint names, possibly empty."""
    if v is None or (isinstance(v, list) and all(isinstance(j, str) for j in v)):
        return v
    raise ScenarioError("robot.freeze", v, "must be a list of joint names (an empty list: "
                        "freeze none)")


def _load_robot(r: dict) -> RobotModel:
    """The robot of a validated robot section, its ``freeze`` joints locked; fills in
    ``r["freeze"]`` and ``r["freeze_q"]`` when they are None (the robot's defaults)."""
    if r["urdf"] is not None:
        path = Path(r["urdf"])
        require(path.is_file(), "robot.urdf", r["urdf"], "not a file")
        try:
            import xml.etree.ElementTree as ET

            root = ET.parse(path).getroot()
        except (ET.ParseError, OSError, UnicodeDecodeError) as exc:
            raise ScenarioError("robot.urdf", r["urdf"], f"is not valid XML ({exc})") from None
        if r["ee_frame"] is None:
            links = [e.get("name") for e in root.iter("link")]
            raise ScenarioError("robot.ee_frame", None,
                                f"required with robot.urdf; links of this URDF: {links}")
    try:
        full = load_robot(r["name"], urdf=r["urdf"], ee_frame=r["ee_frame"], freeze=[])
    except ModelError as exc:
        msg = str(exc)
        if "ee_frame" in msg:
            field, value = "robot.ee_frame", r.get("ee_frame")
        elif r["urdf"] is not None:
            field, value = "robot.urdf", r.get("urdf")
            msg = msg.replace(f"urdf {str(Path(r['urdf']))!r}: ", "")  # the value names it
        else:  # a shipped robot whose package or file is missing
            field, value = "robot.name", r["name"]
        raise ScenarioError(field, value, msg) from None
    spec = ROBOTS.get(r["name"]) if r["urdf"] is None else None
    if r.get("freeze") is None:
        r["freeze"] = list(spec.freeze) if spec is not None else []
    freeze = r["freeze"]
    if r.get("freeze_q") is None and all(j in full.joint_names for j in freeze):
        r["freeze_q"] = [home_position(full, j, spec.home if spec else None) for j in freeze]
    try:
        model = full.with_frozen_joints(freeze, r.get("freeze_q"))
    except ModelError as exc:
        field, _, msg = str(exc).partition(": ")
        raise ScenarioError(f"robot.{field}", r.get(field), msg) from None
    where = ("robot.urdf", r["urdf"]) if r["urdf"] is not None else ("robot.name", r["name"])
    lo, hi, vel, eff = model.q_min, model.q_max, model.qd_max, model.effort_max
    bad = [j for j, a, b, v, e in zip(model.joint_names, lo, hi, vel, eff, strict=True)
           if not (a < b and np.isfinite(v) and v > 0 and np.isfinite(e) and e > 0)]
    require(not bad, *where, f"joint(s) {', '.join(bad)} without usable limits: every joint "
            "needs lower < upper and a finite velocity and effort limit > 0 (the plant clips "
            "torques at the effort limit and sizes its end stops by both); freeze them "
            "(robot.freeze) or fix the URDF's <limit>")
    return model


def validate(raw: dict) -> dict:
    """Check every field of a scenario table; return the completed copy."""
    top = validate_section("", raw, TOP)
    require(bool(re.fullmatch(r"[A-Za-z0-9_.+-]+", top["name"])) and top["name"] not in
            (".", ".."), "name", top["name"], "letters, digits and _ . + - only (it names the "
            "output folder)")
    require(top["duration"] >= top["Ts"], "duration", top["duration"],
            f"must be at least one control period Ts = {top['Ts']:g} s")
    steps = round(top["duration"] / top["Ts"])
    require(steps <= MAX_STEPS, "duration", top["duration"],
            f"at most {MAX_STEPS} control steps: <= {MAX_STEPS * top['Ts']:g} s at "
            f"Ts = {top['Ts']:g} s")
    robot_raw = dict(top["robot"] or {})
    freeze = _check_freeze(robot_raw.pop("freeze", None))  # [] is allowed, unlike strlist
    first = ("name", "urdf", "ee_frame", "freeze_q")
    r0 = validate_section("robot", {k: v for k, v in robot_raw.items() if k in first},
                          [f for f in ROBOT if f.name in first])
    r0["freeze"] = freeze
    model = _load_robot(r0)  # fills in freeze and freeze_q
    n = model.n
    robot = validate_section("robot", robot_raw, ROBOT, n)
    robot["freeze"], robot["freeze_q"] = r0["freeze"], r0["freeze_q"]
    if robot["q0"] is None:
        robot["q0"] = start_configuration(r0["name"] if r0["urdf"] is None else None,
                                          model).tolist()
    q0 = np.asarray(robot["q0"])
    require(bool(np.all(q0 >= model.q_min) and np.all(q0 <= model.q_max)), "robot.q0",
            robot["q0"], f"outside the joint limits [{model.q_min.round(3).tolist()}, "
            f"{model.q_max.round(3).tolist()}]")
    plant = validate_section("plant", top["plant"], PLANT, n)
    require(not (plant["friction"] and model.friction_params is None), "plant.friction", True,
            f"robot {model.name!r} (from a URDF) has no friction model; set it false")
    spec = ROBOTS.get(r0["name"]) if r0["urdf"] is None else None
    require(not (plant["armature"] and (spec is None or not spec.armature)), "plant.armature",
            True, f"robot {model.name!r} has no drive inertia in its description; set it "
            "false")
    fixed = plant["fixed_joints"]
    require(len(set(fixed)) == len(fixed) and len(fixed) < n, "plant.fixed_joints", fixed,
            f"distinct joint numbers between 1 and {n}, leaving at least one joint free")
    require(not fixed or plant["engine"] == "own", "plant.fixed_joints", fixed,
            "needs plant.engine = own (the MuJoCo plant has no brake)")
    moving = [j for j in fixed if robot["qd0"][j - 1] != 0.0]
    if moving:
        raise ScenarioError("plant.fixed_joints", fixed, f"robot.qd0 of joint {moving[0]} is "
                            "not 0: a fixed joint starts at rest")
    plant["wrench"] = validate_section("plant.wrench", plant["wrench"], WRENCH)
    w = plant["wrench"]
    require(w["t_off"] is None or w["t_off"] > w["t_on"], "plant.wrench.t_off", w["t_off"],
            f"must be later than t_on = {w['t_on']}")
    plant["measurement"] = validate_section("plant.measurement", plant["measurement"],
                                            MEASUREMENT)
    me = plant["measurement"]
    require(me["observer_gain"] * top["Ts"] <= 1.0, "plant.measurement.observer_gain",
            me["observer_gain"], f"at most 1 / Ts = {1.0 / top['Ts']:g} 1/s (the observer's "
            "discrete lag has its pole at 1 - K_O Ts)")
    plant["filter"] = _validate_filter(plant["filter"])
    require(not plant["obstacles"] or plant["engine"] == "mujoco", "plant.obstacles",
            f"{len(plant['obstacles'])} obstacle(s)", "needs plant.engine = mujoco: the own "
            "plant has no contact")
    require(not plant["obstacles"] or plant["ee_radius"] > 0, "plant.ee_radius",
            plant["ee_radius"], "> 0 with plant.obstacles: the sphere is the end-effector's "
            "only collision shape (without it the arm passes through every obstacle)")
    require(plant["ee_radius"] == 0.0 or plant["engine"] == "mujoco", "plant.ee_radius",
            plant["ee_radius"], "needs plant.engine = mujoco: the own plant has no contact "
            "(or 0.0)")
    belief = validate_section("model", top["model"], BELIEF)
    require(belief["friction"] != "identified" or belief["file"] is not None,
            "model.friction", "identified", "needs model.file (the identified model whose "
            "friction it is)")
    if belief["filter"] != "plant":
        belief["filter"] = _validate_filter(belief["filter"], "model.filter")
    craw = dict(top["controller"] or {})
    ctype = craw.pop("type", "inverse_dynamics")
    if not isinstance(ctype, str):
        raise ScenarioError("controller.type", ctype,
                            f"one of {', '.join(sorted(CONTROLLERS))}")
    try:
        ct = controller_type(ctype)
    except UnknownNameError:
        raise ScenarioError("controller.type", ctype,
                            f"one of {', '.join(sorted(CONTROLLERS))}") from None
    ctrl = validate_section("controller", craw, ct.fields, n)
    exp = validate_section("experiment", top["experiment"], EXPERIMENT, n)
    if exp["enabled"]:
        require(plant["engine"] == "own", "plant.engine", plant["engine"],
                "own: the experiment's robot controller runs inside the own plant")
        require(exp["settle_timeout"] > exp["settle_dwell"], "experiment.settle_timeout",
                exp["settle_timeout"], f"> settle_dwell = {exp['settle_dwell']:g}")
        longest = max(exp["handover_time"], exp["return_time"])
        require(exp["ramp_timeout"] > longest, "experiment.ramp_timeout",
                exp["ramp_timeout"], f"> handover_time and return_time ({longest:g})")
        if exp["q_start"] is not None:
            qs = np.asarray(exp["q_start"], dtype=float)
            require(bool(np.all(qs >= model.q_min) and np.all(qs <= model.q_max)),
                    "experiment.q_start", exp["q_start"],
                    f"inside the joint limits [{model.q_min.round(3).tolist()}, "
                    f"{model.q_max.round(3).tolist()}]")
            off = [j for j in plant["fixed_joints"] if qs[j - 1] != q0[j - 1]]
            if off:
                raise ScenarioError("experiment.q_start", exp["q_start"], f"joint {off[0]} is "
                                    "in plant.fixed_joints: its q_start must be its robot.q0 "
                                    "(it cannot move)")
    col = validate_section("collision", top["collision"], COLLISION, n)
    top.update(robot=robot, plant=plant, model=belief, controller={"type": ctype, **ctrl},
               experiment=exp, collision=col)
    return top


def _validate_filter(f, path: str = "plant.filter"):
    plant = "plant, " if path == "model.filter" else ""
    if isinstance(f, str):
        require(f in ("none", *NAMED_FILTERS), path, f,
                f"one of {plant}none, {', '.join(NAMED_FILTERS)}, or a table {{num, den}}")
        return f
    require(isinstance(f, dict), path, f,
            f"a name ({plant}none, F1, F2) or a table with the keys num, den")
    f = validate_section(path, f, FILTER)
    num, den = f["num"], f["den"]
    require(len(num) <= len(den) and den[0] != 0, path, f,
            "must be proper: deg num <= deg den, leading den coefficient non-zero "
            f"(order <= {MAX_FILTER_ORDER})")
    with np.errstate(all="ignore"):
        poles = np.roots(np.asarray(den, dtype=float)) if len(den) > 1 else np.zeros(0)
    require(bool(np.all(np.isfinite(poles)) and np.all(poles.real < 0)),
            f"{path}.den", den, "must be stable (all poles in the left half-plane)")
    require(num[-1] != 0, f"{path}.num", num, "the DC gain num[-1] / den[-1] must be "
            "non-zero (the torque channel starts holding the arm through the filter)")
    return f


def _filter_tf(f) -> tuple | None:
    """A validated filter entry as (num, den), or None for "none"."""
    if f == "none":
        return None
    if isinstance(f, str):
        return NAMED_FILTERS[f]
    return tuple(f["num"]), tuple(f["den"])


def build(data: dict) -> Built:
    """Plant (truth) and controller (on its own belief model) from a validated table.

    Truth and belief are built apart from the robot's description (its files, frozen
    joints, friction and the Euler-angle reference): the truth complete with the plant's
    friction choice, the belief by :meth:`RobotModel.perturbed` with the scenario's model
    error. Neither is changed after it is built, and they share no array (each model owns
    copies, see :mod:`opspace.core.model`)."""
    r, p, b, c = data["robot"], data["plant"], data["model"], data["controller"]
    robot = _load_robot(r)  # the description; not handed to the plant nor the controller
    q0, qd0 = np.asarray(r["q0"]), np.asarray(r["qd0"])
    R_ref = robot.kinematics(q0).R if r["euler_reference"] == "initial" else None
    described = robot.replace(R_ref=R_ref)
    truth = described.replace(friction=robot.friction_params if p["friction"] else None)
    if p["armature"]:
        truth = truth.replace(armature=ROBOTS[r["name"]].armature_of(truth))
    fr_scale = b["friction_scale"] if b["friction"] != "none" else None
    if b["friction"] == "scaled" and robot.friction_params is None:
        raise ScenarioError("model.friction", "scaled",
                            f"robot {robot.name!r} has no friction model to scale")
    believed = described
    if b["file"] is not None:  # the identified model: its inertias, armature, friction
        believed = belief_from_file(described, b["file"])
        if b["friction"] == "scaled":
            believed = believed.replace(friction=robot.friction_params)
    belief = believed.perturbed(n_scale=b["n_scale"], mass_scale=b["mass_scale"],
                                friction_scale=fr_scale)
    plant_filter = _filter_tf(p["filter"])
    filt = None if plant_filter is None else TorqueFilter(*plant_filter, truth.n)
    filter_model = plant_filter if b["filter"] == "plant" else _filter_tf(b["filter"])
    w = p["wrench"]
    wrench = Wrench(w["value"], t_on=w["t_on"],
                    t_off=np.inf if w["t_off"] is None else w["t_off"])
    e = data.get("experiment") or {"enabled": False}
    robot_ctrl = _robot_controller(truth, e, q0, data["Ts"]) if e["enabled"] else None
    extra = {"robot_controller": robot_ctrl, "hold_initial": False} if robot_ctrl else {}
    if p["engine"] == "mujoco" and (p["obstacles"] or p["ee_radius"] > 0):
        extra.update(obstacles=p["obstacles"], ee_radius=p["ee_radius"])
    if p["fixed_joints"]:  # engine own (validate)
        extra["fixed_joints"] = [int(j) - 1 for j in p["fixed_joints"]]
    plant = make_plant(p["engine"], truth, data["Ts"], data["substeps"], delay=p["delay"],
                       torque_filter=filt, saturate=p["saturate"], wrench=wrench,
                       sensor=MeasurementOptions(**p["measurement"]), q0=q0, qd0=qd0,
                       urdf=r["urdf"] or ROBOTS[r["name"]].urdf_path(), **extra)
    ct = controller_type(c["type"])
    params = {k: v for k, v in c.items() if k != "type"}
    ctx = BuildContext(q0=q0, Ts=data["Ts"], path="controller", plant_delay=p["delay"],
                       task_idx=task_indices(r["task"]), wrench=wrench,
                       filter_model=filter_model,
                       wrench_observer=p["measurement"]["wrench"] == "observer")
    controller, imp = ct.build(params, belief, ctx)
    de = c.get("delay_estimate", -1)
    known_delay = p["delay"] if de is None or de == -1 else int(de)  # the controller's
    if p["measurement"]["wrench"] in ("observer", "robot"):  # robot: the observer beside it
        controller = ObservedWrench(
            controller, K_O=p["measurement"]["observer_gain"], delay=known_delay,
            filter_model=filter_model, bias_time=p["measurement"]["observer_bias_time"],
            rows=p["measurement"]["observer_rows"],
            filter_dc=p["measurement"]["observer_filter_dc"],
            use="observer" if p["measurement"]["wrench"] == "observer" else "measured")
    col = data.get("collision") or {"reaction": "none"}
    if col["reaction"] != "none":
        controller = CollisionReflex(
            controller, col["threshold"], col["reaction"], K_O=col["observer_gain"],
            bias_time=col["bias_time"], dwell=col["dwell"], delay=known_delay,
            filter_model=filter_model, hold_omega=col["hold_omega"])
    if robot_ctrl is not None:
        controller = _experiment(controller, robot_ctrl, e, q0, belief)
    return Built(plant=plant, controller=controller, impedance=imp, truth=truth,
                 belief=belief)


def _q_start(e: dict, q0: np.ndarray) -> np.ndarray:
    return q0.copy() if e["q_start"] is None else np.asarray(e["q_start"], dtype=float)


def _robot_controller(truth: RobotModel, e: dict, q0: np.ndarray, Ts: float):
    """The robot's own joint controller (chapter 6): PID at ``pid_bandwidth`` designed at
    q_start, with the robot's own gravity model (the truth's: the manufacturer's model)."""
    kp, kd, ki = default_gains(truth, _q_start(e, q0), omega=np.asarray(e["pid_bandwidth"]),
                               Ts=Ts)
    return RobotSideController(truth.n, kp, kd, ki, gravity=truth.gravity)


def _experiment(inner: Controller, robot_ctrl, e: dict, q0: np.ndarray, belief: RobotModel):
    """The experiment's state machine around the scenario's controller."""
    mc = MachineConfig(settle_pos_tol=e["settle_tol"], settle_speed_tol=e["settle_speed"],
                       settle_dwell=e["settle_dwell"], handover_time=e["handover_time"],
                       experiment_duration=e["impedance_time"], return_time=e["return_time"],
                       move_timeout=e["move_timeout"], settle_timeout=e["settle_timeout"],
                       ramp_timeout=e["ramp_timeout"])
    deadline = e["deadline"] if e["deadline"] > 0 else None
    limits = FaultLimits(saturation_time=e["saturation_time"], sigma_max=e["sigma_max"],
                         link_timeout=e["link_timeout"], deadline=deadline)
    otg = (e["v_max"] * belief.qd_max, e["a_max"], e["j_max"])
    return ExperimentController(inner, robot_ctrl, _q_start(e, q0), mc, limits, otg,
                                monitor_deadline=deadline is not None)


# -- loading ------------------------------------------------------------------------------
def catalogue() -> dict[str, Path]:
    """Shipped scenarios by name."""
    return {p.stem: p for p in sorted(CATALOGUE.glob("*.toml"))}


def apply_override(raw: dict, assignment: str) -> None:
    """Apply one ``--set a.b.c=VALUE`` (VALUE parsed as TOML, else taken as a string)."""
    if "=" not in assignment:
        raise ScenarioError("--set", assignment, "expected KEY=VALUE, e.g. plant.delay=2")
    key, text = assignment.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if not all(parts):
        raise ScenarioError("--set", assignment, "KEY must be a dotted path like plant.delay")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    except (ValueError, RecursionError) as exc:  # e.g. an integer of more than 4300 digits
        raise ScenarioError(key, text, f"not a usable TOML value ({exc})") from None
    node = raw
    for i, k in enumerate(parts[:-1]):
        nxt = node.get(k)
        if nxt is None:
            nxt = node[k] = {}
        if not isinstance(nxt, dict):
            raise ScenarioError(".".join(parts[: i + 1]), nxt,
                                f"is not a table, cannot set {key}")
        node = nxt
    node[parts[-1]] = value


def load_raw(name_or_path: str | None) -> tuple[dict, str]:
    """The raw table of a catalogue name or a TOML file path (None or "default": the
    default scenario, :data:`DEFAULT_SCENARIO`)."""
    if name_or_path is None or name_or_path == "default":  # like a catalogue name, wins
        name_or_path = DEFAULT_SCENARIO
    cat = catalogue()
    if name_or_path in cat:
        path = cat[name_or_path]
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ScenarioError("scenario", name_or_path,
                                f"not a file and not a scenario name; known: default, "
                                f"{', '.join(cat)}")
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError("scenario", str(path), f"cannot be read ({exc})") from None
    except (ValueError, RecursionError) as exc:  # TOMLDecodeError, an int of > 4300 digits
        raise ScenarioError("scenario", str(path), f"is not valid TOML ({exc})") from None
    if not raw:
        raise ScenarioError("scenario", str(path), "is empty (no keys); write at least a "
                            "name, or start from `opspace show default`")
    return raw, str(path)


def load_scenario(name_or_path: str | None = None, overrides=()) -> Scenario:
    raw, src = load_raw(name_or_path)
    raw = copy.deepcopy(raw)
    for a in overrides:
        apply_override(raw, a)
    return Scenario(raw, source=src)
