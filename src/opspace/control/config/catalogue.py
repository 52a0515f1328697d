"""Every configuration class by its controller type (:data:`CONFIGS`): a scenario's
controller section as its configuration (:func:`config_from_section`) and whether the
section's delay estimate does anything (:func:`uses_delay_estimate`)."""

from __future__ import annotations

from ...core.errors import ScenarioError
from .cartesian_impedance import CartesianImpedanceConfig
from .fields import ControllerConfig
from .gravity_compensation import GravityCompensationConfig
from .inverse_dynamics import InverseDynamicsConfig
from .joint_smc import JointSMCConfig
from .joint_smc3 import JointSMC3Config
from .opspace_smpc import OpSpaceSMPCConfig
from .opspace_smpc3 import OpSpaceSMPC3Config
from .parts import config_uses_delay_estimate

#: every configuration class by controller type
CONFIGS: dict[str, type[ControllerConfig]] = {
    c.type: c for c in (InverseDynamicsConfig, JointSMCConfig, JointSMC3Config,
                        OpSpaceSMPCConfig, OpSpaceSMPC3Config, GravityCompensationConfig,
                        CartesianImpedanceConfig)}


def config_from_section(section: dict, path: str = "controller",
                        n: int | None = None) -> ControllerConfig:
    """The configuration of a scenario's controller section (with its ``type``, default
    ``inverse_dynamics`` as in a scenario)."""
    data = dict(section or {})
    ctype = data.pop("type", "inverse_dynamics")
    if not isinstance(ctype, str) or ctype not in CONFIGS:
        raise ScenarioError(f"{path}.type", ctype, f"one of {', '.join(sorted(CONFIGS))}")
    return CONFIGS[ctype].from_section(data, path, n)


def uses_delay_estimate(section: dict, wrench_observer: bool = False) -> bool:
    """Whether a controller section's ``delay_estimate`` does anything: the controller's
    type has the field and it predicts the delayed state (``prediction`` not "none"), its
    torques go through a filtered channel whose model delays them (``torque_filter = "fl"``,
    and the 3rd-order types always), or the scenario's wrench observer (``wrench_observer``)
    takes it. Else the estimate is unused and a value >= 1 is refused by the builder.
    ``section``: with its ``type`` (default ``inverse_dynamics``, as in a scenario)."""
    cls = CONFIGS.get(section.get("type", "inverse_dynamics"))
    return cls is not None and config_uses_delay_estimate(cls, section, wrench_observer)
