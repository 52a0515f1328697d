"""Task types by name: what a scenario's ``controller.tasks`` may compose into the op-space
controller's QP, each with its scenario keys as schema :class:`~opspace.core.schema.Field`\\ s.

An entry ``{type = "posture", priority = 2, weight = 1e-4, kp = 25.0}`` is validated like
any scenario section (errors name ``controller.tasks[0].kp``) and built into a :class:`Task`
passed to :class:`~opspace.control.opspace_smpc.OpSpaceSMPC` as one of its ``extra_tasks``.

Priorities: level 1 is the impedance task's, the top of the stack, solved exactly; an extra
task has priority >= 2. Every level below the top is one weighted least-squares cost (the
stack's lexicographic step), so an extra task's ``weight`` against the joint-velocity task's
effective weight ``Q2 Ts^2`` (1e-6 at Q2 = 1, Ts = 1 ms; its rows are ``Ts I``) sets the
trade-off between the two in the impedance's null space.

Adding a task type: a class (a new file in this package) with a ``fields`` class attribute
(its keys besides ``type``, ``priority`` and ``weight``), built as ``cls(n, **params)`` or
by its classmethod ``from_scenario(params, model, Ts, path)``; and one entry in
:data:`TASKS` (``task_type(MyTask)``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...core.errors import ScenarioError
from ...core.schema import Field, N
from .base import Task
from .posture import PostureTask

#: the highest priority number an extra task may have
MAX_TASK_PRIORITY = 9
#: extra tasks of one controller (each adds n rows to every QP)
MAX_EXTRA_TASKS = 16

PRIORITY = Field("priority", "int", 2, "level in the stack (1: the impedance task's; the "
                 "levels below it share one weighted cost)", minimum=2,
                 maximum=MAX_TASK_PRIORITY)
WEIGHT = Field("weight", "float", 1e-4, "weight within the weighted cost (the joint-velocity "
               "task's is Q2 Ts^2)", check="positive", maximum=1e6)


@dataclass(frozen=True)
class TaskType:
    """A task type of the scenario: its class, its scenario keys (besides ``type``), one line
    of doc and the builder ``make(params, model, Ts, path) -> Task``."""

    name: str
    cls: type[Task]
    fields: tuple[Field, ...]
    doc: str
    make: Callable[..., Task]


def task_type(cls: type[Task], fields: tuple[Field, ...] | None = None,
              make: Callable[..., Task] | None = None, doc: str | None = None) -> TaskType:
    """The registry entry of ``cls`` (``fields``, ``make``: default ``cls.fields`` and
    ``cls.from_scenario`` or ``cls(n, **params)``)."""
    fields = tuple(getattr(cls, "fields", ())) if fields is None else tuple(fields)
    if make is None:
        make = getattr(cls, "from_scenario", None) or (
            lambda p, model, Ts, path: cls(model.n, **p))
    doc = doc if doc is not None else (cls.__doc__ or "").strip().splitlines()[0]
    return TaskType(cls.name, cls, (PRIORITY, WEIGHT, *fields), doc, make)


# -- posture ----------------------------------------------------------------------------------
POSTURE_FIELDS = (
    Field("q_p", "vector", None, "posture [rad] (default: the initial joint angles)",
          length=N, optional=True),
    Field("kp", "float", 25.0, "posture stiffness [1/s^2]", check="positive"),
    Field("kd", "float", 10.0, "posture damping [1/s]", check="positive"),
)


def _posture(p: dict, model, Ts: float, path: str) -> PostureTask:
    q_p = p.get("q_p")
    if q_p is not None and (np.any(np.asarray(q_p) < model.q_min)
                            or np.any(np.asarray(q_p) > model.q_max)):
        raise ScenarioError(f"{path}.q_p", q_p,
                            f"outside the joint limits [{model.q_min.round(3).tolist()}, "
                            f"{model.q_max.round(3).tolist()}]")
    kp, kd = p["kp"], p["kd"]  # the fastest pole of s^2 + kd s + kp within 1/Ts
    disc = kd * kd - 4.0 * kp
    fast = (kd + np.sqrt(disc)) / 2.0 if disc > 0 else np.sqrt(kp)
    if not fast <= 1.0 / Ts:
        key = "kd" if disc > 0 else "kp"
        raise ScenarioError(f"{path}.{key}", p[key],
                            f"the posture's fastest pole is {fast:.3g} rad/s, above 1/Ts = "
                            f"{1.0 / Ts:g} rad/s, which a controller at Ts cannot realise")
    return PostureTask(model.n, q_p=q_p, kp=kp, kd=kd, priority=p["priority"],
                       weight=p["weight"])


#: every task type a scenario may name in ``controller.tasks``
TASKS: dict[str, TaskType] = {
    t.name: t for t in (
        task_type(PostureTask, POSTURE_FIELDS, _posture,
                  "joint-space PD toward q_p in the null space of the tasks above it"),
    )}


def build_tasks(entries, model, Ts: float, path: str) -> tuple[Task, ...]:
    """The tasks of validated entries (``path``: the scenario key, e.g. controller.tasks)."""
    out = []
    for i, e in enumerate(entries):
        tt = TASKS[e["type"]]
        params = {k: v for k, v in e.items() if k != "type"}
        for f in tt.fields:  # the optional keys a validated entry omits
            params.setdefault(f.name, None)
        out.append(tt.make(params, model, Ts, f"{path}[{i}]"))
    return tuple(out)
