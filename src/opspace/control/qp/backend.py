"""The interface every QP backend implements: :class:`QPSolver` (``solve(qp) -> QPResult``).

A backend never raises: a library exception becomes ``status = "failed"`` with the exception in
``message``; crossed sides (``lb > ub`` or ``lbA > ubA``) give ``"infeasible"`` without calling
the library. Duals follow :mod:`opspace.control.qp.problem`'s convention
(``H x + g + y_bounds + A^T y_rows = 0``). The backends: :mod:`.daqp_solver`,
:mod:`.quadprog_solver`, :mod:`.proxsuite_solver`, by name in :mod:`.registry`.
Equations: docs/equations.md §8.8.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .problem import QP

Array = NDArray[np.float64]


@dataclass
class QPResult:
    """Outcome of one QP solve.

    Attributes
    ----------
    x : ndarray, shape (n,)
        Solution (NaN from a bare backend that failed; always finite from
        :class:`SafeQPSolver`).
    status : str
        ``"optimal"``, ``"infeasible"`` or ``"failed"``. From :class:`SafeQPSolver`, the status
        of the *original* problem; when ``fallback`` is set, ``x`` came from that stage.
    solver : str
        Backend name.
    iterations : int or None
        Backend iterations, if reported.
    message : str
        Backend message / reasons for any fallback.
    fallback : str or None
        :data:`FALLBACK_STAGES` entry that produced ``x``, or None.
    y_bounds : ndarray, shape (n,), or None
        Bound multipliers, if the backend gives them.
    y_rows : ndarray, shape (m,), or None
        Row multipliers, if the backend gives them.
    primal_violation : float
        Largest absolute bound/row violation of ``x`` on the original problem (set by
        :class:`SafeQPSolver`; NaN from a bare backend).
    """

    x: Array
    status: str
    solver: str
    iterations: int | None = None
    message: str = ""
    fallback: str | None = None
    y_bounds: Array | None = None
    y_rows: Array | None = None
    primal_violation: float = float("nan")

    @property
    def ok(self) -> bool:
        """Optimal for the original problem (no fallback)."""
        return self.status == "optimal" and self.fallback is None


class QPSolver(ABC):
    """A QP backend: ``solve(qp) -> QPResult``; never raises.

    Parameters
    ----------
    **options
        Passed to the library call (backend specific).
    """

    name: ClassVar[str] = ""

    def __init__(self, **options: Any):
        self.options = options

    def solve(self, qp: QP) -> QPResult:
        """Solve ``qp`` (see :mod:`opspace.control.qp.problem` for the form)."""
        return self.solve_arrays(qp.H, qp.g, qp.lb, qp.ub, qp.A, qp.lbA, qp.ubA)

    def solve_arrays(
        self, H: Array, g: Array, lb: Array, ub: Array, A: Array, lbA: Array, ubA: Array
    ) -> QPResult:
        """Solve the problem given as arrays.

        Parameters
        ----------
        H : ndarray, shape (n, n)
        g, lb, ub : ndarray, shape (n,)
        A : ndarray, shape (m, n)
        lbA, ubA : ndarray, shape (m,)
        """
        n = g.shape[0]
        if (lb > ub).any() or (lbA > ubA).any():
            return QPResult(
                np.full(n, np.nan), "infeasible", self.name, message="crossed sides: lower > upper"
            )
        try:
            return self._solve(H, g, lb, ub, A, lbA, ubA)
        except Exception as exc:  # noqa: BLE001 - a library failure is a result, not a crash
            return QPResult(
                np.full(n, np.nan), "failed", self.name, message=f"{type(exc).__name__}: {exc}"
            )

    @abstractmethod
    def _solve(
        self, H: Array, g: Array, lb: Array, ub: Array, A: Array, lbA: Array, ubA: Array
    ) -> QPResult:
        """Call the library (may raise; :meth:`solve_arrays` catches)."""
