"""Translate SymPy expressions (and straight-line programs of named definitions) to CasADi SX.

Every distinct SymPy node is translated once (a memo keyed by the node), so subexpressions
shared inside and across expressions stay shared in the SX graph: common-subexpression
elimination by construction, on top of the named intermediates of the model. Traversal
follows the nodes' argument order, which SymPy fixes canonically, so the SX graph (and the C
generated from it) does not depend on the hash seed.

Supported: Add, Mul, Pow (integer, rational and symbolic exponents), sin, cos, tan, asin, acos,
atan, atan2, sinh, cosh, tanh, exp, log, sqrt, Abs, sign, Max, Min, Piecewise (as if_else),
relational and boolean conditions (And, Or, Not, Xor, ITE), numbers.
Anything else raises :class:`TranslationError`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import reduce

import casadi as ca
import sympy as sp


class TranslationError(TypeError):
    """A SymPy construct that has no CasADi translation here."""


_UNARY = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.asin: ca.asin, sp.acos: ca.acos,
    sp.atan: ca.atan, sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.tanh: ca.tanh, sp.exp: ca.exp,
    sp.log: ca.log, sp.Abs: ca.fabs, sp.sign: ca.sign,
}


class SxTranslator:
    """Stateful translator: ``env`` maps SymPy symbols to SX (inputs and named definitions)."""

    def __init__(self, env: Mapping[sp.Symbol, ca.SX] | None = None) -> None:
        self.env: dict[sp.Basic, ca.SX] = dict(env or {})
        self._memo: dict[sp.Basic, ca.SX] = {}

    def define(self, definitions: Sequence[tuple[sp.Symbol, sp.Expr]]) -> None:
        """Translate ``symbol = expression`` assignments in order and bind the symbols."""
        for sym, expr in definitions:
            self.env[sym] = self(expr)

    def matrix(self, m: sp.Matrix | Sequence[sp.Expr]) -> ca.SX:
        """Translate a matrix (or a flat sequence, as a column)."""
        if isinstance(m, sp.MatrixBase):
            out = ca.SX(m.shape[0], m.shape[1])
            for i in range(m.shape[0]):
                for j in range(m.shape[1]):
                    out[i, j] = self(m[i, j])
            return out
        return ca.vertcat(*[self(e) for e in m]) if len(m) else ca.SX(0, 1)

    def __call__(self, expr: sp.Basic) -> ca.SX:
        expr = sp.sympify(expr)
        if expr in self.env:
            return self.env[expr]
        hit = self._memo.get(expr)
        if hit is not None:
            return hit
        out = self._translate(expr)
        self._memo[expr] = out
        return out

    def _translate(self, e: sp.Basic) -> ca.SX:
        if e.is_Symbol:
            raise TranslationError(f"symbol {e} is not bound to an input or a definition")
        if e.is_Number:
            if e in (sp.nan, sp.zoo) or e.is_infinite:
                raise TranslationError(f"non-finite number {e}")
            return ca.SX(float(e))
        if e is sp.true or e is sp.S.true:
            return ca.SX(1.0)
        if e is sp.false or e is sp.S.false:
            return ca.SX(0.0)
        if e is sp.pi:
            return ca.SX(float(sp.pi))
        if e is sp.E:
            return ca.SX(float(sp.E))
        if isinstance(e, sp.Add):
            return reduce(lambda a, b: a + b, (self(a) for a in e.args))
        if isinstance(e, sp.Mul):
            return reduce(lambda a, b: a * b, (self(a) for a in e.args))
        if isinstance(e, sp.Pow):
            return self._pow(e.base, e.exp)
        for fn, cfn in _UNARY.items():
            if isinstance(e, fn):
                return cfn(self(e.args[0]))
        if isinstance(e, sp.atan2):
            return ca.atan2(self(e.args[0]), self(e.args[1]))
        if isinstance(e, sp.Max):
            return reduce(ca.fmax, (self(a) for a in e.args))
        if isinstance(e, sp.Min):
            return reduce(ca.fmin, (self(a) for a in e.args))
        if isinstance(e, sp.Piecewise):
            return self._piecewise(e)
        if isinstance(e, sp.core.relational.Relational):
            lhs, rhs = self(e.lhs), self(e.rhs)
            ops = {"<": ca.lt, "<=": ca.le, ">": ca.gt, ">=": ca.ge, "==": ca.eq, "!=": ca.ne}
            return ops[e.rel_op](lhs, rhs)
        if isinstance(e, sp.And):
            return reduce(ca.logic_and, (self(a) for a in e.args))
        if isinstance(e, sp.Or):
            return reduce(ca.logic_or, (self(a) for a in e.args))
        if isinstance(e, sp.ITE):
            return ca.if_else(self(e.args[0]), self(e.args[1]), self(e.args[2]))
        if isinstance(e, sp.Xor):
            return reduce(lambda a, b: ca.ne(a, b), (self(a) for a in e.args))
        if isinstance(e, sp.Not):
            return ca.logic_not(self(e.args[0]))
        raise TranslationError(f"no CasADi translation for {type(e).__name__}: {e}")

    def _pow(self, base: sp.Expr, exp: sp.Expr) -> ca.SX:
        b = self(base)
        if exp.is_Integer:
            n = int(exp)
            if n == 0:
                return ca.SX(1.0)
            if n < 0:
                return 1 / self._int_power(b, -n)
            return self._int_power(b, n)
        if exp.is_Rational:
            if exp == sp.Rational(1, 2):
                return ca.sqrt(b)
            if exp == sp.Rational(-1, 2):
                return 1 / ca.sqrt(b)
            if exp.q == 2:
                return self._int_power(ca.sqrt(b), int(exp.p)) if exp.p > 0 else 1 / self._int_power(
                    ca.sqrt(b), -int(exp.p))
            return ca.power(b, float(exp))
        return ca.power(b, self(exp))

    @staticmethod
    def _int_power(b: ca.SX, n: int) -> ca.SX:
        if n == 1:
            return b
        if n == 2:
            return b * b
        return ca.constpow(b, n)

    def _piecewise(self, e: sp.Piecewise) -> ca.SX:
        # nested if_else from the last (default) branch upward
        out: ca.SX | None = None
        for value, cond in reversed(e.args):
            if out is None:
                if cond is not sp.true:
                    raise TranslationError(f"Piecewise without a default branch: {e}")
                out = self(value)
            else:
                out = ca.if_else(self(cond), self(value), out)
        assert out is not None
        return out
