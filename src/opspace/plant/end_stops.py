"""Mechanical end stops: a stiff, damped, unilateral stop just past each software limit.

A real joint has a hard stop a little beyond the position limit its controller is told about.
Each joint ``i`` gets two stop surfaces, ``lower_i = q_min_i - margin`` and
``upper_i = q_max_i + margin``. With the penetration ``x = q - upper_i`` (upper stop) or
``x = lower_i - q`` (lower stop) and its rate ``xd``, the stop pushes the joint back with

    F = max(0, k_i x + d_i xd)        for x > 0,  else 0        (clipped Kelvin-Voigt)

(the joint torque is ``-F`` at the upper stop, ``+F`` at the lower one). The clip is what
keeps the stop from being "sticky": the damping force may only push the joint out, never pull
it in, so a joint leaving fast is released instead of held.

Energy. With the stop's potential ``0.5 k x^2`` (:meth:`EndStops.energy`), the stop's power
into the joint is ``-F xd``, so ``d/dt (E_mech + 0.5 k x^2) = xd (k x - F)``. Unclipped this
is ``-d xd^2 <= 0``; clipped (``F = 0``, which needs ``k x + d xd < 0``, i.e. ``xd < 0``)
it is ``k x xd < 0``. The stop therefore never adds energy: after a bounce the arm's
mechanical energy is at most what it was before.

Parameters (:meth:`EndStops.for_model`), per joint, from the joint's effort limit ``tau``,
speed limit ``v`` and an inertia estimate ``I`` (the largest diagonal ``B_ii(q)`` over a fixed
sample of configurations within the limits, a deterministic estimate of the worst case)::

    k = max(tau / x_static, (I v^2 + 2 tau (margin + x_design)) / x_design^2)
    d = 2 zeta sqrt(k I)

The second term is the energy balance of the design case: the joint leaves its software limit
at full speed ``v`` and is pushed by its full effort ``tau`` through the margin and into the
stop; ``0.5 k x^2 = 0.5 I v^2 + tau (margin + x)`` then gives a penetration ``x <= x_design``
without counting the damping, which only shortens it. The first term bounds the static
penetration under full effort by ``x_static``. Defaults: ``margin = 0.03`` rad,
``x_design = 0.015`` rad, ``x_static = 1e-3`` rad, ``zeta = 0.5`` (at ``I``; a lighter
configuration is more damped). :data:`OVERSHOOT` (0.02 rad) is the penetration the tests
promise: ``x_design`` plus headroom for what the energy balance leaves out (gravity, the
reaction of the other joints).

For yumi_left this gives k = 5.03e4, 5e4, 2.5e4, 2e4, 5e3, 5e3, 5e3 N m/rad (the effort term
decides but on joint 1) and d = 186, 179, 65, 50, 5.3, 4.0, 0.9 N m s/rad. Measured: driven
at full speed and full effort from the software limit, no joint penetrates more than
0.0061 rad at 1, 2 or 4 sub-steps; it comes to rest at the static penetration.

The stop is stiff (``sqrt(k / I)`` reaches ~6e3 rad/s on the light last wrist joint): the
plant cuts a sub-step in which a joint may touch its stop (:meth:`near`) into steps that
resolve it (:meth:`subcycles`), and in its linearly implicit (friction) method the matrix
holds ``k`` and ``d`` of the joints in contact (see :meth:`opspace.plant.Plant.advance`).

Contact episodes: a joint enters contact when it touches its stop (``x > 0`` at the end of a
sub-step, or at any stage of it) and leaves it once it is more than ``release`` (1e-4 rad) off
the stop surface again, so that numerical noise around ``x = 0`` does not count as new hits.
Equations: docs/equations.md §3.4.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..core.model import RobotModel

#: penetration beyond the stop surface [rad] the design promises for a joint leaving its
#: software limit at full speed under full effort (tests/test_end_stops.py)
OVERSHOOT = 0.02


class EndStops:
    """Stiff damped stops at ``q_min - margin`` and ``q_max + margin`` of each joint.

    Parameters
    ----------
    q_min, q_max : software position limits [rad] (n,).
    stiffness : k [N m/rad] (n,); damping : d [N m s/rad] (n,).
    margin : distance of the stop surfaces past the limits [rad].
    release : a joint in contact leaves it when it is this far off the surface [rad].
    zone : a joint counts as near its stop (its sub-step is cut to resolve the stop, with
        the stop force in every stage) within ``zone + 2 h |qd|`` of the surface [rad].
    """

    def __init__(self, q_min, q_max, stiffness, damping, margin: float = 0.03,
                 release: float = 1e-4, zone: float = 0.01):
        self.q_min = np.array(q_min, dtype=float)
        self.q_max = np.array(q_max, dtype=float)
        n = self.q_min.shape[0]
        self.k = np.broadcast_to(np.asarray(stiffness, dtype=float), (n,)).copy()
        self.d = np.broadcast_to(np.asarray(damping, dtype=float), (n,)).copy()
        if margin < 0 or release < 0 or zone < 0:
            raise ValueError(f"end stops: margin {margin}, release {release}, zone {zone} "
                             "must be >= 0")
        if np.any(self.k <= 0) or np.any(self.d < 0):
            raise ValueError("end stops: stiffness must be > 0 and damping >= 0")
        self.n, self.margin, self.release, self.zone = n, float(margin), float(release), \
            float(zone)
        self.lower = self.q_min - margin
        self.upper = self.q_max + margin
        self.reset()

    @classmethod
    def for_model(cls, model: RobotModel, margin: float = 0.03, x_design: float = 0.015,
                  x_static: float = 1e-3, zeta: float = 0.5, samples: int = 64,
                  **kw) -> EndStops:
        """Stops sized for ``model`` by the rule in the module docstring. A URDF without
        usable limits still gets valid stops: a missing (zero or non-finite) effort limit
        drops the effort terms, a missing speed limit counts as pi rad/s, and k is at least
        1 N m/rad; a joint without a finite position limit has no stop on that side."""
        tau, v = model.effort_max, model.qd_max
        tau = np.where(np.isfinite(tau) & (tau > 0), tau, 0.0)
        v = np.where(np.isfinite(v) & (v > 0), v, np.pi)
        inertia = cls.inertia_estimate(model, samples)
        k = np.maximum(tau / x_static,
                       (inertia * v**2 + 2.0 * tau * (margin + x_design)) / x_design**2)
        k = np.maximum(k, 1.0)
        d = 2.0 * zeta * np.sqrt(k * inertia)
        return cls(model.q_min, model.q_max, k, d, margin=margin, **kw)

    @staticmethod
    def inertia_estimate(model: RobotModel, samples: int = 64) -> np.ndarray:
        """Largest ``B_ii(q)`` [kg m^2] (n,) over ``samples`` configurations drawn uniformly
        within the limits (fixed seed, so the stops are the same in every run)."""
        rng = np.random.default_rng(20240607)
        lo, hi = model.q_min, model.q_max
        lo = np.where(np.isfinite(lo), lo, -np.pi)
        hi = np.where(np.isfinite(hi), hi, np.pi)
        best = np.zeros(model.n)
        for q in rng.uniform(lo, hi, size=(samples, model.n)):
            best = np.maximum(best, np.diag(model.mass_matrix(q)))
        return best

    # -- force law ----------------------------------------------------------------------------
    def torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Joint torque of the stops [N m] (n,); zero for a joint off its stops."""
        xu = q - self.upper
        xl = self.lower - q
        fu = np.where(xu > 0, np.maximum(self.k * xu + self.d * qd, 0.0), 0.0)
        fl = np.where(xl > 0, np.maximum(self.k * xl - self.d * qd, 0.0), 0.0)
        return fl - fu

    def penetration(self, q: np.ndarray) -> np.ndarray:
        """Depth past the nearer stop surface [rad] (n,), negative while off the stops."""
        return np.maximum(q - self.upper, self.lower - q)

    def energy(self, q: np.ndarray) -> float:
        """Energy stored in the compressed stops, ``sum 0.5 k x^2`` over touching joints [J]."""
        x = np.maximum(self.penetration(q), 0.0)
        return float(0.5 * np.sum(self.k * x**2))

    def near(self, q: np.ndarray, qd: np.ndarray, h: float) -> np.ndarray:
        """Joints that may touch a stop within a time ``h`` (bool, n): within
        ``zone + 2 h |qd|`` of a surface. ``zone`` covers what acceleration adds over ``h``,
        ``0.5 |qdd| h^2``: 0.01 rad is |qdd| up to 2e4 rad/s^2 at h = 1 ms, 8e4 at 0.5 ms."""
        return self.penetration(q) > -(self.zone + 2.0 * h * np.abs(qd))

    def quiet(self, q: np.ndarray, qd: np.ndarray, T: float, near_any=None) -> bool:
        """No joint touches a stop now or can within ``T`` (:meth:`near`), and no contact
        episode is open: the stops can be left out over ``T``. ``near_any(q, qd, T)``: a
        compiled ``near(q, qd, T).any()`` to use instead (the plant's, on these surfaces)."""
        if self.in_contact.any():
            return False
        return not (near_any(q, qd, T) if near_any is not None else self.near(q, qd, T).any())

    def subcycles(self, B: np.ndarray, near: np.ndarray, h: float,
                  slope: np.ndarray | None = None, resolution: float = 1.0,
                  cap: int = 64) -> int:
        """Steps to cut a step ``h`` into so that each resolves the stops of the ``near``
        joints: ``h / m`` times the fastest rate ``max(sqrt(k / I), (d + s) / I)`` is at most
        ``resolution``, with ``I = 1 / (B^-1)_ii`` the joint's inertia with the other joints
        free (the lightest it can be) and ``s`` the magnitude of a negative friction slope
        (``slope``: d tau_f / d qd, (n,); None: no friction); at most ``cap``."""
        binv = np.diag(np.linalg.inv(B))[near]
        damp = self.d[near]
        if slope is not None:
            damp = damp - np.minimum(slope[near], 0.0)
        rate = np.maximum(np.sqrt(self.k[near] * binv), damp * binv).max()
        return int(min(cap, max(1, np.ceil(h * rate / resolution))))

    # -- contact episodes -----------------------------------------------------------------
    def reset(self) -> None:
        self.events: list[dict] = []
        self.hits = 0
        self.in_contact = np.zeros(self.n, dtype=bool)

    def update(self, t: float, q: np.ndarray, touched: np.ndarray | None = None) -> None:
        """Track contact episodes after a sub-step ending at time ``t`` in state ``q``;
        ``touched``: joints whose stop acted at some stage of the sub-step (bool, n)."""
        pen = self.penetration(q)
        now = pen > 0
        if touched is not None:
            now = now | touched
        new = now & ~self.in_contact
        if new.any():
            for j in np.flatnonzero(new):
                side = "upper" if q[j] - self.upper[j] > self.lower[j] - q[j] else "lower"
                self.events.append({"t": float(t), "kind": "end_stop", "joint": int(j),
                                    "side": side, "q": float(q[j])})
                self.hits += 1
        self.in_contact = (self.in_contact | now) & ~(~now & (pen < -self.release))
