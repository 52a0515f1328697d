"""The 3-D replay (opspace.studies.replay): one self-contained HTML file, checked by its content.

No headless browser is installed here (nor installable offline), so the file is decoded
back (its msgpack meshcat commands) and compared with independent references: the
simulator's own logged end-effector pose, forward kinematics computed here from the logged
joints, the scenario's numbers (target, obstacles, wrench), a closed-form rotation. Where
Node.js exists, the page's own loader script is run under it with a stub viewer.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("meshcat")

from opspace.core.errors import OpspaceError, UsageError  # noqa: E402
from opspace.sim.result import Result  # noqa: E402
from opspace.sim.simulate import run_scenario  # noqa: E402
from opspace.studies.replay import (  # noqa: E402
    COMMANDS_ID,
    ReplayUnavailable,
    bundle_path,
    read_replay,
    require_meshcat,
    write_replay,
)

# float32 in the file: |x| < 2 m rounds to < 2^-23 * 2 m = 0.24 um; 1e-6 m leaves 4x margin
TOL_POS = 1e-6
# a float32 unit quaternion (error ~6e-8 per component) gives a rotation within ~3e-7
TOL_ROT = 1e-6
FPS = 30.0
# the wrench scenario, short: the constant 3-D force switches on at 0.2 s of 0.5 s
WRENCH_RUN = ("impedance_wrench", ["duration=0.5", "plant.wrench.t_on=0.2"])


@pytest.fixture(scope="module")
def wrench_run(tmp_path_factory):
    """(result, built, path, meta, commands) of the short wrench run and its replay,
    written from the saved run folder (as ``opspace run --replay`` would have it)."""
    res, built = run_scenario(*WRENCH_RUN)
    folder = tmp_path_factory.mktemp("run")
    res.save(folder)
    path = write_replay(folder, folder / "replay.html", fps=FPS)
    meta, cmds = read_replay(path)
    return res, built, path, meta, cmds


def _animations(cmds) -> dict[str, dict[str, list]]:
    """{node path: {property: [value per key]}} of the set_animation command, after
    checking that every track's keys are the frame numbers 0, 1, ... in order."""
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1 and cmds[-1] is anims[0]  # last: after every node exists
    out = {}
    for a in anims[0]["animations"]:
        tracks = {}
        for tr in a["clip"]["tracks"]:
            times = [key["time"] for key in tr["keys"]]
            assert times == list(range(len(times)))
            tracks[tr["name"].lstrip(".")] = [key["value"] for key in tr["keys"]]
        out[a["path"]] = tracks
        assert a["clip"]["fps"] == pytest.approx(anims[0]["animations"][0]["clip"]["fps"])
    return out


def _static(cmds, path: str) -> np.ndarray:
    """The 4x4 transform of a set_transform on ``path`` (meshcat sends it column-major)."""
    ms = [c["matrix"] for c in cmds if c["type"] == "set_transform" and c["path"] == path]
    assert len(ms) == 1, path
    return np.array(ms[0], dtype=float).reshape(4, 4).T


def _rot(quat_xyzw) -> np.ndarray:
    x, y, z, w = quat_xyzw
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def _nearest(t, times):
    """Index of the logged sample nearest to each time (by brute force)."""
    return np.array([int(np.argmin(np.abs(t - s))) for s in times])


# -- the file ---------------------------------------------------------------------------
def test_one_self_contained_file(wrench_run):
    """One HTML file: the viewer bundle inlined byte for byte, no resource loaded from a
    URL (no src/href, no fetch, no "://" outside the bundle), and bounded."""
    _, _, path, _, _ = wrench_run
    text = path.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    bundle = bundle_path().read_text(encoding="utf-8")
    assert bundle in text
    rest = text.replace(bundle, "")
    assert not re.search(r"\b(src|href)\s*=", rest, re.I)
    assert "://" not in rest and "fetch(" not in rest and "connect(" not in rest
    # the bundle itself names no URL but the XHTML namespace and the websocket of
    # Viewer.connect(), which the page never calls (checked above)
    assert set(re.findall(r"[a-z]+://[^\"' )]*", bundle)) <= {
        "http://www.w3.org/1999/xhtml", "ws://${location.host}`"}
    assert path.stat().st_size < len(bundle) + 200_000  # 0.5 s: well under 0.2 MB of scene


def test_one_frame_per_sampled_time(wrench_run):
    res, _, _, meta, cmds = wrench_run
    span = res.t[-1] - res.t[0]
    F = math.floor(span * FPS + 1e-9) + 1
    assert meta["frames"] == F and meta["fps"] == FPS
    anims = _animations(cmds)
    for node, tracks in anims.items():
        for prop, values in tracks.items():
            assert len(values) == F, (node, prop)
    assert meta["sample_index"] == _nearest(res.t, res.t[0] + np.arange(F) / FPS).tolist()


def test_arm_links_follow_forward_kinematics(wrench_run):
    """At the first, a middle and the last frame, every joint node's position and
    orientation equal Pinocchio's forward kinematics of the logged joints, computed here."""
    res, built, _, meta, cmds = wrench_run
    anims = _animations(cmds)
    m = built.truth.model
    d = m.createData()
    F = meta["frames"]
    ks = _nearest(res.t, res.t[0] + np.arange(F) / FPS)
    assert set(meta["arm_paths"]) == set(m.names[1:])
    for i in (0, F // 2, F - 1):
        pin.forwardKinematics(m, d, res.q[ks[i]])
        for j in range(1, m.njoints):
            tr = anims[meta["arm_paths"][m.names[j]]]
            np.testing.assert_allclose(tr["position"][i], d.oMi[j].translation, atol=TOL_POS)
            np.testing.assert_allclose(_rot(tr["quaternion"][i]), d.oMi[j].rotation,
                                       atol=TOL_ROT)


def test_end_effector_is_the_logged_pose(wrench_run):
    """The end-effector node is where the simulator logged it (pose[:, :3]) at every frame."""
    res, _, _, meta, cmds = wrench_run
    ee = np.array(_animations(cmds)[meta["ee_path"]]["position"])
    ks = _nearest(res.t, res.t[0] + np.arange(meta["frames"]) / FPS)
    np.testing.assert_allclose(ee, res.pose[ks, :3], atol=TOL_POS)


def test_target_reference_and_force_arrow(wrench_run):
    """The target is the controller's x_d (by default the initial end-effector position,
    logged at t = 0); the reference point is x_ref; the force arrow starts at the
    end-effector, points along the logged force and is 1 cm/N long, and has no length
    before the force switches on."""
    res, _, _, meta, cmds = wrench_run
    anims = _animations(cmds)
    ks = np.array(meta["sample_index"])
    np.testing.assert_allclose(_static(cmds, "/opspace/target")[:3, 3], res.pose[0, :3],
                               atol=TOL_POS)
    ref = np.array(anims["/opspace/reference"]["position"])
    np.testing.assert_allclose(ref, res.reference["x_ref"][ks], atol=TOL_POS)
    f = res.wrench[ks, :3]
    assert np.abs(f).max() > 1.0 and np.abs(f).min() == 0.0  # both phases sampled
    root = anims["/opspace/force"]
    np.testing.assert_allclose(root["position"], res.pose[ks, :3], atol=TOL_POS)
    for i, fi in enumerate(f):
        R = _rot(root["quaternion"][i])
        shaft = anims["/opspace/force/shaft"]["scale"][i][1]
        head_at = anims["/opspace/force/head"]["position"][i][1]
        head_scale = anims["/opspace/force/head"]["scale"][i][1]
        head_len = _head_length(cmds) * head_scale
        length = head_at + head_len  # the tip, along the arrow's y axis
        assert length == pytest.approx(0.01 * np.linalg.norm(fi), abs=1e-5)  # 2 x 1e-6
        assert shaft == pytest.approx(head_at, rel=1e-6)
        if np.linalg.norm(fi) > 0:
            np.testing.assert_allclose(R[:, 1], fi / np.linalg.norm(fi), atol=TOL_ROT)


def _head_length(cmds) -> float:
    (c,) = [c for c in cmds if c["type"] == "set_object"
            and c["path"] == "/opspace/force/head/body"]
    (g,) = c["object"]["geometries"]
    assert g["type"] == "CylinderGeometry" and g["radiusTop"] == 0.0  # a cone
    return float(g["height"])


def test_obstacles_from_a_hand_written_table(wrench_run, tmp_path):
    """plant.obstacles boxes (read with .get, so the scenario above has none) are drawn at
    their centre, with their size and the URDF roll-pitch-yaw R = Rz(y) Ry(p) Rx(r)
    (closed form here); plant.ee_radius sizes the end-effector's sphere."""
    res, built, _, meta0, cmds0 = wrench_run
    assert meta0["obstacles"] == 0
    assert not [c for c in cmds0 if c["path"].startswith("/opspace/obstacles")]
    rpy = (0.3, -0.2, 0.9)
    table = [{"type": "box", "center": [0.5, 0.1, 0.3], "half_size": [0.01, 0.2, 0.1],
              "euler": list(rpy), "friction": 0.5},
             {"type": "box", "center": [0.3, -0.2, 0.05], "half_size": [0.3, 0.3, 0.05]}]
    sc = {**res.meta["scenario"], "plant": {**res.meta["scenario"]["plant"],
                                            "obstacles": table, "ee_radius": 0.02}}
    res2 = Result(**{k: getattr(res, k) for k in ("t", "q", "qd", "tau_cmd", "tau_m", "pose",
                                                   "wrench", "ctrl_time")},
                  reference=res.reference, meta={**res.meta, "scenario": sc})
    meta, cmds = read_replay(write_replay(res2, tmp_path / "r.html", built=built))
    assert meta["obstacles"] == 2
    r, p, y = rpy
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    for b, R_expected in ((0, Rz @ Ry @ Rx), (1, np.eye(3))):
        T = _static(cmds, f"/opspace/obstacles/box{b}")
        np.testing.assert_allclose(T[:3, :3], R_expected, atol=1e-6)
        np.testing.assert_allclose(T[:3, 3], table[b]["center"], atol=TOL_POS)
        (c,) = [c for c in cmds if c["type"] == "set_object"
                and c["path"] == f"/opspace/obstacles/box{b}"]
        (g,) = c["object"]["geometries"]
        np.testing.assert_allclose([g["width"], g["height"], g["depth"]],
                                   2 * np.array(table[b]["half_size"]), atol=TOL_POS)
    (c,) = [c for c in cmds if c["type"] == "set_object" and c["path"] == "/opspace/ee/sphere"]
    assert c["object"]["geometries"][0]["radius"] == pytest.approx(0.02, abs=1e-7)


# -- synthetic runs: size, long runs, non-finite states, errors ---------------------------
def _synthetic(model, seconds: float, Ts: float = 1e-3) -> Result:
    """A smooth made-up run of ``model`` (no scenario in its meta)."""
    t = np.arange(int(round(seconds / Ts)) + 1) * Ts
    q = 0.5 * np.sin(np.outer(t, np.arange(1, model.n + 1)) * 0.7)
    z = np.zeros_like(q)
    w = np.zeros((len(t), 6))
    w[:, 0] = 5.0 * np.sin(t)
    pose = np.array([model.pose(qi) for qi in q])
    return Result(t=t, q=q, qd=z, tau_cmd=z, tau_m=z, pose=pose, wrench=w,
                  ctrl_time=np.zeros_like(t), meta={"Ts": Ts, "name": "synthetic"})


def test_size_of_a_5_s_run(yumi, tmp_path):
    """The stated bound: a 5 s run of the 7-joint arm at 30 fps is under 5 MB (measured
    1.0 MB: the 0.85 MB bundle and ~30 kB of scene per second)."""
    path = write_replay(_synthetic(yumi, 5.0), tmp_path / "r.html", model=yumi)
    meta, _ = read_replay(path)
    assert meta["frames"] == 151
    assert path.stat().st_size < 5e6


def test_long_run_is_sampled_within_max_frames(yumi, tmp_path):
    meta, cmds = read_replay(write_replay(_synthetic(yumi, 2.0), tmp_path / "r.html",
                                          model=yumi, fps=60, max_frames=21))
    assert meta["frames"] == 21 and meta["fps"] == pytest.approx(10.0)
    assert all(len(v) == 21 for tr in _animations(cmds).values() for v in tr.values())


def test_non_finite_state_is_held(yumi, tmp_path):
    """A diverged run: the frames from the first non-finite state on hold the last finite
    one (every number in the file finite), and the page says so."""
    res = _synthetic(yumi, 1.0)
    res.q[600:, 2] = np.nan
    path = write_replay(res, tmp_path / "r.html", model=yumi)
    meta, cmds = read_replay(path)
    assert meta["held_from"] == pytest.approx(0.6)
    anims = _animations(cmds)
    vals = np.concatenate([np.ravel(v) for tr in anims.values() for v in tr.values()])
    assert np.all(np.isfinite(vals))
    ee = np.array(anims[meta["ee_path"]]["position"])
    np.testing.assert_allclose(ee[-1], yumi.position(res.q[599]), atol=TOL_POS)
    assert "not finite from t = 0.6 s" in path.read_text(encoding="utf-8")


@pytest.mark.parametrize("kw, word", [({"fps": 0}, "fps"), ({"fps": float("nan")}, "fps"),
                                      ({"fps": True}, "fps"),
                                      ({"force_scale": -1.0}, "force_scale"),
                                      ({"max_frames": 1}, "max_frames")])
def test_bad_options_are_one_line_errors(yumi, tmp_path, kw, word):
    with pytest.raises(UsageError) as e:
        write_replay(_synthetic(yumi, 0.1), tmp_path / "r.html", model=yumi, **kw)
    assert str(e.value).startswith(f"{word} = ") and "\n" not in str(e.value)
    assert not (tmp_path / "r.html").exists()


def test_not_a_run_folder_is_a_one_line_error(tmp_path):
    with pytest.raises(UsageError, match="result.npz") as e:
        write_replay(tmp_path / "nothing", tmp_path / "r.html")
    assert str(e.value).startswith("result = ") and "\n" not in str(e.value)


def test_no_scenario_and_no_model_is_a_one_line_error(yumi, tmp_path):
    with pytest.raises(OpspaceError, match="model") as e:
        write_replay(_synthetic(yumi, 0.1), tmp_path / "r.html")
    assert "\n" not in str(e.value)


def test_missing_meshcat_names_the_fix(monkeypatch):
    monkeypatch.setitem(sys.modules, "meshcat", None)  # import meshcat -> ImportError
    with pytest.raises(ReplayUnavailable, match=r"pip install 'opspace\[replay\]'") as e:
        require_meshcat()
    assert isinstance(e.value, ImportError) and "\n" not in str(e.value)


@pytest.mark.skipif(shutil.which("node") is None, reason="Node.js not installed")
def test_page_scripts_run_under_node(wrench_run, tmp_path):
    """The inlined bundle parses (node --check), and the page's loader, run with a stub
    viewer, hands over every command's bytes in order, equal to the bytes decoded here."""
    _, _, path, _, _ = wrench_run
    text = path.read_text(encoding="utf-8")
    scripts = re.findall(r"<script>\n(.*?)</script>", text, re.S)
    assert len(scripts) == 2  # the bundle, the loader
    bundle_js = tmp_path / "bundle.js"
    bundle_js.write_text(scripts[0], encoding="utf-8")
    subprocess.run(["node", "--check", str(bundle_js)], check=True, timeout=60)
    blob = re.search(rf'id="{COMMANDS_ID}">(.*?)</script>', text, re.S).group(1)
    stub = (
        "const sent = [];\n"
        "global.MeshCat = {Viewer: function () {\n"
        "  this.handle_command_bytearray = (b) => sent.push(Buffer.from(b).toString('hex'));"
        "}};\n"
        "global.document = {body: {dataset: {}}, getElementById: (id) => id === "
        "'meshcat-pane' ? {} : "
        f"{{textContent: require('fs').readFileSync({str(tmp_path / 'c.json')!r}, 'utf8')}}}};\n"
        + scripts[1] + "\nconsole.log(JSON.stringify(sent));\n"
        "if (document.body.dataset.replayApplied !== String(sent.length)) process.exit(3);\n")
    (tmp_path / "c.json").write_text(blob, encoding="utf-8")
    (tmp_path / "loader.js").write_text(stub, encoding="utf-8")
    out = subprocess.run(["node", str(tmp_path / "loader.js")], check=True, timeout=60,
                         capture_output=True, text=True).stdout
    import base64
    import json

    expected = [base64.b64decode(c).hex() for c in json.loads(blob)]
    assert json.loads(out) == expected


def test_opspace_run_replay_writes_the_file(tmp_path):
    from opspace.cli.commands import main

    assert main(["run", "impedance_wrench", "--duration", "0.1", "--out", str(tmp_path),
                 "--quiet", "--no-plots", "--replay"]) == 0
    meta, commands = read_replay(tmp_path / "replay.html")
    assert commands and (tmp_path / "result.npz").is_file()


def _browser() -> str | None:
    for name in ("chromium-headless-shell", "chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.skipif(_browser() is None, reason="no headless browser installed (.ci/run "
                    "installs Debian's chromium-headless-shell where it can)")
def test_a_real_headless_browser_renders_the_replay(tmp_path):
    """The file in a real browser (software WebGL): every command is handled without an
    exception (the page marks the body with their count) and the arm is drawn (pixels of the
    links' orange, which neither the sky, the grid nor the legend has)."""
    import matplotlib.image as mpimg

    from opspace.cli.commands import main

    assert main(["run", "impedance_wrench", "--duration", "0.1", "--out", str(tmp_path),
                 "--quiet", "--no-plots", "--replay"]) == 0
    page = tmp_path / "replay.html"
    _, commands = read_replay(page)
    flags = [_browser(), "--headless", "--no-sandbox", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", "--window-size=800,600",
             "--virtual-time-budget=3000"]
    dom = subprocess.run([*flags, "--dump-dom", page.as_uri()], capture_output=True,
                         text=True, timeout=120)
    assert f'data-replay-applied="{len(commands)}"' in dom.stdout
    shot = tmp_path / "shot.png"
    subprocess.run([*flags, f"--screenshot={shot}", page.as_uri()], capture_output=True,
                   timeout=120)
    img = mpimg.imread(shot)[..., :3]
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    orange = (r > 0.8) & (g > 0.5) & (g < 0.8) & (b < 0.35)
    # measured 971 px at 800x600 on this arm; 200 leaves room for another GL rasteriser
    assert orange.sum() > 200
