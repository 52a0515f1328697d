"""The program on the robot's side of the world.

The real-time runtime: any controller against a robot through a driver
(:class:`RobotDriver`; :class:`UdpRobotDriver` over the UDP link of :mod:`.link`), with
deadline monitoring, a watchdog, torque and torque-rate limits, a measured delay and a safe
hold (:class:`RealtimeRunner`, :class:`RuntimeSupervisor`), and the simulated robot behind
that link (:class:`RobotServer`). The chapter-6 experiment it runs (the state machine, the
fault monitor, the move to the start pose) is :mod:`opspace.experiment`.
"""

from .driver import DriverState, RobotDriver, UdpRobotDriver
from .limits import RuntimeLimits, TorqueLimiter
from .realtime import RealtimeRunner
from .robot_server import LinkFaults, RobotServer
from .supervisor import RuntimeSupervisor

__all__ = ["RobotDriver", "DriverState", "UdpRobotDriver", "RealtimeRunner", "RuntimeLimits",
           "RuntimeSupervisor", "TorqueLimiter", "RobotServer", "LinkFaults"]
