"""The SymPy -> CasADi translator against SymPy's own numeric evaluation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from solardeploy.codegen.sympy_to_casadi import SxTranslator, TranslationError

X = sp.symbols("x0:4", real=True)


def _random_expr(rng: np.random.Generator, depth: int) -> sp.Expr:
    if depth == 0 or rng.random() < 0.2:
        if rng.random() < 0.7:
            return X[rng.integers(len(X))]
        return sp.Rational(int(rng.integers(-9, 10)), int(rng.integers(1, 5)))
    a = _random_expr(rng, depth - 1)
    b = _random_expr(rng, depth - 1)
    choice = rng.integers(17)
    return [
        lambda: a + b, lambda: a * b, lambda: a - b,
        lambda: a ** int(rng.integers(-3, 5)),
        lambda: sp.Abs(a) ** sp.Rational(int(rng.integers(1, 7)), int(rng.integers(2, 4))),
        lambda: (sp.Abs(a) + 1) ** (sp.Abs(b) / 3),
        lambda: sp.sin(a), lambda: sp.cos(a), lambda: sp.tanh(a), lambda: sp.exp(sp.tanh(a)),
        lambda: sp.log(sp.Abs(a) + 1), lambda: sp.sqrt(a**2 + 1), lambda: sp.Max(a, b, 0),
        lambda: sp.Min(a, b), lambda: sp.sign(a),
        lambda: sp.Piecewise((a, b < 0), (a * b, sp.And(b >= 0, a <= 1)), (b, True)),
        lambda: sp.atan2(a, b + 3),
    ][choice]()


@pytest.mark.slow  # default-run time: CI's slow set runs it
def test_random_expressions_match_sympy():
    rng = np.random.default_rng(1)
    syms = [ca.SX.sym(str(x)) for x in X]
    tr = SxTranslator(dict(zip(X, syms, strict=True)))
    checked = 0
    for _ in range(300):
        try:
            expr = _random_expr(rng, 4)
        except ValueError:  # sympy refuses e.g. Max(zoo, x) while building
            continue
        if expr.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
            continue
        f = ca.Function("f", [ca.vertcat(*syms)], [tr(expr)])
        for _ in range(3):
            point = rng.uniform(-2, 2, len(X))
            ref = complex(expr.evalf(30, subs=dict(zip(X, point, strict=True))))
            if not np.isfinite(ref) or abs(ref.imag) > 0 or abs(ref.real) > 1e12:
                continue
            got = float(f(point))
            assert got == pytest.approx(ref.real, rel=1e-12, abs=1e-12), str(expr)
            checked += 1
    assert checked > 400


def test_definitions_are_shared_not_expanded():
    a, b = sp.symbols("a b", real=True)
    t1 = sp.Symbol("t1", real=True)
    x = ca.SX.sym("x", 2)
    tr = SxTranslator({a: x[0], b: x[1]})
    tr.define([(t1, sp.sin(a) * b + a**2)])
    out = tr(t1 * t1 + t1)
    f = ca.Function("f", [x], [out])
    v = np.sin(0.3) * 1.7 + 0.09
    assert float(f([0.3, 1.7])) == pytest.approx(v * v + v, rel=1e-15)
    # the definition is evaluated once: a single sin in the graph
    assert f.n_instructions() < 12


def test_unbound_symbol_and_unknown_function_are_errors():
    tr = SxTranslator({})
    with pytest.raises(TranslationError, match="not bound"):
        tr(sp.Symbol("q"))
    with pytest.raises(TranslationError, match="no CasADi translation"):
        tr(sp.gamma(sp.Integer(3) + sp.Symbol("q")))
