"""The plant on a second, independent engine: MuJoCo, loaded from the truth's own URDF.

:class:`MujocoPlant` implements :class:`~opspace.plant.protocol.PlantProtocol` like the own
:class:`~opspace.plant.Plant`, with the same torque channel around the engine: the same
:class:`~opspace.plant.delay.DelayLine`, :class:`~opspace.core.torque_filter.TorqueFilter`
and saturation at the model's effort limits, the same ``hold_initial`` start, the same
:class:`~opspace.core.measurement.Sensor` and the same :class:`~opspace.plant.Wrench`. What
MuJoCo does itself: the rigid-body dynamics (from the URDF, not from Pinocchio), the
integration and the end stops.

* **Model** (:func:`mujoco_model`): the URDF as MuJoCo's own parser reads it, without
  visuals, collisions (no contacts: the own plant has none either; obstacles and an
  end-effector sphere are added only when asked, :mod:`opspace.plant.contact`) and
  ``mimic`` tags (Pinocchio ignores them too), fixed links kept as bodies, the URDF's
  inertials as given;
  no joint damping or friction loss, and the truth's armature (the drives' reflected
  inertia, :attr:`RobotModel.armature`; 0 unless the scenario gives it). A joint the truth
  has frozen
  (:attr:`RobotModel.frozen`) is made a ``fixed`` joint whose origin is the joint's pose at
  its frozen value, so MuJoCo's robot is the same reduced robot.
* **Torque**: ``qfrc_applied``, held over each MuJoCo step; with a filter, the trapezoidal
  mean of the filter's exact (zero-order-hold) output at the step's ends, saturated.
* **External wrench**: ``xfrc_applied`` on the end-effector frame's body, its moment moved
  from the frame's origin to the body's centre of mass (where MuJoCo applies it).
* **End stops**: MuJoCo joint limits at ``q_min - 0.03`` and ``q_max + 0.03`` (the own
  plant's stop surfaces, :mod:`opspace.plant.end_stops`), ``solref = (STOP_TIMECONST, 1)``
  (critically damped, 1 ms), ``solimp = STOP_SOLIMP``. Contact episodes are tracked by an
  :class:`~opspace.plant.end_stops.EndStops` after every MuJoCo step, so :attr:`events` has
  the own plant's format; the force law is MuJoCo's soft constraint, not the own plant's
  spring-damper, so penetrations differ.
* **Friction** (the truth's :class:`~opspace.core.friction.FrictionModel`): a generalised
  force from ``q, qd`` at the start of every MuJoCo step; its positive velocity slope (the
  stiff band ``|qd| < qd_th``, up to ~90 N m s/rad on a wrist joint of ~1e-4 kg m^2) is put
  into ``dof_damping`` for that step, which MuJoCo's Euler integrator takes implicitly, and
  only the rest is explicit (the own plant's Rosenbrock-W matrix holds the same slope).
* **Contact** (``obstacles`` and ``ee_radius > 0``): MuJoCo's soft contacts between the
  end-effector's sphere and the boxes (parameters and reasons in
  :mod:`opspace.plant.contact`); after every control period (and at reset) one
  ``mj_forward`` at the present state gives the contact wrench, which :meth:`wrench_now`
  and the sensor add to the applied wrench (world-aligned, at the frame's origin).
* **Integrator** (default ``"auto"``): RK4 at ``timestep`` without friction, semi-implicit
  Euler (implicit in the damping) with friction. ``timestep`` default 1e-4 s, made to divide
  ``Ts``.
Equations: docs/equations.md §3.5.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ..core.errors import ScenarioError
from ..core.torque_filter import TorqueFilter
from .contact import EE_GEOM, Box, add_to_spec, contact_wrench
from .delay import DelayLine
from .end_stops import EndStops
from .measurement import MeasurementOptions, Sensor
from .outputs import PlantOutputs
from .plant import Wrench

if TYPE_CHECKING:
    from ..core.model import RobotModel

#: distance of the end stops past the position limits [rad] (as :class:`EndStops`)
STOP_MARGIN = 0.03
#: time constant of MuJoCo's joint-limit constraint [s] (solref[0]; damping ratio 1) and its
#: impedance (solimp dmin, dmax, width): chosen so that a joint leaving its limit at full
#: speed under full effort penetrates < OVERSHOOT = 0.02 rad (measured on yumi_left: 2.4e-3,
#: 1.6e-3, 0.018 rad on joints 1, 4, 7; MuJoCo's defaults (0.02 s, (0.9, 0.95)) let joint 7
#: in by 0.038 rad)
STOP_TIMECONST = 0.001
STOP_SOLIMP = (0.99, 0.999, 0.001)
#: the MuJoCo step when not given [s]
DEFAULT_TIMESTEP = 1e-4


def _import_mujoco():
    try:
        import mujoco
    except ImportError:
        raise ScenarioError("plant.engine", "mujoco", "needs the mujoco package: pip install "
                            "'opspace[mujoco]'") from None
    return mujoco


def _origin(el) -> np.ndarray:
    """The homogeneous transform (4, 4) of a URDF element's ``<origin>``."""
    o = el.find("origin")
    xyz = np.zeros(3) if o is None else np.array(o.get("xyz", "0 0 0").split(), dtype=float)
    rpy = np.zeros(3) if o is None else np.array(o.get("rpy", "0 0 0").split(), dtype=float)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = pin.rpy.rpyToMatrix(rpy), xyz
    return T


def urdf_for_mujoco(urdf: str | Path, frozen: dict[str, float] | None = None) -> str:
    """The URDF text MuJoCo is given (see the module docstring): visuals, collisions and
    mimic tags removed, the ``frozen`` joints (name -> position) made fixed at their pose,
    MuJoCo's compiler options added."""
    root = ET.fromstring(Path(urdf).read_text())
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    frozen = dict(frozen or {})
    for joint in root.iter("joint"):
        for el in joint.findall("mimic"):
            joint.remove(el)
        name = joint.get("name")
        if name not in frozen:
            continue
        kind = joint.get("type")
        ax = joint.find("axis")
        axis = np.array((ax.get("xyz", "1 0 0") if ax is not None else "1 0 0").split(),
                        dtype=float)
        axis = axis / np.linalg.norm(axis)
        T = _origin(joint)
        M = np.eye(4)
        if kind in ("revolute", "continuous"):
            M[:3, :3] = pin.exp3(axis * frozen[name])
        elif kind == "prismatic":
            M[:3, 3] = axis * frozen[name]
        else:
            raise ScenarioError("robot.freeze", name, f"a {kind} joint cannot be frozen on "
                                "the MuJoCo engine (revolute and prismatic only)")
        T = T @ M
        for el in joint.findall("origin") + joint.findall("axis") + joint.findall("limit") \
                + joint.findall("dynamics") + joint.findall("safety_controller"):
            joint.remove(el)
        o = ET.SubElement(joint, "origin")
        o.set("xyz", " ".join(repr(float(v)) for v in T[:3, 3]))
        o.set("rpy", " ".join(repr(float(v)) for v in pin.rpy.matrixToRpy(T[:3, :3])))
        joint.set("type", "fixed")
        del frozen[name]
    if frozen:
        raise ScenarioError("robot.freeze", sorted(frozen), "not joints of the URDF")
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", discardvisual="true", fusestatic="false",
                  inertiafromgeom="false", balanceinertia="false")
    return ET.tostring(root, encoding="unicode")


def mujoco_model(urdf: str | Path, frozen: dict[str, float] | None = None,
                 timestep: float = DEFAULT_TIMESTEP, integrator: str = "rk4", *,
                 obstacles: list[Box] | None = None, ee_radius: float = 0.0,
                 ee_body: str | None = None):
    """A ``mujoco.MjModel`` of the URDF (see the module docstring), no joint damping,
    armature, friction loss or limits; ``integrator`` "rk4" or "euler". Contacts only with
    ``obstacles`` and an end-effector sphere (``ee_radius`` [m] > 0 on the body ``ee_body``,
    :mod:`opspace.plant.contact`); else none."""
    mujoco = _import_mujoco()
    text = re.sub(r"<\?xml[^>]*\?>", "", urdf_for_mujoco(urdf, frozen))
    obstacles = list(obstacles or ())
    if obstacles or ee_radius > 0:
        spec = mujoco.MjSpec.from_string(text)
        if ee_radius > 0 and (ee_body is None or spec.body(ee_body) is None):
            raise ScenarioError("robot.ee_frame", ee_body, "the MuJoCo engine needs an "
                                "end-effector frame that is a link of the URDF")
        add_to_spec(mujoco, spec, ee_body, obstacles, ee_radius)
        m = spec.compile()
    else:
        m = mujoco.MjModel.from_xml_string(text)
    m.opt.timestep = timestep
    m.opt.integrator = {"rk4": mujoco.mjtIntegrator.mjINT_RK4,
                        "euler": mujoco.mjtIntegrator.mjINT_EULER}[integrator]
    if obstacles and ee_radius > 0:
        m.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    else:
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    m.dof_damping[:] = 0.0
    m.dof_armature[:] = 0.0
    m.dof_frictionloss[:] = 0.0
    m.jnt_limited[:] = 0
    return m


class MujocoPlant(PlantOutputs):
    """The simulated robot on MuJoCo (see the module docstring); the parameters are
    :class:`~opspace.plant.Plant`'s, plus:

    urdf : the URDF the truth ``model`` was loaded from (its frozen joints are frozen here).
    timestep : MuJoCo's step [s] (rounded down to divide ``Ts``).
    integrator : "auto" (RK4 without friction, Euler with it), "rk4" or "euler".
    substeps : accepted for the same signature; MuJoCo's step is ``timestep``.
    end_stops : True (MuJoCo joint limits 0.03 rad past the limits) or False.
    obstacles : boxes fixed in the world (:class:`~opspace.plant.contact.Box`, or validated
        ``plant.obstacles`` entries); ee_radius : the end-effector's collision sphere [m]
        (0: none). Both needed for contact; then :meth:`wrench_now` (and the sensor) has the
        contact wrench added, and :attr:`events` the contact episodes
        (``{"t", "kind": "contact", "obstacle", "state": "start" | "end"}``, checked once per
        control period).
    """

    def __init__(self, model: RobotModel, Ts: float, substeps: int = 2, *,
                 urdf: str | Path, delay: int = 0, torque_filter: TorqueFilter | None = None,
                 saturate: bool = True, wrench: Wrench | None = None,
                 sensor: MeasurementOptions | None = None, q0=None, qd0=None,
                 friction: bool = True, hold_initial: bool = True, end_stops: bool = True,
                 timestep: float = DEFAULT_TIMESTEP, integrator: str = "auto",
                 obstacles=None, ee_radius: float = 0.0):
        mujoco = _import_mujoco()
        self._mujoco = mujoco
        if Ts <= 0 or timestep <= 0:
            raise ValueError(f"Ts = {Ts}, timestep = {timestep}: must be > 0")
        self.model, self.Ts, self.n = model, Ts, model.n
        n = model.n
        self.friction = model.friction if friction else None
        if integrator == "auto":
            integrator = "euler" if self.friction is not None else "rk4"
        if integrator not in ("rk4", "euler"):
            raise ValueError(f"integrator {integrator!r}: one of auto, rk4, euler")
        self.steps = max(1, int(np.ceil(Ts / timestep - 1e-9)))  # MuJoCo steps per period
        self.dt = Ts / self.steps
        self.integrator = integrator
        if not ee_radius >= 0:
            raise ValueError(f"ee_radius = {ee_radius}: must be >= 0 [m]")
        self.obstacles = [b if isinstance(b, Box) else Box.from_entry(b)
                          for b in obstacles or ()]
        self.ee_radius = float(ee_radius)
        m = self.mj = mujoco_model(urdf, model.frozen, self.dt, integrator,
                                   obstacles=self.obstacles, ee_radius=self.ee_radius,
                                   ee_body=model.ee_frame)
        self.d = mujoco.MjData(m)
        self.contact = bool(self.obstacles) and self.ee_radius > 0
        self._ee_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, EE_GEOM) \
            if self.contact else -1
        self._obstacle_geoms = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM,
                                                  f"opspace_obstacle_{i}"): i
                                for i in range(len(self.obstacles))} if self.contact else {}
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)]
        if sorted(names) != sorted(model.joint_names) or m.nq != n or m.nv != n:
            raise ScenarioError("plant.engine", "mujoco", f"MuJoCo reads the joints {names} "
                                f"from the URDF, the model has {model.joint_names}")
        jid = [names.index(j) for j in model.joint_names]
        self._iq = np.array([m.jnt_qposadr[i] for i in jid])
        self._iv = np.array([m.jnt_dofadr[i] for i in jid])
        m.dof_armature[self._iv] = model.armature  # the truth's drives (0: none)
        self._ident = bool(np.array_equal(self._iq, np.arange(n))
                           and np.array_equal(self._iv, np.arange(n)))
        self.end_stops = None
        if end_stops:
            for i, j in enumerate(jid):
                m.jnt_limited[j] = 1
                m.jnt_range[j] = (model.q_min[i] - STOP_MARGIN, model.q_max[i] + STOP_MARGIN)
                m.jnt_solref[j] = (STOP_TIMECONST, 1.0)
                m.jnt_solimp[j, :3] = STOP_SOLIMP
            # contact-episode bookkeeping only (the force is MuJoCo's)
            self.end_stops = EndStops(model.q_min, model.q_max, 1.0, 0.0, margin=STOP_MARGIN)
        self._ee_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, model.ee_frame)
        if self._ee_body < 0:  # the frame is not a link of the URDF (a Pinocchio op-frame)
            raise ScenarioError("robot.ee_frame", model.ee_frame, "the MuJoCo engine needs "
                                "an end-effector frame that is a link of the URDF")
        # a massless end-effector link (a flange frame): its "centre of mass" is free to
        # choose, put it at the frame's origin, where MuJoCo then applies the wrench as it is
        # (at every stage of a step); else the moment is moved there once per step
        self._ee_massless = m.body_mass[self._ee_body] == 0.0
        if self._ee_massless:
            m.body_ipos[self._ee_body] = 0.0
        self.delay = DelayLine(n, delay)
        self.filter = torque_filter
        self.saturate = saturate
        self.effort_max = model.effort_max
        self.wrench = wrench if wrench is not None else Wrench()
        self.sensor = Sensor(sensor or MeasurementOptions(), Ts, n)
        self.hold_initial = hold_initial
        self.q0 = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        self.qd0 = np.zeros(n) if qd0 is None else np.array(qd0, dtype=float)
        #: the robot's own joint controller (as :class:`~opspace.plant.plant.Plant`'s): its
        #: torque, from the true state at the period's start, adds to the motor torque
        #: after the delay line and the filter, before saturation; None: none
        self.robot_controller = None
        self.reset()

    # -- state in the model's joint order ------------------------------------------------
    def _get(self) -> None:
        d = self.d
        if self._ident:
            self.q, self.qd = d.qpos.copy(), d.qvel.copy()
        else:
            self.q, self.qd = d.qpos[self._iq].copy(), d.qvel[self._iv].copy()

    def _to_dofs(self, tau: np.ndarray) -> np.ndarray:
        if self._ident:
            return tau
        out = np.zeros(self.mj.nv)
        out[self._iv] = tau
        return out

    def reset(self) -> None:
        mujoco, m, d = self._mujoco, self.mj, self.d
        mujoco.mj_resetData(m, d)
        d.qpos[self._iq], d.qvel[self._iv] = self.q0, self.qd0
        self.t, self.k = 0.0, 0
        hold = None
        if self.hold_initial:  # MuJoCo's own gravity torque at q0 (at rest)
            d.qvel[:] = 0.0
            mujoco.mj_forward(m, d)
            hold = d.qfrc_bias[self._iv].copy()
            d.qvel[self._iv] = self.qd0
            if self.filter is not None:
                hold = hold / self.filter.dc_gain
        self.delay.reset(hold)
        if self.filter is not None:
            self.filter.reset(hold)
        mujoco.mj_forward(m, d)
        self._get()
        self.sensor.reset()
        self.tau_m = np.zeros(self.n)
        self.saturated = np.zeros(self.n, dtype=bool)
        if self.end_stops is not None:
            self.end_stops.reset()
        self._contact_events: list[dict] = []
        self._touching: set[int] = set()
        self._update_contact()

    # -- contact ------------------------------------------------------------------------
    def _update_contact(self) -> None:
        """The contact wrench on the end-effector at the present state (MuJoCo's forward
        dynamics with the last step's torques), and the contact episodes."""
        self.h_contact = np.zeros(6)
        if not self.contact:
            return
        mujoco, m, d = self._mujoco, self.mj, self.d
        mujoco.mj_forward(m, d)
        origin = d.xpos[self._ee_body]  # the frame's origin (the body's frame is the link's)
        self.h_contact = contact_wrench(mujoco, m, d, self._ee_geom, origin)
        now = set()
        for i in range(d.ncon):
            c = d.contact[i]
            if c.efc_address >= 0 and self._ee_geom in (c.geom1, c.geom2):
                other = c.geom2 if c.geom1 == self._ee_geom else c.geom1
                if other in self._obstacle_geoms:
                    now.add(self._obstacle_geoms[other])
        for i in sorted(now - self._touching):
            self._contact_events.append({"t": self.t, "kind": "contact", "obstacle": i,
                                         "state": "start"})
        for i in sorted(self._touching - now):
            self._contact_events.append({"t": self.t, "kind": "contact", "obstacle": i,
                                         "state": "end"})
        self._touching = now

    @property
    def events(self) -> list[dict]:
        """End-stop and contact episodes so far, in time order."""
        ev = self.end_stops.events if self.end_stops is not None else []
        if not self._contact_events:
            return ev
        return sorted([*ev, *self._contact_events], key=lambda e: e["t"])

    def wrench_now(self) -> np.ndarray:
        """The external wrench on the end-effector now [N, N m] (6,), world-aligned at the
        frame's origin: the applied wrench plus the contact wrench."""
        return self.wrench(self.t) + self.h_contact

    def measure(self):
        """The sensor's reading of the current state (its wrench: :meth:`wrench_now`)."""
        return self.sensor.read(self.t, self.q, self.qd, self.wrench_now())


    def _sat(self, tau: np.ndarray) -> np.ndarray:
        if not self.saturate:
            return tau
        self.saturated |= np.abs(tau) > self.effort_max
        return np.clip(tau, -self.effort_max, self.effort_max)

    def _apply_wrench(self, t: float) -> None:
        """``xfrc_applied`` of the end-effector body: the wrench at time ``t``, its moment
        moved from the frame's origin to the body's centre of mass."""
        d, b = self.d, self._ee_body
        w = self.wrench(t)
        f, mom = w[:3], w[3:]
        d.xfrc_applied[b, :3] = f
        if self._ee_massless:
            d.xfrc_applied[b, 3:] = mom
        else:
            self._mujoco.mj_kinematics(self.mj, d)  # xpos, xipos of the present state
            d.xfrc_applied[b, 3:] = mom + np.cross(d.xpos[b] - d.xipos[b], f)

    def advance(self, tau_cmd: np.ndarray) -> None:
        """Apply this period's command and integrate one period: ``steps`` MuJoCo steps, the
        motor torque (and friction, wrench) set before each."""
        mujoco, m, d = self._mujoco, self.mj, self.d
        u = self.delay.push(np.asarray(tau_cmd, dtype=float))
        self.saturated[:] = False
        dt, fr, filt, stops = self.dt, self.friction, self.filter, self.end_stops
        wrench = not self.wrench.never_acts
        tau_sum = np.zeros(self.n)
        rc = self.robot_controller
        direct = 0.0 if rc is None else np.asarray(rc.torque(self.t, self.q, self.qd),
                                                   dtype=float)
        tau_b = self._sat((filt.output(u) if filt is not None else u) + direct)
        # one call for the whole period when nothing changes within it
        batch = filt is None and fr is None and not wrench and \
            (stops is None or stops.quiet(self.q, self.qd, self.Ts))
        if batch:
            d.qfrc_applied[:] = self._to_dofs(tau_b)
            mujoco.mj_step(m, d, nstep=self.steps)
            tau_sum = tau_b * self.steps
        else:
            t0 = self.t
            for i in range(self.steps):
                tau_a = tau_b
                if filt is not None:
                    filt.advance(u, dt)
                    tau_b = self._sat(filt.output(u) + direct)
                tau = 0.5 * (tau_a + tau_b)
                tau_sum += tau
                if fr is not None:
                    q, qd = self._state()
                    slope = np.maximum(fr.dtorque_dqd(q, qd), 0.0)
                    m.dof_damping[self._iv] = slope
                    # MuJoCo adds -slope qd itself (implicitly): apply the rest
                    tau = tau - fr.torque(q, qd) + slope * qd
                d.qfrc_applied[:] = self._to_dofs(tau)
                if wrench:
                    self._apply_wrench(t0 + i * dt)
                mujoco.mj_step(m, d)
                if stops is not None:
                    q, _ = self._state()
                    stops.update(t0 + (i + 1) * dt, q)
        self._get()
        self.k += 1
        self.t = self.k * self.Ts
        self.tau_m = tau_sum / self.steps
        self._update_contact()

    def _state(self) -> tuple[np.ndarray, np.ndarray]:
        d = self.d
        if self._ident:
            return d.qpos, d.qvel
        return d.qpos[self._iq], d.qvel[self._iv]
