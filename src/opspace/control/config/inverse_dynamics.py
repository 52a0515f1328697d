"""The configuration of inverse dynamics + joint impedance (:class:`InverseDynamicsConfig`)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ...core.impedance import ImpedanceModel
from ..inverse_dynamics import InverseDynamicsController
from ..reference import JointReference
from .checks import check_impedance, joint_target
from .fields import keyword_config
from .parts import FrictionCompensationParams, JointPDParams, JointTargetParams


@keyword_config
class InverseDynamicsConfig(FrictionCompensationParams, JointTargetParams, JointPDParams):
    """Inverse dynamics + joint impedance (:class:`InverseDynamicsController`)."""

    type: ClassVar[str] = "inverse_dynamics"
    doc: ClassVar[str] = ("inverse dynamics + joint impedance (docs/equations.md §4, "
                          "thesis fig. 2.4)")

    def _build(self, p, model, ctx):
        qf = joint_target(p, model, ctx)
        check_impedance(ctx, ("1", "kv", "kp"), 1.0, p["kv"], p["kp"], p)
        ref = JointReference(qf, kind=p["reference"], duration=p["reference_duration"])
        fc = self._friction(p, model, ctx, supported=False)
        ctrl = InverseDynamicsController(model, ctx.Ts, p["kp"], p["kv"], ref,
                                         friction_compensation=fc is not None)
        n = model.n

        def forcing(t):
            q_d, qd_d, qdd_d = ref(t)
            return qdd_d + ctrl.kv * qd_d + ctrl.kp * q_d

        imp = ImpedanceModel(M=np.ones(n), D=ctrl.kv, K=ctrl.kp, forcing=forcing,
                             coordinate="joint", idx=np.arange(n))
        return ctrl, imp
