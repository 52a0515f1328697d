"""PNG plots of a result: joint and task tracking, tracking error, torques, signals."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..experiment.state_machine import State
from .metrics import tracking_error
from .result import Result

POSE_NAMES = ("x [m]", "y [m]", "z [m]", "roll [rad]", "pitch [rad]", "yaw [rad]")


def pyplot():
    """matplotlib's pyplot on the file-only Agg backend, imported where a plot is drawn (its
    import costs the command line ~0.6 s of start-up)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grid(k: int, title: str, width: float = 11.0):
    cols = 2 if k > 3 else 1
    rows = int(np.ceil(k / cols))
    fig, axes = pyplot().subplots(rows, cols, figsize=(width, 1.9 * rows + 0.8), sharex=True,
                             squeeze=False)
    fig.suptitle(title)
    axes = axes.ravel()
    for ax in axes[k:]:
        ax.set_visible(False)
    return fig, axes[:k]


def _finish(fig, axes, path: Path) -> Path:
    for ax in axes[-2:]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    pyplot().close(fig)
    return path


def plot_result(res: Result, out_dir: str | Path) -> list[Path]:
    """Write the standard plots into out_dir; return their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t, names = res.t, res.meta.get("joint_names", [f"q{i + 1}" for i in range(res.q.shape[1])])
    title = res.meta.get("name", "")
    paths = []
    has_ref = "x_ref" in res.reference
    joint_ref = has_ref and res.meta.get("reference_coordinate") == "joint"

    fig, axes = _grid(len(names), f"{title}: joint positions")
    for i, ax in enumerate(axes):
        ax.plot(t, res.q[:, i], label="q")
        if joint_ref and i in res.meta["reference_idx"]:
            j = res.meta["reference_idx"].index(i)
            ax.plot(t, res.reference["x_ref"][:, j], "--", label="ideal impedance")
        if "q_d" in res.signals:
            ax.plot(t, res.signals["q_d"][:, i], ":", label="q_d")
        ax.set_ylabel(f"{names[i]} [rad]", fontsize=8)
    axes[0].legend(fontsize=7)
    paths.append(_finish(fig, axes, out / "joints.png"))

    fig, axes = _grid(3, f"{title}: end-effector position")
    for i, ax in enumerate(axes):
        ax.plot(t, res.pose[:, i], label="x")
        if has_ref and not joint_ref and i in res.meta["reference_idx"]:
            j = res.meta["reference_idx"].index(i)
            ax.plot(t, res.reference["x_ref"][:, j], "--", label="ideal impedance")
        ax.set_ylabel(POSE_NAMES[i], fontsize=8)
    axes[0].legend(fontsize=7)
    paths.append(_finish(fig, axes, out / "task.png"))

    if has_ref:
        e = tracking_error(res)
        labels = res.meta.get("reference_names") or [
            names[i] if joint_ref else POSE_NAMES[i] for i in res.meta["reference_idx"]]
        fig, axes = _grid(e.shape[1], f"{title}: impedance tracking error x - x_ref")
        for i, ax in enumerate(axes):
            ax.plot(t, e[:, i])
            ax.set_ylabel(str(labels[i]), fontsize=8)
            ax.axhline(0.0, color="k", lw=0.5)
        paths.append(_finish(fig, axes, out / "errors.png"))

    fig, axes = _grid(len(names), f"{title}: torque command")
    for i, ax in enumerate(axes):
        ax.plot(t, res.tau_cmd[:, i], lw=0.8, label="command")
        ax.plot(t, res.tau_m[:, i], lw=0.8, alpha=0.7, label="motor")
        ax.set_ylabel(f"{names[i]} [N m]", fontsize=8)
    axes[0].legend(fontsize=7)
    paths.append(_finish(fig, axes, out / "torques.png"))

    if "sigma" in res.signals:
        paths.append(plot_phase_plane(res, out / "phase_plane.png"))

    if "state" in res.signals:
        paths.append(plot_states(res, out / "states.png"))

    for name, sig in res.signals.items():
        if name in ("q_d", "v", "state"):
            continue
        sig2 = sig.reshape(len(t), -1)
        fig, axes = _grid(sig2.shape[1], f"{title}: {name}")
        for i, ax in enumerate(axes):
            ax.plot(t, sig2[:, i], lw=0.8)
            ax.set_ylabel(f"{name}[{i}]", fontsize=8)
        paths.append(_finish(fig, axes, out / f"signal_{name}.png"))
    return paths


def plot_states(res: Result, path: Path) -> Path:
    """The experiment's state timeline (thesis fig. 6.3's states against time), with the
    robot PID's weight and its gravity share below it."""
    names = [s.name for s in State]
    t = res.t
    fig, axes = _grid(2, f"{res.meta.get('name', '')}: experiment states")
    axes[0].step(t, res.signals["state"], where="post")
    axes[0].set_yticks(range(len(names)), names, fontsize=7)
    axes[0].set_ylim(-0.5, len(names) - 0.5)
    for name in ("pid_weight", "gravity_share"):
        if name in res.signals:
            axes[1].plot(t, res.signals[name], label=name.replace("_", " "))
    axes[1].set_ylabel("robot PID", fontsize=8)
    axes[1].legend(fontsize=7)
    return _finish(fig, axes, path)


def plot_phase_plane(res: Result, path: Path) -> Path:
    """sigma vs sigma' per component (thesis figs. 3.1, 3.4); sigma' by differences."""
    sig = res.signals["sigma"].reshape(len(res.t), -1)
    dsig = np.gradient(sig, res.Ts, axis=0)
    k = sig.shape[1]
    cols = min(k, 4)
    rows = int(np.ceil(k / cols))
    fig, axes = pyplot().subplots(rows, cols, figsize=(3.0 * cols, 2.8 * rows), squeeze=False)
    fig.suptitle(f"{res.meta.get('name', '')}: sliding-variable phase plane")
    axes = axes.ravel()
    for i in range(k):
        ax = axes[i]
        ax.plot(sig[:, i], dsig[:, i], lw=0.6)
        ax.plot(sig[0, i], dsig[0, i], "go", ms=4)
        ax.plot(sig[-1, i], dsig[-1, i], "rs", ms=4)
        ax.set_xlabel(f"sigma[{i}]", fontsize=8)
        ax.set_ylabel(f"d sigma[{i}]/dt", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes[k:]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    pyplot().close(fig)
    return path
