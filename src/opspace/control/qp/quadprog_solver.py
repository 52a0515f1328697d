"""The ``"quadprog"`` QP backend (GPL-2.0: the ``[quadprog]`` extra): Goldfarb-Idnani dual
method, form ``min 1/2 x^T G x - a^T x`` s.t. ``C^T x >= b`` with the first ``meq`` columns
equalities. Every finite side of every row and bound becomes one column. ``G`` must be
positive definite: when quadprog rejects ``H`` the solve is retried once with
``H + 1e-10 max(1, max|diag H|) I`` and the message says so.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from opspace.core.errors import QPError

from .backend import QPResult, QPSolver


class QuadprogSolver(QPSolver):
    """Goldfarb-Idnani dual method (``quadprog.solve_qp``).

    Parameters
    ----------
    psd_regularisation : float
        Relative regularisation added when quadprog rejects ``H`` as not positive definite:
        ``H + psd_regularisation * max(1, max|diag H|) I`` (default ``1e-10``).
    """

    name = "quadprog"

    def __init__(self, psd_regularisation: float = 1e-10, **options: Any):
        try:
            import quadprog
        except ImportError:
            raise QPError("QP solver 'quadprog' needs the quadprog package (GPL-2.0, not in "
                          "the default install): pip install 'opspace[quadprog]'") from None

        super().__init__(**options)
        self.psd_regularisation = psd_regularisation
        self._qp = quadprog

    def _solve(self, H, g, lb, ub, A, lbA, ubA):
        n, m = g.shape[0], A.shape[0]
        eye = np.eye(n)
        eqb, eqr = lb == ub, lbA == ubA
        fin = np.isfinite
        # columns of C (as rows here), right-hand sides, target index in [bounds; rows], sign
        parts = [
            (eye[eqb], lb[eqb], np.flatnonzero(eqb), 1.0),
            (A[eqr], lbA[eqr], n + np.flatnonzero(eqr), 1.0),
        ]
        meq = int(eqb.sum() + eqr.sum())
        for M, lo, hi, off, neq in ((eye, lb, ub, 0, ~eqb), (A, lbA, ubA, n, ~eqr)):
            il, iu = np.flatnonzero(neq & fin(lo)), np.flatnonzero(neq & fin(hi))
            parts.append((M[il], lo[il], off + il, 1.0))
            parts.append((-M[iu], -hi[iu], off + iu, -1.0))
        Ct = np.concatenate([p[0] for p in parts], axis=0)  # (k, n)
        b = np.concatenate([p[1] for p in parts])
        idx = np.concatenate([p[2] for p in parts]).astype(int)
        sgn = np.concatenate([np.full(p[2].size, p[3]) for p in parts])
        note = ""
        G = H
        for attempt in range(2):
            try:
                if Ct.shape[0]:
                    out = self._qp.solve_qp(G, -g, np.ascontiguousarray(Ct.T), b, meq)
                else:
                    out = self._qp.solve_qp(G, -g)
                break
            except ValueError as exc:
                text = str(exc)
                if "positive definite" in text and attempt == 0:
                    delta = self.psd_regularisation * max(1.0, float(np.max(np.abs(np.diag(H)))))
                    G = H + delta * eye
                    note = f"; H not positive definite: solved with H + {delta:.3g} I"
                    continue
                status = "infeasible" if "inconsistent" in text else "failed"
                return QPResult(
                    np.full(n, np.nan), status, self.name, message=f"quadprog: {text}{note}"
                )
        x, lam = np.asarray(out[0], dtype=float), np.asarray(out[4], dtype=float)
        y = np.zeros(n + m)
        np.add.at(y, idx, -sgn * lam)
        return QPResult(
            x,
            "optimal",
            self.name,
            iterations=int(out[3][0]),
            message=f"quadprog: optimal{note}",
            y_bounds=y[:n],
            y_rows=y[n:],
        )
