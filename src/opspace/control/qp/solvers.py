"""QP solver backends behind one interface, and the never-failing wrapper used by controllers.

Backends (chosen by name, :data:`SOLVERS`, :func:`get_solver`):

- ``"daqp"``: dual active-set (``daqp.solve``); bounds are passed as its "simple bounds"
  (the first ``n`` entries of its bound vectors), equalities with ``sense = 5``.
- ``"quadprog"``: Goldfarb-Idnani dual method, form ``min 1/2 x^T G x - a^T x`` s.t.
  ``C^T x >= b`` with the first ``meq`` columns equalities. Every finite side of every row and
  bound becomes one column. ``G`` must be positive definite: when quadprog rejects ``H`` the
  solve is retried once with ``H + 1e-10 max(1, max|diag H|) I`` and the message says so.
- ``"proxsuite"``: ProxQP dense (``proxsuite.proxqp.dense.solve``), equalities as ``A x = b``,
  inequality rows as ``l <= C x <= u``, bounds as its box constraints; ``eps_abs = 1e-9`` and
  a checked duality gap ``<= 1e-9 + 1e-13 * (its largest term)``. An iterative method: it may
  stop at its iteration limit (``"failed"``), which :class:`SafeQPSolver` handles as a failure.

A backend never raises: a library exception becomes ``status = "failed"`` with the exception in
``message``; crossed sides (``lb > ub`` or ``lbA > ubA``) give ``"infeasible"`` without calling
the library. Duals follow :mod:`opspace.control.qp.problem`'s convention
(``H x + g + y_bounds + A^T y_rows = 0``).

:class:`SafeQPSolver` adds input checks, scaling, residual verification and the fallback chain;
it never raises and always returns a finite ``x``.
Equations: docs/equations.md §8.8.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from opspace.control.qp.problem import QP
from opspace.core.errors import QPError, UnknownNameError

__all__ = [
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

Array = NDArray[np.float64]

#: the fallback stages of :class:`SafeQPSolver`, in order
FALLBACK_STAGES = ("drop_rows", "clipped_unconstrained", "zeros")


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
