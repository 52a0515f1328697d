"""The configuration of franka_ros's Cartesian impedance example controller
(:class:`CartesianImpedanceConfig`)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ...core.errors import ScenarioError
from ...core.impedance import ImpedanceModel
from ..cartesian_impedance import CartesianImpedance
from .checks import task_forcing, task_target
from .fields import ControllerConfig, Vector, keyword_config, param


@keyword_config
class CartesianImpedanceConfig(ControllerConfig):
    """franka_ros's Cartesian impedance example controller, the baseline Franka users run
    (:class:`~opspace.control.cartesian_impedance.CartesianImpedance`)."""

    type: ClassVar[str] = "cartesian_impedance"
    doc: ClassVar[str] = ("Cartesian impedance of franka_ros's example controller: J^T (-K e "
                          "- D J qd) + null-space PD + C qd + g, D = 2 sqrt(K) (baseline)")

    x_d: Vector | None = param("vector", None, "target (task coordinates of robot.task) [m, "
                               "rad]; default: the initial pose", length=None, optional=True)
    K_trans: Vector = param("vector", 200.0, "translational stiffness per base axis x, y, z "
                            "[N/m]", check="positive", length=3)
    K_rot: Vector = param("vector", 10.0, "rotational stiffness per base axis [N m/rad]",
                          check="positive", length=3)
    nullspace_stiffness: float = param("float", 0.5, "null-space stiffness toward the start "
                                       "joint angles [N m/rad] (damping 2 sqrt of it; 0: "
                                       "off)", check="nonnegative")
    target_filter: float = param("float", 0.005, "the target's first-order filter per "
                                 "period, x_f += a (x_d - x_f) (0: off)",
                                 check="nonnegative", maximum=1.0)
    delta_tau_max: float | None = param("float", 1.0, "torque rate limit per period [N m] "
                                        "(0: off)", check="nonnegative", optional=True)
    coriolis: bool = param("bool", True, "add the model's Coriolis torque C qd")
    orientation_error: str = param("str", "quaternion", "quaternion: -R vec(q^-1 q_d) (the "
                                   "example's); axis_angle: angle * axis of q q_d^-1",
                                   choices=("quaternion", "axis_angle"))
    pinv_damping: float = param("float", 0.2, "damping of the pseudo-inverse of J^T in the "
                                "null-space projector (the example's; 0: Moore-Penrose)",
                                check="nonnegative", maximum=1e3)

    def _build(self, p, model, ctx):
        idx, x_d, _ = task_target({**p, "locked_joints": []}, model, ctx)
        limit = 1.0 / ctx.Ts
        for key in ("K_trans", "K_rot", "nullspace_stiffness"):  # poles of a unit mass
            fast = float(np.sqrt(np.max(p[key])))
            if fast > limit:
                raise ScenarioError(f"{ctx.path}.{key}", p[key],
                                    f"the unit-mass impedance's pole sqrt({key}) = "
                                    f"{fast:.3g} rad/s is above 1/Ts = {limit:g} rad/s, which "
                                    f"a controller at Ts cannot realise; lower {key} (or Ts)")
        ctrl = CartesianImpedance(model, ctx.Ts, idx, x_d, p["K_trans"], p["K_rot"],
                                  nullspace_stiffness=p["nullspace_stiffness"],
                                  target_filter=p["target_filter"],
                                  delta_tau_max=p["delta_tau_max"], coriolis=p["coriolis"],
                                  orientation_error=p["orientation_error"],
                                  pinv_damping=p["pinv_damping"])
        pos = idx < 3
        if not pos.any():
            return ctrl, None  # no translational coordinate: no ideal model to compare with
        K = ctrl.K[idx[pos]]
        imp = ImpedanceModel(M=np.ones(int(pos.sum())), D=ctrl.D[idx[pos]], K=K,
                             forcing=task_forcing(K, x_d[pos], idx[pos], ctx.wrench),
                             coordinate="task", idx=idx[pos], x_d=x_d[pos])
        return ctrl, imp
