#!/usr/bin/env python3
"""Generate ``src/opspace/robots/planar2_fl.py``: the classical feedback linearisation of the
thesis's 2-DOF planar arm with a first-order torque filter (thesis section 5.2, eqs. 5.2-5.6),
computed symbolically with SymPy.

Run from anywhere::

    python tools/generate_planar2_fl.py           # (re)write the module
    python tools/generate_planar2_fl.py --check   # exit 1 if the shipped file differs

:func:`generate` returns the module source as a string (``tests/test_planar2_fl.py`` compares
it with the shipped file). The output is deterministic for a given SymPy version.

What is computed
----------------
Robot + filter, state ``x = (x1, x2, x3) = (q, qd, filtered torque)``::

    x1' = x2
    x2' = zeta(x1, x2, x3) = B(x1)^-1 (x3 - N(x1, x2)),    N = C(x1, x2) x2 + g(x1)
    x3' = alpha tau - beta x3                               (alpha, beta diagonal)

(the thesis's eq. 5.2b prints ``-B^-1 (N + tau_f + x3)``, a sign typo: its 5.3 and 5.6 use
``-B^-1 (N + tau_f - x3)``; the classical method is applied without friction, ``tau_f = 0``).
With output ``y = x1`` the relative degree is 3 and eq. 5.6 is::

    tau = diag(alpha)^-1 B (v - dzeta/dx1 x2 - dzeta/dx2 zeta - dzeta/dx3 (-beta x3))

which makes ``qddd = v``. ``B``, ``C x2`` and ``g`` are the closed forms of
``opspace.robots.planar2`` (thesis section 5.2.1), with every parameter a symbol; before use
they are checked against an independent Lagrangian derivation (kinetic and potential energy of
the two links, Christoffel symbols). ``B^-1`` is the symbolic 2x2 inverse (adjugate over
determinant). The Jacobians of ``zeta`` are taken symbolically and the resulting expressions
are emitted, after common-subexpression elimination (``sympy.cse``) only, as NumPy code. No
further simplification is applied: ``sympy.simplify`` takes minutes on this expression, and the
point of this module is an independent, brute-force route to the law that the simplified
method of section 5.3 (``opspace.control.feedback_linearization``) must reproduce.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import sympy as sp
from sympy.printing.str import StrPrinter

ROOT = Path(__file__).resolve().parents[1]
OUTPUT = ROOT / "src" / "opspace" / "robots" / "planar2_fl.py"
LINE_LENGTH = 100

# --- symbols -------------------------------------------------------------------------------
PARAMS = sp.symbols("a1 l1 l2 m1 m2 I1 I2 g0", positive=True)
a1, l1, l2, m1, m2, I1, I2, g0 = PARAMS
q1, q2, qd1, qd2, f1, f2, v1, v2 = sp.symbols("q1 q2 qd1 qd2 f1 f2 v1 v2", real=True)
alpha1, alpha2, beta1, beta2 = sp.symbols("alpha1 alpha2 beta1 beta2", real=True)
Q = sp.Matrix([q1, q2])
QD = sp.Matrix([qd1, qd2])
X3 = sp.Matrix([f1, f2])
V = sp.Matrix([v1, v2])
ALPHA = sp.diag(alpha1, alpha2)
BETA = sp.diag(beta1, beta2)


# --- dynamics of the arm -------------------------------------------------------------------
def closed_forms() -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """``B(q)``, ``C(q, qd) qd`` and ``g(q)`` as in ``opspace.robots.planar2`` (thesis
    section 5.2.1; ``C`` is the thesis's factorisation, whose product with ``qd`` equals the
    Christoffel one)."""
    c2 = sp.cos(q2)
    b11 = m1 * l1**2 + I1 + m2 * (a1**2 + l2**2 + 2 * a1 * l2 * c2) + I2
    b12 = m2 * (l2**2 + a1 * l2 * c2) + I2
    b22 = m2 * l2**2 + I2
    B = sp.Matrix([[b11, b12], [b12, b22]])
    h = m2 * a1 * l2 * sp.sin(q2)
    C = sp.Matrix([[-2 * h * qd2, -h * qd2], [h * qd1, 0]])
    g = sp.Matrix([
        (m1 * l1 + m2 * a1) * g0 * sp.cos(q1) + m2 * g0 * l2 * sp.cos(q1 + q2),
        m2 * l2 * g0 * sp.cos(q1 + q2),
    ])
    return B, C * QD, g


def lagrangian_forms() -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """``B``, ``C qd`` (Christoffel symbols) and ``g`` from the energies of the two links:
    ``q1`` from the horizontal, ``q2`` relative to link 1, gravity along in-plane -y."""
    p1 = sp.Matrix([l1 * sp.cos(q1), l1 * sp.sin(q1)])
    p2 = sp.Matrix([a1 * sp.cos(q1) + l2 * sp.cos(q1 + q2),
                    a1 * sp.sin(q1) + l2 * sp.sin(q1 + q2)])
    w1, w2 = qd1, qd1 + qd2
    v1c, v2c = p1.jacobian(Q) * QD, p2.jacobian(Q) * QD
    T = (m1 * v1c.dot(v1c) + I1 * w1**2 + m2 * v2c.dot(v2c) + I2 * w2**2) / 2
    U = g0 * (m1 * p1[1] + m2 * p2[1])
    B = sp.hessian(T, QD).applyfunc(sp.simplify)
    g = sp.Matrix([sp.diff(U, qi) for qi in Q])
    cqd = sp.zeros(2, 1)
    for i in range(2):
        for j in range(2):
            for k in range(2):
                gamma = (sp.diff(B[i, j], Q[k]) + sp.diff(B[i, k], Q[j])
                         - sp.diff(B[j, k], Q[i])) / 2
                cqd[i] += gamma * QD[j] * QD[k]
    return B, cqd, g


def check_closed_forms() -> None:
    """Raise AssertionError if the closed forms differ from the Lagrangian derivation."""
    for name, a, b in zip(("B", "C qd", "g"), closed_forms(), lagrangian_forms(), strict=True):
        diff = (a - b).applyfunc(lambda e: sp.simplify(sp.expand_trig(e)))
        if diff != sp.zeros(*diff.shape):
            raise AssertionError(f"closed-form {name} differs from the Lagrangian one: {diff}")


# --- the law ------------------------------------------------------------------------------
def classical_law() -> tuple[sp.Matrix, sp.Matrix]:
    """``(zeta, tau)``: the acceleration and the control law (5.6), unsimplified."""
    B, cqd, g = closed_forms()
    binv = B.adjugate() / B.det()
    zeta = binv * (X3 - cqd - g)
    la3 = zeta.jacobian(Q) * QD + zeta.jacobian(QD) * zeta + zeta.jacobian(X3) * (-BETA * X3)
    lb_la2 = zeta.jacobian(X3) * ALPHA  # = B^-1 diag(alpha), eq. 5.5f
    assert (lb_la2 - binv * ALPHA) == sp.zeros(2, 2)
    # tau = (L_b L_a^2 c)^-1 (v - L_a^3 c) with (B^-1 diag(alpha))^-1 = diag(alpha)^-1 B
    tau = ALPHA.inv() * B * (V - la3)
    return zeta, tau


# --- code printing ------------------------------------------------------------------------
class _NumpyPrinter(StrPrinter):
    """Python source of an expression in the symbols above, ``sin``/``cos`` from NumPy."""

    def _print_Function(self, expr):  # noqa: N802 (SymPy's naming)
        if expr.func in (sp.sin, sp.cos):
            return f"np.{expr.func.__name__}({self._print(expr.args[0])})"
        raise ValueError(f"unexpected function {expr.func}")


def _wrap(lhs: str, rhs: str, indent: str) -> list[str]:
    """``lhs = rhs`` as lines of at most LINE_LENGTH characters: a long right-hand side is
    parenthesised and broken before `` + ``/`` - ``/``*`` at spaces between tokens."""
    line = f"{indent}{lhs} = {rhs}"
    if len(line) <= LINE_LENGTH:
        return [line]
    tokens = rhs.replace(" + ", " \0+ ").replace(" - ", " \0- ").split(" \0")
    # further split a token too long for one line at its multiplications
    pieces: list[str] = []
    width = LINE_LENGTH - len(indent) - 8
    for tok in tokens:
        while len(tok) > width:
            # the last multiplication "*" (not part of a power "**") before the width
            cuts = [i for i in range(1, width) if tok[i] == "*" and tok[i - 1] != "*"
                    and tok[i + 1] != "*"]
            if not cuts:
                raise ValueError(f"cannot wrap {tok!r}")
            cut = cuts[-1]
            pieces.append(tok[:cut])
            tok = tok[cut:]
        pieces.append(tok)
    out = [f"{indent}{lhs} = ("]
    cont = indent + "    "
    cur = cont
    for piece in pieces:
        sep = "" if cur == cont or piece.startswith("*") else " "
        if len(cur) + len(sep) + len(piece) > LINE_LENGTH:
            out.append(cur.rstrip())
            cur = cont + piece
        else:
            cur += sep + piece
    out.append(cur)
    out.append(f"{indent})")
    return out


def _function_body(exprs: list[sp.Expr], outputs: list[str]) -> list[str]:
    """Lines computing ``outputs`` (names) from ``exprs`` after CSE, indented 4."""
    printer = _NumpyPrinter()
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), order="canonical")
    lines: list[str] = []
    for sym, expr in replacements:
        lines += _wrap(str(sym), printer.doprint(expr), "    ")
    for name, expr in zip(outputs, reduced, strict=True):
        lines += _wrap(name, printer.doprint(expr), "    ")
    return lines


HEADER = '''\
# GENERATED FILE -- DO NOT EDIT.
# Written by tools/generate_planar2_fl.py (SymPy); regenerate with
#     python tools/generate_planar2_fl.py
# tests/test_planar2_fl.py checks that this file equals the tool's output.
"""Classical feedback linearisation of the 2-DOF planar arm with a first-order torque filter
(thesis section 5.2, eqs. 5.2-5.6), from symbolic computation.

Robot + filter, state ``(x1, x2, x3) = (q, qd, filtered torque)``, no friction::

    x1' = x2
    x2' = zeta(x1, x2, x3) = B(x1)^-1 (x3 - C(x1, x2) x2 - g(x1))
    x3' = alpha tau - beta x3

with ``B``, ``C``, ``g`` the closed forms of :mod:`opspace.robots.planar2` (thesis 5.2.1) and
``alpha``, ``beta`` per joint (diagonal) or scalar. The thesis's 5.2b prints the sign of ``x3``
wrongly; its 5.3 and 5.6 use the sign above. With output ``y = q`` the relative degree is 3
and the law (5.6)::

    tau = diag(alpha)^-1 B (v - dzeta/dx1 x2 - dzeta/dx2 zeta - dzeta/dx3 (-beta x3))

makes ``qddd = v``. ``zeta`` and its Jacobians were computed symbolically (every arm parameter
a symbol), the expressions emitted after common-subexpression elimination only; the code is
long and not meant to be read. It validates the simplified method (thesis 5.3,
:mod:`opspace.control.feedback_linearization`), which must give the same torque on this exact
model. ``Planar2Params.a2`` does not enter the dynamics.
Equations: docs/equations.md §11.3.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .planar2 import DEFAULT, Planar2Params

__all__ = ["classical_fl_torque", "zeta"]


def _per_joint(x: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float)
    if a.ndim > 1 or a.size not in (1, 2):
        raise ValueError(f"{name} must be a scalar or have shape (2,), got shape {a.shape}")
    return np.broadcast_to(a.reshape(-1), (2,)).astype(float)


def _vec2(x: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float)
    if a.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got shape {a.shape}")
    return a
'''

ZETA_DOC = '''\
def zeta(q: ArrayLike, qd: ArrayLike, x3: ArrayLike,
         p: Planar2Params = DEFAULT) -> NDArray[np.float64]:
    """Joint acceleration ``zeta = B(q)^-1 (x3 - C(q, qd) qd - g(q))`` (eq. 5.5b).

    Parameters
    ----------
    q, qd : array_like, shape (2,)
        Joint positions [rad] and velocities [rad/s].
    x3 : array_like, shape (2,)
        Filtered torque acting on the joints [N m].
    p : Planar2Params, optional
        Arm parameters.

    Returns
    -------
    ndarray, shape (2,)
        Joint acceleration [rad/s^2].
    """
    q1, q2 = _vec2(q, "q")
    qd1, qd2 = _vec2(qd, "qd")
    f1, f2 = _vec2(x3, "x3")
    a1, l1, l2, m1, m2, I1, I2, g0 = p.a1, p.l1, p.l2, p.m1, p.m2, p.I1, p.I2, p.g0
'''

TAU_DOC = '''\
def classical_fl_torque(q: ArrayLike, qd: ArrayLike, x3: ArrayLike, v: ArrayLike,
                        alpha: ArrayLike, beta: ArrayLike,
                        p: Planar2Params = DEFAULT) -> NDArray[np.float64]:
    """Torque command of the classical feedback linearisation (eq. 5.6), ``qddd = v``.

    ``tau = diag(alpha)^-1 B (v - dzeta/dx1 qd - dzeta/dx2 zeta - dzeta/dx3 (-beta x3))``.

    Parameters
    ----------
    q, qd : array_like, shape (2,)
        Joint positions [rad] and velocities [rad/s].
    x3 : array_like, shape (2,)
        Filtered torque (state of the filter ``x3' = alpha tau - beta x3``) [N m].
    v : array_like, shape (2,)
        Desired joint jerk [rad/s^3].
    alpha, beta : float or array_like, shape (2,)
        Filter gain and pole [1/s], per joint or one for both; ``alpha`` non-zero.
    p : Planar2Params, optional
        Arm parameters.

    Returns
    -------
    ndarray, shape (2,)
        Torque command ``tau`` entering the filter [N m].
    """
    q1, q2 = _vec2(q, "q")
    qd1, qd2 = _vec2(qd, "qd")
    f1, f2 = _vec2(x3, "x3")
    v1, v2 = _vec2(v, "v")
    alpha1, alpha2 = _per_joint(alpha, "alpha")
    beta1, beta2 = _per_joint(beta, "beta")
    if alpha1 == 0.0 or alpha2 == 0.0:
        raise ValueError("alpha must be non-zero")
    a1, l1, l2, m1, m2, I1, I2, g0 = p.a1, p.l1, p.l2, p.m1, p.m2, p.I1, p.I2, p.g0
'''


def generate() -> str:
    """The source of ``src/opspace/robots/planar2_fl.py``."""
    check_closed_forms()
    z, tau = classical_law()
    parts = [HEADER, "", ""]
    parts.append(ZETA_DOC + "\n".join(_function_body(list(z), ["zeta1", "zeta2"])))
    parts.append("    return np.array([zeta1, zeta2])\n\n")
    parts.append(TAU_DOC + "\n".join(_function_body(list(tau), ["tau1", "tau2"])))
    parts.append("    return np.array([tau1, tau2])\n")
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if the shipped file differs from the generated source")
    args = parser.parse_args(argv)
    src = generate()
    if args.check:
        same = OUTPUT.exists() and OUTPUT.read_text(encoding="utf-8") == src
        print(f"{OUTPUT.relative_to(ROOT)}: {'up to date' if same else 'DIFFERS'}")
        return 0 if same else 1
    OUTPUT.write_text(src, encoding="utf-8")
    print(f"wrote {OUTPUT.relative_to(ROOT)} ({len(src.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
