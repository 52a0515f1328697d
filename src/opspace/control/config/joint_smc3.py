"""The configuration of the 3rd-order joint-space SMC through the filtered channel
(:class:`JointSMC3Config`)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ...core.impedance import ImpedanceModel
from ..joint_smc3 import JointSMC3
from ..reference import JointReference
from .checks import check_impedance3, joint_target
from .fields import keyword_config
from .parts import FLParams, JointImpedance3Params, JointTargetParams, SMCParams


@keyword_config
class JointSMC3Config(SMCParams, FLParams, JointTargetParams, JointImpedance3Params):
    """3rd-order joint-space SMC through the filtered channel (:class:`JointSMC3`)."""

    type: ClassVar[str] = "joint_smc3"
    doc: ClassVar[str] = ("3rd-order decentralized SMC on the feedback-linearised robot + "
                          "filter (docs/equations.md §12.1, thesis 5.7-5.10)")

    def _build(self, p, model, ctx):
        qf = joint_target(p, model, ctx)
        ref = JointReference(qf, kind=p["reference"], duration=p["reference_duration"])
        n = model.n
        check_impedance3(ctx, ("P", "Q", "R", "T"), p["P"], p["Q"], p["R"], p["T"], p)
        sw, limits, delay = self._smc_parts(p, model, ctx)
        channel = self._channel(p, model, ctx, delay, p["friction_compensation"])
        ctrl = JointSMC3(model, ctx.Ts, p["P"], p["Q"], p["R"], p["T"], ref, sw, channel,
                         ismc=p["ismc"], delay=delay, prediction=p["prediction"],
                         limits=limits, solver=p["solver"])

        def forcing(t):
            q_d, qd_d, qdd_d = ref(t)
            return ctrl.P * ref.jerk(t) + ctrl.Q * qdd_d + ctrl.R * qd_d + ctrl.T * q_d

        imp = ImpedanceModel(M=ctrl.Q, D=ctrl.R, K=ctrl.T, forcing=forcing,
                             coordinate="joint", idx=np.arange(n), P=ctrl.P)
        return ctrl, imp
