"""The configuration of gravity compensation, ``tau = N_hat(q, qd)``
(:class:`GravityCompensationConfig`)."""

from __future__ import annotations

from typing import ClassVar

from ..inverse_dynamics import InverseDynamicsController
from .fields import ControllerConfig, keyword_config


@keyword_config
class GravityCompensationConfig(ControllerConfig):
    """``tau = N_hat(q, qd)``: no parameters."""

    type: ClassVar[str] = "gravity_compensation"
    doc: ClassVar[str] = "tau = N_hat(q, qd): the arm floats where it is"

    def _build(self, p, model, ctx):
        return InverseDynamicsController.gravity_compensation(model, ctx.Ts), None
