"""The simulated robot (the truth): friction, delay, torque filter, saturation, integrator."""

from .delay import DelayLine
from .friction import FrictionModel, FrictionParams
from .measurement import Measurement, MeasurementOptions, Sensor
from .plant import Plant, Wrench
from .torque_filter import NAMED_FILTERS, TorqueFilter

__all__ = ["DelayLine", "FrictionModel", "FrictionParams", "Measurement", "MeasurementOptions",
           "Sensor", "Plant", "Wrench", "TorqueFilter", "NAMED_FILTERS"]
