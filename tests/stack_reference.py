"""A readable reference of the task stack's step-1 closed form, for the tests: the same
algorithm as the compiled ``opspace._native.step_one`` (src/native/stack_core.hpp), written
in NumPy and LAPACK (SciPy's wrappers), which tests/test_native_stack.py compares with the
compiled one on random problems and tests/test_native_step.py uses for the reference step.
Not product code: the product runs the compiled one only (``TaskStack._step_one``); the
independent references (SciPy's SVD, exact rational arithmetic) are in
tests/test_step_reference.py and conftest.py."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

from opspace.control.stack import TaskStack


class Line(NamedTuple):
    """Step 1's bounds along its equalities' line ``v + t z`` (:meth:`StepOneReference._line`)."""

    lo: float     # t in [lo, hi] meets every bound of a joint that moves along the line
    hi: float
    z_lo: float   # |z| of the moving joints that set lo and hi
    z_hi: float
    binding: tuple[int, str] | None  # the bound ending [lo, hi] nearest t = 0, if 0 is outside
    stuck: bool   # a joint that does not move along the line leaves a bound


class StepOneReference:
    """Step 1 of ``st`` (a :class:`TaskStack`: its size, tolerances and pass limit) in
    Python: :meth:`step_one` takes and returns what ``TaskStack._step_one`` does, and sets
    ``st.active`` as it does."""

    INFEASIBLE = TaskStack.INFEASIBLE

    def __init__(self, st: TaskStack):
        self.st, self.n = st, st.n
        self.KKT_TOL, self.ACTIVE_SET_PASSES = st.KKT_TOL, st.ACTIVE_SET_PASSES
        self.INFEASIBLE_MARGIN = st.INFEASIBLE_MARGIN
        self.active: tuple = ()

    def _stacked(self, rows):
        return self.st._stacked(rows)

    def step_one(self, lower, eq_rows, lb, ub) -> np.ndarray | str | None:
        """``TaskStack._step_one`` in Python: the lower levels' normalised cost
        (``TaskStack._lower_cost``), then :meth:`_equality_optimum`."""
        cost = self.st._lower_cost(lower) if lower else None
        x = self._equality_optimum(cost, eq_rows, lb, ub)
        if isinstance(x, np.ndarray):
            self.st.active = self.active
        return x

    def _equality_optimum(self, cost, eq_rows, lb, ub) -> np.ndarray | str | None:
        """Step 1 in closed form: the minimiser of the lower levels' cost ``1/2 v^T H v +
        g^T v`` (``cost = (H, g)``, None: the regularisation ``1/2 ||v||^2``) subject to the
        equalities ``E v = e`` and the bounds ``lb <= v <= ub``.

        Each pass solves the equalities plus the bounds held active (``v_i`` = its bound) by
        the null-space method on a QR factorisation (:meth:`_null_space_solve`); a bound the
        solution violates becomes active (the worst one; with one degree of freedom left,
        the bound that ends the equalities' line nearest the solution, :meth:`_line`, which
        is the optimum's), an active bound whose multiplier has the wrong sign is released;
        the answer is returned only when it is a KKT point: rows met to :attr:`KKT_TOL`,
        every bound satisfied, every active bound's multiplier of the right sign. The cost
        is strictly convex on the null space of ``E`` (the velocity task's identity, or the
        regularisation), so a KKT point is the unique optimum. None (the QP decides) when a
        pass is rank deficient or not finite, or no KKT point is found in
        :attr:`ACTIVE_SET_PASSES` changes of the active set; :attr:`INFEASIBLE` when, with
        one degree of freedom left, no point of the equalities' line meets the bounds
        (:meth:`_line_infeasible`). ``self.active``: the bounds held at the answer,
        ``((joint, "lower"|"upper"), ...)``."""
        n = self.n
        E, e = self._stacked(eq_rows)
        k0 = e.shape[0]
        if k0 > n or not (np.isfinite(E).all() and np.isfinite(e).all()):
            return None
        if lb is not None and not (lb <= ub).all():  # also False for a NaN bound
            return None
        H, g = cost if cost is not None else (None, None)
        active: list[tuple[int, str]] = []
        for _ in range(self.ACTIVE_SET_PASSES + 1):
            if active:
                idx = [i for i, _ in active]
                S = np.zeros((len(active), n))
                S[np.arange(len(active)), idx] = 1.0
                val = np.array([lb[i] if side == "lower" else ub[i] for i, side in active])
                Ea, ea = np.vstack([E, S]), np.concatenate([e, val])
            else:
                Ea, ea = E, e
            sol = self._null_space_solve(H, g, Ea, ea)
            if sol is None:
                return None
            v, qr, Q = sol
            if active:
                v[idx] = val  # on the bound exactly (the rows hold to rounding)
            if k0:
                scale = 1.0 + float(np.abs(E).max()) * float(np.abs(v).max())
                if float(np.abs(E @ v - e).max()) > self.KKT_TOL * scale:
                    return None
            if lb is None:
                self.active = ()
                return v
            below, above = lb - v, v - ub
            worst = int(np.argmax(np.maximum(below, above)))
            if max(below[worst], above[worst]) > 0.0:  # violated (never an active one)
                if not active and n - k0 == 1:  # one degree of freedom: the line's interval
                    line = self._line(v, Q[:, k0], lb, ub)
                    if self._line_infeasible(v, Q[:, k0], lb, ub, line):
                        return self.INFEASIBLE
                    if line.binding is not None:  # the bound that ends it nearest v
                        active.append(line.binding)
                        continue
                active.append((worst, "lower" if below[worst] > 0.0 else "upper"))
                continue
            if not active:
                self.active = ()
                return v
            # multipliers of Ea^T nu = -(H v + g): a lower bound's must be <= 0, an upper's >= 0
            r = -(v if H is None else H @ v + g)
            k = ea.shape[0]
            nu, info = lapack.dtrtrs(qr[:k, :k], Q[:, :k].T @ r, lower=0, trans=0)
            if info != 0 or not np.isfinite(nu).all():
                return None
            mu = nu[k0:] * np.array([-1.0 if side == "lower" else 1.0 for _, side in active])
            tol = 1e-12 * (1.0 + float(np.abs(r).max()))
            bad = int(np.argmin(mu))
            if mu[bad] >= -tol:
                self.active = tuple(active)
                return v
            active.pop(bad)
        return None

    def _line(self, v, z, lb, ub) -> Line:
        """The bounds along the line ``v + t z`` the equalities leave (one degree of freedom;
        ``z`` the unit null-space direction, ``v`` the cost's minimiser on it): a
        :class:`Line`, ``t`` in ``[lo, hi]`` meeting every bound of a joint
        that moves along it (``z_lo``, ``z_hi`` the moving joints' ``|z|`` that set ``lo`` and
        ``hi``); ``binding`` the bound ``(joint, "lower"|"upper")`` at the end of the interval
        nearest ``t = 0`` where ``0`` is outside it and ``lo <= hi`` (the cost along the line
        is ``c t^2``: the constrained optimum holds that bound), else None; ``stuck``: a joint
        that does not move along the line leaves a bound by more than the margin."""
        margin = self.INFEASIBLE_MARGIN * (1.0 + float(np.abs(v).max()))
        lo, hi, z_lo, z_hi = -np.inf, np.inf, 1.0, 1.0
        b_lo = b_hi = None
        stuck = False
        for i in range(self.n):
            zi = float(z[i])
            if abs(zi) <= 1e-12:  # this joint does not move along the line
                stuck = stuck or lb[i] - v[i] > margin or v[i] - ub[i] > margin
                continue
            a, b = (lb[i] - v[i]) / zi, (ub[i] - v[i]) / zi
            side_a, side_b = "lower", "upper"
            if zi < 0:
                a, b, side_a, side_b = b, a, side_b, side_a
            if a > lo:
                lo, z_lo, b_lo = a, abs(zi), (i, side_a)
            if b < hi:
                hi, z_hi, b_hi = b, abs(zi), (i, side_b)
        binding = None
        if not stuck and lo <= hi:
            binding = b_lo if lo > 0.0 else b_hi if hi < 0.0 else None
        return Line(lo, hi, z_lo, z_hi, binding, stuck)

    def _line_infeasible(self, v, z, lb, ub, line=None) -> bool:
        """Whether no point ``v + t z`` of the line the equalities leave (one degree of
        freedom; ``z`` the unit null-space direction) meets the bounds: the smallest, over
        ``t``, of the largest bound violation exceeds :attr:`INFEASIBLE_MARGIN` (a
        certificate: the two binding bounds alone already force it). ``line``: its
        :meth:`_line`, if computed."""
        margin = self.INFEASIBLE_MARGIN * (1.0 + float(np.abs(v).max()))
        L = self._line(v, z, lb, ub) if line is None else line
        # below lo bound i_lo is violated by (lo - t)|z_lo|, above hi i_hi by (t - hi)|z_hi|:
        # the best t balances the two
        return L.stuck or (L.lo > L.hi
                           and (L.lo - L.hi) * L.z_lo * L.z_hi / (L.z_lo + L.z_hi) > margin)

    def _null_space_solve(self, H, g, E, e):
        """``(v, qr, Q)``: the minimiser of ``1/2 v^T H v + g^T v`` (H None: ``1/2 ||v||^2``)
        subject to ``E v = e`` by the null-space method on ``E^T = [Q1 Q2] [R; 0]``: ``v =
        Q1 R^-T e + Q2 w`` with ``(Q2^T H Q2) w = -Q2^T (H v_p + g)`` (accurate to ``eps
        cond(E)`` on the rows, where the KKT system's LU loses ``cond(E)^2``); ``qr`` is
        LAPACK's Householder form of ``E^T`` (R in its upper triangle), ``Q`` the complete
        orthogonal factor (n, n). None when ``E`` has no rows or more rows than columns, is
        rank deficient (``|R_ii| <= 1e-12 max|R_ii|``) or ``v`` is not finite."""
        n, k = self.n, e.shape[0]
        if k == 0 or k > n:
            return None
        # LAPACK directly (numpy.linalg's wrappers cost ~10x the 7 x 6 factorisation)
        qr, tau, _, info = lapack.dgeqrf(E.T)  # E^T = Q R, Householder form (n, k)
        d = np.abs(np.diag(qr[:k, :k]))
        if info != 0 or d.min() <= 1e-12 * d.max():
            return None
        y, info = lapack.dtrtrs(qr[:k, :k], e, lower=0, trans=1)  # R^T y = e
        full = np.zeros((n, n))
        full[:, :k] = qr
        Q, _, info2 = lapack.dorgqr(full, tau)  # the complete Q (n, n)
        if info != 0 or info2 != 0:
            return None
        vp = Q[:, :k] @ y
        if k < n and H is not None:
            Q2 = Q[:, k:]
            _, _, w, info = lapack.dgesv(Q2.T @ H @ Q2, -(Q2.T @ (H @ vp + g)))
            if info != 0:
                return None
            v = vp + Q2 @ w
        else:  # no freedom left, or the regularisation 1/2 ||v||^2: v_p is the minimiser
            v = vp
        if not np.isfinite(v).all():
            return None
        return v, qr, Q
