"""Controller interface: ``step(measurement) -> torque`` once per control period."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..model import RobotModel
from ..plant.measurement import Measurement


class Controller(ABC):
    """Maps a measurement to a joint torque command [N m] (n,), on its *own* model.

    Subclasses declare the internal signals they expose for logging in ``signal_shapes``
    (name -> shape) and write their current values into ``self.signals`` at every step.
    """

    name = "controller"

    def __init__(self, model: RobotModel, Ts: float):
        self.model, self.Ts, self.n = model, float(Ts), model.n
        self.signals: dict[str, np.ndarray] = {}

    def signal_shapes(self) -> dict[str, tuple[int, ...]]:
        return {}

    @abstractmethod
    def reset(self, meas: Measurement) -> None:
        """Initialise the controller's state from the first measurement."""

    @abstractmethod
    def step(self, meas: Measurement) -> np.ndarray:
        """This period's torque command [N m] (n,)."""
