"""The contact study: measurements on MuJoCo runs with obstacles, each a
function of a scenario returning a dict of numbers (the tests assert on them,
``tools/contact_report.py`` writes them and their plots).

* :func:`wall_press`: the target a known depth behind a wall; the steady normal force
  against ``K * depth``, the force's ripple and the contact's bounces.
* :func:`wiping`: the target below a table's surface and to the side: the arm slides along
  the table pressing; the normal force's band while it slides, the friction ratio.
* :func:`collision_detection`: a wall the controller does not know about in the path of a
  free motion; when the collision detector on the momentum observer fires after the first
  contact.
* :func:`collision_over_link`: the same in real time, the controller (with its collision
  reflex) over the UDP link against the robot server simulating the MuJoCo plant: when the
  reflex reacts after the first contact the measured states show.

Everything is computed after the run from the :class:`~opspace.sim.result.Result` (``q``,
``pose``, ``wrench``: the contact wrench MuJoCo exerts on the end-effector) and the
obstacle geometry (:mod:`opspace.plant.contact`): the penetration is the geometry's own
(sphere centre to box), not MuJoCo's.
"""

from __future__ import annotations

import numpy as np

from ..control.collision_detector import detect
from ..control.collision_reflex import CollisionReflex
from ..plant.contact import Box, boxes, penetration
from ..runtime.driver import UdpRobotDriver
from ..runtime.limits import RuntimeLimits
from ..runtime.realtime import RealtimeRunner
from ..runtime.session import ServerProcess, controller_factory, load_for_link, result_from_log
from ..sim.simulate import run_scenario
from ..sim.verdict import assess


def _reflex_of(controller) -> CollisionReflex | None:
    """The collision reflex among ``controller`` and the controllers it wraps (``inner``)."""
    while controller is not None and not isinstance(controller, CollisionReflex):
        controller = controller.__dict__.get("inner")
    return controller


def _run(scenario: str, overrides=()):
    res, built = run_scenario(scenario, list(overrides))
    p = res.meta["scenario"]["plant"]
    obstacles, radius = boxes(p["obstacles"]), float(p["ee_radius"])
    return res, built, obstacles, radius


def contact_channels(res, obstacles: list[Box], radius: float) -> dict[str, np.ndarray]:
    """Per logged step: ``penetration`` [m] (K,) (< 0: the clearance), the obstacle's
    outward ``normal`` (K, 3), the ``normal_force`` [N] (K,) (the contact force along the
    normal, > 0 pushing the end-effector out), the ``tangential_force`` [N] (K,)."""
    pen, n = penetration(obstacles, radius, res.pose[:, :3])
    f = res.wrench[:, :3]
    fn = np.einsum("ki,ki->k", f, n)
    ft = np.linalg.norm(f - fn[:, None] * n, axis=1)
    return {"penetration": pen, "normal": n, "normal_force": fn, "tangential_force": ft}


def _stiffness_along(built, n: np.ndarray) -> float:
    """``n^T K n`` [N/m] of the controller's diagonal position stiffness (x, y, z)."""
    c = built.controller
    K = np.zeros(3)
    idx = list(np.asarray(c.idx))
    for axis in range(3):
        if axis in idx:
            K[axis] = float(np.asarray(c.K)[idx.index(axis)])
    return float(n @ (K * n))


def _target(built) -> np.ndarray:
    c = built.controller
    x = np.full(3, np.nan)
    for i, axis in enumerate(np.asarray(c.idx)):
        if axis < 3:
            x[axis] = float(np.asarray(c.x_d)[i])
    return x


def _pressed(scenario: str, overrides):
    """A run pressing its target into the scenario's first obstacle: ``(result, built,
    contact channels, x_d (3,), depth [m] of the target's sphere in the obstacle, the
    obstacle's normal there (3,), the impedance's stiffness along it [N/m], the obstacle)``."""
    res, built, obstacles, radius = _run(scenario, overrides)
    ch = contact_channels(res, obstacles[:1], radius)
    x_d = _target(built)
    depth, n_d = penetration(obstacles[:1], radius, x_d)
    depth, n_d = float(depth[0]), n_d[0]
    return res, built, ch, x_d, depth, n_d, _stiffness_along(built, n_d), obstacles[0]


#: a contact start later than this after the first [s] is a re-contact (the contact did
#: not settle): the first touch may bounce once or twice within it
SETTLE_TIME = 0.2


def _late_starts(starts: list[float], settle: float = SETTLE_TIME) -> int:
    """How many contact starts come ``settle`` [s] or more after the first."""
    return sum(t >= starts[0] + settle for t in starts) if starts else 0


def wall_press(scenario: str = "contact_wall_press", overrides=(), window: float = 0.5) -> dict:
    """Press the target ``depth`` behind a wall (the scenario's first obstacle): the steady
    normal force (mean over the last ``window`` [s]) against ``K depth`` (``depth`` the
    target's penetration of the sphere into the wall, ``K`` the stiffness along the wall's
    normal), and against ``K (x_d - x) . n`` (the impedance's own law at the position
    reached); its ripple (std and peak-to-peak in the window); the contact's starts (more
    than one: it bounced; ``contact_starts_late``: those :data:`SETTLE_TIME` or more after
    the first, re-contacts); the largest penetration."""
    res, built, ch, x_d, depth, n_d, K_n, surface = _pressed(scenario, overrides)
    t = res.t
    last = t >= t[-1] - window
    fn = ch["normal_force"]
    f_ss = float(fn[last].mean())
    x_ss = res.pose[last, :3].mean(axis=0)
    f_law = float(K_n * (x_ss - x_d) @ n_d)  # K (x - x_d) along the normal: h at rest
    starts = [e["t"] for e in res.meta.get("events", []) if e.get("kind") == "contact"
              and e.get("state") == "start"]
    ends = [e["t"] for e in res.meta.get("events", []) if e.get("kind") == "contact"
            and e.get("state") == "end"]
    return {
        "success": bool(res.success), "duration": float(t[-1]),
        "depth": depth, "K_normal": K_n, "force_expected": K_n * depth,
        "target": x_d.tolist(), "normal": n_d.tolist(), "force_steady": f_ss,
        "force_error": abs(f_ss - K_n * depth) / (K_n * depth),
        "force_law": f_law, "force_law_error": abs(f_ss - f_law) / abs(f_law),
        "force_std": float(fn[last].std()), "force_ptp": float(np.ptp(fn[last])),
        "force_peak": float(fn.max()),
        "penetration_steady": float(ch["penetration"][last].mean()),
        "penetration_max": float(ch["penetration"].max()),
        "contact_starts": len(starts), "contact_ends": len(ends),
        "contact_starts_late": _late_starts(starts),
        "first_contact": starts[0] if starts else None,
        "_result": res, "_channels": ch,
    }


def wiping(scenario: str = "contact_wiping", overrides=(), speed_min: float = 0.01,
           settle: float = 0.1) -> dict:
    """Slide along a table (the scenario's first obstacle) pressing: over the sliding phase
    (in contact for ``settle`` [s] or more, tangential speed > ``speed_min`` [m/s]), the
    normal force's mean, std, min and max against ``K depth``, the friction ratio
    ``|f_t| / f_n`` against the table's ``mu``; the distance slid, the contact losses (all,
    and those after the first ``settle`` [s] of contact), the re-contacts
    (``contact_starts_late``, as :func:`wall_press`)."""
    res, built, ch, x_d, depth, n_d, K_n, surface = _pressed(scenario, overrides)
    t, x = res.t, res.pose[:, :3]
    v = np.gradient(x, t, axis=0)
    v_t = np.linalg.norm(v - (v @ n_d)[:, None] * n_d, axis=1)
    ev = [e for e in res.meta.get("events", []) if e.get("kind") == "contact"]
    starts = [e["t"] for e in ev if e["state"] == "start"]
    first = starts[0] if starts else np.inf
    sliding = (t >= first + settle) & (v_t > speed_min) & (ch["penetration"] > 0)
    fn, ft = ch["normal_force"], ch["tangential_force"]
    out = {"success": bool(res.success), "duration": float(t[-1]), "depth": depth,
           "target": x_d.tolist(), "normal": n_d.tolist(), "K_normal": K_n,
           "force_expected": K_n * depth, "mu": surface.mu,
           "first_contact": starts[0] if starts else None,
           "contact_starts": len(starts), "contact_starts_late": _late_starts(starts),
           "contact_ends": sum(e["state"] == "end" for e in ev),
           "contact_ends_after_settle": sum(e["state"] == "end" and e["t"] >= first + settle
                                            for e in ev),
           "sliding_time": float(sliding.sum() * res.Ts),
           "slid": float(np.linalg.norm(x[-1] - x[0] - ((x[-1] - x[0]) @ n_d) * n_d)),
           "_result": res, "_channels": ch, "_sliding": sliding}
    if sliding.any():
        s = sliding
        out.update(force_mean=float(fn[s].mean()), force_std=float(fn[s].std()),
                   force_min=float(fn[s].min()),
                   force_max=float(fn[s].max()),
                   force_band=float(max(fn[s].max() - K_n * depth, K_n * depth - fn[s].min())
                                    / (K_n * depth)),
                   friction_ratio=float(np.median(ft[s] / fn[s])),
                   speed_max=float(v_t[s].max()))
    return out


def collision_detection(scenario: str = "contact_collision", overrides=(),
                        threshold: float = 5.0, K_O: float = 50.0, bias_time: float = 0.1,
                        dwell: int = 2) -> dict:
    """An unexpected collision: the :class:`~opspace.control.collision_detector.
    CollisionDetector` (its arguments) on the controller's own model, run on the logged
    ``q, qd, tau_m``; the detection's delay after the first contact (the plant's contact
    event), the true contact force then, and the detector's force estimate (K, 3). With the
    scenario's collision reflex (``[collision]``) also when it reacted in the loop, its delay
    after the first contact, and the contact's starts and force after it."""
    res, built, obstacles, radius = _run(scenario, overrides)
    ch = contact_channels(res, obstacles, radius)
    det, f_est = detect(built.belief, res.t, res.q, res.qd, res.tau_m, K_O=K_O,
                        threshold=threshold, bias_time=bias_time, dwell=dwell)
    starts = [e["t"] for e in res.meta.get("events", []) if e.get("kind") == "contact"
              and e.get("state") == "start"]
    first = starts[0] if starts else None
    delay = None if first is None or det.detected is None else det.detected - first
    k_first = None if first is None else int(np.searchsorted(res.t, first - 1e-9))
    x_d = _target(built)
    depth, n_d = penetration(obstacles[:1], radius, x_d) if obstacles else (None, None)
    reflex = _reflex_of(built.controller)
    reacted = None if reflex is None else reflex.reacted
    k_react = None if reacted is None else int(np.searchsorted(res.t, reacted - 1e-9))
    return {"success": bool(res.success), "duration": float(res.t[-1]),
            "verdict": assess(res, res.meta["metrics"])["verdict"],
            "reaction": None if reflex is None else reflex.reaction, "reacted": reacted,
            "reaction_delay": None if first is None or reacted is None else reacted - first,
            "contact_starts": len(starts),
            "force_after_reaction": None if k_react is None else float(
                ch["normal_force"][k_react:].max()),
            "force_final": float(ch["normal_force"][-1]),
            "target": x_d.tolist(),
            "depth": None if depth is None else float(depth[0]),
            "normal": None if n_d is None else n_d[0].tolist(), "threshold": threshold,
            "K_O": K_O, "first_contact": first,
            "detected": det.detected, "delay": delay,
            "false_alarm": det.detected is not None and (first is None
                                                          or det.detected < first),
            "impact_speed": None if k_first is None else float(np.linalg.norm(
                np.gradient(res.pose[:, :3], res.t, axis=0)[max(k_first - 1, 0)])),
            "force_peak": float(ch["normal_force"].max()),
            "events": det.events, "_result": res, "_channels": ch, "_force_est": f_est}


def collision_over_link(scenario: str = "contact_collision", duration: float = 0.6,
                        warmup: int = 100, deadline: float = 0.002) -> dict:
    """The collision reflex in the real-time runtime: ``scenario``'s controller at its rate
    over the UDP link (127.0.0.1) against the robot server, in its own process, simulating
    the scenario's MuJoCo plant with its obstacles, for ``duration`` [s] of control after
    ``warmup`` periods. The first contact is the first measured state (the ones the
    controller stepped on, over the link) whose sphere penetrates an obstacle; the reaction
    is the reflex's detection, on the same states' clock. Returns the run's end, safe hold,
    missed deadlines, the first contact and the reaction [s] and their difference."""
    sc, ov = load_for_link(scenario, [], None)
    make = controller_factory(sc, ov)
    with ServerProcess(duration + 20.0, scenario, [], None, None, None) as sp:
        runner = RealtimeRunner(UdpRobotDriver(sp.address), make, duration,
                                limits=RuntimeLimits(deadline=deadline), delay="measured",
                                warmup=warmup)
        try:
            runner.run()
        finally:
            server = sp.report()
    res = result_from_log(runner, sc)
    p = sc.data["plant"]
    pen, _ = penetration(boxes(p["obstacles"]), float(p["ee_radius"]), res.pose[:, :3])
    first = float(res.t[int(np.argmax(pen > 0))]) if (pen > 0).any() else None
    reflex = _reflex_of(runner.sup.c)
    reacted = None if reflex is None else reflex.reacted
    r = runner.report
    return {"ended": r["ended"], "safe_hold": r["safe_hold"],
            "missed_deadlines": r["missed_deadlines"], "periods": r["periods"],
            "first_contact": first, "reacted": reacted,
            "reaction": None if reflex is None else reflex.reaction,
            "reaction_delay": None if first is None or reacted is None else reacted - first,
            "penetration_max": float(pen.max()),
            "server_hold_drift": None if server is None else server.get("hold_drift_rad")}
