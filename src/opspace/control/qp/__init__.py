"""The QP of the equivalent control: build it (:class:`QP`), then solve it (:class:`SafeQPSolver`).

See :mod:`opspace.control.qp.problem` for the problem form and multiplier convention and
:mod:`.backend` for the interface of the backends (:mod:`.daqp_solver`, :mod:`.quadprog_solver`,
:mod:`.proxsuite_solver`, by name in :mod:`.registry`) and :mod:`.safe_solver` for the
fallback chain.
"""

from opspace.control.qp.backend import QPResult, QPSolver
from opspace.control.qp.daqp_solver import DaqpSolver
from opspace.control.qp.problem import QP
from opspace.control.qp.proxsuite_solver import ProxsuiteSolver
from opspace.control.qp.quadprog_solver import QuadprogSolver
from opspace.control.qp.registry import SOLVERS, get_solver
from opspace.control.qp.safe_solver import FALLBACK_STAGES, SafeQPSolver

__all__ = [
    "QP",
    "QPResult",
    "QPSolver",
    "DaqpSolver",
    "QuadprogSolver",
    "ProxsuiteSolver",
    "SOLVERS",
    "get_solver",
    "SafeQPSolver",
    "FALLBACK_STAGES",
]
