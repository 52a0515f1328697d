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

**Closed forms** (``closed_form = False`` forces the QP chain, the reference that
``tests/test_step_reference.py`` compares them with):

* one task whose rows are the identity (``identity_rows``, the joint-space SMC's
  ``v = v_des``) with bounds only and no constraint is the QP ``min w ||v - b||^2,
  lb <= v <= ub``, separable per joint with a positive weight: its unique minimiser is
  ``clip(b, lb, ub)``, taken directly when ``b`` is finite and ``lb <= ub`` (otherwise 1-4).
  The task gives way (``qp_relaxed``) exactly when steps 1-2 would say so;
* step 1 is an equality-constrained least-squares problem under bounds, solved by the
  null-space method (a QR of the rows) with a few primal active-set passes on the bounds
  (a violated bound held, a wrong-signed one released); an answer is taken only when it is
  a KKT point, hence step 1's optimum (the cost is strictly convex on the equalities' null
  space), and the QP is skipped. Otherwise (dependent or unmet rows, no KKT point in
  ``ACTIVE_SET_PASSES``) step 1 goes to the QP. Compiled only (``opspace._native.step_one``
  on Eigen's QR, src/native/stack_core.hpp); its readable reference is in the tests
  (``tests/stack_reference.py``);
* step 2, where step 1 was proved infeasible: the weighted problem, its cost kept as its
  factor ``F = [sqrt(w_t) A_t]`` (never ``F^T F``, whose 1e16 spread of weights rounds the
  light ones away), the constraints as equalities. Goldfarb and Idnani's dual active-set
  method, on the problem rewritten in ``u = R v`` (``F = Q R``: an identity Hessian), finds
  the active bounds in finitely many steps from the unconstrained optimum; the answer is
  then solved on that set by the null-space method on ``F``'s rows (a Householder QR of
  ``F Z``, heavy rows first), whose accuracy does not pass through ``R^-1``. Compiled only
  (``opspace._native.step_two``, src/native/dual_active_set.hpp); where it finds no answer,
  or the constraints and bounds contradict, step 2 goes to the QP.

An event is recorded when an episode of relaxation starts (the set of relaxed rows changes
to a non-empty one), not at every step of it.
Equations: docs/equations.md §8.8.
"""

from __future__ import annotations

import numpy as np

from ..core import native
from ..core.declared import Structure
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
        # tuples: a change is an assignment (declared), never an edit in place
        self.tasks = tuple(sorted(tasks, key=lambda t: t.priority))
        self.constraints = tuple(sorted(constraints, key=lambda c: c.priority))
        self.bounds = tuple(bounds)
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
        #: the one identity task under bounds only: its QP is a clip (see the module doc)
        self.clip_form = (len(self.tasks) == 1 and not self.constraints
                          and t0.identity_rows and bool(np.all(np.asarray(t0.weight) > 0)))
        #: take the closed forms where they apply (False: always the QP chain, the
        #: reference the tests compare them with)
        self.closed_form = True
        self.closed_hits = 0  # solves answered by a closed form (since construction)
        self.active_hits = 0  # ... of them with a bound held active
        #: solves whose step 1 the closed form proved infeasible (its QP skipped)
        self.infeasible_hits = 0
        #: ... and whose step 2 the closed form then answered (:meth:`_step_two`)
        self.step_two_hits = 0
        self.relaxed: tuple[str, ...] = ()  # rows given way at the last solve
        self.active: tuple = ()  # bounds the last closed-form step 1 held active
        self.fallback = False  # a constraint gave way or the last resort was used
        self._empty, self._no_rows = np.zeros(0), np.zeros((0, n))
        self._active_out = np.zeros(n, dtype=np.int32)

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
        if self.closed_form and self.clip_form:
            x = self._clipped(task_rows[0][2], lb, ub)
            if x is not None:  # unclipped: the task holds exactly (no residual to test)
                names = () if (x == task_rows[0][2]).all() else self._gave_way(task_rows, x)
                self.closed_hits += 1
                return self._done(s.t, x, names, False)
        qp = self.qp
        top = self.tasks[0].priority
        if self.lexicographic:
            level = [r for r in task_rows if r[0].priority == top]
            n_rows = sum(len(b) for _, _, b in level) + sum(len(b) for _, _, b in cons)
            if n_rows <= self.n:
                lower = [r for r in task_rows if r[0].priority != top]
                infeasible = False
                if self.closed_form:
                    x = self._step_one(lower, (*level, *cons), lb, ub)
                    if isinstance(x, np.ndarray):
                        self.closed_hits += 1
                        self.active_hits += bool(self.active)
                        return self._done(s.t, x, (), False)
                    infeasible = x is self.INFEASIBLE
                    self.infeasible_hits += infeasible
                    if infeasible:  # step 2 in closed form (its QP skipped if answered)
                        x = self._step_two(task_rows, cons, lb, ub)
                        if x is not None:
                            self.step_two_hits += 1
                            return self._done(s.t, x, self._gave_way(level, x), False)
                if not infeasible:  # (a proved-infeasible step 1: no QP for it)
                    cost = self._lower_cost(lower) if lower else None
                    qp.reset()
                    if cost is None:  # no lower level: a tiny regularisation
                        qp.add_regularisation(1.0)
                    else:
                        qp.add_cost(*cost)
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

    def answer_clip(self, t: float, b: np.ndarray | None, x: np.ndarray) -> None:
        """Book a clip of the one identity task's target ``b`` to ``x`` (n,) that a compiled
        step computed (:attr:`clip_form`: the joint-space SMC's kernel) as :meth:`solve`
        books its own closed form: the count, and a ``qp_relaxed`` event where an episode
        of the task giving way starts. ``b`` None: no bound cut it (``x`` is the target)."""
        names = () if b is None or (x == b).all() else self._gave_way(
            [(self.tasks[0], np.eye(self.n), b)], x)
        self.closed_hits += 1
        self._done(t, x, names, False)

    def answer_clips(self, ts: np.ndarray, clipped: np.ndarray, b: np.ndarray,
                     x: np.ndarray) -> None:
        """:meth:`answer_clip` for a run of compiled steps at the stamps ``ts`` (K,):
        ``clipped`` (K,) where the clip cut the target, ``b`` and ``x`` (K, n) their targets
        and clips (read only where ``clipped``; elsewhere the task held exactly)."""
        K = len(ts)
        idx = np.flatnonzero(clipped)
        prev = -1
        for k in idx:
            if k != prev + 1:  # a step between held the task: the episode ended there
                self.relaxed, self.fallback = (), False
            self.answer_clip(ts[k], b[k], x[k])
            prev = k
        self.closed_hits += K - len(idx)
        if K and prev != K - 1:
            self.relaxed, self.fallback = (), False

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

    def _step_one(self, lower, eq_rows, lb, ub) -> np.ndarray | str | None:
        """Step 1 in closed form, compiled (``opspace._native.step_one``,
        src/native/stack_core.hpp): the minimiser of the lower levels' cost (normalised,
        :meth:`_lower_cost`; none: the regularisation ``1/2 ||v||^2``) subject to the
        equalities ``eq_rows`` and the bounds, by the null-space method on a QR of the rows
        with primal active-set passes on the bounds (a violated bound held, with one degree
        of freedom left the one that ends the equalities' line nearest the minimiser; a
        wrong-signed one released), taken only at a KKT point: rows met to :attr:`KKT_TOL`,
        every bound met, the active bounds' multipliers of the right sign (the cost is
        strictly convex on the equalities' null space, so that is the unique optimum).
        :attr:`INFEASIBLE` where, with one degree of freedom left, no point of the line
        meets the bounds by more than :attr:`INFEASIBLE_MARGIN`; None (the QP decides)
        where a pass is rank deficient, no KKT point is found in :attr:`ACTIVE_SET_PASSES`
        changes of the active set, lower levels have no rows, or on the reference path
        (:attr:`native` off). ``self.active``: the bounds held at the answer, ``((joint,
        "lower"|"upper"), ...)``. Its readable reference: tests/stack_reference.py."""
        if not (self.native and native.enabled()) or (
                lower and not sum(len(b) for _, _, b in lower)):
            return None
        n = self.n
        A_low, b_low = self._stacked(lower)
        w_low = self._row_weights(lower)
        E, e = self._stacked(eq_rows)
        v = np.empty(n)
        status, na = native._native.step_one(
            A_low, b_low, w_low, E, e, self._empty if lb is None else lb,
            self._empty if ub is None else ub, self.ACTIVE_SET_PASSES, self.KKT_TOL,
            self.INFEASIBLE_MARGIN, v, self._active_out)
        if status == 1:
            self.active = self._active_bounds(na)
            return v
        return self.INFEASIBLE if status == 2 else None

    def _stacked(self, rows) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` of ``rows`` ``[(obj, A_i, b_i), ...]`` stacked in their order (one:
        its own arrays; none: ``(0, n)`` and ``(0,)``)."""
        if len(rows) == 1:
            return rows[0][1], rows[0][2]
        if not rows:
            return self._no_rows, self._empty
        return np.vstack([A for _, A, _ in rows]), np.concatenate([b for _, _, b in rows])

    @staticmethod
    def _row_weights(rows) -> np.ndarray:
        """Each row's weight (tasks' scalar or per-row ``weight``), stacked as
        :meth:`_stacked` stacks the rows."""
        return np.concatenate([np.broadcast_to(np.asarray(t.weight, dtype=float), (len(b),))
                               for t, _, b in rows]) if rows else np.zeros(0)

    def _active_bounds(self, na: int) -> tuple:
        """The compiled step 1's active bounds (``_active_out``, +-(joint + 1), + upper) as
        ``self.active`` holds them: ``((joint, "lower"|"upper"), ...)``."""
        if not na:  # (nearly every step: no generator over an empty slice)
            return ()
        return tuple((abs(int(a)) - 1, "lower" if a < 0 else "upper")
                     for a in self._active_out[:na])

    def closed_form_answered(self, t: float, x: np.ndarray, na: int) -> np.ndarray:
        """The bookkeeping of :meth:`solve` for a step 1 answered in closed form outside it
        (the op-space SMPC's compiled step): the counters, the ``na`` active bounds in
        ``_active_out``, and :meth:`_done` with no row given way. Returns ``x``."""
        self.closed_hits += 1
        self.active_hits += bool(na)
        self.active = self._active_bounds(na)
        return self._done(t, x, (), False)

    def step_two_answered(self, t: float, x: np.ndarray, na: int, gave_way: bool) -> np.ndarray:
        """:meth:`closed_form_answered` for a step 1 proved infeasible and a step 2 answered
        in closed form outside :meth:`solve` (the compiled step, one top-level task):
        ``gave_way`` whether the top task did (:meth:`_gave_way`). Returns ``x``."""
        self.infeasible_hits += 1
        self.step_two_hits += 1
        self.active = self._active_bounds(na)
        names = (self.tasks[0].name,) if gave_way else ()
        return self._done(t, x, names, False)

    def answered_run(self, ts: np.ndarray, codes: np.ndarray, na: np.ndarray) -> None:
        """:meth:`closed_form_answered` / :meth:`step_two_answered` for a run of compiled
        steps (the compiled period, ``opspace.sim.fused``): their stamps ``ts`` [s], answer
        codes (1: step 1; 2, 3: step 2 with the top task given way or held) and numbers of
        active bounds; ``_active_out`` holds the last step's bounds."""
        last = len(ts) - 1
        if np.all(codes == 1):  # (nearly every run: no relaxation, counted at once)
            self.closed_hits += len(ts)
            self.active_hits += int(np.count_nonzero(na))
            self.active = self._active_bounds(int(na[last]))
            self._done(float(ts[last]), None, (), False)
            return
        for t, code, n_act in zip(ts.tolist(), codes.tolist(), na.tolist(), strict=True):
            if code == 1:
                self.closed_form_answered(t, None, n_act)
            else:
                self.step_two_answered(t, None, n_act, gave_way=code == 2)
        self.active = self._active_bounds(int(na[last]))  # (_active_out: the last step's)

    def _lower_cost(self, rows) -> tuple[np.ndarray, np.ndarray]:
        """``(H, g)`` of the lower levels' weighted cost ``sum w A^T A``, ``-sum w A^T b``
        divided by its largest diagonal (same minimiser, unit-scale Hessian), by the compiled
        kernel the compiled steps use (``opspace._native.lower_cost``); ``rows`` not empty."""
        A = np.vstack([a for _, a, _ in rows])
        b = np.concatenate([bb for _, _, bb in rows])
        w = np.concatenate([np.broadcast_to(np.asarray(t.weight, dtype=float), (len(bb),))
                            for t, _, bb in rows])
        return native._native.lower_cost(A, b, w)

    #: the closed forms (compiled: ``opspace._native.step_one``, ``step_two``); False: the
    #: QP chain answers every step (the reference path)
    native = Structure(True)
    #: declared (:mod:`opspace.core.declared`): a compiled controller copies them
    tasks, constraints, bounds = Structure(), Structure(), Structure()
    lexicographic, closed_form = Structure(), Structure()

    #: the closed-form equality optimum is accepted with row residuals up to this times
    #: ``1 + max|E| ||v||_inf`` (the exact layer's own primal tolerance)
    KKT_TOL = 1e-9

    #: bounds the closed form may make active, one a pass (a primal active-set step on the
    #: QR solution); beyond that the QP decides
    ACTIVE_SET_PASSES = 4

    #: step 1 is declared infeasible only when every point of its equalities' line leaves a
    #: bound by more than this times ``1 + max|v|`` (far beyond the QP's own tolerances, so
    #: the exact QP this skips would have failed too)
    INFEASIBLE_MARGIN = 1e-6

    #: what :meth:`_step_one` returns for a step 1 proved infeasible
    INFEASIBLE = "infeasible"

    def _step_two(self, task_rows, cons, lb, ub) -> np.ndarray | None:
        """Step 2 in closed form, where step 1 was proved infeasible: the weighted problem
        ``min sum_t w_t ||A_t v - b_t||^2`` subject to the constraints ``E v = e`` and the
        bounds, the same QP the factored formulation gives daqp, on its factor ``F =
        [sqrt(w_t) A_t]`` (the levels in priority order, heavy first), by the compiled
        ``opspace._native.step_two``: Goldfarb and Idnani's dual active-set method finds the
        active bounds, the answer is solved on them from ``F``'s rows (see the module doc).
        The velocity task makes the cost strictly convex, so the optimum is unique. None (the
        QP decides) where it finds none, where the constraints and bounds contradict, on the
        reference path (:attr:`native` off: the QP chain is the reference) and for a task
        weighted by a full matrix (``(m, m)``)."""
        if not (self.native and native.enabled()) or any(
                np.ndim(t.weight) > 1 for t, _, _ in task_rows):
            return None
        A, b = self._stacked(task_rows)
        w = np.sqrt(self._row_weights(task_rows))
        F, f = w[:, None] * A, w * b
        if not (np.isfinite(F).all() and np.isfinite(f).all()):
            return None
        E, e = self._stacked(cons)
        v = np.empty(self.n)
        status, na = native._native.step_two(
            F, f, E, e, self._empty if lb is None else lb, self._empty if ub is None else ub,
            self.ACTIVE_SET_PASSES, self.KKT_TOL, self.INFEASIBLE_MARGIN, v, self._active_out)
        if status == 1:
            self.active = self._active_bounds(na)
            return v
        return None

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
