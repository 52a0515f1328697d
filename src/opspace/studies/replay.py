"""A 3-D replay of a run as one self-contained HTML file (meshcat's three.js viewer).

:func:`write_replay` draws the arm as simple link shapes (a cylinder along each joint axis,
a rod from each joint to the next and to the end-effector, a column from the ground to the
first joint; URDF meshes are not used), the end-effector (a sphere of the scenario's
``plant.ee_radius``, or 1.5 cm, and a triad), the controller's target ``x_d`` (a green
sphere; the position coordinates that are not in the task keep their initial value), the
ideal impedance response's point when the run has one (``x_ref``, orange), the scenario's
``plant.obstacles`` (boxes, ``R = Rz(yaw) Ry(pitch) Rx(roll)``), the external force on the
end-effector as an arrow from it (``force_scale`` [m/N], 1 cm/N by default; the logged
``wrench`` includes the contact force) and a ground grid (0.1 m cells).

The file holds meshcat's viewer bundle (``meshcat/viewer/dist/main.min.js``, ~0.85 MB)
inline and the scene as msgpack-encoded meshcat commands (floats in single precision,
base64 in a JSON array) that the page feeds to ``viewer.handle_command_bytearray`` in
order, without a server, a network access or a ``fetch``: it opens offline. The animation
has one key per sampled time ``t_0 + i / fps`` (the logged sample nearest to it); the
viewer's "Animations" panel plays, pauses and scrubs it. Size: the bundle plus about
35 kB per second of run at 30 fps for a 7-joint arm (a 5 s run: 1.0 MB, measured;
asserted < 5 MB in ``tests/test_replay.py``); at most ``max_frames`` frames (a longer run
is sampled at a lower rate, said in the page's legend).
"""

from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..core.errors import OpspaceError, ScenarioError, UsageError
from ..core.rotations import rot_zyx
from ..sim.result import Result
from ..sim.scenario import Scenario

#: the most animation frames in one file (10 min at 30 fps; ~20 MB)
MAX_FRAMES = 18000
#: id of the <script type="application/json"> blocks holding the commands and the metadata
COMMANDS_ID = "opspace-replay-commands"
META_ID = "opspace-replay-meta"
#: scene-tree root of everything opspace draws
ROOT = "/opspace"

_ARM_COLORS = (0xE8A33D, 0x6F7D8C)  # alternating link colours
_JOINT_COLOR = 0x2F3640
_EE_COLOR = 0x1F77B4
_TARGET_COLOR = 0x2CA02C
_REFERENCE_COLOR = 0xFF7F0E
_FORCE_COLOR = 0xD62728
_OBSTACLE_COLOR = 0x8C6D62


class ReplayUnavailable(OpspaceError, ImportError):
    """The optional viewer package (meshcat) is not installed. One line, with the fix."""


def require_meshcat():
    """The meshcat modules used here ``(geometry, commands, animation, umsgpack)``; raise
    :class:`ReplayUnavailable` if meshcat is missing (call it before a long run)."""
    try:
        import umsgpack
        from meshcat import animation, commands, geometry
    except ImportError as exc:
        raise ReplayUnavailable(f"--replay needs meshcat ({exc}): pip install "
                                "'opspace[replay]'") from None
    return geometry, commands, animation, umsgpack


def bundle_path() -> Path:
    """The meshcat viewer bundle inlined in every replay."""
    require_meshcat()
    import meshcat

    return Path(meshcat.viewer_assets_path()) / "dist" / "main.min.js"


# -- small geometry helpers -----------------------------------------------------------------
def _align_y(v: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) taking the unit y axis (three.js cylinders) to ``v / |v|``;
    identity for ``v = 0``."""
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        return np.eye(3)
    u = np.asarray(v, dtype=float) / n
    y = np.array([0.0, 1.0, 0.0])
    c = float(y @ u)
    if c < -1.0 + 1e-12:  # opposite: half a turn about x
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(y, u)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _homogeneous(R: np.ndarray | None = None, p=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def _quaternions(Rs: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(x, y, z, w)`` (three.js order) of rotations (F, 3, 3), each
    sign chosen nearest to the previous one (a continuous track)."""
    out = np.empty((len(Rs), 4))
    for i, R in enumerate(Rs):
        out[i] = pin.Quaternion(R).normalized().coeffs()  # (x, y, z, w)
        if i and out[i] @ out[i - 1] < 0.0:
            out[i] = -out[i]
    return out


def _path_name(name: str) -> str:
    """A scene-tree path element (meshcat splits paths at "/")."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "_"


# -- sampling ---------------------------------------------------------------------------
def sample_indices(t: np.ndarray, fps: float, max_frames: int = MAX_FRAMES
                   ) -> tuple[np.ndarray, float]:
    """``(k, fps_used)``: for each frame ``i`` (time ``t[0] + i / fps_used`` up to the last
    sample) the index of the logged sample nearest to it. ``fps_used`` is ``fps``, or lower
    when the run would need more than ``max_frames`` frames."""
    t = np.asarray(t, dtype=float)
    span = float(t[-1] - t[0]) if t.size else 0.0
    if span * fps + 1 > max_frames:
        fps = (max_frames - 1) / span
    F = int(np.floor(span * fps + 1e-9)) + 1
    tf = t[0] + np.arange(F) / fps
    j = np.clip(np.searchsorted(t, tf), 1, max(len(t) - 1, 1))
    k = np.where(np.abs(t[j - 1] - tf) <= np.abs(t[j] - tf), j - 1, j) if len(t) > 1 \
        else np.zeros(F, dtype=int)
    return k.astype(int), float(fps)


# -- what to draw, from the scenario ------------------------------------------------------
def _unwrap(controller):
    """The innermost controller of a wrapper chain (ObservedWrench, Experiment: ``inner``)."""
    seen = 0
    while hasattr(controller, "inner") and seen < 10:
        controller, seen = controller.inner, seen + 1
    return controller


def target_pose(controller, model, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``(p, R)`` of the controller's op-space target ``x_d`` on its task coordinates
    ``idx`` (the other coordinates: the end-effector's at ``q0``); None for a controller
    without one (joint space)."""
    c = _unwrap(controller)
    x_d, idx = getattr(c, "x_d", None), getattr(c, "idx", None)
    if x_d is None or idx is None:
        return None
    idx = np.asarray(idx, dtype=int)
    x_d = np.asarray(x_d, dtype=float)
    if x_d.shape != idx.shape or not np.all(np.isfinite(x_d)):
        return None
    x = np.asarray(model.pose(q0), dtype=float).copy()  # (6,) x, y, z, roll, pitch, yaw
    x[idx] = x_d
    return x[:3], model.R_ref @ rot_zyx(x[3:])


def _obstacle_boxes(entries) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(center, half_size, R)`` of each ``plant.obstacles`` entry of type box."""
    boxes = []
    for i, e in enumerate(entries or ()):
        kind = e.get("type", "box")
        if kind != "box":
            raise ScenarioError(f"plant.obstacles[{i}].type", kind, "the replay draws boxes")
        boxes.append((np.asarray(e["center"], dtype=float),
                      np.asarray(e["half_size"], dtype=float),
                      pin.rpy.rpyToMatrix(np.asarray(e.get("euler", [0.0, 0.0, 0.0]),
                                                     dtype=float))))
    return boxes


# -- the scene --------------------------------------------------------------------------
class _Scene:
    """Meshcat commands in order (lowered dicts) and the animation clips."""

    def __init__(self, fps: float, n_frames: int):
        self.g, self.c, self.a, self.msgpack = require_meshcat()
        from meshcat.path import Path as MPath

        self._MPath = MPath
        self.commands: list[dict] = []
        self.anim = self.a.Animation(default_framerate=fps)
        self.fps, self.F = fps, n_frames

    def path(self, p: str):
        return self._MPath(tuple(e for e in p.split("/") if e))

    def add(self, p: str, geometry, material=None, T: np.ndarray | None = None):
        self.commands.append(self.c.SetObject(geometry, material, self.path(p)).lower())
        if T is not None:
            self.transform(p, T)

    def transform(self, p: str, T: np.ndarray):
        self.commands.append(self.c.SetTransform(np.asarray(T, dtype=float),
                                                 self.path(p)).lower())

    def prop(self, p: str, key: str, value):
        self.commands.append(self.c.SetProperty(key, value, self.path(p)).lower())

    def track(self, p: str, prop: str, jstype: str, values: np.ndarray):
        """Animate ``prop`` of the node ``p``: one value per frame (F, d)."""
        clip = self.anim.clips.setdefault(self.path(p),
                                          self.a.AnimationClip(fps=self.fps))
        clip.tracks[prop] = self.a.AnimationTrack(
            prop, jstype, frames=list(range(self.F)),
            values=np.asarray(values, dtype=float).tolist())

    def pose_track(self, p: str, pos: np.ndarray, R: np.ndarray):
        self.track(p, "position", "vector3", pos)
        self.track(p, "quaternion", "quaternion", _quaternions(R))

    def encoded(self) -> list[str]:
        """Every command, the animation last, as base64 msgpack (floats single)."""
        cmds = [*self.commands,
                self.c.SetAnimation(self.anim, play=True, repetitions=1).lower()]
        return [base64.b64encode(self.msgpack.packb(c, force_float_precision="single"))
                .decode("ascii") for c in cmds]


def _material(scene: _Scene, color: int, opacity: float = 1.0):
    return scene.g.MeshLambertMaterial(color=color, opacity=opacity)


def _joint_axes(model: pin.Model, q: np.ndarray) -> list[np.ndarray]:
    """Each joint's motion axis in its own frame (3,), index 1..njoints-1 (the angular part
    of its motion subspace for a revolute joint, the linear part for a prismatic one)."""
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    axes = [np.zeros(3)]
    for i in range(1, model.njoints):
        col = pin.getJointJacobian(model, data, i, pin.LOCAL)[:, model.joints[i].idx_v]
        a = col[3:] if np.linalg.norm(col[3:]) > 1e-9 else col[:3]
        axes.append(a / max(np.linalg.norm(a), 1e-12))
    return axes


def _grid(scene: _Scene, center_xy: np.ndarray, half: float = 1.0, cell: float = 0.1):
    c = np.round(np.asarray(center_xy) / cell) * cell
    ticks = np.arange(-half, half + cell / 2, cell)
    pts = []
    for s in ticks:
        pts += [[c[0] + s, c[1] - half, 0.0], [c[0] + s, c[1] + half, 0.0],
                [c[0] - half, c[1] + s, 0.0], [c[0] + half, c[1] + s, 0.0]]
    geom = scene.g.PointsGeometry(np.array(pts, dtype=np.float32).T)
    scene.add(f"{ROOT}/grid", scene.g.LineSegments(
        geom, scene.g.LineBasicMaterial(color=0x9A9A9A)))


def _finite_prefix(q: np.ndarray) -> tuple[np.ndarray, int | None]:
    """``q`` with every row from the first non-finite one on replaced by the last finite
    row; the index of that first row (None: all finite)."""
    bad = ~np.all(np.isfinite(q), axis=1)
    if not bad.any():
        return q, None
    k = int(np.argmax(bad))
    q = q.copy()
    q[k:] = q[k - 1] if k > 0 else 0.0
    return q, k


def write_replay(result: Result | str | Path, path: str | Path, fps: float = 30.0, *,
                 force_scale: float = 0.01, built=None, model=None, target=None,
                 obstacles=None, ee_radius: float | None = None,
                 max_frames: int = MAX_FRAMES, title: str | None = None) -> Path:
    """Write the 3-D replay of a run to ``path`` (one HTML file); return its path.

    result : the run (a :class:`Result` or its folder).
    fps : frames per second of run time [1/s]; force_scale : arrow length per newton [m/N].
    built : the scenario's built objects (``.truth`` the plant's model, ``.controller``);
        default: built again from ``result.meta["scenario"]``.
    model : the plant's :class:`~opspace.core.model.RobotModel` (instead of ``built``);
    target : ``(p (3,), R (3, 3))`` of the target marker, or None (default: the built
        controller's ``x_d``); obstacles : ``plant.obstacles`` entries and ee_radius [m]
        (default: the scenario's, if it has them).
    """
    def number(v):
        return isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v)

    if not (number(fps) and 0 < fps <= 1000):
        raise UsageError(f"fps = {fps!r}: frames per second, a number in (0, 1000]")
    if not (number(force_scale) and force_scale >= 0):
        raise UsageError(f"force_scale = {force_scale!r}: arrow length per newton [m/N], "
                         ">= 0")
    if not (isinstance(max_frames, int) and not isinstance(max_frames, bool)
            and max_frames >= 2):
        raise UsageError(f"max_frames = {max_frames!r}: an integer >= 2")
    require_meshcat()
    if isinstance(result, Result):
        res = result
    elif (Path(result) / "result.npz").is_file() and (Path(result) / "result.json").is_file():
        res = Result.load(result)
    else:
        raise UsageError(f"result = {str(result)!r}: a Result or a run folder holding "
                         "result.npz and result.json")
    sc = res.meta.get("scenario") or {}
    plant_table = sc.get("plant") or {}
    if model is None and built is None:
        if not sc:
            raise ScenarioError("model", None, "give the robot model: the result has no "
                                "scenario (meta['scenario']) to build it from")
        built = Scenario(sc).build()
    if model is None:
        model = built.truth
    q_all = np.asarray(res.q, dtype=float)
    if q_all.ndim != 2 or q_all.shape[1] != model.n or len(res.t) != len(q_all) \
            or len(q_all) == 0:
        raise ScenarioError("result.q", f"shape {q_all.shape}", f"(K, {model.n}) with K = "
                            f"len(t) = {len(res.t)} >= 1, the joints of {model.name}")
    if target is None and built is not None:
        target = target_pose(built.controller, model, q_all[0])
    if obstacles is None:
        obstacles = plant_table.get("obstacles") or []
    if ee_radius is None:
        ee_radius = float(plant_table.get("ee_radius") or 0.0)
    boxes = _obstacle_boxes(obstacles)

    k, fps_used = sample_indices(res.t, float(fps), max_frames)
    F = len(k)
    q, k_bad = _finite_prefix(q_all)
    qs = q[k]
    wrench = np.nan_to_num(np.asarray(res.wrench, dtype=float)[k, :3])

    m = pin.Model(model.model)
    d = m.createData()
    fid = model.frame_id
    nj = m.njoints
    pos = np.empty((nj, F, 3))
    rot = np.empty((nj, F, 3, 3))
    ee_p, ee_R = np.empty((F, 3)), np.empty((F, 3, 3))
    for i, qi in enumerate(qs):
        pin.forwardKinematics(m, d, qi)
        pin.updateFramePlacement(m, d, fid)
        for j in range(1, nj):
            pos[j, i], rot[j, i] = d.oMi[j].translation, d.oMi[j].rotation
        ee_p[i], ee_R[i] = d.oMf[fid].translation, d.oMf[fid].rotation

    scene = _Scene(fps_used, F)
    # segments (parent joint -> child joint origin, and last joint -> end-effector), in the
    # parent joint's frame
    segs: dict[int, list[np.ndarray]] = {j: [] for j in range(nj)}
    for j in range(1, nj):
        segs[m.parents[j]].append(np.array(m.jointPlacements[j].translation))
    ee_parent = m.frames[fid].parentJoint
    segs[ee_parent].append(np.array(m.frames[fid].placement.translation))
    reach = sum(float(np.linalg.norm(v)) for j in range(1, nj) for v in segs[j])
    r = float(np.clip(0.035 * reach, 0.008, 0.04))  # link radius [m]
    axes = _joint_axes(m, qs[0])
    names = list(m.names)
    # the column from the ground to the first joint(s) (static)
    for j in range(1, nj):
        p0 = np.array(m.jointPlacements[j].translation)
        if m.parents[j] == 0 and p0[2] > 1e-3:
            foot = np.array([p0[0], p0[1], 0.0])
            scene.add(f"{ROOT}/arm/base_{_path_name(names[j])}",
                      scene.g.Cylinder(p0[2], 1.6 * r), _material(scene, _JOINT_COLOR),
                      _homogeneous(_align_y(p0 - foot), (p0 + foot) / 2))
    arm_paths = {}
    for j in range(1, nj):
        node = f"{ROOT}/arm/{j:02d}_{_path_name(names[j])}"
        arm_paths[names[j]] = node
        if m.joints[j].nv > 0:
            scene.add(f"{node}/joint", scene.g.Cylinder(3.2 * r, 1.25 * r),
                      _material(scene, _JOINT_COLOR), _homogeneous(_align_y(axes[j])))
        for s, v in enumerate(segs[j]):
            L = float(np.linalg.norm(v))
            if L < 1e-6:
                continue
            scene.add(f"{node}/link{s}", scene.g.Cylinder(L, r),
                      _material(scene, _ARM_COLORS[j % 2]), _homogeneous(_align_y(v), v / 2))
        scene.pose_track(node, pos[j], rot[j])
    # end-effector: sphere (its collision sphere if any) and a triad
    ee_r = float(ee_radius) if ee_radius and ee_radius > 0 else 1.5 * r
    scene.add(f"{ROOT}/ee/sphere", scene.g.Sphere(ee_r), _material(scene, _EE_COLOR, 0.8))
    scene.add(f"{ROOT}/ee/triad", scene.g.triad(max(0.08, 4 * r)))
    scene.pose_track(f"{ROOT}/ee", ee_p, ee_R)
    # target (static)
    if target is not None:
        tp, tR = (np.asarray(a, dtype=float) for a in target)
        scene.add(f"{ROOT}/target/sphere", scene.g.Sphere(0.8 * ee_r),
                  _material(scene, _TARGET_COLOR, 0.6))
        scene.add(f"{ROOT}/target/triad", scene.g.triad(max(0.05, 2.5 * r)))
        scene.transform(f"{ROOT}/target", _homogeneous(tR, tp))
    # ideal impedance response's point (task coordinates with a position part)
    x_ref = res.reference.get("x_ref")
    ridx = np.asarray(res.meta.get("reference_idx", []), dtype=int)
    has_ref = (x_ref is not None and res.meta.get("reference_coordinate") == "task"
               and ridx.size and np.any(ridx < 3) and len(x_ref) == len(q_all))
    if has_ref:
        rp = ee_p.copy()
        sel = ridx < 3
        rp[:, ridx[sel]] = np.nan_to_num(np.asarray(x_ref, dtype=float)[k][:, sel])
        scene.add(f"{ROOT}/reference/sphere", scene.g.Sphere(0.6 * ee_r),
                  _material(scene, _REFERENCE_COLOR, 0.7))
        scene.track(f"{ROOT}/reference", "position", "vector3", rp)
    # obstacles (static)
    for b, (c, h, R) in enumerate(boxes):
        scene.add(f"{ROOT}/obstacles/box{b}", scene.g.Box((2 * h).tolist()),
                  _material(scene, _OBSTACLE_COLOR, 0.55), _homogeneous(R, c))
    # force arrow: from the end-effector along f, |f| force_scale long (tip included)
    f_len = np.linalg.norm(wrench, axis=1) * force_scale  # (F,) [m]
    ra = 0.6 * r
    head = 5.0 * ra
    s_head = np.clip(f_len / head, 1e-6, 1.0)
    scene.add(f"{ROOT}/force/shaft/body", scene.g.Cylinder(1.0, ra),
              _material(scene, _FORCE_COLOR), _homogeneous(p=[0.0, 0.5, 0.0]))
    scene.add(f"{ROOT}/force/head/body", scene.g.Cylinder(head, radiusTop=0.0,
                                                          radiusBottom=2.2 * ra),
              _material(scene, _FORCE_COLOR), _homogeneous(p=[0.0, head / 2, 0.0]))
    scene.pose_track(f"{ROOT}/force", ee_p, np.array([_align_y(f) for f in wrench]))
    shaft = np.maximum(f_len - s_head * head, 1e-6)
    scene.track(f"{ROOT}/force/shaft", "scale", "vector3",
                np.column_stack([np.ones(F), shaft, np.ones(F)]))
    scene.track(f"{ROOT}/force/head", "position", "vector3",
                np.column_stack([np.zeros(F), shaft, np.zeros(F)]))
    scene.track(f"{ROOT}/force/head", "scale", "vector3", np.repeat(s_head[:, None], 3, 1))
    # the ground grid (ours, 0.1 m; meshcat's own 0.5 m one hidden) and the camera
    pts = np.concatenate([pos[1:].reshape(-1, 3), ee_p]
                         + ([np.asarray(target[0], dtype=float)[None]] if target else []))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = (lo + hi) / 2
    _grid(scene, center[:2], half=max(1.0, float(np.ceil(np.max(hi - lo)))))
    scene.prop("/Grid", "visible", False)
    dist = 2.0 * max(float(np.linalg.norm(hi - lo)), 0.4)
    off = dist * np.array([1.0, -0.7, 0.55]) / np.linalg.norm([1.0, -0.7, 0.55])
    scene.transform("/Cameras/default", _homogeneous(p=center))
    # the camera's frame "rotated" is y-up: world (x, y, z) is (x, z, -y) there
    scene.prop("/Cameras/default/rotated/<object>", "position",
               [float(off[0]), float(off[2]), float(-off[1])])

    name = str(res.meta.get("name", "run"))
    t0 = float(res.t[0])
    meta = {
        "name": name, "fps": fps_used, "frames": F, "t0": t0,
        "duration": float(res.t[-1] - t0), "sample_index": k.tolist(),
        "force_scale": float(force_scale), "arm_paths": arm_paths,
        "ee_path": f"{ROOT}/ee", "ee_frame": model.ee_frame,
        "target": None if target is None else np.asarray(target[0], float).tolist(),
        "obstacles": len(boxes), "reference": bool(has_ref),
        "held_from": None if k_bad is None else float(res.t[k_bad]),
    }
    return _write_html(Path(path), scene.encoded(), meta, title or f"opspace replay: {name}")


def _legend(meta: dict) -> str:
    held = meta["held_from"]
    lines = [
        f"<b>{html.escape(meta['name'])}</b>: {meta['duration']:.3g} s, {meta['frames']} "
        f"frames at {meta['fps']:.4g} fps, played once on opening (Open Controls, top "
        "right, then Animations: play, pause, reset, time)",
        "arm: link shapes &middot; <span style='color:#1f77b4'>&#9679;</span> end-effector"
        + (" &middot; <span style='color:#2ca02c'>&#9679;</span> target x_d"
           if meta["target"] is not None else "")
        + (" &middot; <span style='color:#ff7f0e'>&#9679;</span> ideal impedance x_ref"
           if meta["reference"] else "")
        + (f" &middot; {meta['obstacles']} obstacle(s)" if meta["obstacles"] else "")
        + f" &middot; <span style='color:#d62728'>&#10148;</span> force on the end-effector, "
        f"{meta['force_scale'] * 100:g} cm/N &middot; grid 0.1 m",
    ]
    if held is not None:
        lines.append(f"<b>the state is not finite from t = {held:.4g} s: the frames after it "
                     "hold the last finite state</b>")
    return "<br>".join(lines)


def _as_json(o) -> str:
    """Compact JSON that cannot close a <script> element."""
    return json.dumps(o, separators=(",", ":")).replace("<", "\\u003c")


def _write_html(path: Path, commands: list[str], meta: dict, title: str) -> Path:
    bundle = bundle_path().read_text(encoding="utf-8")
    # inside a <script> element nothing may close it; JSON escapes "<" below, and the
    # bundle's own text is kept verbatim unless it held such a sequence
    bundle = bundle.replace("</script", "<\\/script")
    page = f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{html.escape(title)}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#opspace-legend {{ position: absolute; left: 8px; bottom: 8px; padding: 6px 10px;
  font: 13px sans-serif; background: rgba(255, 255, 255, 0.85); border-radius: 4px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="opspace-legend">{_legend(meta)}</div>
<script>
{bundle}
</script>
<script type="application/json" id="{META_ID}">{_as_json(meta)}</script>
<script type="application/json" id="{COMMANDS_ID}">{_as_json(commands)}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var opspaceCommands = JSON.parse(document.getElementById("{COMMANDS_ID}").textContent);
for (const text of opspaceCommands) {{
  const raw = atob(text);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  viewer.handle_command_bytearray(bytes);
}}
// every command handled without an exception: a headless browser's DOM dump can tell
document.body.dataset.replayApplied = String(opspaceCommands.length);
</script>
</body>
</html>
"""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path


def read_replay(path: str | Path) -> tuple[dict, list[dict]]:
    """``(meta, commands)`` of a replay file: the metadata block and every meshcat command,
    decoded (for tests and tools)."""
    _, _, _, msgpack = require_meshcat()
    text = Path(path).read_text(encoding="utf-8")

    def block(ident):
        m = re.search(rf'<script type="application/json" id="{ident}">(.*?)</script>', text,
                      re.S)
        if m is None:
            raise ValueError(f"{path}: no {ident} block: not an opspace replay")
        return json.loads(m.group(1))

    return block(META_ID), [msgpack.unpackb(base64.b64decode(c)) for c in block(COMMANDS_ID)]
