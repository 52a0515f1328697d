"""The compiled parts of opspace (``opspace._native``, C++ built at install) and the hand-over
of Python objects to them.

``opspace._native`` runs Pinocchio's own C++ algorithms (its header-only templates) on a
model rebuilt joint by joint from the Python model (:func:`dynamics`), so both sides compute
with the same joint types, placements, inertias, armature and gravity. The extension is part
of the package (built by its install; the switching laws, the task stack's closed forms and
the controllers' kernels exist only there): without it, importing opspace fails with one line
saying how to build it. :func:`reference_path` turns the compiled paths that have a Python
reference off, for the tests.
"""

from __future__ import annotations

import contextlib
import contextvars
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from .friction import FrictionModel

try:
    from .. import _native
except ImportError as exc:  # pragma: no cover - the extension is built at install
    raise ImportError(f"opspace's compiled extension (opspace._native) does not import "
                      f"({exc}): reinstall opspace to build it (pip install -e . in a "
                      "checkout)") from None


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


check_pinocchio(str(_native.PINOCCHIO_VERSION), pin.__version__)

#: the joint types the compiled side rebuilds (Pinocchio's short names)
JOINT_KINDS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
               "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


def supports(model: pin.Model) -> bool:
    """True if every joint of ``model`` is one the extension rebuilds."""
    if model.nq != model.nv:
        return False
    return all(model.joints[i].shortname() in JOINT_KINDS for i in range(1, model.njoints))


def dynamics(model: pin.Model):
    """The compiled twin of a Pinocchio model: ``_native.Dynamics`` with ``aba``,
    ``mass_matrix`` (both triangles) and ``rnea``. Raises ValueError for joint types it does
    not rebuild (see :func:`supports`)."""
    if not supports(model):
        raise ValueError("native dynamics: the model has joints "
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


def friction(model: FrictionModel):
    """The compiled friction kernel of a friction model (``_native.Friction``, the one its
    :meth:`FrictionModel.torque` calls), for a compiled part to hold a copy of."""
    return model.kernel


#: True inside a :func:`reference_path` block, in that block's context only
_REFERENCE_PATH = contextvars.ContextVar("opspace_native_reference_path", default=False)


@contextlib.contextmanager
def reference_path():
    """Inside the block every compiled path of the control step that has a Python reference
    is off: the op-space SMPC's whole step at orders 2 and 3 (``OpSpaceSMPC._step_core``)
    runs its Python reference, and the task stack's closed forms (``TaskStack._step_one``,
    ``_step_two``) give way to daqp's QP chain. (The model's kinematics and dynamics, the
    switching laws, the friction law, the filtered channel's kernels, the stack's
    lower-level cost and the joint-limit bounds are compiled only.) Scoped to the block and
    to its context (the thread or asyncio task that opens it; another thread keeps the
    compiled paths); each class's own switch (``OpSpaceSMPC.native_step``,
    ``TaskStack.native``) turns its path off on its own. The plant's period has its own
    switch, ``Plant(native=False)``."""
    token = _REFERENCE_PATH.set(True)
    try:
        yield
    finally:
        _REFERENCE_PATH.reset(token)


def enabled() -> bool:
    """True where the control step may take its compiled paths: no :func:`reference_path`
    block is open in this context."""
    return not _REFERENCE_PATH.get()
