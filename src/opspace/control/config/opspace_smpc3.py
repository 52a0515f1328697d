"""The configuration of the 3rd-order operational-space SMPC through the filtered channel
(:class:`OpSpaceSMPC3Config`)."""

from __future__ import annotations

from typing import ClassVar

from ...core.impedance import ImpedanceModel
from ...core.schema import N
from ..joint_limits import JointLimits
from ..opspace_smpc3 import OpSpaceSMPC3
from .checks import check_impedance3, task_forcing, task_target, task_vector
from .fields import Vector, keyword_config, param
from .parts import FLParams, OpSpaceCommonParams, SMCParams, TaskImpedance3Params


@keyword_config
class OpSpaceSMPC3Config(SMCParams, FLParams, OpSpaceCommonParams, TaskImpedance3Params):
    """3rd-order operational-space SMPC through the filtered channel
    (:class:`OpSpaceSMPC3`)."""

    type: ClassVar[str] = "opspace_smpc3"
    doc: ClassVar[str] = ("3rd-order operational-space SMPC on the feedback-linearised robot "
                          "+ filter: QP at jerk level (docs/equations.md §12.3, thesis 5.19-5.36)")

    l3: float = param("float", 1.1, "third constraint pole lambda_3 [1/s] (thesis 5.4.3: "
                      "3.5, 2.5, 1.1)", check="positive")
    qddd_max: Vector | None = param("vector", None, "jerk limit [rad/s^3] (default: qdd_max "
                                    "/ 0.02 s)", check="positive", length=N, optional=True)

    def _build(self, p, model, ctx):
        idx, x_d, locked = task_target(p, model, ctx)
        P, Q, R, T = (task_vector(p, k, len(idx), ctx) for k in ("P", "Q", "R", "T"))
        check_impedance3(ctx, ("P", "Q", "R", "T"), P, Q, R, T, p)
        sw, limits, delay = self._smc_parts(p, model, ctx)
        if limits is not None and p["qddd_max"] is not None:
            limits = JointLimits(model.q_min, model.q_max, model.qd_max, p["qdd_max"],
                                 ctx.Ts, margin=p["limit_margin"], qddd_max=p["qddd_max"])
        channel = self._channel(p, model, ctx, delay, p["friction_compensation"])
        ctrl = OpSpaceSMPC3(model, ctx.Ts, idx, P, Q, R, T, x_d, sw, channel,
                            null_space=p["null_space"], Q1=p["Q1"], Q2=p["Q2"],
                            hold_orientation=p["hold_orientation"], l1=p["l1"], l2=p["l2"],
                            l3=p["l3"], locked=locked, limits=limits, delay=delay,
                            prediction=p["prediction"], solver=p["solver"],
                            formulation=p["formulation"], use_wrench=p["use_wrench"],
                            ismc=p["ismc"])
        imp = ImpedanceModel(M=Q, D=R, K=T, forcing=task_forcing(T, x_d, idx, ctx.wrench),
                             coordinate="task", idx=idx, P=P, x_d=x_d)
        return ctrl, imp
