"""Automatic gain tuning: ``opspace tune SCENARIO --trials N``.

Optuna's TPE sampler searches the controller's gains (a :class:`Param` per gain: a scenario
field of ``[controller]``, one value for every joint/axis or, as ``FIELD[i,j,...]``, for some
joints, uniform or log-uniform between ``low`` and ``high``) to minimise :data:`COST_HELP`'s
cost over a small Monte-Carlo set of ``M`` draws of the plant's truth
(:func:`opspace.studies.sweep.draw_overrides`, seeds ``SEED + i``).
Every trial runs the *same* draws (common random numbers), so two trials differ only by their
gains, and the tuned gains are robust to a set of plants, not fitted to one.

The search space is :func:`default_space` (per controller type and switching function: the
switching gains and the constraint poles), or a ``--space FILE.toml`` with ``[space]`` and
``[weights]`` tables and an optional ``[targets]`` (thresholds: a part costs only its excess
over its target, so targets met together cost nothing; the scenario schema is untouched).
The impedance the controller is judged against (``M D K``, ``Bb Cb Gb``, ``P Q R T``,
``kp kv``) and its target ``x_d`` are never tunable: changing them would move the yardstick,
not improve the controller.

Trial ``k`` is sampled by ``TPESampler(seed=f(SEED, k))``: the study is reproducible and a
resumed study samples what an uninterrupted one would. Trial 0 is the scenario's own gains
(when they are in the ranges), the baseline the best is compared with. The study lives in an
Optuna storage (``sqlite:///OUT/tune.db`` by default, any RDB URL to share it between
machines): the same command again continues it until it has ``N`` complete trials. Written:
``OUT/best.toml`` (the full scenario with the best gains; ``opspace run OUT/best.toml``),
``OUT/tune.json`` (settings, every trial's gains, cost and parts) and
``OUT/plots/tune_cost.png``.
Equations: docs/equations.md §16.6.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.registry import controller_type
from ..core.errors import OpspaceError, ScenarioError, UsageError
from ..core.progress import Progress
from ..sim.scenario import load_scenario
from . import sweep

MAX_TRIALS = 100_000
MAX_TUNE_DRAWS = 1000
TUNE_VERSION = 1
STUDY_NAME = "opspace-tune"

#: the weights of the cost's parts (``--weight NAME=VALUE`` or ``[weights]`` of --space)
DEFAULT_WEIGHTS: dict[str, float] = {
    "tracking": 100.0,   # [1/(m|rad)]: 1 cm of impedance tracking error costs 1
    "constraint": 10.0,  # [1/rad]: 0.1 rad off a held Euler angle / locked joint costs 1
    "chattering": 1.0,   # [1]: all torque power above 10 Hz costs 1
    "verdict": 100.0,    # per non-ok draw: a lost run costs more than any kept one
}
#: caps of a draw's raw parts (a non-finite or missing metric counts as its cap)
CAPS: dict[str, float] = {"tracking": 1.0, "constraint": math.pi, "chattering": 1.0,
                          "verdict": 1.0}
#: the parts a ``[targets]`` threshold may be set on (the verdict is already a threshold)
TARGET_PARTS = ("tracking", "constraint", "chattering")
#: how a part's values over the draws become one number (``--statistic``): their mean, a
#: high quantile (the 90th percentile, NumPy's linear interpolation) or the worst draw's
STATISTICS = ("mean", "p90", "max")
#: the validation draws' seeds start this far after the tuning's (which are at most
#: MAX_TUNE_DRAWS long): the two sets never share a plant
VALIDATION_SEED_OFFSET = 1_000_000

COST_HELP = """\
cost of a trial (minimised), over its M draws i (the same draws for every trial; with
--nominal also the scenario's own run, undrawn):
  cost = w_tracking   * mean_i min(tracking_max_abs_i, 1)      [m|rad]
       + w_constraint * mean_i min(constraint_i, pi)           [rad]
       + w_chattering * mean_i hf_share_max_i                  [0..1]
       + w_verdict    * (share of draws whose verdict is not ok)
  --statistic p90 or max puts the 90th percentile or the worst draw in place of each mean
  (the verdict part then: the 90th percentile or the worst of the 0/1 not-ok values)
  tracking_max_abs: max over axes of max_t |x - x_ref| (x_ref: the ideal impedance);
  constraint: max over held Euler angles and locked joints of the deviation from the start;
  hf_share_max: max over joints (--chattering-joints: those) of the commanded torque's
    power share above 10 Hz;
  a failed draw or a non-finite metric counts as the cap.
  default weights: tracking=100 [1/m], constraint=10 [1/rad], chattering=1, verdict=100
  with [targets] in --space (e.g. tracking = 0.005, constraint = 0.02, chattering = 0.1):
    a part with a target costs only what exceeds it, w_k * mean_i max(x_ik - t_k, 0):
    every target met costs 0 (thresholds as constraints, not a trade of one against another)"""

#: controller fields that define what the controller is judged against, never tuned
NOT_TUNABLE = frozenset({"M", "D", "K", "Bb", "Cb", "Gb", "P", "Q", "R", "T", "kp", "kv",
                         "x_d", "q_final", "x_final", "delay_estimate", "K_trans", "K_rot"})


@dataclass(frozen=True)
class Param:
    """One tuned gain: the scenario field ``controller.FIELD``, uniform (or log-uniform:
    ``log``) in ``[low, high]``. ``name`` is ``FIELD`` (one value for every element of a
    per-joint vector) or ``FIELD[i,j,...]`` (only those joints, 1-based: e.g. ``W[5,6,7]``
    for the wrist's SMC gains, the other elements kept from the scenario or set by
    another ``FIELD[...]`` of the space)."""

    name: str
    low: float
    high: float
    log: bool = False
    integer: bool = False

    @property
    def field(self) -> str:
        return self.name.split("[", 1)[0]

    @property
    def joints(self) -> tuple[int, ...] | None:
        """The 1-based joints of ``FIELD[i,j,...]``, or None (every element)."""
        if "[" not in self.name:
            return None
        return tuple(int(j) for j in self.name[self.name.index("[") + 1:-1].split(","))

    @property
    def key(self) -> str:
        return f"controller.{self.field}"

    def distribution(self):
        import optuna

        if self.integer:
            return optuna.distributions.IntDistribution(int(self.low), int(self.high),
                                                        log=self.log)
        return optuna.distributions.FloatDistribution(self.low, self.high, log=self.log)

    def value(self, v):
        return int(v) if self.integer else float(v)

    def override(self, value) -> str:
        """The ``--set`` override of a whole-field gain (see :func:`gain_overrides`)."""
        return f"{self.key}={self.value(value)!r}"


def gain_overrides(space, params: dict, controller: dict, n: int) -> list[str]:
    """The ``--set`` overrides of the gains ``params`` (name -> value) of ``space``: one per
    field; a field with ``FIELD[...]`` parameters becomes the scenario's (n,) vector
    ``controller[FIELD]`` with those joints replaced."""
    out, vectors = [], {}
    for p in space:
        if p.name not in params:
            continue
        if p.joints is None:
            out.append(p.override(params[p.name]))
            continue
        if p.field not in vectors:
            base = controller[p.field]
            vectors[p.field] = ([float(x) for x in base] if isinstance(base, list)
                                else [float(base)] * n)
        for j in p.joints:
            vectors[p.field][j - 1] = p.value(params[p.name])
    out += [f"controller.{f}={v!r}" for f, v in vectors.items()]
    return out


# -- the search space ----------------------------------------------------------------------
_SWITCHING_SPACE = {
    "none": (),
    "sign": (Param("smc_K", 1.0, 500.0, log=True),),
    "saturation": (Param("smc_K", 1.0, 500.0, log=True), Param("delta", 0.01, 1.0, log=True)),
    "sigmoid": (Param("smc_K", 1.0, 500.0, log=True), Param("delta", 0.01, 1.0, log=True)),
    "sta": (Param("W", 0.1, 200.0, log=True), Param("u_g", 0.5, 5.0),
            Param("v_g", 0.5, 5.0)),
    "smooth_sta": (Param("W", 0.1, 200.0, log=True), Param("u_g", 0.5, 5.0),
                   Param("v_g", 0.5, 5.0), Param("delta", 0.01, 1.0, log=True)),
}
_SMC_TYPES = ("joint_smc", "joint_smc3", "opspace_smpc", "opspace_smpc3")


def default_space(data: dict) -> tuple[Param, ...]:
    """The default search space of the validated scenario ``data``: the gains of its
    switching function and, for an op-space controller holding a constraint, the constraint
    poles ``l1``, ``l2`` [1/s]."""
    c = data["controller"]
    if c["type"] not in _SMC_TYPES:
        raise UsageError(f"controller.type = {c['type']!r}: has no default search space "
                         f"(defaults exist for {', '.join(_SMC_TYPES)}); give one with "
                         "--space FILE.toml ([space] NAME = {low, high, log})")
    space = list(_SWITCHING_SPACE[c["switching"]])
    if c["type"].startswith("opspace") and (c.get("hold_orientation")
                                            or c.get("locked_joints")):
        space += [Param("l1", 0.5, 30.0, log=True), Param("l2", 0.5, 30.0, log=True)]
    if not space:
        raise UsageError(f"controller.switching = {c['switching']!r}: nothing to tune by "
                         "default; give a search space with --space FILE.toml")
    return tuple(space)


def _number(path: str, v, integer: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or (
            isinstance(v, float) and not math.isfinite(v)) or (integer
                                                              and not isinstance(v, int)):
        raise ScenarioError(path, v, "must be " + ("an integer" if integer
                                                   else "a finite number"))
    return v


def parse_space(table: dict, ctype: str, path: str = "space", n: int = 0
                ) -> tuple[Param, ...]:
    """The ``[space]`` table (``NAME = {low, high, log}``, ``NAME`` a field or
    ``FIELD[i,j,...]``, joints 1..``n``) for controller type ``ctype``; one-line
    :class:`ScenarioError` naming ``space.NAME[.key]``."""
    fields = {f.name: f for f in controller_type(ctype).fields}
    tunable = sorted(k + ("[i]" if _by_elements(f) else "") for k, f in fields.items()
                     if _tunable(f))
    if not isinstance(table, dict) or not table:
        raise ScenarioError(path, table, "a table of NAME = {low = .., high = .., log = "
                            f"false}} entries; tunable for {ctype}: {', '.join(tunable)}")
    out, taken = [], {}
    for name, spec in table.items():
        p = f"{path}.{name}"
        field = name.split("[", 1)[0]
        f = fields.get(field)
        if f is not None and _by_elements(f):
            field, joints = _split_name(p, name, spec, f.length, "elements")
            if joints is None:
                raise ScenarioError(p, spec, f"{field} has {f.length} elements, each its own "
                                    f"gain: tune them as {field}[i] (i in 1..{f.length})")
        else:
            field, joints = _split_name(p, name, spec, n)
        if field not in fields:
            raise ScenarioError(p, spec, f"not a field of controller type {ctype}; "
                                f"tunable: {', '.join(tunable)}")
        if field in NOT_TUNABLE:
            raise ScenarioError(p, spec, "defines the impedance, target or model the "
                                "controller is judged against: not tunable")
        if not _tunable(fields[field]):
            raise ScenarioError(p, spec, f"not a number (or a one-for-all vector); "
                                f"tunable: {', '.join(tunable)}")
        if joints is not None and fields[field].kind != "vector":
            raise ScenarioError(p, spec, f"{field} is one number, not a per-joint vector: "
                                f"give it as {field}, without joints")
        mine = set(range(1, n + 1)) if joints is None else set(joints)  # (or elements)
        for other, theirs in taken.get(field, []):
            if mine & theirs:
                raise ScenarioError(p, spec, f"its joints overlap {other}'s: each joint of "
                                    f"{field} is tuned by one entry")
        taken.setdefault(field, []).append((name, mine))
        if not isinstance(spec, dict):
            raise ScenarioError(p, spec, "a table {low = .., high = .., log = false}")
        unknown = set(spec) - {"low", "high", "log"}
        if unknown:
            k = sorted(unknown)[0]
            raise ScenarioError(f"{p}.{k}", spec[k], "unknown key; known: low, high, log")
        for k in ("low", "high"):
            if k not in spec:
                raise ScenarioError(f"{p}.{k}", None, "missing: give low and high")
        integer = fields[field].is_integer
        lo = _number(f"{p}.low", spec["low"], integer)
        hi = _number(f"{p}.high", spec["high"], integer)
        log = spec.get("log", False)
        if not isinstance(log, bool):
            raise ScenarioError(f"{p}.log", log, "must be true or false")
        if not lo < hi:
            raise ScenarioError(f"{p}.high", hi, f"must be > low = {lo!r}")
        if log and not lo > 0:
            raise ScenarioError(f"{p}.low", lo, "must be > 0 for a log-uniform range")
        out.append(Param(name, lo, hi, log=log, integer=integer))
    return tuple(out)


def _distinct_joints(joints: tuple[int, ...], n: int) -> bool:
    """Whether ``joints`` (1-based) is a non-empty tuple of distinct joints in 1..n."""
    return bool(joints) and len(set(joints)) == len(joints) and all(1 <= j <= n for j in joints)


def _split_name(path: str, name: str, spec, n: int, what: str = "joints"
                ) -> tuple[str, tuple[int, ...] | None]:
    """``FIELD`` -> (FIELD, None); ``FIELD[i,j,...]`` -> (FIELD, indices), each in 1..n, no
    repeats (one-line :class:`ScenarioError` otherwise); ``what`` names the indices."""
    if "[" not in name:
        return name, None
    field, rest = name.split("[", 1)
    allowed = f"FIELD[i,j,...] with distinct {what} in 1..{n}, e.g. W[5,6,7]"
    if not field or not rest.endswith("]"):
        raise ScenarioError(path, spec, f"not a field name or {allowed}")
    try:
        joints = tuple(int(j) for j in rest[:-1].split(","))
    except ValueError:
        raise ScenarioError(path, spec, f"not {allowed}") from None
    if not _distinct_joints(joints, n):
        raise ScenarioError(path, spec, f"not {allowed}")
    canonical = f"{field}[{','.join(str(j) for j in joints)}]"
    if name != canonical:
        raise ScenarioError(path, spec, f"write it as {canonical!r} ({allowed})")
    return field, joints


def _tunable(f) -> bool:
    if f.name in NOT_TUNABLE:
        return False
    if f.kind in ("float", "int"):
        return True
    return f.kind == "vector" and (f.broadcast and f.length == "n" or _by_elements(f))


def _by_elements(f) -> bool:
    """A vector of fixed length that does not broadcast (e.g. ``k_fl``, the outer loop's
    three gains): tuned element by element, ``FIELD[i]`` with ``i`` in 1..its length."""
    return f.kind == "vector" and isinstance(f.length, int) and not f.broadcast


def _part_numbers(table, path: str, known, what: str) -> dict[str, float]:
    """The numbers of a table keyed by cost parts (``known``); one-line errors naming the
    entry for a non-table, an unknown name (``what``: "weight", "target") or a non-number."""
    if not isinstance(table, dict):
        raise ScenarioError(path, table, f"a table of {', '.join(known)}")
    out = {}
    for k, v in table.items():
        if k not in known:
            raise ScenarioError(f"{path}.{k}", v, f"unknown {what}; known: {', '.join(known)}")
        out[k] = float(_number(f"{path}.{k}", v))
    return out


def parse_weights(table: dict, path: str = "weights") -> dict[str, float]:
    """The ``[weights]`` table over :data:`DEFAULT_WEIGHTS` (unknown names are errors)."""
    out = dict(DEFAULT_WEIGHTS)
    for k, v in _part_numbers(table, path, DEFAULT_WEIGHTS, "weight").items():
        if v < 0:
            raise ScenarioError(f"{path}.{k}", v, "must be >= 0")
        out[k] = v
    return out


#: what a target's number is, for its error message
TARGET_UNITS = {"tracking": "m (the tracking part's unit: 5 mm is 0.005)",
                "constraint": "rad", "chattering": "(a share of the torque's power)"}


def parse_targets(table: dict, path: str = "targets") -> dict[str, float]:
    """The ``[targets]`` table: a threshold > 0 per part of :data:`TARGET_PARTS` (in that
    part's unit, at most its cap; unknown names are errors)."""
    out = _part_numbers(table, path, TARGET_PARTS, "target")
    for k, v in out.items():
        if not 0 < v <= CAPS[k]:
            cap = "pi" if k == "constraint" else f"{CAPS[k]:g}"
            raise ScenarioError(f"{path}.{k}", v, f"must be in (0, {cap}] {TARGET_UNITS[k]}")
    return out


def load_space_file(path: str) -> tuple[dict | None, dict, dict]:
    """``(space table or None, weights table, targets table)`` of a ``--space`` TOML
    file."""
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text())
    except OSError as exc:
        raise ScenarioError("--space", path, f"cannot be read ({exc.strerror or exc})") \
            from None
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ScenarioError("--space", path, f"is not valid TOML ({exc})") from None
    unknown = set(raw) - {"space", "weights", "targets"}
    if unknown:
        k = sorted(unknown)[0]
        raise ScenarioError(f"{path}: {k}", raw[k],
                            "unknown table; known: [space], [weights], [targets]")
    return raw.get("space"), raw.get("weights", {}), raw.get("targets", {})


# -- the cost ------------------------------------------------------------------------------
def draw_parts(result: dict, chattering_joints: tuple[int, ...] | None = None
               ) -> dict[str, float]:
    """The raw (unweighted) parts of one draw's result (:func:`opspace.studies.sweep.run_draw`),
    each capped by :data:`CAPS` (a failed draw or non-finite metric: the cap); the
    chattering part over ``chattering_joints`` (1-based) only, when given."""
    s = sweep.scalars(result.get("metrics"))
    if chattering_joints is not None:
        hf = (((result.get("metrics") or {}).get("chattering") or {}).get("hf_share"))
        s["hf_share_max"] = (max(float(hf[j - 1]) for j in chattering_joints)
                             if hf and len(hf) >= max(chattering_joints) else None)

    def capped(v, cap):
        return cap if v is None or not math.isfinite(v) else min(float(v), cap)

    failed = result.get("metrics") is None
    cons = [v for v in (s["orientation_max_dev"], s["locked_max_dev"]) if v is not None]
    if any(not math.isfinite(v) for v in cons):
        constraint = CAPS["constraint"]
    else:
        constraint = max(cons) if cons else 0.0
    return {
        "tracking": capped(s["tracking_max_abs"], CAPS["tracking"])
        if (failed or "tracking" in (result.get("metrics") or {})) else 0.0,
        "constraint": CAPS["constraint"] if failed else min(constraint, CAPS["constraint"]),
        "chattering": capped(s["hf_share_max"], CAPS["chattering"]),
        "verdict": 0.0 if result.get("verdict") == "ok" else 1.0,
    }


def over_draws(values: list[float], statistic: str = "mean") -> float:
    """One number from a part's values over the draws (:data:`STATISTICS`)."""
    if statistic == "mean":
        return math.fsum(values) / len(values)
    if statistic == "max":
        return max(values)
    if statistic == "p90":
        return float(np.percentile(np.asarray(values, dtype=float), 90))
    raise ValueError(f"statistic {statistic!r}: one of {', '.join(STATISTICS)}")


def trial_cost(parts: list[dict[str, float]], weights: dict[str, float],
               targets: dict[str, float] | None = None, statistic: str = "mean"
               ) -> tuple[float, dict[str, float]]:
    """``(cost, weighted parts)`` of a trial from its draws' raw parts (in draw order):
    part ``k`` = ``w_k * S_i x_ik``, or with a target ``t_k`` ``w_k * S_i max(x_ik - t_k,
    0)``, ``S`` the ``statistic`` over the draws (:func:`over_draws`), and the cost is their
    sum (see :data:`COST_HELP`)."""
    t = targets or {}
    weighted = {k: weights[k] * over_draws([max(p[k] - t[k], 0.0) if k in t else p[k]
                                            for p in parts], statistic)
                for k in DEFAULT_WEIGHTS}
    return math.fsum(weighted.values()), weighted


# -- the tuning ----------------------------------------------------------------------------
@dataclass
class Tuning:
    """What a tuning study runs; ``settings()`` identify it (a stored study must match)."""

    study: object            # the sweep's Study of the M draws (scenario, overrides, seeds)
    space: tuple[Param, ...]
    weights: dict[str, float]
    baseline: dict | None    # the scenario's own gains (None: not all in the ranges)
    n: int = 0               # the robot's joints (for FIELD[...] gains)
    chattering_joints: tuple[int, ...] | None = None  # the chattering part's joints (1-based)
    targets: dict[str, float] | None = None  # [targets]: thresholds of parts (None: none)
    statistic: str = "mean"  # over the draws (STATISTICS)
    nominal: bool = False    # the scenario's own run (nothing drawn) is one more draw

    def specs(self) -> list[dict]:
        """The draws every trial runs; the nominal run (``nominal``) is index -1."""
        nominal = [{"index": -1, "seed": None, "drawn": []}] if self.nominal else []
        return nominal + [self.study.draw(i) for i in range(self.study.draws)]

    def overrides(self, params: dict) -> list[str]:
        """The ``--set`` overrides of a trial's gains."""
        return gain_overrides(self.space, params, self.study.data["controller"], self.n)

    def settings(self) -> dict:
        st = self.study
        return {"version": TUNE_VERSION, "scenario": st.scenario,
                "scenario_name": st.data["name"], "seed": st.seed, "draws": st.draws,
                "base_overrides": st.base_overrides,
                "space": [dataclasses.asdict(p) for p in self.space],
                "weights": self.weights,
                **({"chattering_joints": list(self.chattering_joints)}
                   if self.chattering_joints is not None else {}),
                **({"targets": self.targets} if self.targets else {}),
                **({"statistic": self.statistic} if self.statistic != "mean" else {}),
                **({"nominal": True} if self.nominal else {}),
                **({"target_box": st.target_box} if st.target_box else {})}


def make_tuning(scenario: str, seed: int, draws: int, overrides: list[str],
                space_file: str | None = None, weights: dict[str, float] | None = None,
                chattering_joints: tuple[int, ...] | None = None, statistic: str = "mean",
                nominal: bool = False, target_box: float = 0.0) -> Tuning:
    """Validate everything a tuning needs (a one-line error before any run)."""
    if not 1 <= draws <= MAX_TUNE_DRAWS:
        raise UsageError(f"--draws {draws}: must be an integer in [1, {MAX_TUNE_DRAWS}]")
    if statistic not in STATISTICS:
        raise UsageError(f"--statistic {statistic!r}: one of {', '.join(STATISTICS)}")
    st = sweep.make_study(scenario, seed, draws, overrides, target_box=target_box)
    table, wtable, ttable = load_space_file(space_file) if space_file else (None, {}, {})
    w = parse_weights(wtable, f"{space_file}: weights" if space_file else "weights")
    targets = parse_targets(ttable, f"{space_file}: targets") or None
    w.update(weights or {})
    ctype = st.data["controller"]["type"]
    c = st.data["controller"]
    n = load_scenario(scenario, overrides).build().plant.n
    if chattering_joints is not None and not _distinct_joints(chattering_joints, n):
        raise UsageError(f"--chattering-joints {','.join(map(str, chattering_joints))}: "
                         f"distinct joints in 1..{n}, e.g. 5,6,7")
    space = (parse_space(table, ctype, f"{space_file}: space", n) if table is not None
             else default_space(st.data))
    pinned = {sweep.override_key(a) for a in overrides}
    for p in space:
        if p.key in pinned:
            raise UsageError(f"--set {p.key}: is a tuned gain; remove it from the --set "
                             "options or from the search space")
    for end in ("low", "high"):  # both ends of every range validate (and build) like `run`
        for p in space:
            try:
                load_scenario(scenario, overrides + gain_overrides(
                    [p], {p.name: getattr(p, end)}, c, n))
            except ScenarioError as exc:
                raise ScenarioError(f"space.{p.name}.{end}", getattr(p, end),
                                    f"not a valid {p.key}: {exc.allowed}") from None
        load_scenario(scenario, overrides + gain_overrides(
            space, {p.name: getattr(p, end) for p in space}, c, n)).build()
    base = {}
    for p in space:
        v = c[p.field]
        if p.joints is not None and isinstance(v, list):
            v = [v[j - 1] for j in p.joints]
        v = v[0] if isinstance(v, list) and v and all(x == v[0] for x in v) else v
        if isinstance(v, list) or not p.low <= v <= p.high:
            base = None
            break
        base[p.name] = p.value(v)
    return Tuning(study=st, space=space, weights=w, baseline=base, n=n,
                  chattering_joints=chattering_joints, targets=targets, statistic=statistic,
                  nominal=nominal)


def evaluate(tn: Tuning, params: dict, engine=None, on_draw=None) -> dict:
    """Run the trial with gains ``params`` on the tuning's M draws (serially, or through the
    sweep's ``engine``); returns cost, weighted parts, raw part means, verdicts, wall time."""
    st = tn.study
    specs = tn.specs()
    t0 = time.perf_counter()
    gains = tn.overrides(params)
    results: dict[int, dict] = {}
    if engine is None:
        for s in specs:
            results[s["index"]] = sweep.run_draw(st.raw, st.source,
                                           st.base_overrides + gains + s["drawn"])
            if on_draw:
                on_draw(len(results))
    else:
        trial_st = dataclasses.replace(st, base_overrides=st.base_overrides + gains)
        for s, r in engine.run(trial_st, specs):
            results[s["index"]] = r
            if on_draw:
                on_draw(len(results))
    ordered = [results[s["index"]] for s in specs]
    parts = [draw_parts(r, tn.chattering_joints) for r in ordered]
    cost, weighted = trial_cost(parts, tn.weights, tn.targets, tn.statistic)
    verdicts: dict[str, int] = {}
    for r in ordered:
        verdicts[r["verdict"]] = verdicts.get(r["verdict"], 0) + 1
    return {"cost": cost, "parts": weighted,
            "raw": {k: math.fsum(p[k] for p in parts) / len(parts) for k in DEFAULT_WEIGHTS},
            "verdicts": verdicts, "wall_s": time.perf_counter() - t0,
            "draw_wall_s": [float(r.get("wall_s", 0.0)) for r in ordered]}


def trial_seed(seed: int, number: int) -> int:
    """The TPE sampler's seed for trial ``number`` of a study with ``seed``."""
    return (int(seed) * 1_000_003 + int(number)) % 2**32


def open_study(tn: Tuning, storage: str, study_name: str = STUDY_NAME):
    """Create or load the Optuna study (one-line :class:`UsageError` for a bad storage or
    a stored study with other settings)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.create_study(storage=storage, study_name=study_name,
                                    direction="minimize", load_if_exists=True,
                                    sampler=optuna.samplers.TPESampler(seed=tn.study.seed))
    except (ImportError, ValueError, OSError) as exc:  # bad URL, missing driver, no file
        raise UsageError(f"--storage {storage!r}: not a usable Optuna storage (an RDB URL "
                         f"such as sqlite:///tune.db): {type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:200]}") from None
    except Exception as exc:  # noqa: BLE001 - SQLAlchemy's errors (cannot connect, ...)
        if type(exc).__module__.startswith(("sqlalchemy", "optuna")):
            raise UsageError(f"--storage {storage!r}: cannot open the study: "
                             f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}") \
                from None
        raise
    settings = json.loads(json.dumps(tn.settings()))
    old = study.user_attrs.get("settings")
    if old is None:
        if study.trials:
            raise UsageError(f"--storage {storage!r}: study {study_name!r} has trials but "
                             "no opspace settings; use another --study or --storage")
        study.set_user_attr("settings", settings)
        if tn.baseline is not None:
            study.enqueue_trial(tn.baseline, user_attrs={"baseline": True})
    elif old != settings:
        diff = sorted(k for k in set(old) | set(settings) if old.get(k) != settings.get(k))
        raise UsageError(f"--storage {storage!r}: study {study_name!r} was run with other "
                         f"settings ({', '.join(diff)} differ); use another --out, --storage "
                         "or --study")
    elif tn.baseline is not None and not any(  # the baseline trial was interrupted: again
            t.user_attrs.get("baseline") and t.state.name in ("COMPLETE", "WAITING")
            for t in study.get_trials(deepcopy=False)):
        study.enqueue_trial(tn.baseline, user_attrs={"baseline": True})
    return study


def _complete(study) -> list:
    import optuna

    return [t for t in study.get_trials(deepcopy=False)
            if t.state == optuna.trial.TrialState.COMPLETE]


def run_tuning(tn: Tuning, trials: int, out: Path, storage: str | None = None,
               study_name: str = STUDY_NAME, workers: int = 1, plots: bool = True,
               progress: bool = True, log=print, validation: int = 0) -> dict:
    """Run (or continue) the study until it has ``trials`` complete trials; write
    best.toml, tune.json and the plot into ``out``; with ``validation`` > 0, the best gains
    then run on that many held-out draws (:func:`validate`, into ``out/validation``, its
    summary in tune.json's ``validation``); return the summary (tune.json)."""
    if not 0 <= validation <= sweep.MAX_DRAWS:
        raise UsageError(f"--validate {validation}: must be an integer in [0, "
                         f"{sweep.MAX_DRAWS}]")
    if validation and tn.study.seed + VALIDATION_SEED_OFFSET > sweep.MAX_STUDY_SEED:
        raise UsageError(f"--seed {tn.study.seed}: with --validate, at most "
                         f"{sweep.MAX_STUDY_SEED - VALIDATION_SEED_OFFSET} (the held-out "
                         f"draws' seeds start {VALIDATION_SEED_OFFSET} later)")
    import optuna

    if not 1 <= trials <= MAX_TRIALS:
        raise UsageError(f"--trials {trials}: must be an integer in [1, {MAX_TRIALS}]")
    if not 1 <= workers <= sweep.MAX_WORKERS:
        raise UsageError(f"--workers {workers}: must be an integer in [1, {sweep.MAX_WORKERS}]")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError("--out", str(out), f"cannot be used as the output folder "
                            f"({exc.strerror or exc})") from None
    storage = storage or f"sqlite:///{(out / 'tune.db').resolve()}"
    try:
        study = open_study(tn, storage, study_name)
    except OpspaceError:  # a bad --storage or a stored study of other settings: as it was
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    dists = {p.name: p.distribution() for p in tn.space}
    done = len(_complete(study))
    if done:
        log(f"resuming: {done} complete trials stored in {storage}")
    t_start = time.perf_counter()
    ran, engine_info = 0, {"kind": "serial", "workers": 1, "start_s": 0.0}
    bar = Progress(trials, label="trials", after=0.5) if progress and done < trials else None
    eng = sweep.DrawEngine(workers, None, log=log) if workers > 1 and done < trials else None
    interrupted, failure = False, None
    try:
        if eng is not None:
            eng.__enter__()
            engine_info = {"kind": eng.kind, "workers": eng.workers, "start_s": eng.start_s}
        while len(_complete(study)) < trials:
            study.sampler = optuna.samplers.TPESampler(
                seed=trial_seed(tn.study.seed, len(study.get_trials(deepcopy=False))))
            trial = study.ask(dists)
            try:
                r = evaluate(tn, trial.params, engine=eng)
            except BaseException:
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
                raise
            for k in ("parts", "raw", "verdicts", "wall_s", "draw_wall_s"):
                trial.set_user_attr(k, r[k])
            study.tell(trial, r["cost"])
            ran += 1
            n = len(_complete(study))
            if progress:
                best = study.best_trial
                log(f"trial {trial.number}: cost {r['cost']:.4g} ("
                    + ", ".join(f"{k} {v:.3g}" for k, v in r["parts"].items())
                    + f") in {r['wall_s']:.1f} s; best {best.value:.4g} (#{best.number})")
            if bar is not None:
                bar.show(n, f"{n}/{trials} trials")
    except KeyboardInterrupt:
        interrupted = True
    except Exception as exc:  # noqa: BLE001 - the engine failed: write what is stored, re-raise
        failure = exc
    finally:
        if bar is not None:
            bar.close()
        if eng is not None:
            try:
                eng.__exit__(None, None, None)
            except Exception:  # noqa: BLE001 - a broken engine may fail to close as well
                if failure is None:
                    raise
    # tune.json and best.toml always describe the stored study, also after a failure (not
    # the previous call's files, which would then be stale)
    summary = summarize(tn, study, storage, study_name)
    summary["interrupted"] = interrupted
    summary["failed"] = None if failure is None else " ".join(str(failure).split())
    summary["timing"] = {"wall_s": time.perf_counter() - t_start, "ran": ran,
                         "engine": engine_info}
    if summary["best"] is not None:
        write_best(tn, summary, out / "best.toml")
    _write_json(out / "tune.json", summary)
    if validation and summary["best"] is not None and failure is None and not interrupted:
        # after tune.json holds the trials: an interrupted validation resumes as a sweep
        summary["validation"] = validate(tn, summary["best"]["params"], validation,
                                         out / "validation", workers=workers,
                                         progress=progress, log=log)
        _write_json(out / "tune.json", summary)
    summary["plots"] = [str(p) for p in (plot_tuning(summary, out / "plots") if plots
                                         and summary["trials"] else [])]
    if failure is not None:
        raise failure
    return summary


def validation_study(tn: Tuning, params: dict, draws: int) -> sweep.Study:
    """The held-out draws of the gains ``params``: ``draws`` new plants (seeds from the
    tuning's seed + :data:`VALIDATION_SEED_OFFSET`, never one of the tuning's) and, with the
    tuning's target box, new targets; the scenario with the gains as its base."""
    st = tn.study
    return sweep.make_study(st.scenario, st.seed + VALIDATION_SEED_OFFSET, draws,
                            st.base_overrides + tn.overrides(params),
                            target_box=st.target_box)


def validate(tn: Tuning, params: dict, draws: int, out: Path, workers: int | None = None,
             progress: bool = True, log=print) -> dict:
    """Run :func:`validation_study` into ``out`` (resumable, as a sweep); return the
    validation's summary: its seeds, the ``ok`` share and verdicts, and p5/p50/p95/max of
    the cost's raw parts over the draws (``tracking`` [m|rad], ``constraint`` [rad],
    ``chattering``: over ``chattering_joints`` when set)."""
    return study_parts(validation_study(tn, params, draws), out, tn.chattering_joints,
                       workers=workers, progress=progress, log=log)


def study_parts(st: sweep.Study, out: Path, chattering_joints: tuple[int, ...] | None = None,
                workers: int | None = None, progress: bool = True, log=print) -> dict:
    """Run the sweep ``st`` into ``out`` (resumable) and sum it up as the cost sees it: its
    seeds, the ``ok`` share and verdicts, p5/p50/p95/max of each raw part over the draws
    (:func:`draw_parts`, the chattering part over ``chattering_joints`` when set), and the
    first draw's parts (``draw0``)."""
    summary = sweep.run_study(st, out, workers=workers, plots=False, progress=progress,
                              log=log)
    results = [json.loads(sweep.draw_path(out, i).read_text()) for i in range(st.draws)]
    parts = [draw_parts(r, chattering_joints) for r in results]
    rows = {k: sweep.metric_row(PART_MEANINGS[k], [p[k] for p in parts])
            for k in TARGET_PARTS}
    return {"seed": st.seed, "draws": st.draws, "target_box": st.target_box,
            "base_overrides": st.base_overrides, "ok_share": summary["ok_share"],
            "verdicts": summary["verdicts"], "parts": rows, "worst": summary["worst"],
            "draw0": parts[0], "folder": str(out)}


#: what each raw part of a draw is (the validation's rows)
PART_MEANINGS = {
    "tracking": "max over axes of the max |impedance tracking error| [m|rad]",
    "constraint": "max over held Euler angles and locked joints of the deviation [rad]",
    "chattering": "max over the chattering joints of the torque power share above 10 Hz",
}


def format_validation(v: dict) -> str:
    """The validation's lines: the ``ok`` share and each part's percentiles."""
    lines = [f"validation on {v['draws']} held-out draws (seeds {v['seed']}.."
             f"{v['seed'] + v['draws'] - 1}"
             + (f", targets within +-{v['target_box']:g} m" if v["target_box"] else "")
             + f"): ok {100 * v['ok_share']:.1f} %",
             f"{'part':12s} {'p50':>10s} {'p95':>10s} {'max':>10s}"]
    for k, row in v["parts"].items():
        lines.append(f"{k:12s} " + " ".join(f"{row[c]:10.4g}" if row[c] is not None
                                             else f"{'-':>10s}" for c in ("p50", "p95", "max")))
    return "\n".join(lines)


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1) + "\n")
    os.replace(tmp, path)


def summarize(tn: Tuning, study, storage: str, study_name: str) -> dict:
    """tune.json: the settings, every trial and the best complete one."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        rows.append({"number": t.number, "state": t.state.name, "params": t.params,
                     "cost": t.value, "baseline": bool(t.user_attrs.get("baseline")),
                     **{k: t.user_attrs.get(k) for k in ("parts", "raw", "verdicts",
                                                          "wall_s")}})
    done = [r for r in rows if r["state"] == "COMPLETE"]
    best = min(done, key=lambda r: (r["cost"], r["number"])) if done else None
    base = next((r for r in done if r["baseline"]), None)
    walls = [r["wall_s"] for r in done if r["wall_s"] is not None]
    return {"settings": tn.settings(), "storage": storage, "study_name": study_name,
            "cost_formula": COST_HELP, "scenario_gains": tn.baseline,
            "draws": tn.specs(), "trials": rows, "complete": len(done),
            "best": best, "baseline": base,
            "trial_wall_mean_s": sum(walls) / len(walls) if walls else None,
            "best_overrides": tn.overrides(best["params"]) if best else None}


def write_best(tn: Tuning, summary: dict, path: Path) -> None:
    """The full scenario with the best gains (what ``opspace run`` takes)."""
    st, best = tn.study, summary["best"]
    sc = load_scenario(st.scenario, st.base_overrides + tn.overrides(best["params"]))
    head = [f"# opspace tune: the best of {summary['complete']} trials (#{best['number']}, "
            f"cost {best['cost']:.6g} over {st.draws} draws, seed {st.seed})",
            f"# scenario {st.scenario} with: "
            + " ".join(st.base_overrides + tn.overrides(best["params"]))]
    path.write_text("\n".join(head) + "\n" + sc.to_toml())


def plot_tuning(summary: dict, folder: Path) -> list[Path]:
    """The cost of every complete trial and the running best, over the trial number."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    done = [r for r in summary["trials"] if r["state"] == "COMPLETE"]
    if not done:
        return []
    n = [r["number"] for r in done]
    c = [r["cost"] for r in done]
    run, best = [], math.inf
    for v in c:
        best = min(best, v)
        run.append(best)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(n, c, "o", ms=4, color="tab:blue", label="trial cost")
    ax.step(n, run, where="post", color="tab:red", label="best so far")
    for r in done:
        if r["baseline"]:
            ax.plot(r["number"], r["cost"], "s", ms=8, mfc="none", color="k",
                    label="scenario's own gains")
    if min(c) > 0 and max(c) / min(c) > 20:
        ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("cost")
    ax.set_title(f"opspace tune {summary['settings']['scenario_name']}: "
                 f"{summary['settings']['draws']} draws per trial", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = folder / "tune_cost.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return [p]


def format_summary(summary: dict) -> str:
    """The best gains against the scenario's own, with the cost parts."""
    b, base = summary["best"], summary["baseline"]
    if b is None:
        return "no complete trial"
    lines = [f"best of {summary['complete']} trials: #{b['number']}, cost {b['cost']:.4g}"
             + (f" (the scenario's own gains: {base['cost']:.4g}, trial #{base['number']})"
                if base else "")]
    lines.append(f"{'gain':10s} {'best':>12s} {'scenario':>12s}")
    own = summary["scenario_gains"] or {}
    for k, v in b["params"].items():
        o = own.get(k)
        lines.append(f"{k:10s} {v:12.4g} " + (f"{o:12.4g}" if o is not None else f"{'-':>12s}"))
    lines.append(f"{'part':10s} {'best':>12s} {'scenario':>12s}")
    for k, v in b["parts"].items():
        o = base["parts"][k] if base else None
        lines.append(f"{k:10s} {v:12.4g} " + (f"{o:12.4g}" if o is not None else f"{'-':>12s}"))
    lines.append("verdicts of the best: " + ", ".join(f"{k} {v}"
                                                      for k, v in b["verdicts"].items()))
    return "\n".join(lines)
