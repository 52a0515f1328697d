"""The ``"proxsuite"`` QP backend: ProxQP dense (``proxsuite.proxqp.dense.solve``, BSD-2),
equalities as ``A x = b``, inequality rows as ``l <= C x <= u``, bounds as its box
constraints; ``eps_abs = 1e-9`` and a checked duality gap ``<= 1e-9 + 1e-13 * (its largest
term)``. An iterative method: it may stop at its iteration limit (``"failed"``), which
:class:`~opspace.control.qp.safe_solver.SafeQPSolver` handles as a failure.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from opspace.core.errors import QPError

from .backend import QPResult, QPSolver


class ProxsuiteSolver(QPSolver):
    """ProxQP dense (``proxsuite.proxqp.dense.solve``).

    Parameters
    ----------
    eps_abs : float
        Absolute stopping tolerance (default ``1e-9``; ProxQP's own default ``1e-5`` is too
        loose to agree with the active-set solvers).
    max_iter : int
        Iteration limit (default 1000; bounds the worst case, ~5-10 ms).
    eps_duality_gap : float
        Absolute duality-gap tolerance, checked (default ``1e-9``). Without this check ProxQP
        reports "solved" for points ~1e-6 inside an active constraint (complementarity is not
        enforced by its residual test), about 1 % of random n = 7 problems.
    eps_duality_gap_rel : float
        Relative duality-gap tolerance (default ``1e-13``, ~450 machine epsilons), relative to
        the largest term of the gap (``|x^T H x|``, ``|g^T x|``, ``|b^T y|``, the bound terms).
        The gap is a sum of such terms that cancel at the optimum, so it cannot be computed to
        better than a few ulps of the largest one: with the absolute tolerance alone, a problem
        whose terms exceed ~1e6 (``|g| > ~1e3``; the factored thesis QP has ``|g|^2 ~ 1e10``)
        is declared solved only when the rounding happens to cancel, otherwise it runs to
        ``max_iter`` on an exact solution, and which problems do depends on the BLAS kernels
        of the machine. For O(1)-O(10) data the relative term is < 1e-11, so the
        absolute ``1e-9`` still decides there.
    **options
        Passed to ``proxsuite.proxqp.dense.solve``; they override the settings above (e.g.
        ``eps_rel``).
    """

    name = "proxsuite"

    def __init__(
        self,
        eps_abs: float = 1e-9,
        max_iter: int = 1000,
        eps_duality_gap: float = 1e-9,
        eps_duality_gap_rel: float = 1e-13,
        **options: Any,
    ):
        try:
            from proxsuite import proxqp
        except ImportError as exc:  # optional dependency
            raise QPError("QP solver 'proxsuite' needs: pip install proxsuite") from exc
        super().__init__(**options)
        self.eps_abs, self.max_iter, self.eps_gap = eps_abs, max_iter, eps_duality_gap
        self.eps_gap_rel = eps_duality_gap_rel
        self._dense = proxqp.dense
        self._out = proxqp.QPSolverOutput

    def _solve(self, H, g, lb, ub, A, lbA, ubA):
        n = g.shape[0]
        eq = lbA == ubA
        ne, ni = int(eq.sum()), int((~eq).sum())
        box = bool(np.any(np.isfinite(lb)) or np.any(np.isfinite(ub)))
        kw = dict(
            H=H,
            g=g,
            A=A[eq] if ne else None,
            b=lbA[eq] if ne else None,
            C=A[~eq] if ni else None,
            l=lbA[~eq] if ni else None,
            u=ubA[~eq] if ni else None,
            eps_abs=self.eps_abs,
            eps_rel=0.0,
            max_iter=self.max_iter,
            check_duality_gap=True,
            eps_duality_gap_abs=self.eps_gap,
            eps_duality_gap_rel=self.eps_gap_rel,
        )
        if box:
            kw.update(l_box=lb, u_box=ub)
        kw.update(self.options)  # user options override (a repeated keyword would raise)
        r = self._dense.solve(**kw)
        st = r.info.status
        if st == self._out.PROXQP_SOLVED:
            status = "optimal"
        elif st in (
            self._out.PROXQP_PRIMAL_INFEASIBLE,
            self._out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE,
        ):
            status = "infeasible"
        else:
            status = "failed"
        ok = status == "optimal"
        y_rows = np.zeros(A.shape[0])
        z = np.asarray(r.z, dtype=float)
        if ok:
            y_rows[eq] = np.asarray(r.y, dtype=float)
            y_rows[~eq] = z[:ni]
        return QPResult(
            np.array(r.x, dtype=float) if ok else np.full(n, np.nan),
            status,
            self.name,
            iterations=int(r.info.iter),
            message=f"proxsuite: {st.name}",
            y_bounds=(z[ni:].copy() if box else np.zeros(n)) if ok else None,
            y_rows=y_rows if ok else None,
        )
