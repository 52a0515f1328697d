"""What the simulation loop needs of a plant, and nothing more: :class:`PlantProtocol`.

:func:`opspace.sim.simulate.simulate` talks to its plant only through these members, so any
engine that provides them can be the truth of a run: the own :class:`opspace.plant.Plant`
(Pinocchio, RK4 / Rosenbrock-W) and :class:`opspace.plant.mujoco_plant.MujocoPlant`
(MuJoCo, from the same URDF) both do (``tests/test_mujoco_plant.py`` checks it with
``isinstance``, the protocol being runtime-checkable).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from .measurement import Measurement
from .mujoco_plant import MujocoPlant
from .plant import Plant

if TYPE_CHECKING:
    from ..core.model import RobotModel


@runtime_checkable
class PlantProtocol(Protocol):
    """A simulated robot driven by a torque command, one control period per call.

    Attributes
    ----------
    Ts : control period [s]; n : number of joints.
    t : the present time [s] (``k Ts`` after ``k`` calls of :meth:`advance`).
    q, qd : the true joint positions [rad] and velocities [rad/s] (n,) now.
    tau_m : the mean motor torque [N m] (n,) over the last period (what reached the joints
        after delay, filter and saturation).
    events : what happened in the plant, a list of dicts with at least ``"t"`` and
        ``"kind"`` (e.g. ``{"t", "kind": "end_stop", "joint", "side", "q"}``); cleared by
        :meth:`reset`.
    model : the true :class:`~opspace.core.model.RobotModel` (the loop logs the end-effector pose
        and the run's metadata from it; the controller never sees it).
    """

    Ts: float
    n: int
    t: float
    q: np.ndarray
    qd: np.ndarray
    tau_m: np.ndarray
    model: RobotModel

    @property
    def events(self) -> list[dict]: ...

    def reset(self) -> None:
        """Back to the initial state (time 0, torque channel as at the start, no events)."""

    def measure(self) -> Measurement:
        """What the controller sees now (the sensor's reading of the true state)."""

    def advance(self, tau_cmd: np.ndarray) -> None:
        """Apply this period's torque command (n,) and integrate over one period ``Ts``."""

    def wrench_now(self) -> np.ndarray:
        """The external wrench on the end-effector now [N, N m] (6,), world-aligned."""


#: the engines a scenario can choose (``plant.engine``)
ENGINES = ("own", "mujoco")


def make_plant(engine: str, model: RobotModel, Ts: float, substeps: int, *,
               urdf=None, **kw) -> PlantProtocol:
    """The plant of ``engine`` ("own": :class:`~opspace.plant.Plant`; "mujoco":
    :class:`~opspace.plant.mujoco_plant.MujocoPlant` from ``urdf``, the file ``model`` was
    loaded from), with :class:`~opspace.plant.Plant`'s keyword arguments ``kw``."""
    if engine == "own":
        return Plant(model, Ts, substeps, **kw)
    if engine == "mujoco":
        return MujocoPlant(model, Ts, substeps, urdf=urdf, **kw)
    raise ValueError(f"plant engine {engine!r}: one of {', '.join(ENGINES)}")
