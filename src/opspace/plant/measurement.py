"""What the controller gets to see of the plant: re-exported from :mod:`opspace.core.measurement`
(the step contract's own module, independent of the simulator)."""

from ..core.measurement import Measurement, MeasurementOptions, Sensor

__all__ = ["Measurement", "MeasurementOptions", "Sensor"]
