"""The simulated robot (the truth): friction, delay, torque filter, saturation, end stops,
integrator;
the MuJoCo engine behind the same protocol (:mod:`opspace.plant.protocol`)."""

from ..core.friction import FrictionModel, FrictionParams
from ..core.torque_filter import NAMED_FILTERS, TorqueFilter
from .delay import DelayLine
from .end_stops import EndStops
from .measurement import Measurement, MeasurementOptions, Sensor
from .mujoco_plant import MujocoPlant
from .plant import Plant, Wrench
from .protocol import ENGINES, PlantProtocol, make_plant

__all__ = ["DelayLine", "EndStops", "FrictionModel", "FrictionParams", "Measurement",
           "MeasurementOptions", "Sensor", "Plant", "Wrench", "TorqueFilter", "NAMED_FILTERS",
           "PlantProtocol", "MujocoPlant", "make_plant", "ENGINES"]
