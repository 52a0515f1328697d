"""The task stack: tasks and constraints with priorities -> the equivalent control ``v``.

Solve order (each QP goes through one residual check, :meth:`SafeQPSolver.attempt`):

1. **lexicographic** (when ``lexicographic``): the top task level as equalities besides the
   constraints, the lower levels' weighted cost (normalised; for the joint-velocity task the
   identity Hessian of ``min ||v + qd/Ts||^2``). With the thesis's weights (1e10 vs
   ``Ts^2``) this *is* the weighted optimum to double precision, and well conditioned.
2. **weighted**: every task with its weight (levels by weight, the thesis's 2.16) subject to
   the constraints, in the factored (well-scaled) or normal formulation. When its solution
   leaves a residual on the top task (above 1e-6 of the rows' scale), the top task *gave
   way* (least squares instead of exact): an event ``qp_relaxed`` names its rows.
3. **constraints give way**, lowest priority first: a contradicting constraint's rows move
   into the cost with weight ``relax_weight`` (above every task), until the problem solves;
   each is an event ``qp_fallback`` (``stage = "relax_constraint"``) naming its rows. Hard
   constraints never give way silently, and never before every task has.
4. **last resort**: only the bounds are left; :class:`SafeQPSolver`'s own chain
   (clipped unconstrained minimiser, zeros) with its events. Bounds are never dropped.

**Closed form** (before 1-4): one task whose rows are the identity (``identity_rows``, the
joint-space SMC's ``v = v_des``) with bounds only and no constraint is the QP
``min w ||v - b||^2, lb <= v <= ub``, separable per joint with a positive weight: its unique
minimiser is ``clip(b, lb, ub)``, taken directly when ``b`` is finite and ``lb <= ub``
(otherwise 1-4, which handle the rest). The task gives way (``qp_relaxed``) exactly when
steps 1-2 would say so; ``closed_form = False`` forces 1-4 (tests compare the two).

An event is recorded when an episode of relaxation starts (the set of relaxed rows changes
to a non-empty one), not at every step of it.
"""

from __future__ import annotations

import numpy as np

from .qp import QP, SafeQPSolver
from .tasks.base import BoundConstraint, EqualityConstraint, StepState, Task


class TaskStack:
    """Parameters
    ----------
    n : number of variables (joints).
    tasks, constraints, bounds : lists of :class:`Task`, :class:`EqualityConstraint`,
        :class:`BoundConstraint`.
    solver : QP backend name. formulation : "factored" (default) or "normal" for step 2.
    lexicographic : try step 1 first.
    relax_weight : weight of a constraint's rows once it gives way (default: 1e2 times the
        largest task weight).
    """

    def __init__(self, n: int, tasks: list[Task], constraints: list[EqualityConstraint] = (),
                 bounds: list[BoundConstraint] = (), solver: str = "daqp",
                 formulation: str = "factored", lexicographic: bool = False,
                 relax_weight: float | None = None):
        if not tasks:
            raise ValueError("TaskStack: at least one task")
        if formulation not in ("factored", "normal"):
            raise ValueError(f"formulation {formulation!r}: one of factored, normal")
        self.n = n
        self.tasks = sorted(tasks, key=lambda t: t.priority)
        self.constraints = sorted(constraints, key=lambda c: c.priority)
        self.bounds = list(bounds)
        self.lexicographic = lexicographic
        self.events: list[dict] = []
        # step 1: identity-like Hessian, strict residual check; step 2: the weighted problem
        self.exact = SafeQPSolver(solver, formulation="normal", primal_tol=1e-9)
        self.weighted = SafeQPSolver(solver, formulation=formulation)
        self.weighted.events = self.events
        wmax = max(float(np.max(t.weight)) for t in self.tasks)
        self.relax_weight = relax_weight if relax_weight is not None else 1e2 * wmax
        self.qp = QP(n)
        t0 = self.tasks[0]
        self.closed_form = (len(self.tasks) == 1 and not self.constraints
                            and t0.identity_rows and bool(np.all(np.asarray(t0.weight) > 0)))
        self.relaxed: tuple[str, ...] = ()  # rows given way at the last solve
        self.fallback = False  # a constraint gave way or the last resort was used

    # -- building -----------------------------------------------------------------------
    def reset(self, q, kin) -> None:
        for obj in (*self.tasks, *self.constraints, *self.bounds):
            obj.reset(q, kin)
        self.events.clear()
        self.relaxed, self.fallback = (), False

    def _bounds(self, s: StepState):
        lb = ub = None
        for b in self.bounds:
            lo, hi = b.bounds(s)
            lb = lo if lb is None else np.maximum(lb, lo)
            ub = hi if ub is None else np.minimum(ub, hi)
        return lb, ub

    # -- solving ------------------------------------------------------------------------
    def solve(self, s: StepState) -> np.ndarray:
        """``v`` (n,) for the state ``s``; never raises, always finite."""
        task_rows = [(t, *t.rows(s)) for t in self.tasks]
        cons = [(c, *c.rows(s)) for c in self.constraints]
        lb, ub = self._bounds(s)
        if self.closed_form:
            x = self._clipped(task_rows[0][2], lb, ub)
            if x is not None:  # unclipped: the task holds exactly (no residual to test)
                names = () if (x == task_rows[0][2]).all() else self._gave_way(task_rows, x)
                return self._done(s.t, x, names, False)
        qp = self.qp
        top = self.tasks[0].priority
        if self.lexicographic:
            level = [r for r in task_rows if r[0].priority == top]
            n_rows = sum(len(b) for _, _, b in level) + sum(len(b) for _, _, b in cons)
            if n_rows <= self.n:
                qp.reset()
                self._add_cost(qp, [r for r in task_rows if r[0].priority != top])
                for _, A, b in (*level, *cons):
                    qp.add_equality(A, b)
                if lb is not None:
                    qp.set_bounds(lb, ub)
                res = self.exact.attempt(qp)
                if res.status == "optimal":
                    return self._done(s.t, res.x, (), False)
        top_rows = [r for r in task_rows if r[0].priority == top]
        soft: list = []  # constraints that gave way
        reason = ""
        for k in range(len(cons) + 1):
            keep = cons[:len(cons) - k]
            soft = cons[len(cons) - k:]
            qp.reset()
            for t, A, b in task_rows:
                qp.add_task(A, b, t.weight)
            for _, A, b in soft:
                qp.add_task(A, b, self.relax_weight)
            for _, A, b in keep:
                qp.add_equality(A, b)
            if lb is not None:
                qp.set_bounds(lb, ub)
            res = self.weighted.attempt(qp)
            if res.status == "optimal":
                names = self._gave_way(top_rows, res.x) + tuple(c.name for c, _, _ in soft)
                return self._done(s.t, res.x, names, bool(soft), reason)
            reason = res.message
        # last resort: every constraint soft, bounds only, SafeQPSolver's own chain
        res = self.weighted.solve(qp, t=s.t)
        names = (tuple(t.name for t, _, _ in top_rows) + tuple(c.name for c, _, _ in cons)
                 + ("last_resort",))
        return self._done(s.t, res.x, names, True, reason)

    @staticmethod
    def _clipped(b: np.ndarray, lb, ub) -> np.ndarray | None:
        """``clip(b, lb, ub)`` (n,), the closed-form minimiser; None where it does not
        apply (``b`` not finite, a bound NaN or ``lb > ub``)."""
        if not np.isfinite(b).all():
            return None
        if lb is None:
            return np.array(b, dtype=float)
        if not (lb <= ub).all():  # also False for a NaN bound
            return None
        return np.minimum(np.maximum(b, lb), ub)

    @staticmethod
    def _gave_way(top_rows, x) -> tuple[str, ...]:
        """The top-level tasks that ``x`` does not realise exactly: residual above 1e-6 of
        the rows' scale (the weighted optimum with the thesis's 1e10 : Ts^2 weights realises
        a feasible top task to ~1e-12, so a larger residual means it gave way)."""
        out = []
        for t, A, b in top_rows:
            r = float(np.max(np.abs(A @ x - b)))
            scale = 1.0 + float(np.max(np.abs(b))) + float(np.max(np.abs(A))) * float(
                np.max(np.abs(x)))
            if r > 1e-6 * scale:
                out.append(t.name)
        return tuple(out)

    def _add_cost(self, qp: QP, rows) -> None:
        """The lower levels' weighted cost, divided by its largest diagonal (same minimiser,
        unit-scale Hessian); a tiny regularisation if there is none."""
        if not rows:
            qp.add_regularisation(1.0)
            return
        H = np.zeros((self.n, self.n))
        g = np.zeros(self.n)
        for t, A, b in rows:  # sum of w A^T A, -w A^T b (no cost factors: step 1 is "normal")
            wA = (np.asarray(t.weight)[:, None] * A) if np.ndim(t.weight) else t.weight * A
            H += A.T @ wA
            g -= wA.T @ b
        scale = float(np.max(np.diag(H)))
        if not (scale > 0.0 and np.isfinite(scale)):
            scale = 1.0
        qp.add_cost(H / scale, g / scale)

    def _done(self, t, x, names: tuple[str, ...], fallback: bool, reason: str = ""):
        if names and names != self.relaxed:  # an episode of relaxation starts
            kind = "qp_fallback" if fallback else "qp_relaxed"
            ev = {"t": t, "kind": kind, "rows": list(names)}
            if fallback:
                ev["stage"] = "relax_constraint"
            if reason:
                ev["reason"] = reason
            self.events.append(ev)
        self.relaxed, self.fallback = names, fallback
        return x
