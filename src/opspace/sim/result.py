"""Result of a simulation: arrays + metadata, saved as ``result.npz`` + ``result.json``."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ARRAYS = ("t", "q", "qd", "tau_cmd", "tau_m", "pose", "wrench", "ctrl_time")


@dataclass
class Result:
    """Logged run. K control steps, n joints.

    t (K,) [s]; q, qd (K, n) true joint state at each step [rad, rad/s]; tau_cmd (K, n) the
    controller's command [N m]; tau_m (K, n) mean motor torque over the step [N m];
    pose (K, 6) true end-effector ``x, y, z`` [m] and Euler angles [rad]; wrench (K, 6) the
    external wrench [N, N m]; ctrl_time (K,) wall time of each controller step [s] (in
    a compiled period, :mod:`opspace.sim.fused`, the compiled step's own, without a Python call);
    signals: controller internals by name, (K, ...); reference: the ideal impedance
    response by name (e.g. ``x_ref``); meta: everything else (JSON-serialisable).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau_cmd: np.ndarray
    tau_m: np.ndarray
    pose: np.ndarray
    wrench: np.ndarray
    ctrl_time: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    reference: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    #: the exception that stopped the run (a programming error), kept for re-raising; not
    #: saved (its traceback is in the "error" event)
    error: BaseException | None = field(default=None, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return bool(self.meta.get("success", True))

    @property
    def Ts(self) -> float:
        return float(self.meta["Ts"])

    def save(self, out_dir: str | Path) -> tuple[Path, Path]:
        """Write ``result.npz`` and ``result.json`` into out_dir; return both paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        arrays = {k: getattr(self, k) for k in ARRAYS}
        arrays.update({f"signal.{k}": v for k, v in self.signals.items()})
        arrays.update({f"reference.{k}": v for k, v in self.reference.items()})
        npz = out / "result.npz"
        np.savez_compressed(npz, **arrays)
        js = out / "result.json"
        js.write_text(json.dumps(self.meta, indent=2, default=_jsonable) + "\n")
        return npz, js

    @classmethod
    def load(cls, out_dir: str | Path) -> Result:
        out = Path(out_dir)
        with np.load(out / "result.npz") as z:
            data = {k: z[k] for k in z.files}
        meta = json.loads((out / "result.json").read_text())
        signals = {k[7:]: v for k, v in data.items() if k.startswith("signal.")}
        reference = {k[10:]: v for k, v in data.items() if k.startswith("reference.")}
        return cls(**{k: data[k] for k in ARRAYS}, signals=signals, reference=reference,
                   meta=meta)


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")
