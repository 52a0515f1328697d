"""The QP of the equivalent control, built apart from solving it (thesis 2.15-2.16).

Problem form (thesis 2.15, the qpOASES form)::

    min_v  1/2 v^T H v + g^T v
    s.t.   lb  <= v   <= ub          (bounds, n)
           lbA <= A v <= ubA         (general rows, m; a row with lbA == ubA is an equality)

Each cost term is a weighted least-squares task ``1/2 ||A_i v - b_i||^2_{Q_i}`` contributing
``H += A_i^T Q_i A_i`` and ``g += -A_i^T Q_i b_i`` (thesis 2.16). The factor ``1/2`` is the
thesis's: it does not change the minimiser.

Besides ``(H, g)`` the problem keeps the *square-root factors* of the cost, rows ``F v ~ f`` with
``1/2 ||F v - f||^2 = 1/2 v^T H v + g^T v + const``. They allow an exactly equivalent, better
conditioned formulation when the weights differ by many orders of magnitude (the thesis's
``1e10`` vs ``Ts^2``; see :class:`opspace.control.qp.safe_solver.SafeQPSolver`): ``cond(F) =
sqrt(cond(H))``, and the small terms that rounding removes from ``H`` survive in ``F``.

Multiplier convention (used by :meth:`QP.kkt`, :meth:`QP.check` and the backends' duals)::

    H x + g + y_bounds + A^T y_rows = 0,
    y_i >= 0 where the upper side is active, y_i <= 0 where the lower side is active,
    y_i = 0 where the constraint is inactive, free for equalities (lower == upper).

Storage is preallocated: a control loop builds the problem with :meth:`QP.reset` then the
``add_*`` methods each step, with no allocation beyond small temporaries.
Equations: docs/equations.md §8.1.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["QP"]

Array = NDArray[np.float64]

#: default tolerance for "constraint active" in :meth:`QP.check`, relative to ``1 + |value|``
ACTIVE_TOL = 1e-7


class QP:
    """Dense convex QP in the qpOASES form, with preallocated storage.

    Parameters
    ----------
    n : int
        Number of variables.
    capacity : int, optional
        Initial number of general rows (and of cost-factor rows) stored without reallocation;
        storage doubles when exceeded.

    Attributes
    ----------
    n : int
        Number of variables.
    H : ndarray, shape (n, n)
        Cost Hessian (symmetric positive semidefinite).
    g : ndarray, shape (n,)
        Cost gradient at zero.
    lb, ub : ndarray, shape (n,)
        Bounds on the variables; ``-inf`` / ``inf`` when absent.
    m : int
        Number of general rows.

    Notes
    -----
    Writing ``H`` or ``g`` directly (or :meth:`add_cost`) is allowed; it marks the cost factors
    as unavailable (:attr:`has_factors` becomes False) so that the factored formulation is not
    used for this problem.
    """

    def __init__(self, n: int, capacity: int = 16):
        if int(n) < 1:
            raise ValueError(f"QP: n = {n!r}: expected a positive number of variables")
        self.n = int(n)
        cap = max(int(capacity), 1)
        self.H: Array = np.zeros((self.n, self.n))
        self.g: Array = np.zeros(self.n)
        self.lb: Array = np.full(self.n, -np.inf)
        self.ub: Array = np.full(self.n, np.inf)
        self._A: Array = np.zeros((cap, self.n))
        self._lbA: Array = np.zeros(cap)
        self._ubA: Array = np.zeros(cap)
        self.m = 0
        self._F: Array = np.zeros((cap + self.n, self.n))
        self._f: Array = np.zeros(cap + self.n)
        self._p = 0
        self._factors_ok = True

    # ------------------------------------------------------------------ views
    @property
    def A(self) -> Array:
        """General rows, shape (m, n) (a view of the preallocated storage)."""
        return self._A[: self.m]

    @property
    def lbA(self) -> Array:
        """Lower sides of the general rows, shape (m,)."""
        return self._lbA[: self.m]

    @property
    def ubA(self) -> Array:
        """Upper sides of the general rows, shape (m,)."""
        return self._ubA[: self.m]

    @property
    def is_equality(self) -> NDArray[np.bool_]:
        """Which general rows are equalities (``lbA == ubA``), shape (m,)."""
        return self._lbA[: self.m] == self._ubA[: self.m]

    @property
    def has_factors(self) -> bool:
        """Whether :attr:`F`, :attr:`f` describe the whole cost."""
        return self._factors_ok

    @property
    def F(self) -> Array:
        """Square-root cost rows, shape (p, n): ``1/2||F v - f||^2 = cost + const``."""
        return self._F[: self._p]

    @property
    def f(self) -> Array:
        """Right-hand side of the square-root cost rows, shape (p,)."""
        return self._f[: self._p]

    # ------------------------------------------------------------------ building
    def reset(self) -> None:
        """Empty the problem (H = 0, g = 0, no bounds, no rows), keeping the storage."""
        self.H.fill(0.0)
        self.g.fill(0.0)
        self.lb.fill(-np.inf)
        self.ub.fill(np.inf)
        self.m = 0
        self._p = 0
        self._factors_ok = True

    def _rows(self, A: ArrayLike) -> Array:
        A = np.asarray(A, dtype=float)
        if A.ndim == 1:
            A = A[None, :]
        if A.ndim != 2 or A.shape[1] != self.n:
            raise ValueError(f"QP: A has shape {A.shape}: expected (m, {self.n})")
        return A

    def _vec(self, v: ArrayLike | None, m: int, name: str, fill: float) -> Array:
        if v is None:
            return np.full(m, fill)
        v = np.asarray(v, dtype=float)
        if v.ndim == 0:
            return np.full(m, float(v))
        if v.shape != (m,):
            raise ValueError(f"QP: {name} has shape {v.shape}: expected ({m},)")
        return v

    def _grow(self, need: int) -> None:
        cap = self._A.shape[0]
        if self.m + need <= cap:
            return
        new = max(2 * cap, self.m + need)
        for name in ("_A", "_lbA", "_ubA"):
            old = getattr(self, name)
            buf = np.zeros((new,) + old.shape[1:])
            buf[: self.m] = old[: self.m]
            setattr(self, name, buf)

    def _push_factor(self, F: Array, f: Array) -> None:
        k = F.shape[0]
        cap = self._F.shape[0]
        if self._p + k > cap:
            new = max(2 * cap, self._p + k)
            bF, bf = np.zeros((new, self.n)), np.zeros(new)
            bF[: self._p], bf[: self._p] = self._F[: self._p], self._f[: self._p]
            self._F, self._f = bF, bf
        self._F[self._p : self._p + k] = F
        self._f[self._p : self._p + k] = f
        self._p += k

    def add_task(self, A: ArrayLike, b: ArrayLike, weight: float | ArrayLike = 1.0) -> None:
        """Add the weighted least-squares task ``1/2 ||A v - b||^2_Q`` to the cost (thesis 2.16).

        Parameters
        ----------
        A : array_like, shape (m, n) or (n,)
            Task matrix (a 1-D array is one row).
        b : array_like, shape (m,)
            Task target.
        weight : float or array_like, shape () or (m,) or (m, m)
            ``Q``: a scalar (``Q = w I``), the diagonal of ``Q``, or ``Q`` itself (symmetric
            positive semidefinite). Negative scalar or diagonal weights raise ``ValueError``.

        Notes
        -----
        ``H += A^T Q A`` and ``g += -A^T Q b``, computed as ``F^T F`` and ``-F^T f`` with
        ``F = Q^{1/2} A``, ``f = Q^{1/2} b`` so that ``H`` stays exactly symmetric; ``(F, f)``
        are stored as cost factors.
        """
        A = self._rows(A)
        m = A.shape[0]
        b = self._vec(b, m, "b", 0.0)
        w = np.asarray(weight, dtype=float)
        if w.ndim == 0:
            if w < 0:
                raise ValueError(f"QP.add_task: weight = {float(w)!r}: expected >= 0")
            s = np.sqrt(w)
            F, f = s * A, s * b
        elif w.shape == (m,):
            if np.any(w < 0):
                raise ValueError("QP.add_task: weight has negative entries: expected >= 0")
            s = np.sqrt(w)
            F, f = s[:, None] * A, s * b
        elif w.shape == (m, m):
            try:
                L = np.linalg.cholesky(w)  # Q = L L^T
            except np.linalg.LinAlgError:
                QA = w @ A
                self.H += 0.5 * (A.T @ QA + QA.T @ A)
                self.g -= QA.T @ b
                self._factors_ok = False  # semidefinite Q: no cheap factor
                return
            F, f = L.T @ A, L.T @ b
        else:
            raise ValueError(
                f"QP.add_task: weight has shape {w.shape}: expected (), ({m},) or ({m}, {m})"
            )
        self.H += F.T @ F
        self.g -= F.T @ f
        self._push_factor(F, f)

    def add_regularisation(self, eps: float) -> None:
        """Add ``eps/2 ||v||^2`` to the cost (``H += eps I``), ``eps >= 0``."""
        if eps < 0:
            raise ValueError(f"QP.add_regularisation: eps = {eps!r}: expected >= 0")
        if eps == 0:
            return
        self.H.flat[:: self.n + 1] += eps
        self._push_factor(np.sqrt(eps) * np.eye(self.n), np.zeros(self.n))

    def add_cost(self, H: ArrayLike, g: ArrayLike) -> None:
        """Add a raw cost contribution ``1/2 v^T H v + g^T v`` (marks the factors unavailable).

        Parameters
        ----------
        H : array_like, shape (n, n)
            Symmetric positive semidefinite.
        g : array_like, shape (n,)
        """
        self.H += np.asarray(H, dtype=float)
        self.g += np.asarray(g, dtype=float)
        self._factors_ok = False

    def add_inequality(
        self, A: ArrayLike, lower: ArrayLike | None = None, upper: ArrayLike | None = None
    ) -> None:
        """Add rows ``lower <= A v <= upper``.

        Parameters
        ----------
        A : array_like, shape (m, n) or (n,)
        lower, upper : array_like, shape (m,) or scalar, optional
            ``None`` means ``-inf`` / ``inf``.
        """
        A = self._rows(A)
        k = A.shape[0]
        lo = self._vec(lower, k, "lower", -np.inf)
        hi = self._vec(upper, k, "upper", np.inf)
        self._grow(k)
        self._A[self.m : self.m + k] = A
        self._lbA[self.m : self.m + k] = lo
        self._ubA[self.m : self.m + k] = hi
        self.m += k

    def add_equality(self, A: ArrayLike, b: ArrayLike) -> None:
        """Add rows ``A v = b`` (stored with ``lbA = ubA = b``).

        Parameters
        ----------
        A : array_like, shape (m, n) or (n,)
        b : array_like, shape (m,)
        """
        A = self._rows(A)
        b = self._vec(b, A.shape[0], "b", 0.0)
        self.add_inequality(A, b, b)

    def set_bounds(self, lb: ArrayLike | None = None, ub: ArrayLike | None = None) -> None:
        """Intersect the bounds with ``lb <= v <= ub`` (``lb = max``, ``ub = min``).

        Parameters
        ----------
        lb, ub : array_like, shape (n,) or scalar, optional
            ``None`` leaves that side unchanged.
        """
        if lb is not None:
            np.maximum(self.lb, self._vec(lb, self.n, "lb", -np.inf), out=self.lb)
        if ub is not None:
            np.minimum(self.ub, self._vec(ub, self.n, "ub", np.inf), out=self.ub)

    def copy(self) -> QP:
        """An independent copy with the same content."""
        out = QP(self.n, capacity=max(self.m, 1))
        out.H[:], out.g[:], out.lb[:], out.ub[:] = self.H, self.g, self.lb, self.ub
        if self.m:
            out.add_inequality(self.A, self.lbA, self.ubA)
        out._push_factor(self.F, self.f)
        out._factors_ok = self._factors_ok
        return out

    # ------------------------------------------------------------------ checking
    def objective(self, x: ArrayLike) -> float:
        """``1/2 x^T H x + g^T x``."""
        x = np.asarray(x, dtype=float)
        return float(0.5 * x @ self.H @ x + self.g @ x)

    def primal_violation(self, x: ArrayLike) -> tuple[float, float]:
        """Largest bound violation and largest row violation at ``x`` (both >= 0, absolute).

        Parameters
        ----------
        x : array_like, shape (n,)

        Returns
        -------
        bound_violation, row_violation : float
            ``max(0, lb - x, x - ub)`` and ``max(0, lbA - A x, A x - ubA)``; ``inf`` if ``x``
            is not finite.
        """
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            return np.inf, np.inf
        vb = max(0.0, float(np.max(self.lb - x)), float(np.max(x - self.ub)))
        if self.m == 0:
            return vb, 0.0
        Ax = self._A[: self.m] @ x
        vr = max(0.0, float(np.max(self.lbA - Ax)), float(np.max(Ax - self.ubA)))
        return vb, vr

    def kkt(self, x: ArrayLike, y_bounds: ArrayLike, y_rows: ArrayLike | None = None) -> dict:
        """KKT residuals of ``(x, y)`` given multipliers (convention in the module docstring).

        Parameters
        ----------
        x : array_like, shape (n,)
        y_bounds : array_like, shape (n,)
        y_rows : array_like, shape (m,), optional

        Returns
        -------
        dict
            ``bound_violation``, ``row_violation``, ``primal_violation`` (absolute);
            ``stationarity`` ``||H x + g + y_b + A^T y_r||_inf`` and ``stationarity_rel`` (the
            same divided by ``1 + ||H x||_inf + ||g||_inf``); ``dual_sign_violation``
            (largest wrong-signed multiplier; a multiplier on a side that is infinite counts as
            wrong); ``complementarity`` (largest ``min(|y_i|, distance to the side its sign
            selects)``).
        """
        x = np.asarray(x, dtype=float)
        yb = np.asarray(y_bounds, dtype=float)
        yr = np.zeros(self.m) if y_rows is None else np.asarray(y_rows, dtype=float)
        vb, vr = self.primal_violation(x)
        Hx = self.H @ x
        r = Hx + self.g + yb
        Ax = np.zeros(0)
        if self.m:
            r = r + self.A.T @ yr
            Ax = self.A @ x
        stat = float(np.max(np.abs(r)))
        sign = 0.0
        comp = 0.0
        for y, val, lo, hi in ((yb, x, self.lb, self.ub), (yr, Ax, self.lbA, self.ubA)):
            if y.size == 0:
                continue
            eq = lo == hi
            pos, neg = np.maximum(y, 0.0), np.maximum(-y, 0.0)
            wrong = np.where(np.isinf(hi), pos, 0.0) + np.where(np.isinf(lo), neg, 0.0)
            wrong = np.where(eq, 0.0, wrong)
            sign = max(sign, float(np.max(wrong)))
            with np.errstate(invalid="ignore"):
                d_hi = np.where(np.isinf(hi), 0.0, np.abs(hi - val))
                d_lo = np.where(np.isinf(lo), 0.0, np.abs(val - lo))
            c = np.where(eq, 0.0, np.minimum(pos, d_hi) + np.minimum(neg, d_lo))
            comp = max(comp, float(np.max(c)))
        scale = 1.0 + float(np.max(np.abs(Hx))) + float(np.max(np.abs(self.g)))
        return {
            "bound_violation": vb,
            "row_violation": vr,
            "primal_violation": max(vb, vr),
            "stationarity": stat,
            "stationarity_rel": stat / scale,
            "dual_sign_violation": sign,
            "complementarity": comp,
        }

    def check(self, x: ArrayLike, active_tol: float = ACTIVE_TOL) -> dict:
        """Primal feasibility and first-order optimality of ``x`` without given multipliers.

        The active set is every equality row, and every bound / inequality side within
        ``active_tol * (1 + |side|)`` of ``x`` (or of ``A x``). Multipliers on it are estimated
        twice: by least squares with free signs (``stationarity``, ``dual_sign_violation``, as
        the textbook check), and by non-negative least squares with the signs imposed
        (``stationarity_signed``; robust to degenerate active sets, where least-squares
        multipliers are not unique). ``x`` is a KKT point when the primal violation and
        ``stationarity_signed`` are small.

        Parameters
        ----------
        x : array_like, shape (n,)
        active_tol : float
            Relative activity tolerance (default ``1e-7``).

        Returns
        -------
        dict
            ``bound_violation``, ``row_violation``, ``primal_violation`` (absolute, >= 0);
            ``stationarity`` = ``||H x + g + C_act^T y||_inf`` with least-squares ``y``;
            ``dual_sign_violation`` = largest wrong-signed least-squares multiplier;
            ``stationarity_signed`` = the same residual with sign-constrained multipliers;
            ``scale`` = ``1 + ||H x||_inf + ||g||_inf`` (divide the two residuals by it for
            relative values); ``n_active``. Non-finite ``x`` gives ``inf`` everywhere.
        """
        from scipy.optimize import nnls

        x = np.asarray(x, dtype=float)
        vb, vr = self.primal_violation(x)
        if not np.isfinite(vb):
            out = dict.fromkeys(
                (
                    "bound_violation",
                    "row_violation",
                    "primal_violation",
                    "stationarity",
                    "dual_sign_violation",
                    "stationarity_signed",
                    "scale",
                ),
                np.inf,
            )
            return out | {"n_active": 0}
        Hx = self.H @ x
        grad = Hx + self.g
        cols, kinds = [], []  # kinds: 0 free, +1 upper side (y >= 0), -1 lower side (y <= 0)
        eye = np.eye(self.n)
        Ax = self.A @ x
        for C, val, lo, hi in ((eye, x, self.lb, self.ub), (self.A, Ax, self.lbA, self.ubA)):
            for i in range(val.size):
                if lo[i] == hi[i]:
                    cols.append(C[i])
                    kinds.append(0)
                    continue
                if np.isfinite(hi[i]) and hi[i] - val[i] <= active_tol * (1.0 + abs(hi[i])):
                    cols.append(C[i])
                    kinds.append(1)
                if np.isfinite(lo[i]) and val[i] - lo[i] <= active_tol * (1.0 + abs(lo[i])):
                    cols.append(C[i])
                    kinds.append(-1)
        scale = 1.0 + float(np.max(np.abs(Hx))) + float(np.max(np.abs(self.g)))
        if not cols:
            stat = float(np.max(np.abs(grad)))
            return {
                "bound_violation": vb,
                "row_violation": vr,
                "primal_violation": max(vb, vr),
                "stationarity": stat,
                "dual_sign_violation": 0.0,
                "stationarity_signed": stat,
                "scale": scale,
                "n_active": 0,
            }
        Ct = np.array(cols).T  # (n, k)
        k = np.array(kinds)
        y = np.linalg.lstsq(Ct, -grad, rcond=None)[0]
        stat = float(np.max(np.abs(grad + Ct @ y)))
        sign = float(np.max(np.concatenate(([0.0], -y[k == 1], y[k == -1]))))
        # sign-constrained: y = s * mu, mu >= 0, free columns split into +/- pairs
        S = np.concatenate([Ct[:, k != 0] * k[k != 0], Ct[:, k == 0], -Ct[:, k == 0]], axis=1)
        mu = nnls(S, -grad)[0]
        stat_s = float(np.max(np.abs(grad + S @ mu)))
        return {
            "bound_violation": vb,
            "row_violation": vr,
            "primal_violation": max(vb, vr),
            "stationarity": stat,
            "dual_sign_violation": sign,
            "stationarity_signed": stat_s,
            "scale": scale,
            "n_active": int(k.size),
        }

    def residuals(self, x: ArrayLike) -> dict:
        """Alias of :meth:`check` with the default tolerance."""
        return self.check(x)

    def __repr__(self) -> str:
        return f"QP(n={self.n}, m={self.m}, n_eq={int(np.sum(self.is_equality))})"
