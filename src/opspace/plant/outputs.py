"""What every plant reports the same way, whatever its engine: the end-stop events, the
external wrench now, and the sensor's measurement. A mixin of :class:`Plant` and
:class:`MujocoPlant`; it needs ``t``, ``q``, ``qd``, ``wrench``, ``sensor`` and
``end_stops`` (an :class:`EndStops` or None)."""

from __future__ import annotations

import numpy as np

from .measurement import Measurement


class PlantOutputs:
    @property
    def events(self) -> list[dict]:
        """End-stop contact episodes so far (``{"t", "kind": "end_stop", ...}``)."""
        return self.end_stops.events if self.end_stops is not None else []

    @property
    def end_stop_hits(self) -> int:
        return self.end_stops.hits if self.end_stops is not None else 0

    def wrench_now(self) -> np.ndarray:
        """The external wrench on the end-effector now [N, N m] (6,)."""
        return self.wrench(self.t)

    def measure(self) -> Measurement:
        """The sensor's reading of the current state."""
        return self.sensor.read(self.t, self.q, self.qd, self.wrench(self.t))
