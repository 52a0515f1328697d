"""The simulated robot (the truth): friction, delay, torque filter, saturation, end stops,
integrator."""

from .delay import DelayLine
from .end_stops import EndStops
from .friction import FrictionModel, FrictionParams
from .measurement import Measurement, MeasurementOptions, Sensor
from .plant import Plant, Wrench
from .torque_filter import NAMED_FILTERS, TorqueFilter

__all__ = ["DelayLine", "EndStops", "FrictionModel", "FrictionParams", "Measurement",
           "MeasurementOptions", "Sensor", "Plant", "Wrench", "TorqueFilter", "NAMED_FILTERS"]
