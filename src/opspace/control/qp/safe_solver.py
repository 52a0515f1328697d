"""The QP layer a controller uses: :class:`SafeQPSolver` adds input checks, scaling,
residual verification and the fallback chain (:data:`FALLBACK_STAGES`) to a backend; it never
raises and always returns a finite ``x``.
Equations: docs/equations.md §8.8.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from opspace.core.errors import UnknownNameError

from .backend import Array, QPResult, QPSolver
from .problem import QP
from .registry import get_solver

#: the fallback stages of :class:`SafeQPSolver`, in order
FALLBACK_STAGES = ("drop_rows", "clipped_unconstrained", "zeros")


def _safe_bounds(lb: Array, ub: Array) -> tuple[Array, Array]:
    """NaN sides become absent; a crossed pair (lb > ub) becomes its midpoint on both sides."""
    lo = np.where(np.isnan(lb), -np.inf, lb)
    hi = np.where(np.isnan(ub), np.inf, ub)
    crossed = lo > hi
    if np.any(crossed):
        with np.errstate(invalid="ignore"):
            mid = 0.5 * (lo + hi)
        alt = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi, 0.0))
        mid = np.where(np.isfinite(mid), mid, alt)
        lo = np.where(crossed, mid, lo)
        hi = np.where(crossed, mid, hi)
    return lo, hi


@dataclass
class _Factored:
    """The problem in ``w``, with ``v = vp + T w``: equalities eliminated, ``H = I``."""

    vp: Array  # (n,) particular solution of the equalities
    T: Array  # (n, k) maps w to the null space of the equalities
    g: Array  # (k,)
    A: Array  # (r, k) bounds and inequality rows, normalised to unit inf-norm
    lbA: Array  # (r,)
    ubA: Array  # (r,)
    eq_residual: float  # how far the equalities are from consistent (0 if consistent)


@dataclass
class SafeQPSolver:
    """The QP layer of a controller: ``solve(qp, t) -> QPResult``, never raises, finite ``x``.

    Parameters
    ----------
    solver : str or QPSolver
        Backend name (:data:`SOLVERS`) or instance. Default ``"daqp"``.
    scale : bool
        Divide ``H`` and ``g`` by ``max|diag H|`` before the backend (same minimiser; duals are
        scaled back). Default False: quadprog is insensitive to it, and daqp loses accuracy
        with it on badly conditioned problems (its singularity tolerance is absolute).
    formulation : str
        ``"normal"`` (default): pass ``(H, g)``. ``"factored"``: when the problem has cost
        factors (:attr:`QP.has_factors`), eliminate the equalities by an SVD and solve the
        exactly equivalent problem in ``w = R u`` (``F Z = Q R``), where ``H = I``: the
        condition number is ``cond(R) = sqrt(cond(H_reduced))`` and the small cost terms that
        rounding removes from ``H`` are kept (see :meth:`_factor`). Costs an SVD, a QR and a
        small inverse per solve; no duals are returned; falls back to ``"normal"`` for that
        solve when ``F Z`` is rank deficient.
    primal_tol : float
        An ``"optimal"`` answer is accepted only if bound violation
        ``<= primal_tol * (1 + ||x||_inf)`` and row violation ``<= primal_tol *
        (1 + max|A| ||x||_inf)`` (the scale of the rounding in ``A x``). Default ``1e-6``.
    check_kkt : bool
        Also require ``QP.check(x)["stationarity_signed"] <= kkt_tol * scale`` (costs an NNLS,
        ~50-100 us; off by default).
    kkt_tol : float
        Default ``1e-6``.

    Attributes
    ----------
    events : list of dict
        One ``{"t", "kind": "qp_fallback", "stage", "solver", "reason"}`` per fallback stage
        entered.

    Notes
    -----
    Fallback chain when the answer is not accepted (infeasible, failed, non-finite, residual
    too large):

    1. ``"drop_rows"``: drop the general rows, keep the bounds, re-solve (skipped if m = 0);
    2. ``"clipped_unconstrained"``: least-squares minimiser of ``H x = -g`` clipped to the
       bounds, a crossed pair (``lb > ub``) replaced by its midpoint, NaN sides ignored;
    3. ``"zeros"``: zero clipped to those bounds (taken directly when ``H`` or ``g`` is not
       finite).
    """

    solver: str | QPSolver = "daqp"
    scale: bool = False
    formulation: str = "normal"
    primal_tol: float = 1e-6
    check_kkt: bool = False
    kkt_tol: float = 1e-6
    events: list[dict] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.backend: QPSolver = (
            get_solver(self.solver) if isinstance(self.solver, str) else self.solver
        )
        if self.formulation not in ("normal", "factored"):
            raise UnknownNameError("QP formulation", self.formulation, ["normal", "factored"])

    @property
    def name(self) -> str:
        """Backend name."""
        return self.backend.name

    # ------------------------------------------------------------------ public
    def solve(self, qp: QP, t: float | None = None) -> QPResult:
        """Solve ``qp``, falling back as documented; never raises, ``x`` always finite.

        Parameters
        ----------
        qp : QP
        t : float, optional
            Time stamp for the events [s].
        """
        try:
            return self._solve(qp, t)
        except Exception as exc:  # noqa: BLE001 - last line of defence: hold at zero
            reason = f"internal error {type(exc).__name__}: {exc}"
            self._event(t, "zeros", reason)
            x = np.clip(np.zeros(qp.n), *_safe_bounds(qp.lb, qp.ub))
            x = np.where(np.isfinite(x), x, 0.0)
            return QPResult(
                x,
                "failed",
                self.name,
                message=reason,
                fallback="zeros",
                primal_violation=max(qp.primal_violation(x)),
            )

    def attempt(self, qp: QP) -> QPResult:
        """One backend call on ``qp`` with this layer's formulation, scaling and residual
        check, and no fallback: ``status == "optimal"`` only for an accepted answer. Never
        raises. For callers that relax the problem themselves (the task stack)."""
        try:
            return self._attempt(qp)
        except Exception as exc:  # noqa: BLE001 - as solve(): a failed attempt, not a crash
            return QPResult(np.full(qp.n, np.nan), "failed", self.name,
                            message=f"internal error {type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ internals
    def _event(self, t: float | None, stage: str, reason: str) -> None:
        self.events.append(
            {"t": t, "kind": "qp_fallback", "stage": stage, "solver": self.name, "reason": reason}
        )

    def _solve(self, qp: QP, t: float | None) -> QPResult:
        n = qp.n
        if not (np.all(np.isfinite(qp.H)) and np.all(np.isfinite(qp.g))):
            first = QPResult(np.full(n, np.nan), "failed", self.name, message="non-finite H or g")
            return self._last_resort(qp, t, first, first.message, unconstrained=False)
        first = self._attempt(qp)
        if first.status == "optimal":
            return first
        reason = first.message
        if qp.m:
            self._event(t, "drop_rows", reason)
            res = self._attempt(_bounds_only(qp))
            if res.status == "optimal":
                res.status, res.fallback = first.status, "drop_rows"
                res.y_rows = None
                res.message = f"{reason}; drop_rows: {res.message}"
                res.primal_violation = max(qp.primal_violation(res.x))
                return res
            reason = f"{reason}; drop_rows: {res.message}"
        return self._last_resort(qp, t, first, reason, unconstrained=True)

    def _last_resort(
        self, qp: QP, t: float | None, first: QPResult, reason: str, unconstrained: bool
    ) -> QPResult:
        lo, hi = _safe_bounds(qp.lb, qp.ub)
        if unconstrained:
            self._event(t, "clipped_unconstrained", reason)
            try:
                xu = np.linalg.lstsq(qp.H, -qp.g, rcond=None)[0]
            except np.linalg.LinAlgError as exc:
                xu = np.full(qp.n, np.nan)
                reason = f"{reason}; lstsq: {exc}"
            x = np.clip(xu, lo, hi)
            if np.all(np.isfinite(x)):
                return self._fallback_result(qp, x, first, reason, "clipped_unconstrained")
            reason = f"{reason}; clipped_unconstrained: non-finite"
        self._event(t, "zeros", reason)
        x = np.clip(np.zeros(qp.n), lo, hi)
        x = np.where(np.isfinite(x), x, 0.0)
        return self._fallback_result(qp, x, first, reason, "zeros")

    def _fallback_result(self, qp: QP, x, first: QPResult, reason: str, stage: str) -> QPResult:
        """The result of a fallback stage: the original status, the stage's x."""
        return QPResult(x, first.status, self.name, message=reason, fallback=stage,
                        primal_violation=max(qp.primal_violation(x)))

    def _attempt(self, qp: QP) -> QPResult:
        """One backend call on ``qp`` (with scaling / formulation) and the residual check."""
        n, m = qp.n, qp.m
        A, lbA, ubA = qp.A, qp.lbA, qp.ubA
        if m and (not np.all(np.isfinite(A)) or np.any(np.isnan(lbA)) or np.any(np.isnan(ubA))):
            return QPResult(
                np.full(n, np.nan), "failed", self.name, message="non-finite constraint rows"
            )
        if np.any(np.isnan(qp.lb)) or np.any(np.isnan(qp.ub)):
            return QPResult(np.full(n, np.nan), "failed", self.name, message="NaN bounds")
        fac = self._factor(qp) if self.formulation == "factored" else None
        if fac is not None and fac.eq_residual > self.primal_tol:
            return QPResult(
                np.full(n, np.nan),
                "infeasible",
                self.name,
                message=f"inconsistent equalities (residual {fac.eq_residual:.3g})",
            )
        if fac is not None:
            k = fac.g.shape[0]
            if k == 0:  # the equalities fix v
                res = QPResult(fac.vp.copy(), "optimal", self.name, message="fixed by equalities")
            else:
                inf = np.full(k, np.inf)
                res = self.backend.solve_arrays(
                    np.eye(k), fac.g, -inf, inf, fac.A, fac.lbA, fac.ubA
                )
                if res.status == "optimal":
                    res.x = fac.vp + fac.T @ res.x
            res.y_bounds = res.y_rows = None  # not mapped back in this formulation
            res.message += " (factored formulation)"
        else:
            H, g = qp.H, qp.g
            s = float(np.max(np.abs(np.diag(H)))) if self.scale else 1.0
            if not (s > 0.0 and np.isfinite(s)):
                s = 1.0
            if s != 1.0:
                H, g = H / s, g / s
            res = self.backend.solve_arrays(H, g, qp.lb, qp.ub, A, lbA, ubA)
            if s != 1.0 and res.status == "optimal":
                if res.y_bounds is not None:
                    res.y_bounds = res.y_bounds * s
                if res.y_rows is not None:
                    res.y_rows = res.y_rows * s
        if res.status != "optimal":
            return res
        x = res.x
        if not np.all(np.isfinite(x)):
            res.status, res.message = "failed", f"{res.message}; non-finite x"
            return res
        vb, vr = qp.primal_violation(x)
        res.primal_violation = max(vb, vr)
        xn = float(np.max(np.abs(x)))
        axn = float(np.max(np.abs(A)) * xn) if m else 0.0
        if vb > self.primal_tol * (1.0 + xn) or vr > self.primal_tol * (1.0 + axn):
            res.status = "failed"
            res.message = (
                f"{res.message}; reported optimal but primal violation "
                f"bounds {vb:.3g}, rows {vr:.3g}"
            )
            return res
        if self.check_kkt:
            c = qp.check(x)
            if c["stationarity_signed"] > self.kkt_tol * c["scale"]:
                res.status = "failed"
                res.message = (
                    f"{res.message}; reported optimal but stationarity "
                    f"{c['stationarity_signed']:.3g} (scale {c['scale']:.3g})"
                )
        return res

    @staticmethod
    def _factor(qp: QP) -> _Factored | None:
        """The exactly equivalent well-scaled problem, or None when not applicable.

        Equalities ``E v = e`` are eliminated by an SVD (``v = vp + Z u``, ``Z`` orthonormal,
        rank-revealing: dependent rows are fine, inconsistent ones are reported in
        ``eq_residual``); the cost ``1/2 ||F Z u - (f - F vp)||^2`` is factored as
        ``F Z = Q R`` and ``w = R u``, so that its Hessian is ``I``. Bounds and inequality rows
        become rows in ``w``, each normalised to unit inf-norm. None when the problem has no
        factors or ``F Z`` is rank deficient (then the normal formulation is used).
        """
        n = qp.n
        if not qp.has_factors:
            return None
        F, f = qp.F, qp.f
        eq = qp.is_equality
        A = qp.A
        if eq.any():
            E, e = A[eq], qp.lbA[eq]
            U, S, Vt = np.linalg.svd(E)
            r = int(np.sum(S > 1e-12 * S[0])) if S[0] > 0 else 0
            vp = Vt[:r].T @ ((U[:, :r].T @ e) / S[:r])
            eq_res = float(np.max(np.abs(E @ vp - e))) / (1.0 + float(np.max(np.abs(e))))
            Z = Vt[r:].T  # (n, k)
            FZ, fr = F @ Z, f - F @ vp
        else:
            vp, Z, FZ, fr, eq_res = np.zeros(n), None, F, f, 0.0
        k = FZ.shape[1]
        if k == 0:
            T = np.zeros((n, 0))
            return _Factored(vp, T, np.zeros(0), np.zeros((0, 0)), np.zeros(0), np.zeros(0), eq_res)
        if FZ.shape[0] < k:
            return None
        R = np.linalg.qr(np.column_stack((FZ, fr)), mode="r")  # (min(p, k+1), k+1)
        d = np.abs(np.diag(R[:k, :k]))
        if not np.all(np.isfinite(R)) or d.min() <= 1e-14 * d.max():
            return None
        Rinv = np.linalg.inv(R[:k, :k])  # upper triangular
        T = Rinv if Z is None else Z @ Rinv  # v = vp + T w
        ib = np.flatnonzero(np.isfinite(qp.lb) | np.isfinite(qp.ub))
        ineq = ~eq
        Ain = A[ineq]
        rows = np.concatenate((T[ib], Ain @ T), axis=0)
        Avp = Ain @ vp
        lo = np.concatenate((qp.lb[ib] - vp[ib], qp.lbA[ineq] - Avp))
        hi = np.concatenate((qp.ub[ib] - vp[ib], qp.ubA[ineq] - Avp))
        dn = np.max(np.abs(rows), axis=1) if rows.shape[0] else np.zeros(0)
        dn = np.where(dn > 0.0, dn, 1.0)
        return _Factored(vp, T, -R[:k, k], rows / dn[:, None], lo / dn, hi / dn, eq_res)


def _bounds_only(qp: QP) -> QP:
    """A QP sharing ``H, g, lb, ub`` with ``qp`` and without its general rows."""
    out = QP.__new__(QP)
    out.__dict__.update(qp.__dict__)
    out.m = 0
    return out
