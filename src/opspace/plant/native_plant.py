"""The compiled control period of :class:`opspace.plant.Plant` (``opspace._native.PlantCore``).

:func:`plant_core` hands a plant's parts (the true model's dynamics, its friction, the
integrators' tableaux, the torque filter's exact step and its outputs at the stage times,
the saturation) to the C++ side once; :meth:`Plant.advance` then runs a period there when it
is on its *quiet path* (no external wrench acting, no end stop within reach this period,
no filter of order 0) and in Python otherwise. The Python period stays the reference:
``tests/test_native_plant.py`` runs both on the same inputs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core import native
from .integrators import ROS2, ROS34PW2, RosenbrockW

if TYPE_CHECKING:
    from .plant import Plant


def _tableau(R: RosenbrockW):
    t = native._native.Tableau()
    t.stages, t.gamma = R.stages, R.gamma
    t.a, t.c, t.m, t.alpha = (np.array(x, dtype=float) for x in (R.a, R.c, R.m, R.alpha))
    return t


def stage_fractions(friction: bool) -> list[float]:
    """The fractions of a sub-step (strictly between 0 and 1) at which a quiet period needs
    the filter's output: RK4's midpoint without friction; with friction ROS34PW2's stage
    times and the midpoint (where its two ROS2 half-steps meet)."""
    out = {0.5}
    if friction:
        out |= {float(a) for a in ROS34PW2.alpha if 0.0 < a < 1.0}
    return sorted(out)


def plant_core(plant: Plant, node_row):
    """The ``_native.PlantCore`` of ``plant``, or None if the model has joints it does not
    rebuild. ``node_row(s)`` gives the filter's output row
    ``(cA, gB)`` at the fraction ``s`` of a sub-step (``_FilterNodes._row``)."""
    model = plant.model
    if not native.supports(model.model):
        return None
    nat = native._native
    on = plant.friction is not None
    fr = native.friction(plant.friction) if on else nat.Friction()
    fc = nat.FilterChannel()
    filt = plant.filter
    if filt is not None:
        Ad, Bd = filt.discrete(plant.h)
        fc.order, fc.Ad, fc.Bd = filt.order, Ad, Bd
        fc.C, fc.D = np.array(filt.C, dtype=float), float(filt.D)
        s = stage_fractions(on)
        rows = [node_row(x) for x in s]
        fc.node_s = np.array(s)
        fc.node_cA = np.array([r[0] for r in rows]).reshape(len(s), filt.order)
        fc.node_gB = np.array([r[1] for r in rows], dtype=float)
    ss = nat.StopSurfaces()
    es = plant.end_stops
    if es is not None:
        ss.present, ss.lower, ss.upper, ss.zone = True, es.lower, es.upper, es.zone
    return nat.PlantCore(native.dynamics(model.model), _tableau(ROS34PW2), _tableau(ROS2), on,
                         fr, fc, bool(plant.saturate),
                         np.asarray(plant.effort_max, dtype=float), ss)
