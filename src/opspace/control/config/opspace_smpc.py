"""The configuration of the operational-space sliding-mode MPC (:class:`OpSpaceSMPCConfig`):
the task impedance and its schedule, the target's limiter, the extra tasks of the QP."""

from __future__ import annotations

from typing import ClassVar

from ...core.errors import ScenarioError
from ...core.impedance import ImpedanceModel
from ..opspace_smpc import OpSpaceSMPC
from ..tasks import build_tasks
from .checks import check_impedance, task_forcing, task_target, task_vector
from .fields import BuildContext, Entry, Vector, keyword_config, param
from .parts import SCHEDULE_FIELDS, FilterTrackingParams, OpSpaceParams, SMCParams


@keyword_config
class OpSpaceSMPCConfig(SMCParams, FilterTrackingParams, OpSpaceParams):
    """Operational-space sliding-mode MPC (:class:`OpSpaceSMPC`)."""

    type: ClassVar[str] = "opspace_smpc"
    doc: ClassVar[str] = ("operational-space sliding-mode MPC: task impedance, QP equivalent "
                          "control, null-space surfaces, constraints, prediction "
                          "(docs/equations.md §8-9, thesis ch. 4)")

    schedule: tuple[Entry, ...] = param(
        "tables", [], "stiffness/damping changes, each {type = \"ramp\", t = ..., K = [...], "
        "D = [...], ramp = 0.5, budget = 0.0}: ramped, an increase paid by the damper's "
        "dissipation (opspace.control.impedance_schedule)", items=(("ramp", SCHEDULE_FIELDS),),
        max_length=64)
    target_v_max: Vector | None = param(
        "vector", None, "rate limit of the target [m/s, rad/s on angles] (default: none, a "
        "target is taken at once)", check="positive", length=None, optional=True)
    target_a_max: Vector | None = param(
        "vector", None, "acceleration limit of the target [m/s^2, rad/s^2]",
        check="positive", length=None, optional=True)

    def _changes(self, p, ctx, m, M, D, K):
        """The schedule as ``(t, K, D, ramp, budget)`` tuples (each target impedance's poles
        checked against ``Ts``) and the limiter's bounds."""
        changes = []
        for i, e in enumerate(p["schedule"]):
            where = f"{ctx.path}.schedule[{i}]"
            if e.get("K") is None and e.get("D") is None:
                raise ScenarioError(f"{where}.K", None, "give K and/or D (the new gains)")
            sub = BuildContext(q0=ctx.q0, Ts=ctx.Ts, path=where)
            K1, D1 = (task_vector(e, k, m, sub) if e.get(k) is not None else None
                      for k in ("K", "D"))
            check_impedance(sub, ("M", "D", "K"), M, D if D1 is None else D1,
                            K if K1 is None else K1, {**e, "M": p["M"], "D": e.get("D", p["D"]),
                                                      "K": e.get("K", p["K"])})
            changes.append((e["t"], K1, D1, e["ramp"], e["budget"]))
        if (p["target_v_max"] is None) != (p["target_a_max"] is None):
            key = "target_a_max" if p["target_a_max"] is None else "target_v_max"
            raise ScenarioError(f"{ctx.path}.{key}", None, "give target_v_max and "
                                "target_a_max together (or neither: no limiter)")
        return (changes, task_vector(p, "target_v_max", m, ctx),
                task_vector(p, "target_a_max", m, ctx))

    def _build(self, p, model, ctx):
        idx, x_d, locked = task_target(p, model, ctx)
        M, D, K = (task_vector(p, k, len(idx), ctx) for k in ("M", "D", "K"))
        check_impedance(ctx, ("M", "D", "K"), M, D, K, p)
        changes, v_max, a_max = self._changes(p, ctx, len(idx), M, D, K)
        sw, limits, delay = self._smc_parts(p, model, ctx)
        ctrl = OpSpaceSMPC(model, ctx.Ts, idx, M, D, K, x_d, sw, null_space=p["null_space"],
                           Q1=p["Q1"], Q2=p["Q2"], hold_orientation=p["hold_orientation"],
                           l1=p["l1"], l2=p["l2"], locked=locked,
                           limits=limits, delay=delay, prediction=p["prediction"],
                           solver=p["solver"], formulation=p["formulation"],
                           friction_compensation=self._friction(
                               p, model, ctx, supported=p["torque_filter"] == "ignore"),
                           use_wrench=p["use_wrench"], ismc=p["ismc"],
                           extra_tasks=build_tasks(p["tasks"], model, ctx.Ts,
                                                   f"{ctx.path}.tasks"),
                           channel=self._maybe_channel(p, model, ctx, delay),
                           schedule=changes, target_v_max=v_max, target_a_max=a_max)
        imp = ImpedanceModel(M=M, D=D, K=K, forcing=task_forcing(K, x_d, idx, ctx.wrench),
                             coordinate="task", idx=idx, x_d=x_d)
        return ctrl, imp
