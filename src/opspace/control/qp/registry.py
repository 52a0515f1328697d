"""The QP backends by name (:data:`SOLVERS`) and :func:`get_solver`."""

from __future__ import annotations

from typing import Any

from opspace.core.errors import UnknownNameError

from .backend import QPSolver
from .daqp_solver import DaqpSolver
from .proxsuite_solver import ProxsuiteSolver
from .quadprog_solver import QuadprogSolver

#: QP backends by name
SOLVERS: dict[str, type[QPSolver]] = {
    "daqp": DaqpSolver,
    "quadprog": QuadprogSolver,
    "proxsuite": ProxsuiteSolver,
}


def get_solver(name: str, **options: Any) -> QPSolver:
    """A backend instance by name.

    Parameters
    ----------
    name : str
        One of :data:`SOLVERS`.
    **options
        Backend options.

    Raises
    ------
    UnknownNameError
        For an unknown name (the message lists the known ones).
    QPError
        If the backend's library is not installed.
    """
    try:
        cls = SOLVERS[name]
    except KeyError:
        raise UnknownNameError("QP solver", name, list(SOLVERS)) from None
    return cls(**options)
