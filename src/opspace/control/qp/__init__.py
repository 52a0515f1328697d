"""The QP of the equivalent control: build it (:class:`QP`), then solve it (:class:`SafeQPSolver`).

See :mod:`opspace.control.qp.problem` for the problem form and multiplier convention and
:mod:`opspace.control.qp.solvers` for the backends and the fallback chain.
"""

from opspace.control.qp.problem import QP
from opspace.control.qp.solvers import (
    FALLBACK_STAGES,
    SOLVERS,
    DaqpSolver,
    ProxsuiteSolver,
    QPResult,
    QPSolver,
    QuadprogSolver,
    SafeQPSolver,
    get_solver,
)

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
