"""Contact with rigid obstacles on the MuJoCo engine: the geometry, MuJoCo's contact
parameters, the contact wrench on the end-effector, and the geometry's own distances.

* **Obstacles** (:class:`Box`, the scenario's ``plant.obstacles``): boxes fixed in the world,
  ``center`` [m], ``half_size`` [m] (> 0), ``euler`` roll-pitch-yaw [rad] as in URDF
  (``R = Rz(yaw) Ry(pitch) Rx(roll)``, fixed axes), sliding ``friction`` (Coulomb's ``mu``).
  A wall is a thin box, a table a flat one.
* **End-effector**: a sphere of radius ``ee_radius`` [m] centred at the end-effector frame's
  origin, on the frame's body. It is the only collision shape of the robot (the URDF is
  loaded without its collisions), so contacts are sphere-box only: one explicit MuJoCo
  contact pair per obstacle (the geoms themselves have ``contype = conaffinity = 0``), which
  carries all the contact's parameters.
* **Contact parameters** (:func:`add_to_spec`): ``condim = 3`` (normal force and sliding
  friction; 1, frictionless, when ``mu = 0``), the elliptic friction cone (``|f_t| <= mu
  f_n``; the pyramidal one is anisotropic), ``solref = (CONTACT_TIMECONST, 1)`` (critically
  damped: no bounce), ``solimp = CONTACT_SOLIMP``, ``solreffriction =
  (FRICTION_TIMECONST, 1)``. Chosen by measurement (``tools/contact_report.py``, Ts = 1 ms,
  op-space SMPC with the measured force, M = 4 kg, K = 300 N/m):

  - ``CONTACT_TIMECONST`` = 20 ms (MuJoCo's default): the controller feeds the measured
    contact force back one control period late, and an impact that lasts only a few
    periods is answered by a kick when it is over: at 5 ms and 10 ms the end-effector
    bounced off the wall (4 and 3 contact starts, force peaks 160 N) and came to rest
    30 mm in front of it; at 20 ms (20 control periods) it stays on after one impact, and
    a 3 N press penetrates 0.06 mm (0.6% of a 10 mm depth). ``solimp`` (0.95, 0.99,
    1 mm) makes the contact nearly rigid past 1 mm.
    MuJoCo asks for ``timestep <= tau / 2``: the plant's 0.1 ms step is 100 times finer.
  - ``FRICTION_TIMECONST`` = 1 s: in MuJoCo's convex soft-contact model a sliding contact,
    whose friction "wants" to stop it faster than the cone allows, has its normal force
    raised to widen the cone; with the friction directions as stiff as the normal one
    (solreffriction = solref, MuJoCo's default) the wiping press of 3 N read up to 157 N
    and the sphere hopped along the table (8 contact starts; ``wiping_friction_as_normal``
    in benchmarks/results/contact.json); a lower ``impratio``
    (0.01) tamed the normal force only by giving up Coulomb's law (friction ratio 0.26 for
    mu = 0.5). A slow friction reference (``a_ref = -2 v_t / 1 s``) asks little of the
    sliding contact: the normal force stayed within 2.7-3.4 N and the friction at exactly
    ``mu f_n`` while sliding, and a stuck contact still holds (the friction constraint
    cancels the applied force, only its velocity target is slow).

The contact wrench (:func:`contact_wrench`) is the sum over the sphere's contacts of
``mj_contactForce``, turned to the world and taken about the frame's origin: what a
wrist force/torque sensor at the end-effector frame reads of the environment.
Equations: docs/equations.md §3.7.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

#: MuJoCo's contact solref[0] [s] (damping ratio 1) and solimp (dmin, dmax, width [m]); the
#: reasons are in the module docstring
CONTACT_TIMECONST = 0.02
CONTACT_SOLIMP = (0.95, 0.99, 0.001)
#: the friction directions' solref[0] [s] (solreffriction; damping ratio 1); reason in the
#: module docstring
FRICTION_TIMECONST = 1.0
#: the most obstacles a scenario may have
MAX_OBSTACLES = 16
#: the MuJoCo name of the end-effector's collision sphere
EE_GEOM = "opspace_ee_sphere"


@dataclass(frozen=True)
class Box:
    """A box fixed in the world: ``center`` (3,) [m], ``half_size`` (3,) [m], rotation
    ``R`` (3, 3) (box axes in world), Coulomb friction ``mu``."""

    center: np.ndarray
    half_size: np.ndarray
    R: np.ndarray
    mu: float

    @classmethod
    def from_entry(cls, e: dict) -> Box:
        """From a validated ``plant.obstacles`` entry (``type = "box"``)."""
        return cls(np.asarray(e["center"], dtype=float), np.asarray(e["half_size"], dtype=float),
                   pin.rpy.rpyToMatrix(np.asarray(e.get("euler", [0.0] * 3), dtype=float)),
                   float(e.get("friction", 0.5)))

    def signed_distance(self, p) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance [m] of points ``p`` (K, 3) or (3,) to the box surface (negative
        inside) and the outward unit normal (K, 3) or (3,) of the nearest surface point."""
        p = np.asarray(p, dtype=float)
        P = np.atleast_2d(p)
        local = (P - self.center) @ self.R  # box coordinates
        h = self.half_size
        qv = np.abs(local) - h
        outside = np.linalg.norm(np.maximum(qv, 0.0), axis=1)
        inside = np.minimum(qv.max(axis=1), 0.0)
        dist = outside + inside
        # normal: outside, from the nearest point; inside, the nearest face's
        near = np.clip(local, -h, h)
        n_out = local - near
        face = np.argmax(qv, axis=1)
        n_in = np.zeros_like(local)
        n_in[np.arange(len(local)), face] = np.sign(local[np.arange(len(local)), face])
        norm = np.linalg.norm(n_out, axis=1, keepdims=True)
        n_loc = np.where(norm > 1e-12, n_out / np.maximum(norm, 1e-300), n_in)
        n = n_loc @ self.R.T
        if p.ndim == 1:
            return dist[0], n[0]
        return dist, n


def boxes(entries) -> list[Box]:
    """The :class:`Box` of each validated ``plant.obstacles`` entry."""
    return [Box.from_entry(e) for e in entries or ()]


def penetration(obstacles: list[Box], radius: float, p) -> tuple[np.ndarray, np.ndarray]:
    """Of the sphere of ``radius`` [m] centred at ``p`` (K, 3): its deepest penetration [m]
    (K,) into any obstacle (``radius - distance``, <= 0 when free: minus the clearance), and
    that obstacle's outward normal (K, 3)."""
    P = np.atleast_2d(np.asarray(p, dtype=float))
    best = np.full(len(P), -np.inf)
    normal = np.zeros((len(P), 3))
    for b in obstacles:
        d, n = b.signed_distance(P)
        pen = radius - d
        better = pen > best
        best[better], normal[better] = pen[better], n[better]
    return best, normal


def add_to_spec(mujoco, spec, ee_body: str, obstacles: list[Box], radius: float) -> None:
    """Add the obstacles (world geoms), the end-effector sphere (on ``ee_body``) and one
    explicit contact pair sphere-obstacle each (the geoms themselves collide with nothing:
    a pair is where ``solreffriction`` can be set) to a ``mujoco.MjSpec`` (module
    docstring)."""
    solref, solimp = [CONTACT_TIMECONST, 1.0], [*CONTACT_SOLIMP, 0.5, 2.0]
    for i, b in enumerate(obstacles):
        quat = pin.Quaternion(b.R)
        spec.worldbody.add_geom(
            name=f"opspace_obstacle_{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
            size=b.half_size.tolist(), pos=b.center.tolist(),
            quat=[quat.w, quat.x, quat.y, quat.z], contype=0, conaffinity=0)
    if radius <= 0:
        return
    spec.body(ee_body).add_geom(name=EE_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                size=[radius, 0, 0], pos=[0.0, 0.0, 0.0], mass=0.0,
                                contype=0, conaffinity=0)
    for i, b in enumerate(obstacles):
        spec.add_pair(name=f"opspace_contact_{i}", geomname1=EE_GEOM,
                      geomname2=f"opspace_obstacle_{i}", condim=3 if b.mu > 0 else 1,
                      friction=[b.mu, b.mu, 0.0, 0.0, 0.0], solref=solref, solimp=solimp,
                      solreffriction=[FRICTION_TIMECONST, 1.0], margin=0.0, gap=0.0)


def contact_wrench(mujoco, m, d, geom: int, origin: np.ndarray) -> np.ndarray:
    """The wrench [N, N m] (6,), world-aligned, about ``origin`` (3,) [m], that the contacts
    of geom ``geom`` exert on it (MuJoCo's present ``d.contact``, ``mj_contactForce``)."""
    out = np.zeros(6)
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if c.efc_address < 0 or geom not in (c.geom1, c.geom2):
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        frame = c.frame.reshape(3, 3)  # rows: normal (geom1 -> geom2), tangents
        f = frame.T @ f6[:3]  # world: the force on geom2
        tq = frame.T @ f6[3:]
        if c.geom1 == geom:
            f, tq = -f, -tq
        out[:3] += f
        out[3:] += tq + np.cross(c.pos - origin, f)
    return out
