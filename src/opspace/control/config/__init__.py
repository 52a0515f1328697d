"""Controller configurations: typed, validated, immutable objects, one class per controller
type, the single source of every controller parameter's name, default, bounds and doc.

The scenario schema (the ``[controller]`` section's :class:`~opspace.core.schema.Field` tuples in
:data:`opspace.control.registry.CONTROLLERS`) is derived from these classes
(:meth:`ControllerConfig.schema`), so a TOML file and Python code accept exactly the same
keywords with the same checks. From Python::

    from opspace.control.config import OpSpaceSMPCConfig
    cfg = OpSpaceSMPCConfig(K=[200.0] * 3, D=40.0, W=20.0, switching="sta")
    ctrl = cfg.build(model, Ts=0.001, q0=q0)          # model: the controller's own belief

Every keyword is checked when the object is made: an unknown (misspelt) keyword, a value of
the wrong type or out of its bounds is a one-line :class:`~opspace.core.errors.ConfigError`
naming it (``formulation="hirarchical"`` fails). What depends on the robot (vector lengths,
joint numbers, reachability of the target, the impedance's poles against ``Ts``) is checked
by :meth:`ControllerConfig.build`, with the scenario's messages.

Values are held canonically, so equal settings compare equal: a number field is a float (an
int for integer fields), a vector field one float (the same value for every joint or task
coordinate) or a tuple of floats (one per element); a one-element list is its one float. A
scenario's section, whose scalars the schema broadcasts to every joint, gives the one float
back for a per-joint vector whose values are all equal, so the configuration of a scenario
equals the one written in Python with the file's values (``smc_K = 20.0`` in the file,
``smc_K=20.0`` in Python). ``dataclasses.replace(cfg, W=50.0)`` makes a validated variant;
:meth:`ControllerConfig.to_dict` gives the scenario section.

The package has one file per job: the field framework (:mod:`.fields`: :func:`param`,
:func:`keyword_config`, :class:`ControllerConfig`, :class:`BuildContext`), the parameter
groups the controller types share as mixins (:mod:`.parts`: :class:`JointTargetParams`,
:class:`SwitchingParams`, :class:`PredictionParams`, :class:`LimitsParams`,
:class:`FrictionCompensationParams`, ...), the builders' shared checks (:mod:`.checks`), one
module per controller type (:mod:`.inverse_dynamics`, :mod:`.joint_smc`, :mod:`.joint_smc3`,
:mod:`.opspace_smpc`, :mod:`.opspace_smpc3`, :mod:`.gravity_compensation`,
:mod:`.cartesian_impedance`) and the classes by type (:mod:`.catalogue`: :data:`CONFIGS`,
:func:`config_from_section`). Every name is imported from here.
"""

from opspace.control.config.cartesian_impedance import CartesianImpedanceConfig
from opspace.control.config.catalogue import CONFIGS, config_from_section, uses_delay_estimate
from opspace.control.config.checks import (
    check_impedance,
    check_impedance3,
    joint_target,
    task_forcing,
    task_target,
    task_vector,
)
from opspace.control.config.fields import (
    BuildContext,
    ControllerConfig,
    Entry,
    Vector,
    keyword_config,
    param,
)
from opspace.control.config.gravity_compensation import GravityCompensationConfig
from opspace.control.config.inverse_dynamics import InverseDynamicsConfig
from opspace.control.config.joint_smc import JointSMCConfig
from opspace.control.config.joint_smc3 import JointSMC3Config
from opspace.control.config.opspace_smpc import OpSpaceSMPCConfig
from opspace.control.config.opspace_smpc3 import OpSpaceSMPC3Config
from opspace.control.config.parts import (
    DEFAULT_SOLVER,
    SCHEDULE_FIELDS,
    FilterTrackingParams,
    FLParams,
    FrictionCompensationParams,
    JointImpedance3Params,
    JointImpedanceParams,
    JointPDParams,
    JointTargetParams,
    LimitsParams,
    OpSpaceCommonParams,
    OpSpaceParams,
    PredictionParams,
    SMCParams,
    SwitchingParams,
    TaskImpedance3Params,
    TaskImpedanceParams,
    config_uses_delay_estimate,
)

__all__ = [
    "ControllerConfig",
    "InverseDynamicsConfig",
    "JointSMCConfig",
    "JointSMC3Config",
    "OpSpaceSMPCConfig",
    "OpSpaceSMPC3Config",
    "GravityCompensationConfig",
    "CartesianImpedanceConfig",
    "CONFIGS",
    "config_from_section",
    "uses_delay_estimate",
    "BuildContext",
    "Entry",
    "Vector",
    "keyword_config",
    "param",
    "DEFAULT_SOLVER",
    "SCHEDULE_FIELDS",
    "FrictionCompensationParams",
    "JointTargetParams",
    "SwitchingParams",
    "PredictionParams",
    "LimitsParams",
    "FLParams",
    "FilterTrackingParams",
    "SMCParams",
    "JointPDParams",
    "JointImpedanceParams",
    "JointImpedance3Params",
    "TaskImpedanceParams",
    "TaskImpedance3Params",
    "OpSpaceCommonParams",
    "OpSpaceParams",
    "config_uses_delay_estimate",
    "joint_target",
    "check_impedance",
    "check_impedance3",
    "task_vector",
    "task_target",
    "task_forcing",
]

# the classes' public home is this package, whichever file defines them: they are shown,
# documented and pickled as opspace.control.config.<name>
for _name in __all__:
    if isinstance(globals()[_name], type):
        globals()[_name].__module__ = __name__
del _name
