"""opspace: robust operational-space impedance control of robot manipulators, in simulation.

Main entry points: :func:`opspace.scenario.load_scenario`, :func:`opspace.simulate.simulate`,
:class:`opspace.model.RobotModel`, :class:`opspace.plant.Plant`.
"""

__version__ = "0.1.0"
