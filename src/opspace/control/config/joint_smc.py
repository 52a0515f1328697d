"""The configuration of the joint-space SMC / ISMC / predictive SMC (:class:`JointSMCConfig`)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ...core.impedance import ImpedanceModel
from ..joint_smc import JointSMC
from ..reference import JointReference
from .checks import check_impedance, joint_target
from .fields import keyword_config
from .parts import FilterTrackingParams, JointImpedanceParams, JointTargetParams, SMCParams


@keyword_config
class JointSMCConfig(SMCParams, FilterTrackingParams, JointTargetParams, JointImpedanceParams):
    """Joint-space SMC / ISMC / predictive SMC (:class:`JointSMC`)."""

    type: ClassVar[str] = "joint_smc"
    doc: ClassVar[str] = ("decentralized SMC / ISMC / predictive SMC in joint space "
                          "(docs/equations.md §6-7, thesis ch. 3)")

    def _build(self, p, model, ctx):
        qf = joint_target(p, model, ctx)
        ref = JointReference(qf, kind=p["reference"], duration=p["reference_duration"])
        n = model.n
        check_impedance(ctx, ("Bb", "Cb", "Gb"), p["Bb"], p["Cb"], p["Gb"], p)
        sw, limits, delay = self._smc_parts(p, model, ctx)
        ctrl = JointSMC(model, ctx.Ts, p["Bb"], p["Cb"], p["Gb"], ref, sw, ismc=p["ismc"],
                        delay=delay, prediction=p["prediction"], limits=limits,
                        solver=p["solver"],
                        friction_compensation=self._friction(p, model, ctx, False) is not None,
                        channel=self._maybe_channel(p, model, ctx, delay))

        def forcing(t):
            q_d, qd_d, qdd_d = ref(t)
            return ctrl.Bb * qdd_d + ctrl.Cb * qd_d + ctrl.Gb * q_d

        imp = ImpedanceModel(M=ctrl.Bb, D=ctrl.Cb, K=ctrl.Gb, forcing=forcing,
                             coordinate="joint", idx=np.arange(n))
        return ctrl, imp
