"""The ``"daqp"`` QP backend: dual active-set (``daqp.solve``, MIT); bounds are passed as its
"simple bounds" (the first ``n`` entries of its bound vectors), equalities with ``sense = 5``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .backend import QPResult, QPSolver


class DaqpSolver(QPSolver):
    """DAQP dual active-set solver (``daqp.solve``)."""

    name = "daqp"
    _STATUS: ClassVar[dict[int, tuple[str, str]]] = {
        1: ("optimal", "optimal"),
        2: ("optimal", "soft optimal"),
        -1: ("infeasible", "primal infeasible"),
        -2: ("failed", "cycling detected"),
        -3: ("failed", "unbounded"),
        -4: ("failed", "iteration limit"),
        -5: ("failed", "nonconvex problem"),
        -6: ("failed", "overdetermined initial active set (dependent equalities?)"),
    }

    def __init__(self, **options: Any):
        import daqp  # noqa: F401 - a missing daqp fails here, not at the first solve

        super().__init__(**options)

    @property
    def _daqp(self):
        """The daqp module (looked up, not held: a solver copies and pickles)."""
        import daqp

        return daqp

    def _solve(self, H, g, lb, ub, A, lbA, ubA):
        n, m = g.shape[0], A.shape[0]
        bu = np.concatenate((ub, ubA))
        bl = np.concatenate((lb, lbA))
        sense = np.zeros(n + m, dtype=np.int32)
        sense[bl == bu] = 5  # equality (fixed bounds included)
        x, _, flag, info = self._daqp.solve(
            np.ascontiguousarray(H),
            np.ascontiguousarray(g),
            np.ascontiguousarray(A),
            bu,
            bl,
            sense,
            **self.options,
        )
        status, msg = self._STATUS.get(int(flag), ("failed", f"exit flag {flag}"))
        lam = np.asarray(info.get("lam", np.zeros(n + m)), dtype=float)
        ok = status == "optimal"
        return QPResult(
            np.array(x, dtype=float) if ok else np.full(n, np.nan),
            status,
            self.name,
            iterations=int(info.get("iterations", 0)),
            message=f"daqp: {msg}",
            y_bounds=lam[:n].copy() if ok else None,
            y_rows=lam[n:].copy() if ok else None,
        )
