"""The compiled parts of opspace (``opspace._native``, C++ built at install) and the hand-over
of Python objects to them.

``opspace._native`` runs Pinocchio's own C++ algorithms (its header-only templates) on a
model rebuilt joint by joint from the Python model (:func:`dynamics`), so both sides compute
with the same joint types, placements, inertias, armature and gravity; the Python code it
stands in for stays the reference the tests compare against (``tests/test_native.py``).
Without the extension (:data:`AVAILABLE` False) everything runs in Python.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pinocchio as pin

try:
    from . import _native
except ImportError:  # pragma: no cover - the extension is built at install
    _native = None


class PinocchioMismatch(ImportError):
    """The extension was compiled against other Pinocchio headers than the Pinocchio that
    runs: its numbers would not be the Python side's."""


def check_pinocchio(built: str, running: str) -> None:
    """Raise :class:`PinocchioMismatch` (one line: what to install) when the Pinocchio
    ``running`` is not the one whose headers ``built`` the extension."""
    if built != running:
        raise PinocchioMismatch(f"opspace._native was built against Pinocchio {built}, but "
                                f"Pinocchio {running} is installed: pip install "
                                f"pin=={built} (or reinstall opspace to rebuild it)")


if _native is not None:
    check_pinocchio(str(_native.PINOCCHIO_VERSION), pin.__version__)

#: whether the compiled extension was built and imports
AVAILABLE = _native is not None

#: the joint types the compiled side rebuilds (Pinocchio's short names)
JOINT_KINDS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
               "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


def supports(model: pin.Model) -> bool:
    """True if the extension is there and every joint of ``model`` is one it rebuilds."""
    if not AVAILABLE or model.nq != model.nv:
        return False
    return all(model.joints[i].shortname() in JOINT_KINDS for i in range(1, model.njoints))


def dynamics(model: pin.Model):
    """The compiled twin of a Pinocchio model: ``_native.Dynamics`` with ``aba``,
    ``mass_matrix`` (both triangles) and ``rnea``. Raises ValueError for joint types it does
    not rebuild (see :func:`supports`)."""
    if not supports(model):
        raise ValueError("native dynamics: the extension is missing or the model has joints "
                         f"other than {', '.join(JOINT_KINDS)}")
    parents, kinds, axes, rots, trans, masses, levers, inertias = ([] for _ in range(8))
    for i in range(1, model.njoints):
        jm = model.joints[i]
        kind = jm.shortname()
        axis = np.asarray(jm.extract().axis, dtype=float) if kind.endswith("Unaligned") \
            else np.zeros(3)
        place, Y = model.jointPlacements[i], model.inertias[i]
        parents.append(int(model.parents[i]))
        kinds.append(kind)
        axes.append(axis)
        rots.append(np.array(place.rotation))
        trans.append(np.array(place.translation))
        masses.append(float(Y.mass))
        levers.append(np.array(Y.lever))
        inertias.append(np.array(Y.inertia))
    return _native.Dynamics(parents, kinds, axes, rots, trans, masses, levers, inertias,
                            np.array(model.gravity.linear), np.array(model.armature, float))


@contextlib.contextmanager
def disabled():
    """Inside the block every compiled path of the control step is off: the op-space SMPC's
    whole step (``OpSpaceSMPC.native_step``), the kinematics pass
    (``RobotModel.native_kinematics``), the task stack's step 1 (``TaskStack.native``), the
    joint-limit bounds (``JointLimits.native``) and the filtered channel's step
    (``FilteredTorqueChannel.native``) run their Python references (the class defaults are
    restored after). The plant's period has its own switch, ``Plant(native=False)``."""
    from .control.filtered_channel import FilteredTorqueChannel
    from .control.joint_limits import JointLimits
    from .control.opspace_smpc import OpSpaceSMPC
    from .control.stack import TaskStack
    from .model import RobotModel

    switches = ((RobotModel, "native_kinematics"), (TaskStack, "native"),
                (JointLimits, "native"), (FilteredTorqueChannel, "native"),
                (OpSpaceSMPC, "native_step"))
    saved = [getattr(cls, name) for cls, name in switches]
    try:
        for cls, name in switches:
            setattr(cls, name, False)
        yield
    finally:
        for (cls, name), value in zip(switches, saved, strict=True):
            setattr(cls, name, value)
